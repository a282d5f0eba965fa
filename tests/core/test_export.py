"""Exports for digital and HIL simulation: CSV/JSON/.mat round trips and the C header compiled
and run against numpy.interp.  One synthetic design per module."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from synthetic import write_project  # noqa: E402

from gcs_core import design, load_project  # noqa: E402
from gcs_core.errors import InputError  # noqa: E402
from gcs_core.export import (C_FILE, CSV_FILES, JSON_FILE, MAT_FILE, export_data, parse_formats,  # noqa: E402
                             write_exports)
from gcs_core.export.cheader import c_string  # noqa: E402
from gcs_core.model import loop_model_from_design, open_loop_statespace  # noqa: E402

NASTY_NAME = 'VLS "pitch" \\ */ ??= é\nline2'
NOTCH = {"type": "notch", "name": "notch", "omega_rad_s": 30.0, "zeta_zero": 0.02, "zeta_pole": 0.5}
LEAD = {"type": "lead_lag", "name": "lead", "omega_zero_rad_s": 3.0, "omega_pole_rad_s": 12.0}
CHAIN = [NOTCH, LEAD]


def _h(sec, w):
    """H(jω) of a section from its parameters (the closed forms of docs/project-format.md)."""
    s = 1j * np.asarray(w, float)
    if sec["type"] == "notch":
        o, zz, zp = sec["omega_rad_s"], sec["zeta_zero"], sec["zeta_pole"]
        return (s * s + 2 * zz * o * s + o * o) / (s * s + 2 * zp * o * s + o * o)
    return (1 + s / sec["omega_zero_rad_s"]) / (1 + s / sec["omega_pole_rad_s"])


def _h_coef(cols, name, w, i=0):
    """H(jω) of the exported coefficients <name>_b2 … _a0 at row i."""
    s = 1j * np.asarray(w, float)
    b2, b1, b0, a2, a1, a0 = (float(np.ravel(cols[f"{name}_{c}"])[i]) for c in ("b2", "b1", "b0", "a2", "a1", "a0"))
    return (b2 * s * s + b1 * s + b0) / (a2 * s * s + a1 * s + a0)


W_TEST = np.array([0.3, 3.0, 12.0, 29.0, 30.0, 31.0, 200.0])


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    folder = tmp_path_factory.mktemp("export")
    path = write_project(folder, overrides={"name": NASTY_NAME, "filters": CHAIN,
                                            "events": [{"name": "burnout 1", "t_s": 60.0, "kind": "burnout"}]})
    design_result = design(load_project(path))
    out = folder / "out"
    written = write_exports(design_result, out, formats="csv,json,mat,c")
    ss = open_loop_statespace(loop_model_from_design(design_result))
    return {"path": path, "design_result": design_result, "out": out, "written": written, "ss": ss}


def _read_csv(path):
    return pd.read_csv(path)


def test_files_written(case):
    names = {p.name for ps in case["written"].values() for p in ps}
    assert names == set(CSV_FILES.values()) | {JSON_FILE, MAT_FILE, C_FILE}


def test_csv_gain_table_round_trip(case):
    g = case["design_result"].gains
    df = _read_csv(case["out"] / CSV_FILES["gains"])
    assert list(df.columns) == ["t_s", "KP", "KI", "KD", "integrator_on", "KP_uncapped", "KD_uncapped", "capped"]
    for c in ("t_s", "KP", "KI", "KD"):
        np.testing.assert_array_equal(df[c].to_numpy(), getattr(g, c))  # 17 digits: exact
    np.testing.assert_array_equal(df["integrator_on"].to_numpy(), g.integrator_on.astype(int))
    # the window [0, 5] s of the synthetic project: integrator off, KI = 0
    off = df["t_s"] <= 5.0
    assert (df.loc[off, "integrator_on"] == 0).all() and (df.loc[off, "KI"] == 0).all()


def test_csv_coefficients_round_trip(case):
    design_result = case["design_result"]
    for key, table in (("coefficients", design_result.coefficients), ("database", design_result.database)):
        df = _read_csv(case["out"] / CSV_FILES[key])
        np.testing.assert_array_equal(df["t_s"].to_numpy(), table.t_s)
        for c, v in table.columns.items():
            np.testing.assert_array_equal(df[c].to_numpy(), v)


def test_csv_statespace_round_trip(case):
    ss = case["ss"]
    df = _read_csv(case["out"] / CSV_FILES["statespace"])
    for m in "ABCD":
        M = getattr(ss, m)
        part = df[df["matrix"] == m]
        back = np.zeros(M.shape)
        back[part["instant"], part["row"], part["col"]] = part["value"]
        np.testing.assert_array_equal(back, M)
    a = df[df["matrix"] == "A"]
    assert list(a["col_name"].iloc[:len(ss.states)]) == list(ss.states)


def test_csv_filters_are_the_project_chain(case):
    """filters.csv: every section's continuous coefficients at every schedule instant, whose
    H(jω) is the section's closed form from the project's parameters."""
    df = _read_csv(case["out"] / CSV_FILES["filters"])
    np.testing.assert_array_equal(df["t_s"].to_numpy(), case["design_result"].gains.t_s)
    assert list(df.columns) == ["t_s"] + [f"{s['name']}_{c}" for s in CHAIN for c in ("b2", "b1", "b0", "a2", "a1", "a0")]
    for sec in CHAIN:
        for i in (0, len(df) - 1):
            np.testing.assert_allclose(_h_coef(df, sec["name"], W_TEST, i), _h(sec, W_TEST), rtol=1e-13)


def test_json_round_trip(case):
    d = json.loads((case["out"] / JSON_FILE).read_text(encoding="utf-8"))
    design_result, ss = case["design_result"], case["ss"]
    assert d["project"] == NASTY_NAME and d["format"] == "gcs-export"
    np.testing.assert_array_equal(np.array(d["gains"]["KP"]), design_result.gains.KP)
    np.testing.assert_array_equal(np.array(d["gains"]["integrator_on"]), design_result.gains.integrator_on.astype(int))
    for m in "ABCD":
        np.testing.assert_array_equal(np.array(d["statespace"][m]), getattr(ss, m))
    assert d["statespace"]["states"] == list(ss.states)
    np.testing.assert_array_equal(np.array(d["coefficients"]["M_alpha"]), design_result.coefficients["M_alpha"])
    assert [s["name"] for s in d["filters"]["sections"]] == ["notch", "lead"]
    assert [(s["type"], s["order"]) for s in d["filters"]["sections"]] == [("notch", 2), ("lead_lag", 1)]
    for sec in CHAIN:
        np.testing.assert_allclose(_h_coef(d["filters"], sec["name"], W_TEST), _h(sec, W_TEST), rtol=1e-13)
    assert d["lq_design"]["KP"] == design_result.lq.KP
    assert d["events"] == [{"name": "burnout 1", "t_s": 60.0, "kind": "burnout"}]


def test_mat_round_trip(case):
    from scipy.io import loadmat

    m = loadmat(case["out"] / MAT_FILE, squeeze_me=False, struct_as_record=True)
    design_result, ss = case["design_result"], case["ss"]
    g = m["gains"][0, 0]
    n = design_result.gains.t_s.size
    assert g["KP"].shape == (n, 1)  # MATLAB column vectors
    np.testing.assert_array_equal(g["t_s"][:, 0], design_result.gains.t_s)
    np.testing.assert_array_equal(g["KD"][:, 0], design_result.gains.KD)
    np.testing.assert_array_equal(g["integrator_on"][:, 0], design_result.gains.integrator_on.astype(float))
    s = m["statespace"][0, 0]
    assert s["A"].shape == (ss.nx, ss.nx, n)  # A(:,:,k) is instant k
    for k in (0, n // 2, n - 1):
        np.testing.assert_array_equal(s["A"][:, :, k], ss.A[k])
        np.testing.assert_array_equal(s["C"][:, :, k], ss.C[k])
    assert [str(x[0][0]) for x in s["states"]] == list(ss.states)
    c = m["coefficients"][0, 0]
    np.testing.assert_array_equal(c["M_beta"][:, 0], design_result.coefficients["M_beta"])
    f = m["filters"][0, 0]
    assert f["present"][0, 0] == 1.0 and [str(x[0][0]) for x in f["names"]] == ["notch", "lead"]
    cols = {k: f[k][:, 0] for k in f.dtype.names if k.startswith(("notch_", "lead_"))}
    for sec in CHAIN:
        np.testing.assert_allclose(_h_coef(cols, sec["name"], W_TEST), _h(sec, W_TEST), rtol=1e-13)
    lq = m["lq"][0, 0]
    assert lq["KP"][0, 0] == design_result.lq.KP
    assert str(m["info"][0, 0]["project"][0]) == NASTY_NAME


C_MAIN = r"""
#include <stdio.h>
#include "gcs_gains.h"
int main(void)
{
    static const double times[] = {TIMES};
    size_t k;
    printf("%s\n", gcs_project_name);
    for (k = 0; k < sizeof times / sizeof times[0]; ++k) {
        printf("%.17g %.17g %.17g %.17g %d\n", times[k],
               gcs_interp(gcs_t_s, gcs_KP, GCS_N, times[k]),
               gcs_interp(gcs_t_s, gcs_KI, GCS_N, times[k]),
               gcs_interp(gcs_db_t_s, gcs_db_M_alpha, GCS_DB_N, times[k]),
               (int)gcs_flag_at(gcs_t_s, gcs_integrator_on, GCS_N, times[k]));
    }
    printf("%d %d %.17g %.17g\n", GCS_NX, GCS_N_FILTERS, gcs_ss_A[GCS_N / 2][GCS_NX - 1][0],
           gcs_filter_lead_den[GCS_N - 1][2] / gcs_filter_lead_den[GCS_N - 1][1]);
    return 0;
}
"""


@pytest.mark.parametrize("std", ["c99", "c11"])
def test_c_header_compiles_and_interpolates(case, tmp_path, std):
    cc = shutil.which("cc")
    assert cc, "a C compiler (cc) is required"
    design_result, ss = case["design_result"], case["ss"]
    times = np.array([-3.0, 0.0, 4.9, 5.0, 5.2, 57.3, 60.25, 99.99, 100.0, 250.0])
    src = tmp_path / "main.c"
    src.write_text(C_MAIN.replace("TIMES", ", ".join(repr(float(t)) for t in times)))
    exe = tmp_path / "main"
    comp = subprocess.run([cc, "-Wall", "-Wextra", "-Werror", f"-std={std}", "-pedantic", "-I", str(case["out"]),
                           str(src), "-o", str(exe)], capture_output=True, text=True, timeout=120)
    assert comp.returncode == 0, comp.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=30, check=True)
    lines = run.stdout.splitlines()
    assert lines[0] + "\n" + lines[1] == NASTY_NAME  # the string literal survived quotes, \, */, ??=, é, \n
    rows = np.array([[float(x) for x in ln.split()] for ln in lines[2:2 + times.size]])
    np.testing.assert_array_equal(rows[:, 0], times)
    g, db = design_result.gains, design_result.database
    np.testing.assert_allclose(rows[:, 1], np.interp(times, g.t_s, g.KP), rtol=1e-14, atol=0)
    np.testing.assert_allclose(rows[:, 2], np.interp(times, g.t_s, g.KI), rtol=1e-14, atol=1e-300)
    np.testing.assert_allclose(rows[:, 3], np.interp(times, db.t_s, db["M_alpha"]), rtol=1e-14)
    _, _, _, on = design_result.gains.at(times)
    np.testing.assert_array_equal(rows[:, 4].astype(bool), on)
    nx, n_filters, a, lead_pole = lines[-1].split()
    assert int(nx) == ss.nx and int(n_filters) == 2
    assert float(lead_pole) == pytest.approx(LEAD["omega_pole_rad_s"], rel=1e-14)  # a0/a1 = ωp
    assert float(a) == ss.A[design_result.gains.t_s.size // 2, ss.nx - 1, 0]


@pytest.mark.parametrize("text, literal", [("abc", '"abc"'), ('a"b', '"a\\042b"'), ("a\\b", '"a\\134b"'),
                                           ("??=", '"\\077\\077="'), ("é", '"\\303\\251"'), ("\n", '"\\012"')])
def test_c_string_escapes(text, literal):
    assert c_string(text) == literal


@pytest.mark.parametrize("text, want", [("csv", ("csv",)), ("mat, c", ("mat", "c")), (" JSON ", ("json",)),
                                        ("csv,csv", ("csv",))])
def test_parse_formats(text, want):
    assert parse_formats(text) == want


@pytest.mark.parametrize("text", ["xlsx", "", "csv,hdf5"])
def test_parse_formats_rejects(text):
    with pytest.raises(InputError, match="--format"):
        parse_formats(text)


def test_no_filter_exports(tmp_path):
    path = write_project(tmp_path, overrides={"filters": []})
    data = export_data(design(load_project(path)))
    written = write_exports(data, tmp_path / "out", formats=("csv", "c", "json"))
    assert not (tmp_path / "out" / CSV_FILES["filters"]).exists()
    assert "#define GCS_N_FILTERS 0" in (tmp_path / "out" / C_FILE).read_text()
    assert json.loads((tmp_path / "out" / JSON_FILE).read_text())["filters"] is None
    assert set(written) == {"csv", "c", "json"}


def test_cli_export(case, tmp_path):
    from gcs_core.cli import main

    out = tmp_path / "x"
    assert main(["export", str(case["path"]), "--format", "mat", "--out", str(out)]) == 0
    assert [p.name for p in out.iterdir() if not p.name.startswith(".")] == [MAT_FILE]
    assert {p.name for p in out.iterdir() if p.name.startswith(".")} == {".gcs-manifest-export.json",
                                                                        ".gcs-outputs.lock"}
    assert main(["export", str(case["path"]), "--format", "xls", "--out", str(out)]) == 2
