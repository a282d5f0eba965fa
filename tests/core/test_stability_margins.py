"""Margins against independent oracles: closed forms (Routh, pure delay), python-control,
closed-loop eigenvalues of the gain-scaled loop (brute force)."""

import numpy as np
import pytest

from gcs_core.model import open_loop_statespace
from gcs_core.stability import analyze_model
from gcs_core.stability.margins import group_extreme, phase_margins, wrap180, CrossingTable
from gcs_core.stability.poles import closed_loop_poles, max_real_part

from stability_helpers import control_ss, make_model

# (Ma, Mb, KP, KI, KD): rigid, simplified plant, no actuator/gyro — Routh on
# s³ − k·KD·Mβ·s² − (Mα + k·KP·Mβ)·s − k·KI·Mβ gives k_low = (Mα + KI/KD)/(−KP·Mβ) at
# ω = √(KI/KD) with the integrator, and k_low = Mα/(−KP·Mβ) at ω = 0 without; k_high = ∞.
ROUTH = [
    (2.5, -4.5, 2.0, 0.7, 1.1),
    (0.3, -3.0, 1.0, 0.2, 0.5),
    (3.5, -5.0, 2.7, 0.71, 1.17),
    (1.0, -1.0, 5.0, 0.4, 1.0),
]


@pytest.mark.parametrize("Ma,Mb,KP,KI,KD", ROUTH)
@pytest.mark.parametrize("integrator", [True, False])
def test_rigid_loop_aerodynamic_margin_closed_form(Ma, Mb, KP, KI, KD, integrator):
    m = make_model(Ma, Mb, KP, KI if integrator else 0.0, KD)
    st = analyze_model(m)
    k_exp = (Ma + KI / KD) / (-KP * Mb) if integrator else Ma / (-KP * Mb)
    w_exp = np.sqrt(KI / KD) if integrator else 0.0
    assert st.stable[0]
    assert st.k_low[0] == pytest.approx(k_exp, rel=1e-9)
    assert st.gm_low_db[0] == pytest.approx(-20 * np.log10(k_exp), abs=1e-6)
    assert st.omega_gm_low[0] == pytest.approx(w_exp, rel=1e-7, abs=1e-12)
    assert st.gm_high_db[0] == np.inf and np.isnan(st.omega_gm_high[0])


@pytest.mark.parametrize("K,tau", [(2.0, 0.01), (0.5, 0.2), (5.0, 0.05), (1.0, 0.5)])
def test_pure_delay_margins_closed_form(K, tau):
    """L = K/s·e^(−sτ) (Mα = 0, KP = KI = 0, actuator at 10⁹ rad/s): ω_c = K,
    PM = 90° − Kτ, DM = (π/2 − Kτ)/K, first −180° crossing at π/(2τ) with k_c = π/(2Kτ)."""
    m = make_model(0.0, -4.0, 0.0, 0.0, K / 4.0, actuator=(1e9, 0.7, tau))
    st = analyze_model(m, frequency_range=(1e-3 * K, 30.0 / tau))
    assert st.omega_pm[0] == pytest.approx(K, rel=1e-6)
    assert st.pm_deg[0] == pytest.approx(90 - np.rad2deg(K * tau), abs=1e-3)
    assert st.delay_margin_s[0] == pytest.approx((np.pi / 2 - K * tau) / K, rel=1e-5)
    assert st.omega_gm_high[0] == pytest.approx(np.pi / (2 * tau), rel=1e-5)
    assert st.gm_high_db[0] == pytest.approx(20 * np.log10(np.pi / (2 * K * tau)), abs=1e-3)
    assert st.gm_low_db[0] == np.inf
    # every delay-induced crossing ω = (π/2 + 2πj)/τ appears, with k_c = ω/K
    pc = st.crossings.phase
    j = np.arange(pc.omega.size)
    assert pc.omega == pytest.approx((np.pi / 2 + 2 * np.pi * j) / tau, rel=1e-5)
    assert pc.critical_gain == pytest.approx(pc.omega / K, rel=1e-4)


