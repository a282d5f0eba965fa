"""Full-flight runs, batching and the scheduled integrator."""

from __future__ import annotations

import control
import numpy as np
import pytest

from gcs_core.simulation import RunSet, parse_scenario, simulate_batch

from sim_helpers import RIGID_IDEAL, design_of, frozen_step, rigid_closed_loop, run
from synthetic import coefficient_columns

FLIGHT = {"name": "flight", "reference": {"type": "ramp", "rate_deg_s": 0.05, "amplitude_deg": 1.0,
                                          "start_s": 10.0},
          "t_start_s": 0.0, "t_end_s": 100.0,
          "wind": {"profile": {"peak_mps": 30.0}, "gust": {"speed_mps": 9.0, "half_length_m": 100.0, "at_s": 60.0},
                   "dryden": {"seed": 4, "intensity_mps": 2.0}},
          "sensor_faults": [{"sensor": "rate_gyro", "kind": "noise", "value": 0.01, "sample_hz": 100.0, "from_s": 0.0}],
          "thrust_variant": {"M_beta_scale": 0.9, "t0_s": 40.0, "t1_s": 70.0}}


@pytest.mark.parametrize("case, overrides, n_modes, seed", [
    ("nominal", {}, 1, None),
    ("two modes + notch", {"filters": [{"type": "notch", "omega_rad_s": 22.0, "zeta_zero": 0.05, "zeta_pole": 0.5}]},
     2, 3),
    ("sampled controller", {"controller": {"sample_s": 0.01}, "sensors": {"rate_gyro": None}}, 1, 7),
    ("simplified plant, ideal actuator", {"analysis": {"plant": "simplified", "bending_modes": False},
                                          "actuator": None}, 0, 11),
])
def test_full_flight_has_no_nan(synthetic_project, case, overrides, n_modes, seed):
    cols = coefficient_columns(n_modes=n_modes, seed=seed)
    design_result = design_of(synthetic_project({**overrides, "scenarios": [FLIGHT]}, n_modes=n_modes, columns=cols))
    sim = simulate_batch(design_result, parse_scenario(FLIGHT))
    for name, arr in sim.signals.items():
        assert np.all(np.isfinite(arr)), name
    assert np.all(np.isfinite(sim.max_nozzle)) and sim.t_s[-1] == pytest.approx(100.0)
    ref = sim["theta_ref"][0]
    assert ref[-1] == pytest.approx(np.deg2rad(1.0))


def test_batch_equals_separate_runs(synthetic_project):
    design_result = design_of(synthetic_project())
    sc = parse_scenario({"name": "g", "reference": {"type": "step", "amplitude_deg": 0.2}, "frozen_time_s": 50.0,
                         "duration_s": 3.0, "wind": {"gust": {"speed_mps": 9.0, "half_length_m": 80.0, "at_s": 0.5}}})
    scales, shifts = np.array([0.5, 1.0, 2.0]), np.array([0.0, 0.3, -0.2])
    batch = simulate_batch(design_result, sc, RunSet.from_arrays(gust_scale=scales, gust_shift_s=shifts))
    for r in range(3):
        one = simulate_batch(design_result, sc, RunSet.from_arrays(gust_scale=scales[r], gust_shift_s=shifts[r]))
        np.testing.assert_allclose(batch["theta"][r], one["theta"][0], rtol=0, atol=1e-13)
        assert batch.max_nozzle[r] == pytest.approx(one.max_nozzle[0], abs=1e-15)


def test_dispersed_batch_matches_shared_path_and_scaled_runs(synthetic_project):
    """Per-run plant matrices: run 0 (scale 1) equals the shared-matrix nominal run; a scaled
    run differs.  Time-varying scenario over 2 schedule steps."""
    design_result = design_of(synthetic_project())
    sc = parse_scenario({"name": "s", "reference": {"type": "step", "amplitude_deg": 0.2, "start_s": 50.2},
                         "t_start_s": 50.0, "t_end_s": 51.5})
    nominal = simulate_batch(design_result, sc)
    batch = simulate_batch(design_result, sc, RunSet.from_arrays(M_alpha_scale=[1.0, 1.3], bend_omega_scale=[1.0, 0.9]))
    np.testing.assert_allclose(batch["theta"][0], nominal["theta"][0], rtol=0, atol=1e-12)
    assert np.max(np.abs(batch["theta"][1] - nominal["theta"][0])) > 1e-5


