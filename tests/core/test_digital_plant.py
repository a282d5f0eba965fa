"""The plant seen by the sampler, Z{ZOH·G·e^{−sτ}} with τ = (d + f)·T, against python-control
(sample_system ZOH times z^−d for f = 0), a fine zero-order-hold simulation of the delayed
continuous system (scipy.signal.lsim) for 0 < f < 1, and the continuous frequency response at
low frequency; then the whole sampled loop (plant, anti-alias filter, controller) against a
hybrid simulation: continuous plant on a fine grid, the controller's step() at the ticks."""

import control
import numpy as np
import pytest
from scipy.signal import cont2discrete, lsim

from gcs_core.digital import (ContinuousSection, anti_alias_statespace, build_digital_controller, discretize_plant_zoh,
                              dseries, lowpass_section, notch_section, parse_digital_controller, split_delay,
                              zoh_delay_parts)
from gcs_core.model.statespace import StackedSS, closed_loop_matrix, plant_statespace, series

from stability_helpers import make_model


def _plant(Ma=(1.0, 2.5, -0.5), Mb=(-3.0, -4.0, -2.0), act_omega=50.0, gyro=None, direct=0.0):
    """Actuator ωa²/(s²+2ζωa s+ωa²) → rigid simplified plant, outputs (θ_m, ω) at 3 instants;
    ``gyro`` (ω, ζ) filters the rate; ``direct`` adds a feedthrough D to θ_m (to test D)."""
    m = make_model(np.asarray(Ma), np.asarray(Mb), 1.0, 0.1, 0.5, plant="simplified")
    n = m.n
    ps = plant_statespace(m)
    ps = StackedSS(ps.A, ps.B[:, :, :1], ps.C[:, :2], ps.D[:, :2, :1], ps.states, ("beta",),
                   ("theta_meas", "rate_meas"))
    A, B, C, D = lowpass_section(np.full(n, act_omega), np.full(n, 0.7), name="act").statespace()
    G = series(StackedSS(A, B, C, D, ("beta", "beta_dot"), ("u",), ("beta",)), ps)
    if gyro is not None:
        A, B, C, D = lowpass_section(np.full(n, gyro[0]), np.full(n, gyro[1]), name="gyro").statespace()
        Ag = np.zeros((n, 2, 2))
        Ag[:] = A
        Bg = np.zeros((n, 2, 2))
        Bg[:, :, 1:] = B
        Cg = np.zeros((n, 2, 2))
        Cg[:, 1:, :] = C
        Dg = np.zeros((n, 2, 2))
        Dg[:, 0, 0] = 1.0
        G = series(G, StackedSS(Ag, Bg, Cg, Dg, ("gyro", "gyro_dot"), G.outputs, G.outputs))
    if direct:
        Dn = G.D.copy()
        Dn[:, 0, 0] += direct
        G = StackedSS(G.A, G.B, G.C, Dn, G.states, G.inputs, G.outputs)
    return G


