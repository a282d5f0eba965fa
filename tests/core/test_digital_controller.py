"""The discrete PI + rate controller and its sections: integrator forms (closed-form step and
ramp responses, scipy's gbt), the difference equations against the state-space form, gains per
sample against interpolation by hand, the integrator hold in a window, and the loop form
against the continuous controller of ``model/statespace.py``."""

import numpy as np
import pytest
from scipy.signal import cont2discrete

from gcs_core.digital import (build_digital_controller, gains_at_samples, lowpass_section, notch_section,
                              parse_digital_controller)
from gcs_core.model.loop import INTEGRATOR_OFF_POLE
from gcs_core.model.statespace import controller_statespace, filter_statespace, series

from stability_helpers import make_model

T = 0.02
FORMS = ["forward_euler", "backward_euler", "tustin"]


def _spec(**kw):
    return parse_digital_controller({"sample_s": T, **kw})


# ---- integrator forms -----------------------------------------------------------------------
# ξ_k for e_k = 1 (a step at k = 0) and e_k = kT (a ramp), zero initial state
STEP = {"forward_euler": lambda k: k * T, "backward_euler": lambda k: (k + 1) * T,
        "tustin": lambda k: (k + 0.5) * T}
RAMP = {"forward_euler": lambda k: T**2 * k * (k - 1) / 2, "backward_euler": lambda k: T**2 * k * (k + 1) / 2,
        "tustin": lambda k: T**2 * k**2 / 2}  # the trapezoid is exact for a ramp: ∫₀^{kT} t dt


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("KI", [1.0, 0.37])
def test_integrator_step_and_ramp_responses_closed_form(form, KI):
    ctrl = build_digital_controller(_spec(integrator=form), 0.0, KI, 0.0, True)
    k = np.arange(50)
    u = np.zeros((50, 3))
    u[:, 0] = 1.0  # θref = 1, θ_m = 0: e = 1
    out, _ = ctrl.run(u)
    assert out == pytest.approx(KI * STEP[form](k), rel=1e-13, abs=1e-15)
    u[:, 0] = k * T
    out, _ = ctrl.run(u)
    assert out == pytest.approx(KI * RAMP[form](k), rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("form,gbt_alpha", [("forward_euler", 0.0), ("backward_euler", 1.0), ("tustin", 0.5)])
def test_integrator_form_is_scipy_gbt_of_one_over_s(form, gbt_alpha):
    """y/θ_m of the loop form = KP + KI·I(z) with I(z) = gbt(1/s): forward Euler α = 0, backward
    α = 1, Tustin α = ½ (scipy.signal.cont2discrete)."""
    KP, KI = 1.7, 0.6
    ctrl = build_digital_controller(_spec(integrator=form), KP, KI, 0.9, True)
    numd, dend, _ = cont2discrete(([1.0], [1.0, 0.0]), T, method="gbt", alpha=gbt_alpha)
    w = np.array([0.05, 1.0, 10.0, 100.0])
    z = np.exp(1j * w * T)
    I = np.polyval(np.squeeze(numd), z) / np.polyval(dend, z)
    H = ctrl.loop_statespace().response(w)[0]
    assert H[:, 0, 0] == pytest.approx(KP + KI * I, rel=1e-11)
    assert H[:, 0, 1] == pytest.approx(np.full(w.size, 0.9), rel=1e-12)  # the rate path is the gain KD


@pytest.mark.parametrize("controller_method,expected", [("tustin", "tustin"), ("zoh", "forward_euler"),
                                                          ("matched", "tustin")])
def test_default_integrator_form_follows_the_controller_discretisation(controller_method, expected):
    """ZOH of 1/s is T/(z − 1) (forward Euler); matched with the zero at infinity at −1 is
    (T/2)(z + 1)/(z − 1) (Tustin).  Checked against scipy's zoh of 1/s for the ZOH case."""
    spec = _spec(discretization={"controller": controller_method})
    assert spec.integrator == expected
    if controller_method == "zoh":
        numd, dend, _ = cont2discrete(([1.0], [1.0, 0.0]), T, method="zoh")
        assert np.squeeze(numd)[-1] == pytest.approx(T) and dend == pytest.approx([1.0, -1.0])


# ---- difference equations = state-space form ------------------------------------------------
def _varying_controller(form, n=400, seed=1, with_filters=True):
    """A controller with gains, integrator flag and notch frequency changing every sample."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * T
    KP = 1.5 + 0.5 * np.sin(t)
    KI = 0.4 + 0.1 * np.cos(2 * t)
    KD = 0.8 + 0.2 * np.sin(3 * t)
    on = ~((t > 2.0) & (t < 4.5))
    notch = (20.0 + 10 * np.sin(0.5 * t), 0.02, 0.4)
    filters = (lowpass_section(60 + rng.uniform(-5, 5, n), 0.6, name="lp2"), lowpass_section(np.full(n, 90.0),
                                                                                          name="lp1"))
    spec = _spec(integrator=form, discretization={"notch": "tustin", "filters": "matched"})
    return build_digital_controller(spec, KP, KI, KD, on, notch=notch, filters=filters if with_filters else (),
                                    t_s=t)


@pytest.mark.parametrize("form", FORMS)
def test_step_function_equals_statespace_iteration(form):
    """Random sensor sequence, time-varying coefficients: step() == iterating (A_k, B_k, C_k, D_k)."""
    ctrl = _varying_controller(form)
    rng = np.random.default_rng(7)
    u = rng.normal(size=(ctrl.n, 3)) * [0.1, 0.05, 0.2]
    out, xf = ctrl.run(u)
    ss = ctrl.statespace()
    assert ss.states == ctrl.states and ss.inputs == ("theta_ref", "theta_meas", "rate_meas")
    x = np.zeros(ctrl.nx)
    ref = np.empty(ctrl.n)
    for k in range(ctrl.n):
        ref[k] = (ss.C[k] @ x + ss.D[k] @ u[k])[0]
        x = ss.A[k] @ x + ss.B[k] @ u[k]
    assert np.max(np.abs(out - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))
    assert xf == pytest.approx(x, rel=1e-12, abs=1e-12)


def test_step_is_batched_over_runs():
    ctrl = _varying_controller("tustin", n=100)
    rng = np.random.default_rng(3)
    u = rng.normal(size=(ctrl.n, 5, 3))
    out, _ = ctrl.run(u)
    for r in range(5):
        one, _ = ctrl.run(u[:, r])
        assert out[:, r] == pytest.approx(one, rel=1e-15, abs=1e-15)


def test_sections_in_chain_are_the_product_of_their_responses():
    """At fixed gains the loop form is (KP + KI·I(z))·N(z)·F1(z)·F2(z) (each section's own
    polynomial ratio)."""
    ctrl = _varying_controller("tustin", n=5)
    w = np.array([0.3, 5.0, 25.0, 80.0])
    z = np.exp(1j * w * T)
    H = ctrl.loop_statespace().response(w)
    prod = np.prod([s.response(w) for s in ctrl.sections], axis=0)
    I = (T / 2) * (z + 1) / (z - 1)
    for k in range(ctrl.n):
        KI = ctrl.KI[k] if ctrl.integrator_on[k] else 0.0
        assert H[k, :, 0, 0] == pytest.approx((ctrl.KP[k] + KI * I) * prod[k], rel=1e-10)
        assert H[k, :, 0, 1] == pytest.approx(ctrl.KD[k] * prod[k], rel=1e-10)


# ---- gains per sample ---------------------------------------------------------------------------
T_TAB = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
KP_TAB = np.array([1.0, 1.2, 1.5, 1.4, 1.1, 0.9, 0.8])
KD_TAB = np.array([0.5, 0.55, 0.6, 0.62, 0.58, 0.5, 0.45])
KI_EQ7 = np.array([0.30, 0.35, 0.40, 0.42, 0.41, 0.38, 0.33])
ON_TAB = np.array([True, True, False, False, True, True, True])  # window [1.0, 1.5] on the grid


def _by_hand(t, tab):
    """Linear interpolation between bracketing rows, the end rows held (written out, not np.interp)."""
    if t <= T_TAB[0]:
        return tab[0]
    if t >= T_TAB[-1]:
        return tab[-1]
    i = int(np.floor(t / 0.5 + 1e-12))
    a = (t - T_TAB[i]) / (T_TAB[i + 1] - T_TAB[i])
    return tab[i] + a * (tab[i + 1] - tab[i])


def test_gains_at_samples_interpolate_between_rows_and_hold_the_ends():
    ts = np.arange(-0.1, 3.2, T)
    g = gains_at_samples(T_TAB, KP_TAB, KI_EQ7 * ON_TAB, KD_TAB, ON_TAB, ts)
    assert g.KP == pytest.approx([_by_hand(t, KP_TAB) for t in ts], rel=1e-13)
    assert g.KD == pytest.approx([_by_hand(t, KD_TAB) for t in ts], rel=1e-13)
    assert g.KP == pytest.approx(np.interp(ts, T_TAB, KP_TAB), rel=1e-13)


def test_integrator_flag_and_ki_per_sample_from_rows():
    """Without windows: the flag of the row at or before the sample; KI interpolated between the
    nearest on rows on either side (no ramp into the KI = 0 of the off rows), 0 where off."""
    ts = np.arange(0.0, 3.0 + 1e-9, 0.05)
    g = gains_at_samples(T_TAB, KP_TAB, KI_EQ7 * ON_TAB, KD_TAB, ON_TAB, ts)
    on_rows = np.flatnonzero(ON_TAB)
    for t, on, KI in zip(ts, g.integrator_on, g.KI):
        row = int(np.floor(t / 0.5 + 1e-9))
        assert on == ON_TAB[min(row, T_TAB.size - 1)]
        if not on:
            assert KI == 0.0
        else:
            lo = on_rows[T_TAB[on_rows] <= t + 1e-12].max()
            hi = on_rows[T_TAB[on_rows] >= t - 1e-12].min()
            a = 0.0 if hi == lo else (t - T_TAB[lo]) / (T_TAB[hi] - T_TAB[lo])
            assert KI == pytest.approx(KI_EQ7[lo] + a * (KI_EQ7[hi] - KI_EQ7[lo]), rel=1e-12)
    # t in (0.5, 1.0): on (row 0.5), KI between the on rows 0.5 and 2.0, never blended with the 0 of row 1.0
    sel = (ts > 0.5) & (ts < 1.0)
    assert g.KI[sel] == pytest.approx(np.interp(ts[sel], [0.5, 2.0], KI_EQ7[[1, 4]]), rel=1e-13)


def test_integrator_flag_from_windows_is_the_design_rule():
    """With off_windows the flag is the design's closed-interval rule at each sample time."""
    ts = np.arange(0.0, 3.0 + 1e-9, T)
    g = gains_at_samples(T_TAB, KP_TAB, KI_EQ7 * ON_TAB, KD_TAB, ON_TAB, ts, off_windows=[[1.0, 1.5]])
    expected = ~((ts >= 1.0) & (ts <= 1.5))
    assert np.array_equal(g.integrator_on, expected)
    assert np.all(g.KI[~expected] == 0.0) and np.all(g.KI[expected] > 0.0)


@pytest.mark.parametrize("form", FORMS)
def test_integrator_state_is_held_in_a_window_and_resumes(form):
    """e = 1 throughout, integrator on for 10 samples, off for 5, on again: the output in the window
    is KP·e only (KI = 0) and ξ after the window continues from its value before it."""
    c = {"forward_euler": 0.0, "backward_euler": 1.0, "tustin": 0.5}[form]
    on = np.array([True] * 10 + [False] * 5 + [True] * 10)
    KP, KI = 0.7, 2.0
    ctrl = build_digital_controller(_spec(integrator=form), KP, np.full(on.size, KI), 0.3, on)
    u = np.zeros((on.size, 3))
    u[:, 0] = 1.0
    out, _ = ctrl.run(u)
    s = np.concatenate([[0.0], np.cumsum(on * T)])[:-1]  # accumulator before sample k
    xi = s + c * T * on
    assert out == pytest.approx(KP + np.where(on, KI, 0.0) * xi, rel=1e-13)
    assert out[10:15] == pytest.approx(np.full(5, KP), rel=1e-15)
    # the accumulated integral after the window equals the one just before it
    assert xi[15] - c * T == pytest.approx(10 * T, rel=1e-13)


# ---- loop form: sign, placeholder, the continuous limit --------------------------------------
def test_loop_form_sign_is_minus_the_command():
    """y = −β_c with θref = 0: the loop form is the simulation form on the (θ_m, ω_m) columns with
    the output negated, in the coordinates x_loop = S·x_full, S = diag(1, −1, …, −1) (ξ is the same
    integral of θref − θ_m; the sections carry −v), where the integrator is on."""
    ctrl = _varying_controller("tustin", n=20)
    full, loop = ctrl.statespace(), ctrl.loop_statespace()
    on = ctrl.integrator_on
    assert loop.inputs == ("theta_meas", "rate_meas") and loop.outputs == ("y",)
    S = np.diag([1.0] + [-1.0] * (ctrl.nx - 1))
    assert loop.A[on] == pytest.approx(S @ full.A[on] @ S, rel=1e-15, abs=1e-15)
    assert loop.B[on] == pytest.approx(S @ full.B[on][:, :, 1:], rel=1e-15, abs=1e-15)
    assert loop.C[on] == pytest.approx(-full.C[on] @ S, rel=1e-15, abs=1e-15)
    assert loop.D == pytest.approx(-full.D[:, :, 1:], rel=1e-15, abs=1e-15)
    w = np.array([0.5, 20.0])
    assert loop.response(w)[on] == pytest.approx(-full.response(w)[on][:, :, :, 1:], rel=1e-12)


def test_loop_form_integrator_off_is_a_decoupled_placeholder():
    ctrl = build_digital_controller(_spec(), [1.2, 1.2], [0.5, 0.5], [0.7, 0.7], [True, False],
                                    notch=(24.0, 0.01, 0.5))
    loop = ctrl.loop_statespace()
    assert loop.A[1, 0, 0] == pytest.approx(np.exp(-INTEGRATOR_OFF_POLE * T), rel=1e-15)
    assert np.all(loop.A[1, 0, 1:] == 0) and np.all(loop.A[1, 1:, 0] == 0)
    assert np.all(loop.B[1, 0] == 0) and np.all(loop.C[1, :, 0] == 0)
    assert ctrl.statespace().A[1, 0, 0] == 1.0  # the simulation form holds ξ


@pytest.mark.parametrize("form", FORMS)
def test_loop_form_tends_to_the_continuous_controller_and_notch(form):
    """At ω ≪ π/T the discrete controller + notch is the continuous controller_statespace +
    filter_statespace of a one-notch chain (model/statespace.py), same sign: relative error below ωT, falling like T
    for the Euler forms and like T² for Tustin (integrator and prewarped notch)."""
    KP, KI, KD = np.array([1.8, 2.4]), np.array([0.5, 0.9]), np.array([0.9, 1.1])
    m = make_model(1.0, -3.0, KP, KI, KD, notch=(40.0, 0.05, 0.5))
    cont = series(controller_statespace(m), filter_statespace(m))
    w = np.array([0.05, 0.2, 1.0, 3.0])
    Hc = cont.response(w)
    errs = []
    for Ts in (0.02, 0.002, 0.0002):
        spec = parse_digital_controller({"sample_s": Ts, "integrator": form})
        ctrl = build_digital_controller(spec, KP, KI, KD, True, notch=(40.0, 0.05, 0.5))
        Hd = ctrl.loop_statespace().response(w)
        errs.append(np.max(np.abs(Hd - Hc) / np.abs(Hc)))
        assert errs[-1] < np.max(w) * Ts
    ratio = errs[1] / errs[2]
    assert (80 < ratio < 120) if form == "tustin" else (8 < ratio < 12)


def test_coefficients_table_for_exports():
    ctrl = _varying_controller("tustin", n=10)
    tab = ctrl.coefficients()
    assert list(tab)[:5] == ["t_s", "KP", "KI", "KD", "integrator_on"]
    assert tab["notch_b0"] == pytest.approx(ctrl.sections[0].beta[:, 0])
    assert tab["lp2_a2"] == pytest.approx(ctrl.sections[1].alpha[:, 1])
    assert np.all(tab["lp1_b2"] == 0.0) and np.all(tab["lp1_a2"] == 0.0)


def test_notch_as_a_tracking_section_is_discretised_per_row():
    """(ω(t), ζz, ζp) per row: each row is the single-instant discretisation at that ω."""
    w = np.array([15.0, 24.0, 33.0])
    ctrl = build_digital_controller(_spec(), 1.0, 0.2, 0.5, True, notch=(w, 0.01, 0.5))
    for i, wi in enumerate(w):
        one = build_digital_controller(_spec(), 1.0, 0.2, 0.5, True, notch=notch_section(wi, 0.01, 0.5))
        assert ctrl.sections[0].beta[i] == pytest.approx(one.sections[0].beta[0], rel=1e-15)
        assert ctrl.sections[0].alpha[i] == pytest.approx(one.sections[0].alpha[0], rel=1e-15)


def test_chain_arguments_pick_the_block_of_each_section_type():
    """A project's chain: the notch section is discretised by the "notch" block, the others by
    "filters" (here ZOH for the notch and matched for the rest, compared with discretize_section);
    a section at or above Nyquist is a one-line error naming filters[i] and its parameter."""
    from gcs_core.digital import chain_arguments, discretize_section
    from gcs_core.errors import InputError

    from stability_helpers import make_chain

    t = np.array([0.0, 1.0])
    chain = make_chain(t, [("notch", {"omega_rad_s": 24.0, "zeta_zero": 0.02, "zeta_pole": 0.5}),
                           ("lead_lag", {"omega_zero_rad_s": 3.0, "omega_pole_rad_s": 12.0}),
                           ("lowpass", {"omega_rad_s": 60.0, "zeta": 0.7})])
    spec = _spec(discretization={"notch": "zoh", "filters": "matched"})
    ctrl = build_digital_controller(spec, 1.0, 0.2, 0.5, True, t_s=t, **chain_arguments(chain))
    assert [s.order for s in ctrl.sections] == [2, 1, 2]
    for sec, cont, method in zip(ctrl.sections, chain.continuous_sections(), ("zoh", "matched", "matched")):
        ref = discretize_section(cont, spec.sample_s, method)
        np.testing.assert_array_equal(sec.beta, ref.beta)
        np.testing.assert_array_equal(sec.alpha, ref.alpha)
    fast = make_chain(t, [("notch", {"omega_rad_s": 24.0, "zeta_zero": 0.02, "zeta_pole": 0.5}),
                          ("lowpass", {"omega_rad_s": 200.0, "zeta": 0.7})])
    with pytest.raises(InputError, match=r"filters\[1\]\.omega_rad_s") as err:
        build_digital_controller(_spec(), 1.0, 0.2, 0.5, True, t_s=t, **chain_arguments(fast))
    assert "\n" not in str(err.value) and "Nyquist" in str(err.value)
