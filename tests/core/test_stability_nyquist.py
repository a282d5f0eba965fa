"""The verdict (``docs/stability.md`` § verdict): the Nyquist count of the exact-delay loop against
closed-loop poles computed independently (python-control transfer functions closed by
``feedback``, the delay as a Padé approximant of order 12, or no delay at all), the automatic
Padé order, the fixed-shape poles array."""

import numpy as np
import pytest
from dataclasses import replace

from gcs_core.stability import analyze_model
from gcs_core.stability.charpoly import closed_loop_poles_poly
from gcs_core.stability.nyquist import open_loop_rhp
from gcs_core.stability.verdict import MAX_ORDER, pade_phase_error_deg, phase_limits

from stability_helpers import make_model


def _second_order(w, z):
    """python-control ss of w²/(s² + 2zw·s + w²)."""
    import control

    return control.ss(control.tf([w * w], [1.0, 2 * z * w, w * w]))


def _oracle_unstable(c, pade=12):
    """Closed-loop poles in Re > 0 of the loop ``c`` (make_model arguments): the blocks written
    here as python-control state-space systems (the plant from Eq. 1/2 and the bending
    equations, the gyro, the PI + rate controller, the notch, the actuator, Padé(12) of the
    delay), in series, closed by ``feedback`` (u = −y)."""
    import control

    Ma, Mb, KP, KI, KD = c["Ma"], c["Mb"], c["KP"], c["KI"], c["KD"]
    Mq = c.get("Mq", 0.0)
    modes = c.get("modes", ())
    det = c.get("plant") == "detailed"
    nr = 3 if det else 2
    nx = nr + 2 * len(modes)
    A, B, C = np.zeros((nx, nx)), np.zeros((nx, 1)), np.zeros((2, nx))  # x = θ, q[, α], η, η̇ …
    A[0, 1] = 1.0
    A[1, 1], B[1, 0] = -Mq, -Mb
    if det:  # q̇ = Mα·α − Mq·q − Mβ·β,  α̇ = q − (Zα/U)α + (Zβ/U)β − (g/U)θ
        A[1, 2] = Ma
        A[2, 0], A[2, 1], A[2, 2], B[2, 0] = -9.80665 / c["U"], 1.0, -c["Za"] / c["U"], c["Zb"] / c["U"]
    else:  # q̇ = Mα·θ − Mq·q − Mβ·β
        A[1, 0] = Ma
    C[0, 0], C[1, 1] = 1.0, 1.0  # θ_m, ω_raw
    for i, (w, z, k, sg, sa) in enumerate(modes):
        j = nr + 2 * i
        A[j, j + 1], A[j + 1, j], A[j + 1, j + 1], B[j + 1, 0] = 1.0, -w * w, -2 * z * w, k
        C[0, j], C[1, j + 1] = sa, sg
    sys = control.ss(A, B, C, np.zeros((2, 1)))
    if c.get("gyro"):
        g = _second_order(*c["gyro"])
        sys = control.append(control.ss([], [], [], [[1.0]]), g) * sys
    ctrl = control.ss([[0.0]], [[1.0, 0.0]], [[KI]], [[KP, KD]]) if KI else control.ss([], [], [], [[KP, KD]])
    L = ctrl * sys
    if c.get("notch"):
        w, zz, zp = c["notch"]
        L = control.ss(control.tf([1.0, 2 * zz * w, w * w], [1.0, 2 * zp * w, w * w])) * L
    for typ, f in c.get("filters", ()):  # after the notch, in list order
        if typ == "lead_lag":
            tf = control.tf([1.0 / f["omega_zero_rad_s"], 1.0], [1.0 / f["omega_pole_rad_s"], 1.0])
        elif typ == "lowpass":
            w = f["omega_rad_s"]
            tf = control.tf([w * w], [1.0, 2 * f["zeta"] * w, w * w])
        else:
            tf = control.tf(f["num"], f["den"])
        L = control.ss(tf) * L
    if c.get("actuator"):
        wa, za, tau = c["actuator"]
        L = L * _second_order(wa, za)
        if tau:
            L = L * control.ss(control.tf(*control.pade(tau, pade)))
    return int(np.sum(control.poles(control.feedback(L, 1)).real > 1e-9))


