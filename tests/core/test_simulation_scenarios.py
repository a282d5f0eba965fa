"""Scenario parsing, wind models, indexes and the CLI (the tuner: ``test_tuning.py``)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from gcs_core.cli import EXIT_INPUT, EXIT_REQUIREMENT, main
from gcs_core.errors import InputError
from gcs_core.simulation import parse_scenario, step_indexes
from gcs_core.simulation.scenario import DrydenSpec, GustSpec, ProfileSpec
from gcs_core.simulation.wind import dryden_field, gust_speed, profile_speed
from gcs_core.project import load_project

from sim_helpers import RIGID_IDEAL

STEP = {"name": "step", "reference": {"type": "step", "amplitude_deg": 0.5, "start_s": 0.2},
        "frozen_time_s": 55.0, "duration_s": 6.0}


def test_parse_scenario_units():
    sc = parse_scenario({"name": "a", "reference": {"type": "ramp", "rate_deg_s": 2.0, "amplitude_deg": 1.0,
                                                     "start_s": 10.0},
                         "t_start_s": 5.0, "t_end_s": 20.0,
                         "sensor_faults": [{"sensor": "rate_gyro", "kind": "bias", "value": 0.5, "from_s": 7.0}]})
    assert sc.t0 == 5.0 and not sc.frozen
    assert sc.reference(np.array([9.0, 10.25, 30.0])) == pytest.approx(np.deg2rad([0.0, 0.5, 1.0]))
    assert sc.faults[0].value == pytest.approx(np.deg2rad(0.5)) and sc.faults[0].start == 7.0
    prog = parse_scenario({"name": "p", "reference": {"type": "program", "program": [[0, 0], [2, 4]]},
                           "frozen_time_s": 1.0, "duration_s": 3.0})
    assert prog.reference(1.0) == pytest.approx(np.deg2rad(2.0))


@pytest.mark.parametrize("ref, key", [({"type": "ramp"}, "rate_deg_s"), ({"type": "step"}, "amplitude_deg"),
                                      ({"type": "program", "program": [[1, 0], [0, 1]]}, "program")])
def test_parse_scenario_errors_name_the_key(ref, key):
    with pytest.raises(InputError, match=key):
        parse_scenario({"name": "x", "reference": ref, "frozen_time_s": 1.0, "duration_s": 1.0})


def test_one_minus_cosine_gust_shape():
    g = GustSpec(speed=9.0, half_length=100.0, at=0.0)
    x = np.array([-1.0, 0.0, 50.0, 100.0, 150.0, 200.0, 201.0])
    np.testing.assert_allclose(gust_speed(x, g), [0, 0, 4.5 * (1 - np.cos(np.pi / 2)), 9.0, 4.5, 0.0, 0.0],
                               atol=1e-12)


def test_profile_peak():
    p = ProfileSpec(peak=40.0, peak_altitude=11000.0, width=3000.0, surface=5.0)
    assert profile_speed(11000.0, p) == pytest.approx(40.0)
    assert profile_speed(0.0, p) == pytest.approx(5.0, abs=0.01)


@pytest.mark.parametrize("sigma, L", [(2.0, 266.7), (6.0, 533.4)])
def test_dryden_intensity_and_correlation(sigma, L):
    """The field's std is σ and its correlation at lag L matches the Dryden w-component
    ρ(ξ) = (1 − ξ/(2L))·e^(−ξ/L) at ξ = L: ½·e^(−1)."""
    grid, f = dryden_field(4000 * L, DrydenSpec(seed=1, intensity=sigma, length=L), seeds=[1, 2])
    assert np.std(f) == pytest.approx(sigma, rel=0.05)
    lag = int(round(L / (grid[1] - grid[0])))
    rho = np.mean([np.corrcoef(v[:-lag], v[lag:])[0, 1] for v in f])
    assert rho == pytest.approx(0.5 * np.exp(-1.0), abs=0.03)
    _, f2 = dryden_field(100 * L, DrydenSpec(seed=1, intensity=sigma, length=L), seeds=[1])
    _, f3 = dryden_field(100 * L, DrydenSpec(seed=1, intensity=sigma, length=L), seeds=[1])
    np.testing.assert_array_equal(f2, f3)  # reproducible from the seed


@pytest.mark.parametrize("tr, os_, ts", [(1.0, 0.0, 1.0)])
def test_step_indexes_on_a_known_curve(tr, os_, ts):
    """First-order y = 1 − e^(−t): t_R = ln 9, settling (2 %) = ln 50, no overshoot."""
    t = np.linspace(0, 20, 200001)
    si = step_indexes(t, 1 - np.exp(-t), 1.0)
    assert si.rise_time == pytest.approx(np.log(9.0), rel=1e-6)
    assert si.settling_time == pytest.approx(np.log(50.0), rel=1e-6)
    assert si.overshoot == 0.0


def _project(synthetic_project, **over):
    return synthetic_project({**RIGID_IDEAL, "scenarios": [STEP], **over})


def _eq3_closed_loop(project_path, t_s):
    """The rigid ideal loop at ``t_s`` written from the paper, apart from the simulator: θ/θref of
    Eq. 3 and β/θref (β = KP·e + KI·∫e − KD·θ̇, e = θref − θ), as python-control transfer functions,
    from the coefficient file and the design's gain table at that instant."""
    import control

    from gcs_core.pipeline import design

    c = pd.read_csv(project_path.parent / "coefficients.csv").set_index("t_s").loc[t_s]
    Ma, Mb = float(c["M_alpha"]), float(c["M_beta"])
    g = design(load_project(project_path)).gains
    i = int(np.flatnonzero(np.isclose(g.t_s, t_s))[0])
    KP, KI, KD = float(g.KP[i]), float(g.KI[i]), float(g.KD[i])
    den = [1.0, -KD * Mb, -(Ma + KP * Mb), -KI * Mb]
    theta = control.tf([-KP * Mb, -KI * Mb], den)
    s = control.tf("s")
    e = 1 - theta
    beta = control.minreal((KP + KI / s) * e - KD * s * theta, verbose=False)
    return theta, beta, KP


