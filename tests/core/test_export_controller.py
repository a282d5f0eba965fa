"""One discretisation everywhere (issue 13, items 3–4): the simulator's sampled controller, the
exported difference equations and the exported C ``gcs_step()`` give the same commands.

Oracles: the law written out here from the exported JSON alone (gains per sample by
``numpy.interp`` of the exported rows and the window rule, the notch from its exported
coefficients or its continuous parameters and the Tustin closed form, the Direct Form II
transposed recurrences), and the C file compiled with ``cc -std=c99 -Wall -Wextra -Werror``,
run on the sensor samples the simulator recorded."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

from gcs_core import design, load_project
from gcs_core.export import write_exports
from gcs_core.simulation import parse_scenario, simulate_batch

pytestmark = pytest.mark.xdist_group("export_controller")

NOTCH_24 = {"omega_rad_s": 24.0, "zeta_zero": 0.01, "zeta_pole": 0.5}
NOTCH_TRACK = {"omega_rad_s": 20.0, "zeta_zero": 0.05, "zeta_pole": 0.5, "track_bending_mode": 1}

CASES = {
    "constant notch, Tustin, compute delay 4 ms": {
        "notch": NOTCH_24, "controller": {"sample_s": 0.02, "compute_delay_s": 0.004}},
    "tracking notch, backward Euler, plain bilinear, anti-alias": {
        "notch": NOTCH_TRACK, "controller": {"sample_s": 0.01, "integrator": "backward_euler",
                                             "prewarp_rad_s": "none",
                                             "anti_alias": {"rate_gyro": {"omega_rad_s": 150.0, "zeta": 0.7}}}},
    "tracking notch prewarped at 18 rad/s, forward Euler": {
        "notch": NOTCH_TRACK, "controller": {"sample_s": 0.02, "integrator": "forward_euler",
                                             "prewarp_rad_s": 18.0, "compute_delay_s": 0.02}},
    "tracking notch, Tustin prewarped at its own frequency (the defaults)": {
        "notch": NOTCH_TRACK, "controller": {"sample_s": 0.02}},
    "no notch, Tustin": {"notch": None, "controller": {"sample_s": 0.01, "compute_delay_s": 0.01}},
    "ZOH notch (constant), matched controller": {
        "notch": NOTCH_24, "controller": {"sample_s": 0.02, "discretization": {"notch": "zoh",
                                                                               "controller": "matched"}}},
}

SCENARIO = {"name": "flight", "reference": {"type": "step", "amplitude_deg": 0.5, "start_s": 4.2},
            "t_start_s": 3.0, "t_end_s": 9.0,
            "wind": {"gust": {"speed_mps": 25.0, "half_length_m": 60.0, "at_s": 5.0}},
            "sensor_faults": [{"sensor": "rate_gyro", "kind": "noise", "noise_density_deg_s_rthz": 0.02}]}


@pytest.fixture(scope="module", params=list(CASES))
def case(request, tmp_path_factory):
    """A sampled project across an integrator-off edge (5 s), simulated (every step recorded)
    and exported (JSON, C in double and in float)."""
    from synthetic import write_project

    folder = tmp_path_factory.mktemp("case")
    over = {**CASES[request.param], "schedule.integrator_off": [[0.0, 5.0]]}
    dr = design(load_project(write_project(folder, overrides=over)))
    sim = simulate_batch(dr, parse_scenario(SCENARIO))
    T = dr.project.data["controller"]["sample_s"]
    m = int(round(T / sim.dt))
    ticks = np.arange(0, sim.t_s.size, m)
    samples = np.stack([sim.t_s[ticks], sim["theta_ref"][0][ticks], sim["theta_meas"][0][ticks],
                        sim["rate_meas"][0][ticks]], axis=1)
    out = {}
    for real in ("double", "float"):
        out[real] = folder / real
        write_exports(dr, out[real], formats=("json", "c", "csv", "mat") if real == "double" else ("c",),
                      c_real=real)
    exported = json.loads((out["double"] / "gcs_export.json").read_text())["digital_controller"]
    return dict(name=request.param, dr=dr, samples=samples, command=sim["command"][0][ticks], out=out,
                exported=exported, folder=folder)


def exported_law(dc, samples):
    """β_c at each sample from the exported JSON only: t, θref, θ_m, ω_m columns of ``samples``."""
    t, r, th, w = samples.T
    rows = {k: np.asarray(v, float) for k, v in dc["rows"].items()}
    tt, T, c = rows["t_s"], dc["sample_s"], dc["integrator_c"]
    KP, KD = np.interp(t, tt, rows["KP"]), np.interp(t, tt, rows["KD"])
    on = rows["row_flag"][np.clip(np.searchsorted(tt, t, side="right") - 1, 0, tt.size - 1)] > 0
    for t0, t1 in dc["integrator_off_windows"]:
        on &= ~((t >= t0) & (t <= t1))
    on_rows = rows["integrator_on"] > 0
    KI = np.where(on, np.interp(t, tt[on_rows], rows["KI"][on_rows]), 0.0)
    if "notch_b0" not in rows:  # no notch: the identity section
        b = np.tile([1.0, 0.0, 0.0, 0.0, 0.0], (t.size, 1))
    elif dc["notch_schedule"] is None:
        b = np.stack([np.full(t.size, rows[f"notch_{k}"][0]) for k in ("b0", "b1", "b2", "a1", "a2")], axis=1)
    else:  # Tustin of the interpolated notch: s = K (z - 1)/(z + 1)
        sch = {k: np.asarray(v, float) for k, v in dc["notch_schedule"].items()}
        wn, zz, zp = (np.interp(t, sch["t_s"], sch[k]) for k in ("omega_rad_s", "zeta_zero", "zeta_pole"))
        pw = dc["prewarp_rad_s"]["notch"]
        K = {"centre": wn / np.tan(wn * T / 2), "none": np.full(t.size, 2 / T)}.get(pw) if isinstance(pw, str) \
            else np.full(t.size, pw / np.tan(pw * T / 2))
        den = K**2 + 2 * zp * wn * K + wn**2
        b = np.stack([(K**2 + 2 * zz * wn * K + wn**2) / den, 2 * (wn**2 - K**2) / den,
                      (K**2 - 2 * zz * wn * K + wn**2) / den, 2 * (wn**2 - K**2) / den,
                      (K**2 - 2 * zp * wn * K + wn**2) / den], axis=1)
    s = w1 = w2 = 0.0
    out = np.empty(t.size)
    for k in range(t.size):
        e = r[k] - th[k]
        ei = e if on[k] else 0.0
        v = KP[k] * e + KI[k] * (s + c * T * ei) - KD[k] * w[k]
        s += T * ei
        y = b[k, 0] * v + w1
        w1, w2 = b[k, 1] * v - b[k, 3] * y + w2, b[k, 2] * v - b[k, 4] * y
        out[k] = y
    return out


def test_simulator_equals_the_exported_difference_equations(case):
    """Fed the sensor samples the simulator recorded, the exported law gives the simulator's
    commands to 1e-12 (and they are not trivial: the step, gust and noise move them)."""
    ref = exported_law(case["exported"], case["samples"])
    u = case["command"]
    assert np.max(np.abs(u)) > 1e-3
    np.testing.assert_allclose(u, ref, rtol=0, atol=1e-12)


def test_export_says_whether_the_notch_is_scheduled(case):
    dc = case["exported"]
    assert (dc["notch_schedule"] is not None) == ("tracking" in case["name"])
    assert dc["rows"]["t_s"] == case["dr"].gains.t_s.tolist()


def test_csv_and_mat_hold_the_json_rows(case):
    """The same coefficients in every format: digital_controller.csv (17 digits) and the .mat
    struct ``digital`` equal the JSON rows exactly; the rule (period, integrator c) too."""
    import pandas as pd
    from scipy.io import loadmat

    from gcs_core.export import DIGITAL_CSV_FILES

    dc, out = case["exported"], case["out"]["double"]
    df = pd.read_csv(out / DIGITAL_CSV_FILES["rows"])
    mat = loadmat(out / "gcs_export.mat", squeeze_me=True, struct_as_record=False)["digital"]
    assert list(df.columns) == list(dc["rows"])
    for k, v in dc["rows"].items():
        np.testing.assert_array_equal(df[k].to_numpy(), v)
        np.testing.assert_array_equal(np.atleast_1d(getattr(mat.rows, k)), v)
    rule = dict(pd.read_csv(out / DIGITAL_CSV_FILES["rule"]).itertuples(index=False))
    assert float(rule["sample_s"]) == dc["sample_s"] == mat.sample_s
    assert float(rule["integrator_c"]) == dc["integrator_c"] == mat.integrator_c
    assert (out / DIGITAL_CSV_FILES["notch"]).exists() == (dc["notch_schedule"] is not None)


MAIN_C = r"""
#include <stdio.h>
#include "gcs_controller.h"

