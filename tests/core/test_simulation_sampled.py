"""The simulator's sampled controller keeps the notch where the continuous design put it
(issue 13: a zero-order hold of the notch moved its null from 24 to 21.5 rad/s at T = 20 ms).

Oracles: the continuous notch depth 20·log10(ζz/ζp) at ω_n, and the ZOH figures of
``docs/digital-controller.md`` (null 21.46 rad/s, −11.8 dB at 24 rad/s), measured here as the
steady-state amplitude of the controller's response to sinusoids, by least squares."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_core import design, load_project
from gcs_core.simulation import parse_scenario, simulate_batch
from gcs_core.simulation.sampled import digital_spec, sampled_controller

NOTCH = {"type": "notch", "omega_rad_s": 24.0, "zeta_zero": 0.01, "zeta_pole": 0.5}
T = 0.02
DEPTH_DB = 20 * np.log10(0.01 / 0.5)  # −33.98 dB


def _amplitude(t, y, w):
    """Complex amplitude of the e^{jωt} component of y (least squares with a constant)."""
    M = np.stack([np.cos(w * t), np.sin(w * t), np.ones_like(t)], axis=1)
    c = np.linalg.lstsq(M, y, rcond=None)[0]
    return c[0] - 1j * c[1]


def _design(synthetic_project, notch_method):
    return design(load_project(synthetic_project({"filters": [NOTCH], "controller": {
        "sample_s": T, "discretization": {"notch": notch_method}}})))


@pytest.mark.parametrize("method, null_rad_s, gain_24_db, tol_db", [
    ("tustin", 24.0, DEPTH_DB, 0.05),   # prewarped at the notch: the continuous null and depth
    ("zoh", 21.46, -11.8, 0.1),         # a zero-order hold of the notch: the null moves
])
def test_simulated_controller_notch_null(synthetic_project, method, null_rad_s, gain_24_db, tol_db):
    """The simulator's controller (``sampled_controller``, the rows it runs), fed rate-gyro
    sinusoids with θref = θ_m = 0: β_c = −KD·N(z)·ω_m, so β_c/(−KD·ω_m) is the notch gain."""
    dr = _design(synthetic_project, method)
    n = 1500
    ctrl = sampled_controller(dr, digital_spec(dr.project), np.full(n, 50.0))
    w = np.concatenate([np.arange(20.0, 26.0, 0.02), [24.0]])
    t = T * np.arange(n)
    u = np.zeros((n, w.size, 3))
    u[:, :, 2] = np.sin(np.outer(t, w))
    beta, _ = ctrl.run(u)
    tail = slice(n // 2, n)
    gain = np.array([abs(_amplitude(t[tail], beta[tail, i], w[i])) for i in range(w.size)]) / ctrl.KD[0]
    gain_db = 20 * np.log10(gain)
    assert gain_db[-1] == pytest.approx(gain_24_db, abs=tol_db)
    assert w[np.argmin(gain_db[:-1])] == pytest.approx(null_rad_s, abs=0.03)


def test_closed_loop_simulation_notch_depth_at_24(synthetic_project):
    """In a closed-loop simulation (frozen at 50 s, attitude reference a 0.1° sinusoid at
    24 rad/s) the recorded command's 24 rad/s component is the pre-notch law's times the
    continuous depth with Tustin, and about −11.8 dB with a ZOH notch."""
    out = {}
    for method in ("tustin", "zoh"):
        dr = _design(synthetic_project, method)
        t_prog = np.arange(0.0, 12.0 + 1e-9, 0.002)
        prog = np.stack([t_prog, 0.1 * np.sin(24.0 * t_prog)], axis=1).tolist()
        sc = parse_scenario({"name": "sine", "reference": {"type": "program", "program": prog},
                             "frozen_time_s": 50.0, "duration_s": 12.0, "dt_s": 0.002})
        sim = simulate_batch(dr, sc)
        m = int(round(T / sim.dt))
        k = np.arange(0, sim.t_s.size, m)
        tk = sim.t_s[k]
        e = sim["theta_ref"][0][k] - sim["theta_meas"][0][k]
        ctrl = sampled_controller(dr, digital_spec(dr.project), np.full(k.size, 50.0))
        c = ctrl.feedthrough
        xi = np.concatenate([[0.0], np.cumsum(T * e)[:-1]]) + c * T * e  # the integrator is on at 50 s
        v = ctrl.KP[0] * e + ctrl.KI[0] * xi - ctrl.KD[0] * sim["rate_meas"][0][k]
        tail = tk > 6.0
        ratio = _amplitude(tk[tail], sim["command"][0][k][tail], 24.0) / _amplitude(tk[tail], v[tail], 24.0)
        out[method] = 20 * np.log10(abs(ratio))
    assert out["tustin"] == pytest.approx(DEPTH_DB, abs=0.1)
    assert out["zoh"] == pytest.approx(-11.8, abs=0.2)


@pytest.mark.parametrize("zeta", [None, 0.6])
def test_anti_alias_filter_on_the_attitude_reading(synthetic_project, zeta):
    """``controller.anti_alias.attitude``: the reading the controller samples is the true
    attitude (rigid, ideal sensors) through ω/(s + ω) or ω²/(s² + 2ζωs + ω²); oracle
    ``scipy.signal.lsim`` of the recorded θ (linear between steps of 1 ms)."""
    from scipy.signal import lsim

    from sim_helpers import RIGID_IDEAL, frozen_step

    w = 40.0
    aa = {"omega_rad_s": w} if zeta is None else {"omega_rad_s": w, "zeta": zeta}
    dr = design(load_project(synthetic_project({**RIGID_IDEAL, "controller": {
        "sample_s": 0.01, "anti_alias": {"attitude": aa}}})))
    sim = simulate_batch(dr, frozen_step(55.0, 1.0, duration=3.0, dt=0.001))
    sys = ([w], [1.0, w]) if zeta is None else ([w * w], [1.0, 2 * zeta * w, w * w])
    ref = lsim(sys, sim["theta"][0], sim.t_s)[1]
    peak = np.max(np.abs(sim["theta"][0]))
    assert peak > 1e-3
    np.testing.assert_allclose(sim["theta_meas"][0], ref, rtol=0, atol=1e-5 * peak)
    assert np.max(np.abs(sim["theta_meas"][0] - sim["theta"][0])) > 1e-2 * peak  # the filter acts


@pytest.mark.parametrize("T, delay, dt, m", [
    (0.02, 0.012, 0.002, 10),    # 12 ms is 6 steps of 2 ms
    (0.02, 0.017, 0.002, 20),    # 17 ms needs 1 ms steps
    (0.01, 0.0, 0.003, 4),       # no delay: the first m with T/m ≤ dt
    (0.02, 0.0123, 0.002, 10),   # no m up to 40 fits: rounded (with a warning)
])
def test_steps_per_period(T, delay, dt, m):
    from gcs_core.simulation.sampled import steps_per_period

    assert steps_per_period(T, delay, dt) == m


def test_command_is_a_staircase_delayed_by_the_compute_delay(synthetic_project):
    """Ideal actuator (β = u_c(t − τ)), T = 20 ms, compute delay 5 ms: the command is held
    between ticks and the nozzle is the same staircase exactly 5 ms later (dt = T/12 makes both
    whole numbers of steps), without a warning."""
    from sim_helpers import RIGID_IDEAL, frozen_step

    dr = design(load_project(synthetic_project({**RIGID_IDEAL, "controller": {
        "sample_s": 0.02, "compute_delay_s": 0.005}})))
    sim = simulate_batch(dr, frozen_step(55.0, 0.2, duration=2.0, dt=0.002))
    assert sim.dt == pytest.approx(0.02 / 12) and not sim.warnings  # 12 steps per period, τ = 3 steps
    u, beta = sim["command"][0], sim["nozzle"][0]
    k = np.arange(1, u.size)
    held = k[k % 12 != 0]
    np.testing.assert_array_equal(u[held], u[held - 1])  # held between the ticks
    assert np.ptp(u) > 1e-3 and np.count_nonzero(np.diff(u)) > 50
    # the command of the tick t_j drives the plant over [t_j + 3 dt, …): the nozzle recorded at
    # t_{k+1} is the input held over the step [t_k, t_{k+1}], i.e. u(t_{k−3})
    np.testing.assert_array_equal(beta[4:], u[:-4])


def test_sampled_notch_and_gains_stay_on_nominal_time(synthetic_project, monkeypatch):
    """A run whose plant is shifted by +2 s keeps the flight software's schedule: the ticks'
    notch is the Tustin image (prewarped at ω) of the tracked mode at the nominal time, the gains
    those of the table there."""
    import gcs_core.simulation.simulator as simulator
    from gcs_core.simulation import RunSet

    seen = []
    real = simulator.sampled_controller
    monkeypatch.setattr(simulator, "sampled_controller", lambda *a: seen.append(real(*a)) or seen[-1])
    notch = {"type": "notch", "omega_rad_s": {"track_mode": 1, "ratio": 1.0}, "zeta_zero": 0.05, "zeta_pole": 0.5}
    dr = design(load_project(synthetic_project({"filters": [notch],
                                                "controller": {"sample_s": T}})))
    sc = parse_scenario({"name": "f", "reference": {"type": "step", "amplitude_deg": 0.1, "start_s": 0.1},
                         "frozen_time_s": 80.0, "duration_s": 0.2})
    simulate_batch(dr, sc, RunSet.from_arrays(1, time_shift_s=2.0))
    ctrl = seen[0]
    db, g = dr.database, dr.gains
    wn = np.interp(80.0, db.t_s, db["bend1_omega"])
    K = wn / np.tan(wn * T / 2)
    den = K**2 + 2 * 0.5 * wn * K + wn**2
    np.testing.assert_allclose(ctrl.sections[0].beta[0], [(K**2 + 2 * 0.05 * wn * K + wn**2) / den,
                                                          2 * (wn**2 - K**2) / den,
                                                          (K**2 - 2 * 0.05 * wn * K + wn**2) / den], rtol=1e-13)
    np.testing.assert_allclose(ctrl.KP, np.interp(80.0, g.t_s, g.KP), rtol=1e-15)
    assert abs(np.interp(82.0, db.t_s, db["bend1_omega"]) - wn) > 0.1  # the shift would have moved it
