"""Time variation in the simulator: the parameter segments and the gains per step or sample.

Oracles: the database read back by hand (straight-line departures, the hot-staging Mβ), the
gain table interpolated here with ``numpy.interp`` on its own rows, the controller law of
``docs/conventions.md`` applied to the recorded sensor readings, and the numpy reference loop
(``engine="numpy"``) for the compiled kernel with interpolated matrices.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gcs_core import design, load_project
from gcs_core.design.gains import apply_gain_edits, integrator_windows
from gcs_core.model.loop import build_loop_model
from gcs_core.model.statespace import plant_statespace
from gcs_core.simulation import RunSet, parse_scenario, parse_scenarios, simulate_batch
from gcs_core.simulation import segments as S
from gcs_core.simulation.simulator import _breakpoints, _per_step, _step_grid

from sim_helpers import RIGID_IDEAL, design_of
from synthetic import coefficient_columns


@pytest.fixture(scope="module")
def sample():
    """The pitch sample in its one-notch form (``sample_helpers``): the plant's time variation is
    the point here, not the shipped filter chain's schedule."""
    from gcs_core.project import parse_project

    from sim_helpers import SAMPLES, sample_data

    dr = design(parse_project(sample_data("vls_pitch", one_notch=True), path=SAMPLES / "vls_pitch.json"))
    scen = next(s for s in parse_scenarios(dr.project) if s.wind.gust is not None and not s.frozen)
    dt, n_steps, *_ = _step_grid(dr.project, scen)
    segs = S.segment_steps(dr, scen, n_steps, dt,
                           breakpoints=_breakpoints(dr, scen, (0.0,), integrator_windows(dr)))
    return dr, scen, dt, segs


def test_segment_edges_at_events_windows_and_scenario_times(sample):
    dr, scen, dt, segs = sample
    edges = scen.t0 + segs.edges * dt
    gust = scen.wind.gust
    db = dr.database
    U = np.maximum(db["U"], dr.project.analysis.min_velocity)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (U[1:] + U[:-1]) * np.diff(db.t_s))])
    gust_end = np.interp(np.interp(gust.at, db.t_s, x) + 2 * gust.half_length, x, db.t_s)
    must = [e.t_s for e in dr.events if scen.t0 < e.t_s < scen.t1]
    must += [0.0, 6.0, 100.0, 104.0, 145.0, gust.at, gust_end]  # the sample's windows, the gust
    for t in must:
        assert np.min(np.abs(edges - t)) <= dt / 2 + 1e-9, t


def test_hot_staging_is_followed_and_quiet_flight_keeps_long_segments(sample):
    """Stage-2 ignition: Mβ goes from −1.6 to −8.9 1/s² in 0.4 s (the database rows).  The plant
    the kernel integrates (each segment's first-step and last-step values, interpolated linearly
    in between) follows the database Mβ at every step of 61.5 … 65 s to 0.5 % of its size, where
    a fixed 0.5 s grid held one value per segment; the smooth flight keeps segments of seconds,
    the whole flight fewer segments than the 295 of that grid."""
    dr, scen, dt, segs = sample
    db = dr.database
    mb = db.at(np.array([62.0, 62.5]))["M_beta"]
    assert mb[0] > -1.8 and mb[1] < -8.5
    t_step = scen.t0 + (np.arange(segs.seg_of_step.size) + 0.5) * dt
    ours = _per_step(segs, db.at(segs.t_first)["M_beta"], db.at(segs.t_last)["M_beta"])
    sel = (t_step > 61.5) & (t_step < 65.0) & ~_near_step_change(t_step, [64.5], dt)
    truth = db.at(t_step[sel])["M_beta"]
    assert np.max(np.abs(ours[sel] - truth) / np.abs(truth)) < 0.005
    edges = scen.t0 + segs.edges * dt
    assert np.max(np.diff(edges)) >= 2.0
    assert segs.n < 295