# simple loops (stable airframe, one −180° and one 0 dB crossing): python-control agrees
SIMPLE = [
    dict(Ma=-1.0, Mb=-4.0, KP=1.5, KI=0.5, KD=0.6, actuator=(40, 0.7, 0.0), gyro=(150, 0.7)),
    dict(Ma=-0.5, Mb=-3.0, KP=2.0, KI=0.0, KD=0.8, actuator=(60, 0.6, 0.0), gyro=None),
    dict(Ma=-2.0, Mb=-5.0, KP=1.0, KI=0.3, KD=0.3, actuator=(30, 0.7, 0.0), gyro=(100, 0.5)),
]


@pytest.mark.parametrize("case", SIMPLE)
def test_simple_loops_match_python_control(case):
    import control

    c = dict(case)
    m = make_model(c.pop("Ma"), c.pop("Mb"), c.pop("KP"), c.pop("KI"), c.pop("KD"), **c)
    st = analyze_model(m)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(control_ss(open_loop_statespace(m), 0))
    assert st.gm_high_db[0] == pytest.approx(20 * np.log10(gm), abs=1e-3)
    assert st.omega_gm_high[0] == pytest.approx(wpc, rel=1e-6)
    assert st.pm_deg[0] == pytest.approx(pm, abs=0.01)
    assert st.omega_pm[0] == pytest.approx(wgc, rel=1e-6)
    assert st.gm_low_db[0] == np.inf


def _scaled_stable(m, k):
    ol = open_loop_statespace(m)
    p, h = closed_loop_poles(m, ol, k)
    return max_real_part(p, h) < 0


def test_stability_interval_brute_force_on_synthetic_flight(synthetic_project):
    """Scaling the loop by k just inside (k_low, k_high) keeps the closed loop stable, just
    outside makes it unstable (Padé of order 6, so the rational loop is close to the exact one)."""
    from gcs_core.model import loop_model_from_design
    from gcs_core.pipeline import design
    from gcs_core.project import load_project

    p = synthetic_project({"analysis": {"plant": "detailed", "bending_modes": True, "pade_order": 6},
                           "notch": {"omega_rad_s": 20.0, "zeta_zero": 0.05, "zeta_pole": 0.5},
                           "schedule": {"step_s": 5.0, "t_start_s": 0.0, "t_end_s": 100.0,
                                        "integrator_off": [[0.0, 5.0]]}})
    design_result = design(load_project(p))
    m = loop_model_from_design(design_result)
    st = analyze_model(m)
    assert np.all(st.stable)
    eps = 0.01
    lo_ok = st.k_low > 0
    assert np.all(_scaled_stable(m, np.where(lo_ok, st.k_low * (1 + eps), 1.0)))
    assert not np.any(_scaled_stable(m, st.k_low * (1 - eps))[lo_ok])
    hi = np.isfinite(st.k_high)
    assert hi.all()
    assert np.all(_scaled_stable(m, st.k_high * (1 - eps)))
    assert not np.any(_scaled_stable(m, st.k_high * (1 + eps)))
    # the verdict agrees with the margins' sign: both margins ≥ 0 where stable
    assert np.all(st.gm_low_db >= 0) and np.all(st.gm_high_db >= 0)