@pytest.mark.parametrize("delay_s,T,d", [(0.0, 0.02, 0), (0.02, 0.02, 1), (0.06, 0.02, 3), (0.012, 0.004, 3)])
def test_whole_sample_delay_is_python_control_zoh_times_z_to_minus_d(delay_s, T, d):
    G = _plant(direct=0.3)
    Gd = discretize_plant_zoh(G, T, delay_s)
    assert split_delay(delay_s, T) == (d, 0.0)
    assert Gd.nx == G.nx + d  # one held input per whole sample
    w = np.array([0.05, 1.0, 10.0, 60.0, 0.99 * np.pi / T])
    z = np.exp(1j * w * T)
    H = Gd.response(w)
    for i in range(G.A.shape[0]):
        ref = control.sample_system(control.ss(G.A[i], G.B[i], G.C[i], G.D[i]), T, "zoh")
        for k, zk in enumerate(z):
            assert H[i, k] == pytest.approx(ref(zk) * zk ** (-d), rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("d,f", [(0, 0.35), (1, 0.5), (2, 0.8), (0, 0.05)])
def test_fractional_delay_equals_a_fine_zoh_simulation(d, f):
    """Random held input, zero initial state: the sampled outputs equal scipy.signal.lsim of the
    continuous plant driven by the delayed staircase on a grid that has the switch instants
    kT + τ as nodes (interp=False: exact for a piecewise-constant input)."""
    T, M = 0.02, 200  # fine step T/M; f·M is an integer for every case
    tau = (d + f) * T
    G = _plant(direct=0.2, gyro=(40.0, 0.7))
    Gd = discretize_plant_zoh(G, T, tau)
    assert Gd.nx == G.nx + d + 1
    rng = np.random.default_rng(11)
    K = 60
    u = rng.normal(size=K)
    # discrete model
    x = np.zeros(Gd.nx)
    yd = np.empty((K, 2))
    for k in range(K):
        yd[k] = Gd.C[1] @ x + Gd.D[1, :, 0] * u[k]
        x = Gd.A[1] @ x + Gd.B[1, :, 0] * u[k]
    # fine simulation of the delayed continuous system
    h = T / M
    tf = np.arange(K * M) * h
    shift = int(round(tau / h))
    idx = np.arange(K * M) - shift  # fine index of t − τ
    ufine = np.where(idx >= 0, u[np.clip(idx // M, 0, K - 1)], 0.0)
    sys = (G.A[1], G.B[1], G.C[1], G.D[1])
    _, yf, _ = lsim(sys, ufine, tf, interp=False)
    assert yd == pytest.approx(yf[::M], rel=1e-9, abs=1e-11)


def test_low_frequency_response_tends_to_the_continuous_delayed_plant():
    """H_d(e^{jωT}) → G(jω)·e^{−jω(τ + T/2)} (ZOH ≈ half a sample) with an error ≈ (ωT)²/24,
    falling like T² ; against the exact ZOH factor (1 − e^{−jωT})/(jωT) only aliasing is left."""
    G = _plant()
    w = np.array([0.1, 0.5, 1.0, 2.0])
    Gc = G.response(w)
    tau = 0.016
    errs = []
    for T in (0.01, 0.001):
        H = discretize_plant_zoh(G, T, tau).response(w)
        half = Gc * np.exp(-1j * w * (tau + T / 2))[None, :, None, None]
        zoh = Gc * (np.exp(-1j * w * tau) * (1 - np.exp(-1j * w * T)) / (1j * w * T))[None, :, None, None]
        errs.append(np.max(np.abs(H - half) / np.abs(half)))
        assert errs[-1] < (w.max() * T) ** 2 / 12
        assert np.max(np.abs(H - zoh) / np.abs(zoh)) < 0.05 * errs[-1]
    assert 80 < errs[0] / errs[1] < 120


@pytest.mark.parametrize("delay_s", [0.0, 0.02, 0.007, 0.05])
def test_unaugmented_parts_give_the_same_response(delay_s):
    """z^−d·[C(zI − Φ)⁻¹(Γ_new + z⁻¹Γ_old) + D·z^−[f>0]] = the augmented model's response."""
    G = _plant(direct=0.4, gyro=(40.0, 0.7))
    T = 0.02
    w = np.array([0.01, 0.7, 9.0, 80.0, 150.0])
    parts = zoh_delay_parts(G.A, G.B, T, delay_s)
    assert parts.response(G.C, G.D, w) == pytest.approx(discretize_plant_zoh(G, T, delay_s).response(w),
                                                         rel=1e-11, abs=1e-13)


def test_delay_split_snaps_to_whole_samples():
    assert split_delay(0.06, 0.02) == (3, 0.0)  # 2.9999999999999996 in floating point
    assert split_delay(0.0, 0.02) == (0, 0.0)
    d, f = split_delay(0.016, 0.02)
    assert d == 0 and f == pytest.approx(0.8)


def test_held_inputs_are_named_states():
    G = _plant()
    Gd = discretize_plant_zoh(G, 0.02, 0.05)  # d = 2, f = 0.5 → 3 held inputs
    assert Gd.states[-3:] == ("u[k-3]", "u[k-2]", "u[k-1]")
    assert Gd.inputs == G.inputs and Gd.outputs == G.outputs


def test_anti_alias_block_is_the_filters_on_the_diagonal():
    spec = parse_digital_controller({"sample_s": 0.01, "anti_alias": {"rate_gyro": {"omega_rad_s": 60, "zeta": 0.6},
                                                                      "attitude": {"omega_rad_s": 80}}})
    aa = anti_alias_statespace(spec, 2)
    w = np.array([0.0, 10.0, 60.0, 200.0])
    H = aa.response(w)
    s = 1j * w
    assert H[0, :, 0, 0] == pytest.approx(80 / (s + 80), rel=1e-13)
    assert H[1, :, 1, 1] == pytest.approx(3600 / (s**2 + 2 * 0.6 * 60 * s + 3600), rel=1e-13)
    assert np.all(H[:, :, 0, 1] == 0) and np.all(H[:, :, 1, 0] == 0)
    assert aa.states == ("aa_attitude1", "aa_rate_gyro1", "aa_rate_gyro2")
    num, den = spec.anti_alias["rate_gyro"].transfer_function()
    assert np.polyval(num, s) / np.polyval(den, s) == pytest.approx(H[0, :, 1, 1], rel=1e-13)
    # no filter on a sensor: straight through
    only = anti_alias_statespace(parse_digital_controller({"sample_s": 0.01,
                                                           "anti_alias": {"attitude": {"omega_rad_s": 80}}}), 1)
    assert only.response(w)[0, :, 1, 1] == pytest.approx(np.ones(w.size))


CHAIN = {"notch": dict(notch=(24.0, 0.02, 0.5)),
         "notch + lead-lag + low-pass": dict(filters=(
             notch_section(24.0, 0.02, 0.5, name="notch"),
             ContinuousSection.from_coefficients([0.0, 12.0 / 4.0, 12.0], [0.0, 1.0, 12.0], name="lead"),
             lowpass_section(60.0, 0.7, name="lp")), filter_blocks=("notch", "filters", "filters"))}


@pytest.mark.parametrize("compute_delay_s,integrator,chain", [(0.004, "tustin", "notch"),
                                                               (0.0, "forward_euler", "notch"),
                                                               (0.02, "backward_euler", "notch"),
                                                               (0.004, "tustin", "notch + lead-lag + low-pass")])
def test_sampled_loop_equals_a_hybrid_simulation(compute_delay_s, integrator, chain):
    """L(z) = C(z)·N(z)·Z{ZOH·G_A·G_P·G_gyro·AA·e^{−sτ}}, τ = compute delay + actuator delay, closed
    by u = −y, against a hybrid simulation: the continuous plant (+ anti-alias filter) on a fine
    grid (ZOH at T/M, scipy), sensors read at t = kT, the controller's step() giving β_c,k, applied
    from kT + τ.  Initial attitude error 0.05 rad; θ and the command agree at every tick."""
    T, M, act_delay = 0.02, 100, 0.012
    tau = compute_delay_s + act_delay
    spec = parse_digital_controller({"sample_s": T, "compute_delay_s": compute_delay_s, "integrator": integrator,
                                     "anti_alias": {"rate_gyro": {"omega_rad_s": 70.0, "zeta": 0.7}}})
    G = series(_plant(Ma=(1.0,), Mb=(-3.0,), gyro=(40.0, 0.7)), anti_alias_statespace(spec, 1))
    ctrl = build_digital_controller(spec, 1.8, 0.5, 0.9, True, **CHAIN[chain])
    # the discrete closed loop from the pieces
    Gd = discretize_plant_zoh(G, T, spec.compute_delay_s + act_delay)
    L = dseries(Gd, ctrl.loop_statespace())
    Acl = closed_loop_matrix(L.as_stacked())[0]
    K = 150
    i_theta = G.states.index("theta")
    z = np.zeros(L.nx)
    z[i_theta] = 0.05
    theta_d = np.empty(K)
    for k in range(K):
        theta_d[k] = z[i_theta]
        z = Acl @ z
    assert np.max(np.abs(np.linalg.eigvals(Acl))) < 1.0  # a stable sampled loop
    # the hybrid simulation
    Phi, Gam, *_ = cont2discrete((G.A[0], G.B[0], G.C[0], G.D[0]), T / M, method="zoh")
    x = np.zeros(G.nx)
    x[i_theta] = 0.05
    xc = ctrl.initial_state()
    shift = int(round(tau / (T / M)))
    cmd = np.zeros(K * M + shift + 1)  # β_c applied on each fine step
    theta_h = np.empty(K)
    for k in range(K):
        theta_h[k] = x[i_theta]
        meas = G.C[0] @ x  # (θ_m, ω_m) at t = kT (strictly proper plant)
        xc, beta_c = ctrl.step(xc, [0.0, meas[0], meas[1]], k)
        cmd[k * M + shift:] = beta_c
        for j in range(M):
            x = Phi @ x + Gam[:, 0] * cmd[k * M + j]
    assert theta_d == pytest.approx(theta_h, rel=1e-9, abs=1e-12)
    assert abs(theta_h[-1]) < 0.2 * 0.05  # it converges: the loop is closed with the right sign


def test_the_sampled_plant_is_cached_by_content():
    """The same (A, B, T, τ) gives the same read-only result; another A gives what a fresh
    computation (scipy ``cont2discrete``, the plain ZOH) gives."""
    from gcs_core.digital import plant as P

    A = np.array([[[0.0, 1.0], [-4.0, -0.4]]])
    B = np.array([[[0.0], [4.0]]])
    first = zoh_delay_parts(A, B, 0.01, 0.0)
    again = zoh_delay_parts(A.copy(), B.copy(), 0.01, 0.0)
    assert again is first
    assert not first.Phi.flags.writeable and not first.Gamma_new.flags.writeable
    with pytest.raises(ValueError):
        first.Phi[0, 0, 0] = 1.0
    A2 = A.copy()
    A2[0, 1, 0] = -9.0
    other = zoh_delay_parts(A2, B, 0.01, 0.0)
    assert other is not first
    Ad, Bd, *_ = cont2discrete((A2[0], B[0], np.eye(2), np.zeros((2, 1))), 0.01, method="zoh")
    np.testing.assert_allclose(other.Phi[0], Ad, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(other.Gamma_new[0], Bd, rtol=1e-12, atol=1e-14)
    assert len(P._PARTS_CACHE) <= P._PARTS_CACHE_SIZE