def _model(c, **kw):
    c = dict(c)
    return make_model(c.pop("Ma"), c.pop("Mb"), c.pop("KP"), c.pop("KI"), c.pop("KD"), **c, **kw)


ACT = (60.0, 0.7, 0.0)
MODE = (25.0, 0.01, 3.0, -0.03, 0.005)
# name: loop (make_model arguments), expected closed-loop poles in Re > 0
LOOPS = {
    "stable airframe, detailed, PID": (dict(Ma=-1.0, Mb=-4.0, KP=1.5, KI=0.5, KD=0.6, plant="detailed", Mq=0.3,
                                            Za=0.5, Zb=0.1, U=300.0, actuator=ACT), 0),
    "conditionally stable, PID (Mα > 0)": (dict(Ma=2.5, Mb=-4.5, KP=2.0, KI=0.7, KD=1.1, actuator=ACT), 0),
    "unstable, KP·|Mβ| < Mα, PID (Routh: two sign changes)": (dict(Ma=2.5, Mb=-4.5, KP=0.3, KI=0.7, KD=1.1,
                                                                  actuator=ACT), 2),
    "conditionally stable, PD (integrator off)": (dict(Ma=2.5, Mb=-4.5, KP=2.0, KI=0.0, KD=1.1, actuator=ACT), 0),
    "unstable, PD, L(0) in (-1, 0)": (dict(Ma=2.5, Mb=-4.5, KP=0.4, KI=0.0, KD=1.1, actuator=ACT), 1),
    "too much gain: actuator loop unstable": (dict(Ma=2.5, Mb=-4.5, KP=30.0, KI=5.0, KD=12.0, actuator=ACT,
                                                   gyro=(40.0, 0.5)), 2),
    "undamped stable airframe (Eq. 2: poles on the imaginary axis)": (dict(Ma=-1.0, Mb=-4.0, KP=1.5, KI=0.5, KD=0.6,
                                                                          actuator=(40.0, 0.7, 0.0)), 0),
    "undamped stable airframe, PD": (dict(Ma=-2.0, Mb=-5.0, KP=1.0, KI=0.0, KD=0.3, actuator=(30.0, 0.7, 0.0),
                                          gyro=(100.0, 0.5)), 0),
    "double integrator (Mα = 0), PD": (dict(Ma=0.0, Mb=-4.0, KP=1.0, KI=0.0, KD=0.8, actuator=ACT), 0),
    "double integrator (Mα = 0), PID": (dict(Ma=0.0, Mb=-4.0, KP=1.0, KI=0.2, KD=0.8, actuator=ACT), 0),
    "double integrator, PID, integral too strong": (dict(Ma=0.0, Mb=-4.0, KP=0.2, KI=2.0, KD=0.1, actuator=ACT), 2),
    "bending mode, notch, delay": (dict(Ma=2.5, Mb=-4.5, KP=2.0, KI=0.7, KD=1.1, actuator=(40.0, 0.7, 0.02),
                                        gyro=(100.0, 0.5), modes=[MODE], notch=(30.0, 0.05, 0.5)), 0),
    "bending mode, filter chain, delay": (dict(Ma=2.5, Mb=-4.5, KP=2.0, KI=0.7, KD=1.1, actuator=(40.0, 0.7, 0.02),
                                               gyro=(100.0, 0.5), modes=[MODE], notch=(30.0, 0.05, 0.5),
                                               filters=[("lead_lag", {"omega_zero_rad_s": 10.0,
                                                                      "omega_pole_rad_s": 40.0}),
                                                        ("lowpass", {"omega_rad_s": 150.0, "zeta": 0.5}),
                                                        ("biquad", {"num": [0.0, 1.0, 300.0],
                                                                    "den": [0.0, 1.5, 450.0]})]),
                                          0),
    # a lag that costs the rigid loop its phase margin: the chain's lag alone makes it unstable
    "rigid loop destabilised by a lag section": (dict(Ma=2.5, Mb=-4.5, KP=2.0, KI=0.7, KD=1.1,
                                                      actuator=(40.0, 0.7, 0.02), gyro=(100.0, 0.5),
                                                      filters=[("lead_lag", {"omega_zero_rad_s": 30.0,
                                                                             "omega_pole_rad_s": 1.0})]), 2),
    # open-loop poles in Re > 0 in the chain (sections the project refuses, the analysis counts them)
    "unstable first-order section": (dict(Ma=2.5, Mb=-4.5, KP=2.0, KI=0.7, KD=1.1, actuator=(40.0, 0.7, 0.02),
                                          gyro=(100.0, 0.5), filters=[("biquad", {"num": [0.0, 0.0, -0.5],
                                                                                  "den": [0.0, 1.0, -0.5]})]), 1),
    "unstable second-order section": (dict(Ma=2.5, Mb=-4.5, KP=2.0, KI=0.7, KD=1.1, actuator=(40.0, 0.7, 0.02),
                                           gyro=(100.0, 0.5), filters=[("biquad", {"num": [0.0, 0.0, 1.0],
                                                                                   "den": [1.0, -0.2, 1.0]})]), 2),
    "bending mode destabilised, delay": (dict(Ma=2.5, Mb=-4.5, KP=2.0, KI=0.7, KD=1.1, actuator=(40.0, 0.7, 0.02),
                                              gyro=(100.0, 0.5), modes=[(25.0, 0.002, 40.0, 0.03, 0.0)]), 2),
    "no control authority (Mβ = 0, after burnout), Mα > 0": (dict(Ma=2.5, Mb=0.0, KP=2.0, KI=0.7, KD=1.1,
                                                                actuator=ACT), 1),
    # the sample (vls_pitch) at 90 s and 128 s, rigid
    "detailed plant, Mα > 0 (two unstable open-loop poles)": (dict(Ma=0.01201, Mb=-21.26, KP=0.4381, KI=0.1463,
                                                                   KD=0.2490, plant="detailed", Mq=0.07790,
                                                                   Za=46.20, Zb=46.12, U=2191.4,
                                                                   actuator=(50.0, 0.7, 0.012), gyro=(40.0, 0.7)), 0),
    "detailed plant, Mα ≈ 0 (drift pole near s = 0)": (dict(Ma=8.769e-9, Mb=-39.14, KP=0.2377, KI=0.07946,
                                                             KD=0.1353, plant="detailed", Mq=0.06398, Za=53.33,
                                                             Zb=53.33, U=3665.5, actuator=(50.0, 0.7, 0.012),
                                                             gyro=(40.0, 0.7)), 0),
    "detailed plant, Mα > 0, integral too strong": (dict(Ma=0.01201, Mb=-21.26, KP=0.4381, KI=3.0, KD=0.2490,
                                                         plant="detailed", Mq=0.07790, Za=46.20, Zb=46.12,
                                                         U=2191.4, actuator=(50.0, 0.7, 0.012),
                                                         gyro=(40.0, 0.7)), 2),
}