@pytest.mark.parametrize("KP,expect_stable", [(2.0, True), (0.3, False)])
def test_unstable_nominal_loop_is_reported_and_fails(KP, expect_stable):
    """KP·|Mβ| < Mα: statically unstable at k = 1; the margins are still the crossing figures
    (allmargin rule, here k_c > 1 so gm_low_db = +inf, gm_high_db < 0 would need k > 1) and
    every requirement fails."""
    from gcs_core.project import Requirements

    Ma, Mb, KI, KD = 2.5, -4.5, 0.7, 1.1
    st = analyze_model(make_model(Ma, Mb, KP, KI, KD), Requirements(gm_low_db=6.0))
    assert st.stable[0] == expect_stable
    assert st.passes["all"][0] == (expect_stable and st.gm_low_db[0] >= 6.0)
    k_c = (Ma + KI / KD) / (-KP * Mb)
    assert st.crossings.phase.critical_gain[0] == pytest.approx(k_c, rel=1e-9)
    if not expect_stable:
        assert not st.passes["gm_low_db"][0] and not st.passed


def test_phase_margin_rules_table():
    """pm = the crossing of smallest |PM| (sign kept); DM = min mod(PM, 360°)/ω."""
    # instant 0: PM 40° @ 2, −25° @ 10 ; instant 1: none ; instant 2: PM 170° @ 1
    ph = np.array([-140.0, -205.0, -10.0])
    gc = CrossingTable("gain", np.array([0, 0, 2]), np.zeros(3), np.array([2.0, 10.0, 1.0]),
                       np.zeros(3), ph)
    pm, w_pm, dm, w_dm = phase_margins(gc, 3)
    assert pm[0] == pytest.approx(-25.0) and w_pm[0] == 10.0
    assert dm[0] == pytest.approx(min(np.deg2rad(40) / 2, np.deg2rad(335) / 10))
    assert pm[1] == np.inf and dm[1] == np.inf and np.isnan(w_pm[1])
    assert pm[2] == pytest.approx(170.0) and dm[2] == pytest.approx(np.deg2rad(170.0))


@pytest.mark.parametrize("x,expect", [(180.0, 180.0), (-180.0, 180.0), (190.0, -170.0), (-540.0, 180.0),
                                      (359.0, -1.0), (0.0, 0.0)])
def test_wrap180(x, expect):
    assert wrap180(x) == pytest.approx(expect)


def test_group_extreme():
    inst = np.array([0, 0, 2, 2, 2])
    key = np.array([3.0, 1.0, 5.0, 7.0, 6.0])
    assert list(group_extreme(inst, key, 4, "min")) == [1, -1, 2, -1]
    assert list(group_extreme(inst, key, 4, "max")) == [0, -1, 3, -1]


def _group_extreme_by_sort(instant, key, n, mode):
    """The definition, by a stable sort on (instant, key) (NaN sorts last): the first row of each instant."""
    out = np.full(n, -1)
    o = np.lexsort((key if mode == "min" else -key, instant))
    first = np.ones(o.size, bool)
    first[1:] = instant[o][1:] != instant[o][:-1]
    out[instant[o][first]] = o[first]
    return out


@pytest.mark.parametrize("mode", ["min", "max"])
@pytest.mark.parametrize("seed, rows, n, levels, nan_share", [
    (0, 50, 7, 3, 0.0),          # many ties
    (1, 500, 40, 1000, 0.1),     # NaN keys here and there
    (2, 200, 5, 2, 0.8),         # mostly NaN: some instants have only NaN keys
    (3, 1, 3, 1, 0.0),           # one row
    (4, 3000, 300, 50, 0.02),    # instants in any order
])
def test_group_extreme_is_the_first_row_of_a_stable_sort(seed, rows, n, levels, nan_share, mode):
    rng = np.random.default_rng(seed)
    instant = rng.integers(0, n, rows)
    key = rng.integers(-levels, levels + 1, rows).astype(float)
    key[rng.random(rows) < nan_share] = np.nan
    key[rng.random(rows) < 0.05] = np.inf
    key[rng.random(rows) < 0.05] = -np.inf
    key[key == 0.0] = np.where(rng.random(int(np.sum(key == 0.0))) < 0.5, -0.0, 0.0)
    assert np.array_equal(group_extreme(instant, key, n, mode), _group_extreme_by_sort(instant, key, n, mode))
