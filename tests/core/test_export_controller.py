"""One discretisation everywhere (issue 13, items 3–4): the simulator's sampled controller, the
exported difference equations and the exported C ``gcs_step()`` give the same commands.

Oracles: the law written out here from the exported JSON alone (gains per sample by
``numpy.interp`` of the exported rows and the window rule, each filter section from its exported
coefficients or, when scheduled, its continuous parameters and the Tustin closed form, the Direct
Form II transposed recurrences), and the C file compiled with ``cc -std=c99 -Wall -Wextra -Werror``,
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

NOTCH_24 = {"type": "notch", "omega_rad_s": 24.0, "zeta_zero": 0.01, "zeta_pole": 0.5}
NOTCH_TRACK = {"type": "notch", "omega_rad_s": {"track_mode": 1, "ratio": 1.0, "fallback_rad_s": 20.0},
               "zeta_zero": 0.05, "zeta_pole": 0.5}
LEAD_TABLE = {"type": "lead_lag", "omega_zero_rad_s": {"table": {"t_s": [0.0, 4.6, 7.0], "values": [3.0, 4.0, 5.0]}},
              "omega_pole_rad_s": 14.0}
LOWPASS = {"type": "lowpass", "omega_rad_s": 60.0, "zeta": 0.7}
LEAD = {"type": "lead_lag", "omega_zero_rad_s": 4.0, "omega_pole_rad_s": 12.0}

CASES = {
    "constant notch, Tustin, compute delay 4 ms": {
        "filters": [NOTCH_24], "controller": {"sample_s": 0.02, "compute_delay_s": 0.004}},
    "tracking notch, backward Euler, plain bilinear, anti-alias": {
        "filters": [NOTCH_TRACK], "controller": {"sample_s": 0.01, "integrator": "backward_euler",
                                                 "prewarp_rad_s": "none",
                                                 "anti_alias": {"rate_gyro": {"omega_rad_s": 150.0, "zeta": 0.7}}}},
    "tracking notch prewarped at 18 rad/s, forward Euler": {
        "filters": [NOTCH_TRACK], "controller": {"sample_s": 0.02, "integrator": "forward_euler",
                                                 "prewarp_rad_s": 18.0, "compute_delay_s": 0.02}},
    "tracking notch, Tustin prewarped at its own frequency (the defaults)": {
        "filters": [NOTCH_TRACK], "controller": {"sample_s": 0.02}},
    "no filters, Tustin": {"filters": [], "controller": {"sample_s": 0.01, "compute_delay_s": 0.01}},
    "ZOH notch (constant), matched controller": {
        "filters": [NOTCH_24], "controller": {"sample_s": 0.02, "discretization": {"notch": "zoh",
                                                                                   "controller": "matched"}}},
    "chain: tracking notch, lead-lag on a time table, low-pass (scheduled sections), Tustin": {
        "filters": [NOTCH_TRACK, LEAD_TABLE, LOWPASS], "controller": {"sample_s": 0.01, "compute_delay_s": 0.003}},
    "chain: constant notch, lead-lag, low-pass, filters by matched": {
        "filters": [NOTCH_24, LEAD, LOWPASS], "controller": {"sample_s": 0.02, "discretization": {"filters": "matched"}}},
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
    n = t.size
    KP, KD = np.interp(t, tt, rows["KP"]), np.interp(t, tt, rows["KD"])
    on = rows["row_flag"][np.clip(np.searchsorted(tt, t, side="right") - 1, 0, tt.size - 1)] > 0
    for t0, t1 in dc["integrator_off_windows"]:
        on &= ~((t >= t0) & (t <= t1))
    on_rows = rows["integrator_on"] > 0
    KI = np.where(on, np.interp(t, tt[on_rows], rows["KI"][on_rows]), 0.0)
    sections = []  # (coefficients (n, 5) per sample, order)
    for sec in dc["sections"]:
        name = sec["name"]
        if not sec["scheduled"]:
            b = np.stack([np.full(n, rows[f"{name}_{k}"][0]) for k in ("b0", "b1", "b2", "a1", "a2")], axis=1)
        else:  # Tustin s = K (z - 1)/(z + 1) of the section with its interpolated parameters
            sch = {k: np.asarray(v, float) for k, v in dc["filter_schedule"].items()}
            p = {k[len(name) + 1:]: np.interp(t, sch["t_s"], v) for k, v in sch.items() if k.startswith(name + "_")}
            one, zero = np.ones(n), np.zeros(n)
            if sec["type"] == "notch":
                wn = p["omega_rad_s"]
                num, den, wc = [one, 2 * p["zeta_zero"] * wn, wn**2], [one, 2 * p["zeta_pole"] * wn, wn**2], wn
            elif sec["type"] == "lowpass":
                wn = p["omega_rad_s"]
                num, den, wc = [zero, zero, wn**2], [one, 2 * p["zeta"] * wn, wn**2], wn
            else:  # lead-lag (1 + s/ωz)/(1 + s/ωp)
                num, den = [zero, 1 / p["omega_zero_rad_s"], one], [zero, 1 / p["omega_pole_rad_s"], one]
                wc = p["omega_pole_rad_s"]
            pw = sec["prewarp_rad_s"]
            K = {"centre": wc / np.tan(wc * T / 2), "none": np.full(n, 2 / T)}.get(pw) if isinstance(pw, str) \
                else np.full(n, pw / np.tan(pw * T / 2))
            z = np.ones(n)  # (z + 1)^2 times each polynomial, z = K (z-1)/(z+1) substituted
            poly = [[q[0] * K**2 + q[1] * K + q[2], 2 * (q[2] - q[0] * K**2), q[0] * K**2 - q[1] * K + q[2]]
                    for q in (num, den)]
            if sec["order"] == 1:  # (b1 K + b0, b0 - b1 K) / (a1 K + a0, a0 - a1 K)
                poly = [[q[1] * K + q[2], q[2] - q[1] * K, 0 * z] for q in (num, den)]
            d0 = poly[1][0]
            b = np.stack([poly[0][0] / d0, poly[0][1] / d0, poly[0][2] / d0, poly[1][1] / d0, poly[1][2] / d0], axis=1)
        sections.append((b, sec["order"]))
    s = 0.0
    state = [[0.0, 0.0] for _ in sections]
    out = np.empty(n)
    for k in range(n):
        e = r[k] - th[k]
        ei = e if on[k] else 0.0
        v = KP[k] * e + KI[k] * (s + c * T * ei) - KD[k] * w[k]
        s += T * ei
        for (b, order), st in zip(sections, state):
            y = b[k, 0] * v + st[0]
            if order == 2:
                st[0], st[1] = b[k, 1] * v - b[k, 3] * y + st[1], b[k, 2] * v - b[k, 4] * y
            else:
                st[0] = b[k, 1] * v - b[k, 3] * y
            v = y
        out[k] = v
    return out


def test_simulator_equals_the_exported_difference_equations(case):
    """Fed the sensor samples the simulator recorded, the exported law gives the simulator's
    commands to 1e-12 (and they are not trivial: the step, gust and noise move them)."""
    ref = exported_law(case["exported"], case["samples"])
    u = case["command"]
    assert np.max(np.abs(u)) > 1e-3
    np.testing.assert_allclose(u, ref, rtol=0, atol=1e-12)


def test_export_says_which_sections_are_scheduled(case):
    """A tracking notch and a lead-lag on a time table are scheduled, constant sections are not;
    the sections are listed in chain order with their block and method."""
    dc = case["exported"]
    project = CASES[case["name"]]["filters"]
    assert [s["type"] for s in dc["sections"]] == [s["type"] for s in project]
    assert [s["scheduled"] for s in dc["sections"]] == [s in (NOTCH_TRACK, LEAD_TABLE) for s in project]
    assert (dc["filter_schedule"] is not None) == any(s["scheduled"] for s in dc["sections"])
    assert [s["block"] for s in dc["sections"]] == ["notch" if s["type"] == "notch" else "filters" for s in project]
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
    assert (out / DIGITAL_CSV_FILES["schedule"]).exists() == (dc["filter_schedule"] is not None)
    assert (out / DIGITAL_CSV_FILES["sections"]).exists() == bool(dc["sections"])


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
    dr = design(load_project(synthetic_project({"filters": [NOTCH_24]})))
    written = write_exports(dr, tmp_path, formats=("json", "c", "csv"))
    names = {p.name for ps in written.values() for p in ps}
    assert not names & {"gcs_controller.h", "gcs_controller.c", "digital_controller.csv"}
    assert "digital_controller" not in json.loads((tmp_path / "gcs_export.json").read_text())


def test_cli_c_type_float(synthetic_project, tmp_path):
    """``gcs export --format c --c-type float`` writes the float step next to the header."""
    from gcs_core.cli import main

    path = synthetic_project({"filters": [NOTCH_24], "controller": {"sample_s": 0.02}})
    assert main(["export", str(path), "--format", "c", "--c-type", "float", "--out", str(tmp_path / "o")]) == 0
    assert "typedef float gcs_real;" in (tmp_path / "o" / "gcs_controller.h").read_text()
    assert (tmp_path / "o" / "gcs_gains.h").exists()


def test_scheduled_zoh_notch_is_not_written_in_c(synthetic_project, tmp_path):
    """The C step recomputes a scheduled notch by Tustin only: a tracking notch discretised by
    ZOH is a one-line error naming the key for the C format, and exported with its rule in JSON."""
    from gcs_core.errors import InputError

    dr = design(load_project(synthetic_project({"filters": [NOTCH_TRACK], "controller": {
        "sample_s": 0.02, "discretization": {"notch": "zoh"}}})))
    with pytest.raises(InputError, match="controller.discretization") as err:
        write_exports(dr, tmp_path / "c", formats=("c",))
    assert "\n" not in str(err.value)
    assert not (tmp_path / "c" / "gcs_gains.h").exists()  # nothing of the C set is written
    write_exports(dr, tmp_path / "j", formats=("json",))
    dc = json.loads((tmp_path / "j" / "gcs_export.json").read_text())["digital_controller"]
    assert dc["discretization"]["notch"] == "zoh" and dc["filter_schedule"] is not None