int main(void)
{
    gcs_state x;
    double t, r, th, w;
    gcs_init(&x);
    while (scanf("%lf %lf %lf %lf", &t, &r, &th, &w) == 4) {
        gcs_real u = gcs_step(&x, t, (gcs_real)r, (gcs_real)th, (gcs_real)w);
        printf("%.17g\n", (double)u);
    }
    return 0;
}
"""


def _compiled(folder, out):
    cc = shutil.which("cc")
    if cc is None:  # a required test: under CI=true this skip fails the run (tests/conftest.py)
        pytest.skip("no C compiler (cc) on this machine")
    (folder / "main.c").write_text(MAIN_C)
    exe = folder / "step"
    comp = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I", str(out),
                           str(out / "gcs_controller.c"), str(folder / "main.c"), "-o", str(exe), "-lm"],
                          capture_output=True, text=True)
    assert comp.returncode == 0, comp.stderr
    return exe


@pytest.mark.parametrize("real, tol", [("double", 1e-9), ("float", 1e-4)])
def test_c_step_equals_the_simulator(case, real, tol):
    """``gcs_step()`` compiled warning-free, run on the recorded sensor sequence: the simulator's
    commands to 1e-9 (double) or 1e-4 of their largest magnitude (float)."""
    folder = case["folder"] / f"build_{real}"
    folder.mkdir(exist_ok=True)
    exe = _compiled(folder, case["out"][real])
    text = "\n".join(" ".join(repr(float(v)) for v in row) for row in case["samples"])
    run = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    got = np.array([float(x) for x in run.stdout.split()])
    u = case["command"]
    assert got.size == u.size
    err = np.max(np.abs(got - u))
    if real == "double":
        assert err <= tol
    else:
        assert err <= tol * np.max(np.abs(u))
    head = (case["out"][real] / "gcs_controller.h").read_text()
    assert f"typedef {real} gcs_real;" in head


def test_continuous_project_exports_no_controller_step(synthetic_project, tmp_path):
    """Without controller.sample_s nothing of the digital controller is written."""
    dr = design(load_project(synthetic_project({"notch": NOTCH_24})))
    written = write_exports(dr, tmp_path, formats=("json", "c", "csv"))
    names = {p.name for ps in written.values() for p in ps}
    assert not names & {"gcs_controller.h", "gcs_controller.c", "digital_controller.csv"}
    assert "digital_controller" not in json.loads((tmp_path / "gcs_export.json").read_text())


def test_cli_c_type_float(synthetic_project, tmp_path):
    """``gcs export --format c --c-type float`` writes the float step next to the header."""
    from gcs_core.cli import main

    path = synthetic_project({"notch": NOTCH_24, "controller": {"sample_s": 0.02}})
    assert main(["export", str(path), "--format", "c", "--c-type", "float", "--out", str(tmp_path / "o")]) == 0
    assert "typedef float gcs_real;" in (tmp_path / "o" / "gcs_controller.h").read_text()
    assert (tmp_path / "o" / "gcs_gains.h").exists()


def test_scheduled_zoh_notch_is_not_written_in_c(synthetic_project, tmp_path):
    """The C step recomputes a scheduled notch by Tustin only: a tracking notch discretised by
    ZOH is a one-line error naming the key for the C format, and exported with its rule in JSON."""
    from gcs_core.errors import InputError

    dr = design(load_project(synthetic_project({"notch": NOTCH_TRACK, "controller": {
        "sample_s": 0.02, "discretization": {"notch": "zoh"}}})))
    with pytest.raises(InputError, match="controller.discretization") as err:
        write_exports(dr, tmp_path / "c", formats=("c",))
    assert "\n" not in str(err.value)
    assert not (tmp_path / "c" / "gcs_gains.h").exists()  # nothing of the C set is written
    write_exports(dr, tmp_path / "j", formats=("json",))
    dc = json.loads((tmp_path / "j" / "gcs_export.json").read_text())["digital_controller"]
    assert dc["discretization"]["notch"] == "zoh" and dc["notch_schedule"] is not None
