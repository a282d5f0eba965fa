"""Sampled-data stability analysis (``gcs_core.stability.discrete``) against independent oracles:
python-control ``c2d`` (ZOH plant, Tustin controller) with a stability interval from closed-loop
pole scans, closed forms (ZOH of an integrator, the Nyquist point z = −1, the folded frequency),
brute-force scaling of the augmented loop, and the continuous analysis as T → 0."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import hessenberg as scipy_hessenberg

from gcs_core.digital import parse_digital_controller
from gcs_core.model.statespace import closed_loop_matrix
from gcs_core.stability import analyze_model
from gcs_core.stability.discrete import analyze_discrete, folded_rad_s
from gcs_core.stability.discrete_loop import discrete_loop, hessenberg

from stability_helpers import make_model
from test_stability_margins import ROUTH

# the rigid simplified loop (Eq. 2), no actuator: (Ma, Mb, KP, KI, KD), the continuous Routh cases
RIGID = ROUTH


def _python_control_loop(Ma, Mb, KP, KI, KD, T):
    """L(z) by python-control alone: c2d(ZOH) of the plant β → (θ, θ̇), the PI by c2d(Tustin),
    the rate path the static KD; one SISO state space (the controller 1 × 2 in series)."""
    import control

    plant = control.ss([[0.0, 1.0], [Ma, 0.0]], [[0.0], [-Mb]], np.eye(2), np.zeros((2, 1)))
    gd = control.c2d(plant, T, "zoh")
    if KI:
        pi = control.ss(control.c2d(control.tf([KP, KI], [1.0, 0.0]), T, "tustin"))
        ctrl = control.ss(pi.A, np.hstack([pi.B, [[0.0]]]), pi.C, np.hstack([pi.D, [[KD]]]), T)
    else:
        ctrl = control.ss([], [], [], [[KP, KD]], T)
    return ctrl * gd  # (θ, θ̇) → y = C_θ(z)·θ + KD·θ̇, one copy of the plant states


def _stable(L, k):
    A = L.A - k * L.B @ L.C / (1.0 + k * L.D[0, 0])
    return np.max(np.abs(np.linalg.eigvals(A))) < 1.0


def _interval_by_pole_scan(L):
    """(k_low, k_high) around k = 1 from the closed-loop poles of u = −k·y on a log grid of k,
    each edge bisected on the stability flag."""
    ks = np.logspace(-3, 3, 1201)
    st = np.array([_stable(L, k) for k in ks])
    assert _stable(L, 1.0)
    below, above = ks < 1.0, ks > 1.0

    def edge(a, b):  # stable at a, unstable at b
        for _ in range(60):
            c = np.sqrt(a * b)
            a, b = (c, b) if _stable(L, c) else (a, c)
        return np.sqrt(a * b)

    un_lo = np.flatnonzero(below & ~st)
    k_low = edge(ks[un_lo[-1] + 1], ks[un_lo[-1]]) if un_lo.size else 0.0
    un_hi = np.flatnonzero(above & ~st)
    k_high = edge(ks[un_hi[0] - 1], ks[un_hi[0]]) if un_hi.size else np.inf
    return k_low, k_high


@pytest.mark.parametrize("Ma,Mb,KP,KI,KD", RIGID)
@pytest.mark.parametrize("integrator", [True, False])
def test_known_case_rigid_tustin_pi_20ms_matches_python_control(Ma, Mb, KP, KI, KD, integrator):
    """Issue 13 "Done when": rigid simplified loop, no actuator, Tustin PI at T = 20 ms: the
    stability interval (pole scans) within 0.1 dB, the phase margin (python-control
    ``stability_margins`` of the python-control loop) within 0.5°."""
    import control

    T = 0.02
    KI = KI if integrator else 0.0
    m = make_model(Ma, Mb, KP, KI, KD)
    spec = parse_digital_controller({"sample_s": T, "integrator": "tustin"})
    d = analyze_discrete(m, spec)
    L = _python_control_loop(Ma, Mb, KP, KI, KD, T)
    k_low, k_high = _interval_by_pole_scan(L)
    assert d.stable[0]
    assert d.gm_low_db[0] == pytest.approx(-20 * np.log10(k_low), abs=0.1)
    assert d.gm_high_db[0] == pytest.approx(20 * np.log10(k_high), abs=0.1)
    gm, pm, _, _, wgc, _ = control.stability_margins(L, returnall=True)
    i = int(np.argmin(np.abs(pm)))
    assert d.pm_deg[0] == pytest.approx(pm[i], abs=0.5)
    assert d.omega_pm[0] == pytest.approx(wgc[i], rel=1e-3)
    # much closer than the tolerance: refined crossings against a 60-step bisection
    assert d.gm_low_db[0] == pytest.approx(-20 * np.log10(k_low), abs=1e-6)
    assert d.gm_high_db[0] == pytest.approx(20 * np.log10(k_high), abs=1e-6)
    assert d.pm_deg[0] == pytest.approx(pm[i], abs=1e-3)
    # the z-plane poles are python-control's closed-loop poles
    ours = np.sort_complex(d.poles[0][~d.poles_hidden[0]])
    ref = np.sort_complex(control.poles(control.feedback(L, 1)))
    assert ours == pytest.approx(ref, abs=1e-9)


def _flex_loop(n=3):
    """A loop with everything: detailed-like rigid part (simplified Eq. 2 with Mq), actuator with
    delay, gyro, one bending mode, notch."""
    return make_model(np.linspace(1.0, 2.5, n), -4.0, 2.2, 0.6, 0.9, Mq=0.05, actuator=(50.0, 0.7, 0.012),
                      gyro=(60.0, 0.7), modes=[(30.0, 0.01, 3.0, 0.02, 0.005)], notch=(30.0, 0.02, 0.5))


def test_t_to_zero_converges_to_the_continuous_margins():
    """At T = 0.1 ms the discrete margins equal the continuous ones to the ZOH's first-order
    lag: |ΔPM| ≈ ω_c·T/2, and the error halves with T."""
    m = _flex_loop()
    c = analyze_model(m)
    errs = {}
    for T in (2e-4, 1e-4):
        d = analyze_discrete(m, parse_digital_controller({"sample_s": T}), continuous=c)
        assert np.all(d.stable) and np.all(c.stable)
        errs[T] = (d.gm_low_db - c.gm_low_db, d.gm_high_db - c.gm_high_db, d.pm_deg - c.pm_deg,
                   d.delay_margin_s / c.delay_margin_s - 1.0)
    g_lo, g_hi, dpm, ddm = errs[1e-4]
    assert np.all(np.abs(g_lo) < 0.01) and np.all(np.abs(g_hi) < 0.01)
    assert np.all(np.abs(dpm) < 0.05) and np.all(np.abs(ddm) < 2e-3)
    # the ZOH is a T/2 delay to first order: ΔPM = −ω_c·T/2
    assert dpm == pytest.approx(-np.rad2deg(c.omega_pm * 1e-4 / 2), rel=0.1)
    # first order in T: halving T halves the error
    ratio = errs[2e-4][2] / errs[1e-4][2]
    assert np.all((ratio > 1.8) & (ratio < 2.2))


CONFIGS = [
    {"sample_s": 0.01},
    {"sample_s": 0.01, "compute_delay_s": 0.0035, "integrator": "forward_euler"},
    {"sample_s": 0.02, "compute_delay_s": 0.02, "integrator": "backward_euler", "discretization": {"notch": "zoh"}},
    {"sample_s": 0.015, "compute_delay_s": 0.004, "discretization": {"notch": "matched"},
     "anti_alias": {"rate_gyro": {"omega_rad_s": 80.0, "zeta": 0.7}, "attitude": {"omega_rad_s": 90.0}}},
]


@pytest.mark.parametrize("cfg", CONFIGS)
def test_fast_evaluator_equals_the_augmented_state_space(cfg):
    """L(e^{jωT}) from the Hessenberg kernel = C(zI − A)⁻¹B + D of the augmented stacked model
    (held inputs as states, dense solve), at every instant."""
    m = _flex_loop()
    loop = discrete_loop(m, parse_digital_controller(cfg))
    w = np.array([0.05, 0.7, 3.0, 11.0, 29.0, 31.0, 70.0, 0.999 * loop.nyquist_rad_s])
    fast = loop.response(w)
    ref = loop.statespace().response(w)[:, :, 0, 0]
    assert np.max(np.abs(fast - ref) / np.abs(ref)) < 1e-9


def test_batched_hessenberg_against_scipy():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(5, 9, 9))
    H, Q = hessenberg(A)
    assert np.abs(np.tril(H, -2)).max() == 0.0
    assert Q @ H @ np.swapaxes(Q, 1, 2) == pytest.approx(A, abs=1e-12)
    assert np.swapaxes(Q, 1, 2) @ Q == pytest.approx(np.broadcast_to(np.eye(9), A.shape), abs=1e-12)
    for i in range(5):
        Hs = scipy_hessenberg(A[i])
        assert np.sort_complex(np.linalg.eigvals(H[i])) == pytest.approx(np.sort_complex(np.linalg.eigvals(Hs)),
                                                                          abs=1e-10)


@pytest.mark.parametrize("cfg", CONFIGS[1:])
def test_stability_interval_brute_force(cfg):
    """Scaling the augmented discrete loop by k just inside (k_low, k_high) keeps every
    closed-loop |z| < 1, just outside makes one |z| > 1."""
    m = _flex_loop()
    d = analyze_discrete(m, parse_digital_controller(cfg))
    ss = d.loop.statespace().as_stacked()

    def max_abs(k):
        s = replace(ss, C=ss.C * np.asarray(k)[:, None, None], D=ss.D * np.asarray(k)[:, None, None])
        return np.max(np.abs(np.linalg.eigvals(closed_loop_matrix(s))), axis=1)

    assert np.all(d.stable)
    assert np.all(max_abs(np.ones(m.n)) == pytest.approx(d.max_abs_pole, rel=1e-12))
    eps = 0.01
    lo = d.k_low > 0
    assert np.all(max_abs(np.where(lo, d.k_low * (1 + eps), 1.0)) < 1)
    assert np.all(max_abs(np.where(lo, d.k_low * (1 - eps), 0.5))[lo] > 1)
    hi = np.isfinite(d.k_high)
    assert hi.all()
    assert np.all(max_abs(d.k_high * (1 - eps)) < 1)
    assert np.all(max_abs(d.k_high * (1 + eps)) > 1)


def test_delay_margin_in_samples_is_exact_for_whole_samples():
    """An extra delay of m whole samples is z^{−m}: with m = floor(DM/T) the loop stays stable,
    with m + 1 (when DM/T is not within 5 % of a whole number) it is unstable."""
    m = _flex_loop()
    T = 0.01
    d = analyze_discrete(m, parse_digital_controller({"sample_s": T}))
    samples = d.delay_margin_samples
    for i in range(m.n):
        s = samples[i]
        if abs(s - round(s)) < 0.05:
            continue
        mi = m.select([i])
        for extra, expect in ((int(np.floor(s)), True), (int(np.floor(s)) + 1, False)):
            act = replace(mi.actuator, delay=mi.actuator.delay + extra * T)
            di = analyze_discrete(replace(mi, actuator=act), parse_digital_controller({"sample_s": T}))
            assert bool(di.stable[0]) == expect, (i, extra, s)


def test_nyquist_end_point_crossing_closed_form():
    """L = 4·KD·T/(z − 1) (ZOH of the rate loop of a double integrator, KP = KI = 0): L(−1) =
    −2·KD·T < 0, the −180° crossing is at z = −1 and k_high = 2/(4·KD·T) (closed loop
    z = 1 − 4k·KD·T)."""
    KD, T = 0.8, 0.02
    m = make_model(0.0, -4.0, 0.0, 0.0, KD)
    d = analyze_discrete(m, parse_digital_controller({"sample_s": T}))
    assert d.omega_gm_high[0] == pytest.approx(np.pi / T)
    assert d.k_high[0] == pytest.approx(2.0 / (4.0 * KD * T), rel=1e-12)
    # the gain crossing of K·T/(z − 1): |e^{jωT} − 1| = 2 sin(ωT/2) = K·T
    K = 4.0 * KD
    w_c = 2.0 / T * np.arcsin(K * T / 2.0)
    assert d.omega_pm[0] == pytest.approx(w_c, rel=1e-10)
    assert d.pm_deg[0] == pytest.approx(90.0 - np.rad2deg(w_c * T / 2.0), abs=1e-8)


def test_aliased_mode_folded_frequency_and_gain():
    """A bending mode above Nyquist shows up at its folded frequency 2π/T − ω; the loop gain
    there is the augmented model's, and the discrete L peaks there."""
    T, w_mode = 0.04, 120.0
    m = make_model(1.5, -4.0, 2.0, 0.5, 0.8, actuator=(60.0, 0.7, 0.0), modes=[(w_mode, 0.01, 20.0, 0.3, 0.05)])
    d = analyze_discrete(m, parse_digital_controller({"sample_s": T}))
    wf = 2 * np.pi / T - w_mode
    assert folded_rad_s(w_mode, T) == pytest.approx(wf)
    assert folded_rad_s(np.pi / T * 0.5, T) == pytest.approx(np.pi / T * 0.5)
    fx = d.flex
    assert fx.aliased[0, 0] and fx.apparent_rad_s[0, 0] == pytest.approx(wf)
    ref = d.loop.statespace().response([wf])[0, 0, 0, 0]
    assert fx.gain_db[0, 0] == pytest.approx(20 * np.log10(abs(ref)), abs=1e-9)
    assert not fx.attenuated[0, 0]
    # the sampled mode's pole e^{λT} sits at the folded damped frequency 2π/T − ω_d; the peak of
    # |L| is there, moved a little by the slope of the rest of the loop
    wd = w_mode * np.sqrt(1 - 0.01**2)
    z = np.linalg.eigvals(d.loop.parts.Phi[0])
    assert np.min(np.abs(np.abs(np.angle(z)) / T - (2 * np.pi / T - wd))) < 1e-9
    assert fx.peak_omega[0, 0] == pytest.approx(2 * np.pi / T - wd, rel=0.03)
    tab = d.aliasing()
    assert list(tab["mode"]) == [1] and tab["folded_rad_s"].iloc[0] == pytest.approx(wf)
    cols = d.columns()
    assert cols["d_bend1_aliased"][0] == 1 and cols["d_bend1_folded_rad_s"][0] == pytest.approx(wf)