def test_cli_simulate_writes_performance_and_responses(synthetic_project, tmp_path):
    """``gcs simulate`` on the rigid ideal loop (frozen at 55 s, 0.5° step at 0.2 s): every index
    of performance.json and the histories of responses.csv against Eq. 3 (python-control)."""
    import control

    amp, t_step = 0.5, 0.2
    sc = {**STEP, "duration_s": 20.0}
    p = _project(synthetic_project, scenarios=[sc])
    out = tmp_path / "out"
    assert main(["simulate", str(p), "--out", str(out)]) == 0
    perf = json.loads((out / "performance.json").read_text())
    e = perf["scenarios"][0]
    theta, beta, KP = _eq3_closed_loop(p, 55.0)
    info = control.step_info(theta, T=np.linspace(0.0, 20.0 - t_step, 200_001))
    assert e["rise_time_s"] == pytest.approx(info["RiseTime"], rel=0.01)
    assert e["overshoot_pct"] == pytest.approx(info["Overshoot"], rel=0.01)
    assert e["settling_time_s"] == pytest.approx(info["SettlingTime"], rel=0.01)
    assert info["Overshoot"] > 10  # so the largest error after the rise is the overshoot
    assert e["max_attitude_error_deg"] == pytest.approx(amp * info["Overshoot"] / 100, rel=0.01)
    # ideal actuator: the nozzle jumps by β(0⁺) = KP·A within the step of the reference (the
    # simulator takes the step as a ramp over that step: O(dt) more of KI·∫e and the response)
    assert e["max_nozzle_deg"] == pytest.approx(KP * amp, rel=2e-3)
    assert e["max_nozzle_rate_deg_s"] == pytest.approx(KP * amp / e["dt_s"], rel=2e-3)
    assert (e["saturated"], e["time_saturated_s"], e["diverged"], e["diverged_at_s"]) == (False, 0.0, False, None)
    req = {"rise_time_s": (0.3, 3.0), "overshoot_pct": 30.0, "nozzle_max_deg": 3.0}  # tests/synthetic.py
    v = e["verdict"]
    assert v["rise_time_s"]["pass"] == (req["rise_time_s"][0] < info["RiseTime"] < req["rise_time_s"][1])
    assert info["Overshoot"] > req["overshoot_pct"] and not v["overshoot_pct"]["pass"]
    assert v["nozzle_max_deg"]["pass"] and v["stable"]["pass"]
    assert perf["pass"] is False and e["pass"] is False
    df = pd.read_csv(out / "responses.csv")
    t = df["t_s"].to_numpy()
    assert t[-1] == pytest.approx(20.0) and np.diff(t) == pytest.approx(e["dt_s"])
    np.testing.assert_array_equal(df["theta_ref_deg"], np.where(t >= t_step - 1e-9, amp, 0.0))
    after = t >= t_step - 1e-9
    ref_theta = control.step_response(theta, t[after] - t_step).outputs * amp
    ref_beta = control.step_response(beta, t[after] - t_step).outputs * amp
    assert np.max(np.abs(df["theta_deg"][after] - ref_theta)) < 0.005 * amp
    # the ideal actuator passes the command of the previous step to the plant (no algebraic loop):
    # β lags by about a step while it falls fast after the kick, so it is compared from 1 s on
    late = t[after] - t_step >= 1.0
    assert np.max(np.abs(df["nozzle_deg"][after][late] - ref_beta[late])) < 0.005 * KP * amp
    # and it ends where Eq. 2 is at rest with θ = A: 0 = Mα·A − Mβ·β
    c = pd.read_csv(p.parent / "coefficients.csv").set_index("t_s").loc[55.0]
    assert df["nozzle_deg"].iloc[-1] == pytest.approx(c["M_alpha"] / c["M_beta"] * amp, rel=1e-3)
    assert np.all(df["theta_deg"][~after] == 0.0) and np.all(df["nozzle_deg"][~after] == 0.0)


def test_cli_strict_exits_3_when_a_requirement_fails(synthetic_project, tmp_path):
    p = _project(synthetic_project, **{"requirements.overshoot_pct": 0.001})
    assert main(["simulate", str(p), "--out", str(tmp_path / "o")]) == 0
    assert main(["simulate", str(p), "--out", str(tmp_path / "o"), "--strict"]) == EXIT_REQUIREMENT


def test_cli_simulate_scenario_outside_database_is_input_error(synthetic_project, tmp_path, capsys):
    bad = {**STEP, "frozen_time_s": 500.0}
    p = synthetic_project({"scenarios": [bad]})
    assert main(["simulate", str(p), "--out", str(tmp_path / "o")]) == EXIT_INPUT
    assert "outside the database" in capsys.readouterr().err


def test_cli_run_writes_design_stability_and_performance(synthetic_project, tmp_path):
    p = synthetic_project({"scenarios": [STEP, {**STEP, "name": "other", "frozen_time_s": 70.0}]})
    out = tmp_path / "run"
    code = main(["run", str(p), "--out", str(out), "--strict"])
    assert code == EXIT_REQUIREMENT  # the synthetic vehicle fails its margins (bending, no notch)
    for f in ("gain_table.csv", "stability.csv", "performance.json", "responses.npz"):
        assert (out / f).is_file(), f
    npz = np.load(out / "responses.npz")
    assert "other/theta_deg" in npz.files


