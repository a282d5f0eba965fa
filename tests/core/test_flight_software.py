"""Time shifts move the vehicle, never the flight software (``docs/stability.md`` § flight
software and vehicle), and any subset of a section's ``<name>_*`` columns overrides the project's
parameters (here the migrated notch section "notch": ``notch_omega``, ``notch_zeta_zero``, …).

Oracles: the database columns read directly at t and t + Δt, and L(jω) written out here from
Eq. 1, the bending equations, the gyro, the actuator with its delay and the notch."""

from dataclasses import replace

import numpy as np
import pytest

from gcs_core import design, load_project
from gcs_core.errors import InputError
from gcs_core.model import loop_model_from_design, open_loop_response, shifted_loop_model
from gcs_core.model import filter_chain
from gcs_core.samples import sample_path
from gcs_core.units import G0

from sample_helpers import one_notch_project


@pytest.fixture(scope="module")
def vls_pitch():
    return design(one_notch_project("vls_pitch"))


def _at(db, col, t):
    return np.interp(t, db.t_s, db[col])


def _notch(chain, k=0):
    """(ω, ζ_zero, ζ_pole) (n,) of notch section k: ω its centre frequency, the dampings read back
    from its coefficients after checking their form [1, 2ζz·ω, ω²] / [1, 2ζp·ω, ω²]."""
    b, a, w = chain.num[:, k], chain.den[:, k], chain.centre_rad_s()[:, k]
    assert np.all(b[:, 0] == 1.0) and np.all(a[:, 0] == 1.0)
    np.testing.assert_allclose(b[:, 2], w * w, rtol=1e-15)
    np.testing.assert_allclose(a[:, 2], w * w, rtol=1e-15)
    return w, b[:, 1] / (2.0 * w), a[:, 1] / (2.0 * w)


@pytest.mark.parametrize("dt", [-2.0, 2.0])
def test_tracking_notch_stays_on_the_nominal_schedule(vls_pitch, dt):
    """The sample's notch tracks bending mode 1: shifted by Δt, the vehicle's modes move to
    t + Δt, the notch stays at ω₁(t) (at 101 s, Δt = +2 s: 38.5 rad/s, not the 101.7 rad/s of the
    third stage's mode at 103 s)."""
    db, g = vls_pitch.database, vls_pitch.gains
    m0 = loop_model_from_design(vls_pitch)
    m = loop_model_from_design(vls_pitch, time_shift_s=dt)
    t_v = np.clip(g.t_s + dt, db.t_s[0], db.t_s[-1])
    np.testing.assert_array_equal(m.filters.num, m0.filters.num)
    np.testing.assert_array_equal(m.filters.den, m0.filters.den)
    np.testing.assert_allclose(_notch(m.filters)[0], _at(db, "bend1_omega", g.t_s), rtol=1e-14)
    np.testing.assert_allclose(m.bend_omega[:, 0], _at(db, "bend1_omega", t_v), rtol=1e-14)
    np.testing.assert_allclose(m.M_alpha, _at(db, "M_alpha", t_v), rtol=1e-14, atol=1e-300)
    for k in ("KP", "KI", "KD", "integrator_on"):
        np.testing.assert_array_equal(getattr(m, k), getattr(m0, k))
    if dt > 0:
        i = int(np.argmin(np.abs(g.t_s - 101.0)))
        assert _notch(m.filters)[0][i] == pytest.approx(38.5, abs=0.05)
        assert m.bend_omega[i, 0] == pytest.approx(101.7, abs=0.05)


def test_dispersion_keeps_the_nominal_notch(vls_pitch):
    m0 = loop_model_from_design(vls_pitch)
    m = loop_model_from_design(vls_pitch, scale={"bend1_omega": 1.1, "M_alpha": 1.2})
    np.testing.assert_array_equal(m.filters.den, m0.filters.den)
    np.testing.assert_allclose(m.bend_omega[:, 0], 1.1 * m0.bend_omega[:, 0], rtol=1e-15)
    np.testing.assert_allclose(m.M_alpha, 1.2 * m0.M_alpha, rtol=1e-15)