def _near_step_change(t, times, dt):
    """Steps within a minimal segment of a separation (the data jump inside one segment)."""
    out = np.zeros(t.size, bool)
    for s in times:
        out |= np.abs(t - s) < (S.MIN_STEPS + 1) * dt
    return out


def test_each_segment_follows_the_straight_line_rule(sample):
    """Rule 2 checked directly: at every database row inside a segment, each plant entry is
    within tol·s_a of the straight line between the segment's ends (tol doubled for the bound's
    slack at the step rounding of the edges)."""
    dr, scen, dt, segs = sample
    db = dr.database
    rows = db.t_s[(db.t_s > scen.t0) & (db.t_s < scen.t1)]
    ends = scen.t0 + segs.edges * dt
    allv, loop_scale, _, _ = S._plant_entries(dr, rows, None, None)
    floor = np.maximum(S.FLOOR * np.abs(allv).max(axis=0), loop_scale)
    worst = 0.0
    for a, b in zip(ends[:-1], ends[1:]):
        inside = rows[(rows > a) & (rows < b)]
        if inside.size == 0 or b - a <= S.MIN_STEPS * dt * 1.5:
            continue
        va, _, _, _ = S._plant_entries(dr, np.array([a, b]), None, None)
        vi, _, _, _ = S._plant_entries(dr, inside, None, None)
        chord = va[0] + (inside - a)[:, None] / (b - a) * (va[1] - va[0])
        scale = np.maximum(np.abs(vi), floor)
        live = floor > 0
        worst = max(worst, float(np.max(np.abs(vi - chord)[:, live] / scale[:, live])))
    assert worst <= 2 * S.DEFAULT_TOL


def test_bending_frequency_change_per_segment_is_bounded(sample):
    """Rule 3: each mode's frequency moves by less than √(8·0.01·ζω/dt) within a segment."""
    dr, scen, dt, segs = sample
    ends = scen.t0 + segs.edges * dt
    c = dr.database.at(np.clip(ends, dr.database.t_s[0], dr.database.t_s[-1]))
    for i in (1, 2):
        w, z = c[f"bend{i}_omega"], np.maximum(c[f"bend{i}_zeta"], 1e-3)
        dw_max = np.sqrt(8 * S.BLEND_DAMPING * np.minimum(z[:-1] * w[:-1], z[1:] * w[1:]) / dt)
        jump = np.abs(np.diff(w))
        short = np.diff(ends) <= S.MIN_STEPS * dt + 1e-9  # a separation inside a minimal segment
        assert np.all((jump <= 1.05 * dw_max) | short)


# ---- gains per step / per sample from the gain table itself ----------------------------------
def _edited(design_result):
    """A gain table that is not Eq. 7: KP and KD rows edited, KI doubled on a stretch."""
    g = design_result.gains
    edits = [("KP", float(g.t_s[i]), float(g.KP[i]) * f) for i, f in ((40, 1.3), (41, 0.7), (42, 1.1))]
    edits += [("KD", float(g.t_s[41]), float(g.KD[41]) * 1.4)]
    edits += [("KI", float(g.t_s[i]), float(g.KI[i]) * 2.0) for i in range(36, 46)]
    return replace(design_result, gains=apply_gain_edits(g, edits))


def _table_gains(gains, windows, t):
    """The flight-software rule written out: KP, KD linear between rows; KI linear between the
    rows where the integrator is on, 0 inside the closed windows."""
    on = np.ones(t.size, bool)
    for a, b in windows:
        on &= ~((t >= a) & (t <= b))
    rows = gains.integrator_on
    KI = np.where(on, np.interp(t, gains.t_s[rows], gains.KI[rows]), 0.0)
    return np.interp(t, gains.t_s, gains.KP), KI, np.interp(t, gains.t_s, gains.KD), on