def test_integrator_off_window_gives_the_type0_error(synthetic_project):
    """Frozen at t = 2 s (integrator off): θ_ss = −Mβ·KP·A/a1, a1 = −(Mα + KP·Mβ)."""
    design_result = design_of(synthetic_project(RIGID_IDEAL))
    amp = 0.2
    sim = run(design_result, frozen_step(2.0, amp, duration=20.0, dt=0.002))
    _, _, _, p = rigid_closed_loop(design_result, 2.0)
    a1 = -(p["Ma"] + p["KP"] * p["Mb"])
    assert sim["theta"][0][-1] == pytest.approx(-p["Mb"] * p["KP"] * np.deg2rad(amp) / a1, rel=1e-4)


def test_integrator_is_held_in_the_window_and_resumes_after(synthetic_project):
    """Flight 3 → 75 s, integrator off over [0, 8] s: inside the window θ settles on the type-0
    value −Mβ·KP·A/a1 (integrator held); after it the error is the scheduled integrator's."""
    design_result = design_of(synthetic_project({**RIGID_IDEAL, "schedule.integrator_off": [[0.0, 8.0]]}))
    amp = np.deg2rad(0.2)
    sc = parse_scenario({"name": "s", "reference": {"type": "step", "amplitude_deg": 0.2, "start_s": 3.0},
                         "t_start_s": 3.0, "t_end_s": 75.0})
    sim = run(design_result, sc)
    t, th = sim.t_s, sim["theta"][0]
    _, _, _, p = rigid_closed_loop(design_result, 7.75)
    a1 = -(p["Ma"] + p["KP"] * p["Mb"])
    type0 = -p["Mb"] * p["KP"] * amp / a1
    assert abs(type0 / amp - 1) > 5e-3  # distinguishable from the target
    assert np.interp(7.75, t, th) == pytest.approx(type0, rel=1e-3)
    # after the window the integrator tracks the quasi-steady error of a scheduled integrator:
    # θ = θr needs KI·ξ = Mα·θr/Mβ, i.e. ξ = −Mα·θr/(p0·ωd²) with Eq. 7, so e = ξ̇ = −Ṁα·θr/(p0·ωd²)
    db = design_result.database
    dMa = np.gradient(db["M_alpha"], db.t_s)
    for tt in (35.0, 70.0):
        pred = -np.interp(tt, db.t_s, dMa) * amp / (design_result.lq.p0 * design_result.lq.omega_d**2)
        assert amp - np.interp(tt, t, th) == pytest.approx(pred, rel=0.2)


@pytest.mark.parametrize("integrator, c", [("forward_euler", 0.0), ("backward_euler", 1.0), ("tustin", 0.5)])
def test_sampled_controller_matches_the_discrete_loop(synthetic_project, integrator, c):
    """Controller at Ts = 20 ms, rigid ideal loop: the sampled-data closed loop built with
    python-control (plant c2d ZOH, accumulator s_{k+1} = s_k + Ts·e_k, ξ_k = s_k + c·Ts·e_k for
    the integrator form) gives the same samples."""
    Ts = 0.02
    design_result = design_of(synthetic_project({**RIGID_IDEAL, "controller": {"sample_s": Ts,
                                                                               "integrator": integrator}}))
    amp = 0.1
    sim = run(design_result, frozen_step(55.0, amp, duration=10.0, dt=0.002))
    _, _, _, p = rigid_closed_loop(design_result, 55.0)
    Ap = np.array([[0.0, 1.0], [p["Ma"], 0.0]])
    Bp = np.array([[0.0], [-p["Mb"]]])
    d = control.c2d(control.ss(Ap, Bp, np.eye(2), 0), Ts, "zoh")
    Ad, Bd = np.asarray(d.A), np.asarray(d.B)
    # state [θ, θ̇, s], u_k = (KP + c·Ts·KI)(r − θ_k) + KI s_k − KD θ̇_k, r = 1
    kp = p["KP"] + c * Ts * p["KI"]
    K = np.array([[-kp, -p["KD"], p["KI"]]])
    A = np.block([[Ad + Bd @ K[:, :2], Bd * p["KI"]], [np.array([[-Ts, 0.0]]), np.ones((1, 1))]])
    B = np.vstack([Bd * kp, [[Ts]]])
    cl = control.ss(A, B, np.array([[1.0, 0.0, 0.0]]), 0, Ts)
    n = int(10.0 / Ts)
    y = control.step_response(cl, np.arange(n + 1) * Ts).outputs * np.deg2rad(amp)
    ours = np.interp(np.arange(n + 1) * Ts, sim.t_s, sim["theta"][0])
    np.testing.assert_allclose(ours, y, atol=1e-9 * np.deg2rad(amp) + 1e-12)