def _L_oracle(db, project, t, dt, KP, KI, KD, w):
    """L(jω) at nominal time t with the vehicle at t + Δt, written out from the equations."""
    tv = t + dt
    c = {k: _at(db, k, tv) for k in ("M_alpha", "M_beta", "M_q", "Z_alpha", "Z_beta", "U")}
    s = 1j * w
    za, zb = c["Z_alpha"] / c["U"], c["Z_beta"] / c["U"]
    theta = -(c["M_beta"] * s + (c["M_beta"] * za - c["M_alpha"] * zb)) / (
        s**3 + (c["M_q"] + za) * s**2 + (c["M_q"] * za - c["M_alpha"]) * s + c["M_alpha"] * G0 / c["U"])
    theta_m, rate = theta, s * theta
    for i in (1, 2):
        wi, zi, ki = (_at(db, f"bend{i}_{f}", tv) for f in ("omega", "zeta", "gain"))
        sg = _at(db, f"bend{i}_slope_gyro", tv)
        sa = _at(db, f"bend{i}_slope_att", tv) if f"bend{i}_slope_att" in db else sg
        eta = ki / (s * s + 2 * zi * wi * s + wi * wi)
        theta_m, rate = theta_m + sa * eta, rate + sg * s * eta
    g, a, n = project.rate_gyro, project.actuator, project.data["filters"][0]
    rate = rate * g.omega**2 / (s * s + 2 * g.zeta * g.omega * s + g.omega**2)
    wn = n["omega_rad_s"]["ratio"] * _at(db, "bend1_omega", t)  # the flight software: nominal time
    notch = (s * s + 2 * n["zeta_zero"] * wn * s + wn * wn) / (s * s + 2 * n["zeta_pole"] * wn * s + wn * wn)
    act = a.omega**2 / (s * s + 2 * a.zeta * a.omega * s + a.omega**2) * np.exp(-s * a.delay)
    return notch * act * ((KP + KI / s) * theta_m + KD * rate)


@pytest.mark.parametrize("t", [38.5, 64.0, 101.0, 102.5])
def test_shifted_loop_against_the_equations(vls_pitch, t):
    db, g, p = vls_pitch.database, vls_pitch.gains, vls_pitch.project
    i = int(np.argmin(np.abs(g.t_s - t)))
    m = loop_model_from_design(vls_pitch, time_shift_s=2.0).select([i])
    w = np.geomspace(0.05, 500.0, 4001)
    ref = _L_oracle(db, p, g.t_s[i], 2.0, g.KP[i], g.KI[i] if g.integrator_on[i] else 0.0, g.KD[i], w)
    np.testing.assert_allclose(open_loop_response(m, w)[0], ref, rtol=1e-10)


def test_per_instant_shift_and_vehicle_hook(vls_pitch):
    """shifted_loop_model takes one shift per instant and a vehicle transformation; the flight
    software is the same for every shift."""
    db, g, p = vls_pitch.database, vls_pitch.gains, vls_pitch.project
    t = g.t_s[:6]
    shift = np.array([0.0, 1.0, -1.0, 2.0, 0.5, 3.0])
    m = shifted_loop_model(p, db, t, g.KP[:6], g.KI[:6], g.KD[:6], g.integrator_on[:6], time_shift_s=shift,
                           vehicle=lambda c: c.scaled(M_beta=0.9))
    tv = np.clip(t + shift, db.t_s[0], db.t_s[-1])
    np.testing.assert_allclose(m.M_beta, 0.9 * _at(db, "M_beta", tv), rtol=1e-14)
    np.testing.assert_allclose(_notch(m.filters)[0], _at(db, "bend1_omega", t), rtol=1e-14)


def test_simulator_notch_equals_the_rule(vls_pitch, monkeypatch):
    """The simulator's controller block gets the filter chain of the rule: a frozen flight at 101 s
    whose run is shifted by +2 s keeps the notch at ω₁(101 s), as shifted_loop_model gives it.
    (The sampled controller's chain keeps nominal time too: test_simulation_sampled.py.)"""
    import gcs_core.simulation.simulator as sim
    from gcs_core.simulation import RunSet, parse_scenarios

    vls_pitch = design(vls_pitch.project.updated("controller", {"sample_s": None}))

    seen = []
    real = sim.chain_statespace

    def spy(model):
        seen.append(model.filters)
        return real(model)

    monkeypatch.setattr(sim, "chain_statespace", spy)
    scen = replace(parse_scenarios(vls_pitch.project)[0], frozen_time=101.0)
    scen = replace(scen, t1=scen.t0 + 0.05)
    sim.simulate_batch(vls_pitch, scen, RunSet.from_arrays(1, time_shift_s=2.0))
    g = vls_pitch.gains
    rule = shifted_loop_model(vls_pitch.project, vls_pitch.database, np.array([101.0]), g.KP[:1], g.KI[:1],
                              g.KD[:1], g.integrator_on[:1], time_shift_s=2.0)
    assert seen and seen[0] is not None and seen[0].names == ("notch",)
    w, zz, zp = _notch(seen[0])
    rw, rzz, rzp = _notch(rule.filters)
    assert np.all(w == pytest.approx(rw[0], rel=1e-14))
    assert np.all(zz == pytest.approx(rzz[0], rel=1e-14)) and np.all(zp == pytest.approx(rzp[0], rel=1e-14))
    assert rw[0] == pytest.approx(38.5, abs=0.05)