@pytest.mark.parametrize("sample_s, integrator", [(None, None), (0.01, "forward_euler"), (0.01, "tustin")])
def test_controller_uses_the_gain_table_at_each_step_or_sample(synthetic_project, sample_s, integrator):
    """Rigid ideal loop without notch across an integrator-off edge (5 s) with an edited gain
    table: the recorded command is KP·e + KI·ξ − KD·ω_m with the table's gains at each step (or
    tick), ξ the integral of the recorded e (trapezoids; at the ticks the accumulator of the
    integrator form: forward Euler, or Tustin ξ_k = s_k + (T/2)·on_k·e_k)."""
    over = {**RIGID_IDEAL, "schedule.integrator_off": [[0.0, 5.0]]}
    if sample_s:
        over["controller"] = {"sample_s": sample_s, "integrator": integrator}
    dr = _edited(design_of(synthetic_project(over)))
    sc = parse_scenario({"name": "s", "reference": {"type": "ramp", "rate_deg_s": 0.3, "amplitude_deg": 1.0,
                                                    "start_s": 3.0},
                         "t_start_s": 3.0, "t_end_s": 24.0})
    sim = simulate_batch(dr, sc)
    t, dt = sim.t_s, sim.dt
    e = sim["theta_ref"][0] - sim["theta_meas"][0]
    w = sim["rate_meas"][0]
    KP, KI, KD, on = _table_gains(dr.gains, [(0.0, 5.0)], t)
    if not sample_s:
        xi = np.concatenate([[0.0], np.cumsum(0.5 * dt * (on[1:] * (e[1:] + e[:-1])))])
        u = KP * e + KI * xi - KD * w
        np.testing.assert_allclose(sim["command"][0][1:], u[1:], rtol=0, atol=1e-9 * np.max(np.abs(u)))
    else:
        m = int(round(sample_s / dt))
        ticks = np.arange(0, t.size, m)
        xi = np.concatenate([[0.0], np.cumsum(sample_s * on[ticks][:-1] * e[ticks][:-1])])
        if integrator == "tustin":
            xi = xi + 0.5 * sample_s * on[ticks] * e[ticks]
        u = KP[ticks] * e[ticks] + KI[ticks] * xi - KD[ticks] * w[ticks]
        np.testing.assert_allclose(sim["command"][0][ticks], u, rtol=0, atol=1e-9 * np.max(np.abs(u)))
    # not vacuous: the edited gains differ from Eq. 7 and the integrator switches on inside the run
    eq7 = design_of(synthetic_project(over)).gains
    assert np.max(np.abs(dr.gains.KI - eq7.KI)) > 1e-3 and on[0] == 0 and on[-1] == 1


def test_time_shift_moves_the_plant_not_the_gains(synthetic_project):
    """A run with Δt = +2 s: its plant is the nominal run's 2 s later, its gains (and window) stay
    on nominal time: the recorded command keeps the nominal table's gains."""
    over = {**RIGID_IDEAL, "schedule.integrator_off": [[0.0, 5.0]]}
    dr = design_of(synthetic_project(over))
    sc = parse_scenario({"name": "s", "reference": {"type": "step", "amplitude_deg": 0.3, "start_s": 4.0},
                         "t_start_s": 3.0, "t_end_s": 12.0})
    sim = simulate_batch(dr, sc, RunSet.from_arrays(time_shift_s=[0.0, 2.0]))
    t, dt = sim.t_s, sim.dt
    KP, KI, KD, on = _table_gains(dr.gains, [(0.0, 5.0)], t)
    for r in (0, 1):
        e = sim["theta_ref"][r] - sim["theta_meas"][r]
        xi = np.concatenate([[0.0], np.cumsum(0.5 * dt * (on[1:] * (e[1:] + e[:-1])))])
        u = KP * e + KI * xi - KD * sim["rate_meas"][r]
        np.testing.assert_allclose(sim["command"][r][1:], u[1:], rtol=0, atol=1e-9 * np.max(np.abs(u)))
    assert np.max(np.abs(sim["theta"][1] - sim["theta"][0])) > 1e-6


# ---- the compiled kernel with interpolated matrices ------------------------------------------
NOTCH_TRACK = {"type": "notch", "omega_rad_s": {"track_mode": 1, "ratio": 1.0, "fallback_rad_s": 20.0},
               "zeta_zero": 0.05, "zeta_pole": 0.5}