@pytest.mark.parametrize("name", list(LOOPS))
def test_nyquist_count_against_closed_loop_poles(name):
    c, expect = LOOPS[name]
    assert _oracle_unstable(c) == expect
    st = analyze_model(_model(c, pade_order=2))
    assert st.nyquist_unstable[0] == expect
    assert st.stable[0] == (expect == 0)
    p = st.poles[0][~st.poles_hidden[0]]
    assert np.sum(p.real > 0) == expect  # the Padé poles at the order used agree


def test_open_loop_pole_count():
    """P: the rigid plant of an unstable airframe has one pole in Re > 0 (Eq. 2) or two (Eq. 1
    with gravity, Mα > 0 small), against numpy's roots; an undamped stable airframe has a pair on
    the imaginary axis; the drift pole of Eq. 1 at Mα ≈ 0 is far below the grid, left of s = 0."""
    from gcs_core.model import rigid_polynomials

    for name, p_rigid in (("conditionally stable, PID (Mα > 0)", 1),
                          ("detailed plant, Mα > 0 (two unstable open-loop poles)", 2),
                          ("detailed plant, Mα ≈ 0 (drift pole near s = 0)", 0)):
        m = _model(LOOPS[name][0])
        roots = np.roots(rigid_polynomials(m)[1][0, ::-1])
        assert np.sum(roots.real > 0) == p_rigid
        P, axis, slow = open_loop_rhp(m)
        assert P[0] == p_rigid and np.all(np.isnan(axis))
        assert 0 < slow[0] <= np.min(np.abs(roots)) * (1 + 1e-12)
    assert slow[0] < 1e-6
    P, axis, _ = open_loop_rhp(_model(LOOPS["undamped stable airframe, PD"][0]))
    assert P[0] == 0 and np.nanmax(axis) == pytest.approx(np.sqrt(2.0))