# -- section columns: any subset overrides the project's constants -----------------------------

NOTCH = {"omega_rad_s": 20.0, "zeta_zero": 0.02, "zeta_pole": 0.4}


def _columns(**extra):
    from synthetic import coefficient_columns

    cols = coefficient_columns()
    cols.update(extra)
    return cols


def test_only_notch_omega_column(synthetic_project):
    """A coefficient table with only ``notch_omega`` (a scheduled frequency, constant dampings as
    Greensite-type data sets give it) loads; the loop's notch is that column at the schedule
    instants with the project's dampings."""
    cols = _columns()
    cols["notch_omega"] = 15.0 + 0.1 * cols["t_s"]
    dr = design(load_project(synthetic_project({"notch": NOTCH}, columns=cols)))
    m = loop_model_from_design(dr)
    w, zz, zp = _notch(m.filters)
    np.testing.assert_allclose(w, 15.0 + 0.1 * dr.gains.t_s, rtol=1e-12)
    np.testing.assert_allclose(zz, 0.02, rtol=1e-14)
    np.testing.assert_allclose(zp, 0.4, rtol=1e-14)
    # shifted: the column is flight software, read at nominal time
    np.testing.assert_array_equal(loop_model_from_design(dr, time_shift_s=2.0).filters.den, m.filters.den)


def test_only_a_damping_column_with_a_tracking_notch(synthetic_project):
    cols = _columns()
    cols["notch_zeta_pole"] = np.full(cols["t_s"].size, 0.6)
    dr = design(load_project(synthetic_project({"notch": {**NOTCH, "track_bending_mode": 1, "tracking_ratio": 0.9}},
                                               columns=cols)))
    m = loop_model_from_design(dr)
    w, zz, zp = _notch(m.filters)
    np.testing.assert_allclose(w, 0.9 * m.bend_omega[:, 0], rtol=1e-14)
    np.testing.assert_allclose(zp, 0.6, rtol=1e-14)
    np.testing.assert_allclose(zz, 0.02, rtol=1e-14)


def test_notch_columns_without_a_project_notch_are_ignored(synthetic_project):
    cols = _columns()
    cols["notch_omega"] = np.full(cols["t_s"].size, 20.0)
    dr = design(load_project(synthetic_project({"notch": None}, columns=cols)))
    assert not loop_model_from_design(dr).has_filters


def test_notch_damping_column_above_the_pole_damping_is_an_error(synthetic_project):
    cols = _columns()
    z = np.full(cols["t_s"].size, 0.1)
    z[cols["t_s"] > 40.0] = 0.5  # ≥ the project's zeta_pole = 0.4 from 40.5 s on
    cols["notch_zeta_zero"] = z
    dr = design(load_project(synthetic_project({"notch": NOTCH}, columns=cols)))
    with pytest.raises(InputError, match=r"key 'filters\[0\]\.zeta_zero', column 'notch_zeta_zero', t = 40\.5 s: "
                                         r"a notch needs zeta_zero < zeta_pole"):
        loop_model_from_design(dr)


def test_negative_notch_damping_column_is_refused_at_load(synthetic_project):
    cols = _columns()
    z = np.full(cols["t_s"].size, 0.1)
    z[3] = -0.1
    cols["notch_zeta_zero"] = z
    with pytest.raises(InputError, match=r"column 'notch_zeta_zero', row 4 \(t = 1\.5 s\): must be ≥ 0|"
                                         r"column 'notch_zeta_zero', row 4, t = 1\.5 s: must be ≥ 0"):
        design(load_project(synthetic_project({"notch": NOTCH}, columns=cols)))


def test_filter_chain_general_rule(vls_pitch):
    """filter_chain on a table: columns where present, else the project's parameters (tracking ω)."""
    c = vls_pitch.coefficients
    p = vls_pitch.project
    w, zz, zp = _notch(filter_chain(p, c))
    np.testing.assert_array_equal(w, c["bend1_omega"])
    c2 = c.with_columns(notch_zeta_zero=np.full(c.t_s.size, 0.03))
    w2, zz2, zp2 = _notch(filter_chain(p, c2))
    np.testing.assert_array_equal(w2, w)
    np.testing.assert_allclose(zz2, 0.03, rtol=1e-14)
    np.testing.assert_array_equal(zp2, zp)