def test_integrator_off_placeholder_is_hidden():
    m = make_model([2.0, 2.0], -4.0, 2.0, [0.6, 0.6], 0.9, integrator_on=[True, False])
    d = analyze_discrete(m, parse_digital_controller({"sample_s": 0.02}))
    assert d.poles_hidden[0].sum() == 0 and d.poles_hidden[1].sum() == 1
    assert d.poles[1][d.poles_hidden[1]][0] == pytest.approx(np.exp(-0.02))
    assert d.stable.all()
    # type-0 loop: the static crossing at ω = 0 (z = 1) gives k_low = Mα/(KP·|Mβ|) as in continuous time
    assert d.k_low[1] == pytest.approx(2.0 / (2.0 * 4.0), rel=1e-6)
    assert d.omega_gm_low[1] == 0.0


@pytest.mark.parametrize("mode_gain,cls", [(0.5, "gain"), (3.0, "insufficient"), (8.0, "unstable")])
def test_t_to_zero_flex_figures_converge(mode_gain, cls):
    """At T = 0.1 ms the discrete flex figures of an un-notched mode are the continuous ones:
    same class, peak within 0.02 dB and 0.1 % in frequency, same phase distance."""
    m = make_model(np.linspace(1.0, 2.5, 3), -4.0, 2.2, 0.6, 0.9, Mq=0.05, actuator=(50.0, 0.7, 0.012),
                   gyro=(60.0, 0.7), modes=[(30.0, 0.01, mode_gain, 0.2, 0.05)])
    c = analyze_model(m)
    d = analyze_discrete(m, parse_digital_controller({"sample_s": 1e-4}), continuous=c)
    assert list(c.bend_class[:, 0]) == [cls] * 3 and list(d.flex.cls[:, 0]) == [cls] * 3
    assert d.flex.peak_db[:, 0] == pytest.approx(c.bend_peak_db[:, 0], abs=0.02)
    assert d.flex.peak_omega[:, 0] == pytest.approx(c.bend_peak_omega[:, 0], rel=1e-3)
    assert np.all(d.stable == c.stable)
    fin = np.isfinite(c.bend_pm_deg[:, 0])
    assert np.all(np.isfinite(d.flex.pm_deg[:, 0]) == fin)
    assert d.flex.pm_deg[fin, 0] == pytest.approx(c.bend_pm_deg[fin, 0], abs=0.1)