@pytest.mark.parametrize("k_tau", [1.565, 1.577])
def test_delay_dominated_loop_padé_2_wrong_auto_order_right(k_tau):
    """L = K·e^(−sτ)/s (a rate loop on θ̈ = −Mβ·β; θ itself is a marginal mode at s = 0 in every
    model): the rate loop is stable exactly when Kτ < π/2 (closed form: s + K·e^(−sτ) = 0 has a
    root on the imaginary axis, at ω = π/(2τ), for Kτ = π/2).  Padé(2)'s −180° crossing sits at
    ωτ = 1.583, so for Kτ = 1.577 Padé(2) has no pole in Re > 0; the Nyquist count of the exact
    delay says 2, and the order goes up until the poles agree (python-control, Padé(12): 2)."""
    tau = 0.05
    K = k_tau / tau
    c = dict(Ma=0.0, Mb=-4.0, KP=0.0, KI=0.0, KD=K / 4.0, actuator=(1e9, 0.7, tau))
    m = _model(c, pade_order=2)
    p2, h2 = closed_loop_poles_poly(m)
    assert np.sum(~h2 & (p2.real > 0)) == 0  # Padé(2) alone: no pole in Re > 0
    expect = 2 if k_tau > np.pi / 2 else 0
    assert _oracle_unstable(c) == expect
    st = analyze_model(m, frequency_range=(1e-3 * K, 30.0 / tau))
    assert st.nyquist_unstable[0] == expect
    p = st.poles[0][~st.poles_hidden[0]]
    assert np.sum(p.real > 0) == expect and not st.stable[0]  # (θ: a pole at s = 0)
    assert np.min(np.abs(p)) == 0.0
    if expect:
        assert 2 < st.pade_order[0] <= MAX_ORDER
        hot = p[p.real > 0]
        assert np.abs(hot.imag) == pytest.approx(np.pi / (2 * tau), rel=0.02)
    else:
        assert st.pade_order[0] == 2


def test_padé_2_false_alarm_on_a_mode_fixed_by_the_phase_check():
    """A bending mode at 46 rad/s with a 60 ms delay (ωτ = 2.76, Padé(2)'s phase off by > 5°):
    Padé(2) puts the mode's closed-loop pole in Re > 0; the exact delay (Nyquist) and Padé(12)
    (python-control) say stable.  The phase check raises the order to 3 and the verdict is stable."""
    c = dict(Ma=0.5, Mb=-4.0, KP=1.5, KI=0.3, KD=0.5, actuator=(150.0, 0.7, 0.06), gyro=(300.0, 0.7),
             modes=[(46.0, 0.01, 95.0, 0.02, 0.0)])
    m = _model(c, pade_order=2)
    p2, h2 = closed_loop_poles_poly(m)
    assert np.sum(~h2 & (p2.real >= 0)) == 2
    assert _oracle_unstable(c) == 0
    st = analyze_model(m)
    assert st.pade_order[0] == 3 and st.stable[0] and st.nyquist_unstable[0] == 0
    assert st.bend_class[0, 0] != "unstable"
    assert pade_phase_error_deg(2, 46.0 * 0.06) > 5.0 >= pade_phase_error_deg(3, 46.0 * 0.06)