LEAD_TABLE = {"type": "lead_lag", "omega_zero_rad_s": {"table": {"t_s": [0.0, 5.0, 100.0], "values": [3.0, 5.0, 6.0]}},
              "omega_pole_rad_s": 15.0}
LOWPASS = {"type": "lowpass", "omega_rad_s": 45.0, "zeta": 0.7}

def _columns():
    cols = coefficient_columns(n_modes=2, seed=None)
    cols["thrust_n"] = 4.0e5 + 2.0e3 * cols["t_s"]
    cols["inertia_kgm2"] = 6.0e5 - 2.0e3 * cols["t_s"]
    return cols


@pytest.mark.parametrize("case, overrides, runs_kw", [
    ("continuous, notch tracking mode 1", {"filters": [NOTCH_TRACK]}, {}),
    ("continuous chain: tracking notch, lead-lag on a time table, low-pass",
     {"filters": [NOTCH_TRACK, LEAD_TABLE, LOWPASS]}, {}),
    ("sampled controller", {"controller": {"sample_s": 0.01}}, {}),
    ("sampled chain: tracking notch, lead-lag on a time table, low-pass",
     {"filters": [NOTCH_TRACK, LEAD_TABLE, LOWPASS], "controller": {"sample_s": 0.01}}, {}),
    ("dispersed plant, 8 runs", {}, dict(M_alpha_scale=np.linspace(0.8, 1.2, 8), time_shift_s=np.linspace(-1, 1, 8))),
])
def test_kernel_equals_reference_with_interpolated_matrices(synthetic_project, case, overrides, runs_kw):
    dr = design_of(synthetic_project({**overrides, "schedule.integrator_off": [[0.0, 5.0]]}, n_modes=2,
                                     columns=_columns()))
    sc = parse_scenario({"name": "k", "reference": {"type": "step", "amplitude_deg": 0.5, "start_s": 4.2},
                         "t_start_s": 4.0, "t_end_s": 6.5,
                         "wind": {"gust": {"speed_mps": 30.0, "half_length_m": 60.0, "at_s": 4.5}},
                         "sensor_faults": [{"sensor": "rate_gyro", "kind": "noise",
                                            "noise_density_deg_s_rthz": 0.01}],
                         "disturbances": [{"kind": "thrust_misalignment", "angle_deg": 0.2, "offset_m": 0.01},
                                          {"kind": "booster_imbalance", "fraction": 0.05, "arm_m": 1.0,
                                           "t0_s": 5.0, "t1_s": 5.6}]})
    runs = RunSet.from_arrays(**runs_kw) if runs_kw else None
    fast = simulate_batch(dr, sc, runs, engine="numba", param_tol=1e-4)
    ref = simulate_batch(dr, sc, runs, engine="numpy", param_tol=1e-4)
    assert fast.n_segments > 3  # the interpolation inside segments is exercised
    for sig, arr in ref.signals.items():
        scale = max(1.0, float(np.max(np.abs(arr))))
        np.testing.assert_allclose(fast[sig], arr, rtol=0, atol=1e-12 * scale, err_msg=sig)
    np.testing.assert_allclose(fast.max_dynamic_nozzle, ref.max_dynamic_nozzle, rtol=1e-12, atol=1e-15)


def test_plant_entries_are_those_of_the_loop_model(sample):
    """The monitored quantities are the plant matrices themselves (a change of the plant model,
    e.g. a new wind column, is followed without touching the rule)."""
    dr, _, _, _ = sample
    t = np.array([10.0, 62.3])
    vals, _, w, _ = S._plant_entries(dr, t, None, None)
    c = dr.database.at(t)
    z = np.zeros(2)
    ps = plant_statespace(build_loop_model(dr.project, c, z, z, z, np.ones(2, bool)))
    n = ps.A[0].size
    np.testing.assert_array_equal(vals[:, :n], ps.A.reshape(2, -1))
    np.testing.assert_array_equal(w[:, 0], c["bend1_omega"])