CHAIN = [("lead_lag", {"omega_zero_rad_s": 10.0, "omega_pole_rad_s": 40.0}),
         ("lowpass", {"omega_rad_s": 90.0, "zeta": 0.3}),
         ("biquad", {"num": [0.0, 1.0, 60.0], "den": [0.0, 1.5, 90.0]})]


def _chain_loop(n=3):
    """_flex_loop with a chain of every section type after its notch."""
    return make_model(np.linspace(1.0, 2.5, n), -4.0, 2.2, 0.6, 0.9, Mq=0.05, actuator=(50.0, 0.7, 0.012),
                      gyro=(60.0, 0.7), modes=[(30.0, 0.01, 3.0, 0.02, 0.005)], notch=(30.0, 0.02, 0.5),
                      filters=CHAIN)


def test_chain_sections_discretised_by_their_block():
    """A notch section by ``discretization.notch`` (Tustin prewarped at ω here), every other section
    by ``discretization.filters`` (ZOH here): each discrete section against python-control's
    ``sample_system`` of that section's transfer function."""
    import control

    T = 0.01
    m = _chain_loop()
    spec = parse_digital_controller({"sample_s": T, "discretization": {"notch": "tustin", "filters": "zoh"},
                                     "prewarp_rad_s": {"notch": "centre"}})
    ctl = discrete_loop(m, spec).controller
    assert [s.name for s in ctl.sections] == ["notch", "lead_lag2", "lowpass3", "biquad4"]
    tfs = [control.tf([1, 2 * 0.02 * 30, 900], [1, 2 * 0.5 * 30, 900]),
           control.tf([1 / 10.0, 1], [1 / 40.0, 1]), control.tf([8100], [1, 2 * 0.3 * 90, 8100]),
           control.tf([1, 60], [1.5, 90])]
    refs = [control.sample_system(tfs[0], T, method="tustin", prewarp_frequency=30.0)]
    refs += [control.sample_system(tf, T, method="zoh") for tf in tfs[1:]]
    z = np.exp(1j * np.array([0.3, 5.0, 29.0, 30.0, 85.0, 250.0]) * T)
    for sec, ref in zip(ctl.sections, refs):
        zi = 1 / z
        b, a = sec.beta[1], sec.alpha[1]
        ours = (b[0] + zi * (b[1] + zi * b[2])) / (1 + zi * (a[0] + zi * a[1]))
        np.testing.assert_allclose(ours, ref(z), rtol=1e-9, err_msg=sec.name)


@pytest.mark.parametrize("cfg", CONFIGS)
def test_fast_evaluator_equals_the_augmented_state_space_with_a_chain(cfg):
    loop = discrete_loop(_chain_loop(), parse_digital_controller(cfg))
    w = np.array([0.05, 0.7, 3.0, 11.0, 29.0, 31.0, 70.0, 0.999 * loop.nyquist_rad_s])
    fast = loop.response(w)
    ref = loop.statespace().response(w)[:, :, 0, 0]
    assert np.max(np.abs(fast - ref) / np.abs(ref)) < 1e-9