def test_padé_phase_limits():
    """xₙ: the phase error of Padé(n) is ≤ 5° on [0, xₙ] (dense check) and > 5° just above."""
    lim = phase_limits()
    assert lim.size == MAX_ORDER and np.all(np.diff(lim) > 0)
    assert lim[1] == pytest.approx(2.4784, abs=1e-3)
    for n in range(1, MAX_ORDER + 1):
        x = np.linspace(0.0, lim[n - 1], 5001)
        assert pade_phase_error_deg(n, x).max() <= 5.0 + 1e-9
        assert pade_phase_error_deg(n, lim[n - 1] * (1 + 1e-6)) > 5.0


def test_poles_array_keeps_its_shape_across_padé_orders():
    """Instants at different orders: one (n, nx_max) array; an instant below the largest order
    has its last entries NaN and hidden; its visible poles are those of its own order
    (state-space eigenvalues of that order, independently)."""
    from gcs_core.model import open_loop_statespace
    from gcs_core.stability.poles import closed_loop_poles

    # instant 0: the mode at 10 rad/s (Padé 2 is enough), instant 1: the mode at 46 rad/s (order 3)
    m = make_model(0.5, -4.0, np.array([1.5, 1.5]), 0.3, 0.5, actuator=(150.0, 0.7, 0.06), gyro=(300.0, 0.7),
                   modes=[(np.array([10.0, 46.0]), 0.01, np.array([0.5, 95.0]), 0.02, 0.0)], pade_order=2)
    st = analyze_model(m)
    assert list(st.pade_order) == [2, 3]
    nx2 = open_loop_statespace(replace(m, pade_order=2)).nx
    assert st.poles.shape == (2, nx2 + 1) == st.poles_hidden.shape
    assert np.isnan(st.poles[0, -1]) and st.poles_hidden[0, -1] and not np.isnan(st.poles[1]).any()
    for i, o in ((0, 2), (1, 3)):
        sub = replace(m.select([i]), pade_order=o)
        ref = np.sort_complex(closed_loop_poles(sub, open_loop_statespace(sub))[0][0])
        got = np.sort_complex(st.poles[i][~st.poles_hidden[i]])
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9)
    assert st.loop.nx == nx2 + 1 and int(st.loops_arrays()["pade_order"]) == 3
    assert list(st.to_pandas()["pade_order"]) == [2, 3]
    assert st.summary().endswith("Padé order raised to 3 at 1 instants (1 s)")


@pytest.mark.parametrize("dt", [0.0, -2.0, 2.0])
def test_sample_padé_poles_and_nyquist_count_agree_at_every_instant(dt):
    """The sample (vls_pitch) nominal and shifted by ±2 s: at every instant the Padé poles in
    Re > 0 and the exact-delay Nyquist count are the same number (0 where stable, 2 or more at
    the unstable instants of the shifted cases), without raising the order."""
    from gcs_core import design, load_project
    from gcs_core.samples import sample_path
    from gcs_core.stability import analyze
    from gcs_core.stability.verdict import unstable_count

    st = analyze(design(load_project(sample_path("vls_pitch"))), time_shift_s=dt, zeros=False)
    np.testing.assert_array_equal(unstable_count(st.poles, st.poles_hidden), st.nyquist_unstable)
    assert np.all(st.pade_order == 2) and not any("disagree" in w for w in st.warnings)
    assert np.array_equal(st.stable, st.nyquist_unstable == 0)
    assert dt == 0.0 or st.nyquist_unstable.max() >= 2
