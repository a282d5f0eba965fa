"""Closed-loop characteristic polynomials and their roots (``stability/charpoly.py``) against the
eigenvalues of the state-space closed loop (LAPACK in double precision, mpmath in 40 digits),
which share no code with them, and the root finder against polynomials with known roots."""

import numpy as np
import pytest

from gcs_core.model import open_loop_statespace
from gcs_core.stability import charpoly, polyroots
from gcs_core.stability.charpoly import closed_loop_polynomial, closed_loop_poles_poly
from gcs_core.stability.poles import closed_loop_poles, scaled_closed_loop

from stability_helpers import make_model

S = np.linspace(0.0, 1.0, 40)
CASES = {
    "rigid-ideal": dict(Ma=2.5, Mb=-4.5, KP=2.0, KI=0.7, KD=1.1),
    "stable-airframe-detailed": dict(Ma=-1.0 - S, Mb=-4.0, KP=1.5, KI=0.5, KD=0.6, plant="detailed", Mq=0.3,
                                     Za=0.5, Zb=0.1, U=300.0 + 500 * S),
    "integrator-off-windows": dict(Ma=2.5 + S, Mb=-4.5 + S, KP=2.0 + 0.5 * S, KI=np.where(S < 0.3, 0.0, 0.7),
                                   KD=1.1 + 0.2 * S, actuator=(40, 0.7, 0.02), gyro=(100, 0.5),
                                   modes=[(25, 0.002, 3.0, -0.05, 0.01), (60, 0.01, 1.0, 0.02, -0.01)],
                                   notch=(30, 0.05, 0.5)),
    "three-modes-pade6": dict(Ma=2.0, Mb=-4.0 - S, KP=1.5, KI=0.5, KD=0.6, plant="detailed", Mq=0.3, Za=0.5,
                              Zb=0.1, U=50.0 + 900 * S, actuator=(50, 0.7, 0.012), gyro=(40, 0.7), pade_order=6,
                              modes=[(25, 0.002, 3, -0.05, 0.01), (60, 0.01, 1, 0.02, -0.01),
                                     (90, 0.005, 1, 0.02, -0.01)], notch=(25, 0.01, 0.5)),
    # gain scaled ×6: some instants unstable (a bending mode and the rigid loop), the verdict
    # must still come out of the roots
    "unstable-instants": dict(Ma=2.5, Mb=-4.5, KP=12.0 * (0.2 + S), KI=0.7, KD=6.6 * (0.2 + S),
                              actuator=(40, 0.7, 0.02), gyro=(100, 0.5),
                              modes=[(25, 0.002, 3.0, -0.05, 0.01)]),
    "filter-chain": dict(Ma=2.5 + S, Mb=-4.5, KP=2.0, KI=0.7, KD=1.1, actuator=(40, 0.7, 0.02), gyro=(100, 0.5),
                         modes=[(25, 0.002, 3.0, -0.05, 0.01)], notch=(30, 0.05, 0.5),
                         filters=[("lead_lag", {"omega_zero_rad_s": 4.0, "omega_pole_rad_s": 15.0}),
                                  ("lowpass", {"omega_rad_s": 70.0, "zeta": 0.25}),
                                  ("biquad", {"num": [0.5, 3.0, 900.0], "den": [1.0, 30.0, 900.0]}),
                                  ("biquad", {"num": [0.0, 1.0, 20.0], "den": [0.0, 2.0, 80.0]})]),
    "no-delay-actuator": dict(Ma=2.5, Mb=-4.5, KP=2.0, KI=0.7, KD=1.1, actuator=(40, 0.7, 0.0),
                              modes=[(25, 0.02, 3.0, -0.05, 0.01)]),
}


def _eig(model, k=1.0):
    ol = open_loop_statespace(model)
    return np.linalg.eigvals(scaled_closed_loop(ol, k)), ol


def _same_set(a, b, tol):
    """Every root of a is within tol·max(|root|, 1) of a distinct root of b (greedy matching)."""
    b = list(b)
    for x in a:
        d = np.abs(np.array(b) - x)
        j = int(np.argmin(d))
        assert d[j] <= tol * max(abs(x), 1.0), (x, b[j])
        b.pop(j)


@pytest.mark.parametrize("name", CASES)
def test_polynomial_is_the_characteristic_polynomial_of_the_statespace_loop(name):
    m = make_model(**CASES[name])
    chi = closed_loop_polynomial(m)
    eig, ol = _eig(m)
    assert chi.shape == (m.n, ol.nx + 1)
    assert np.all(chi[:, -1] == 1.0)
    # χ evaluated at every eigenvalue of A − BC vanishes to its rounding level
    for i in range(m.n):
        z = eig[i][:, None] ** np.arange(chi.shape[1])[None, :]
        val = np.abs(z @ chi[i])
        scale = np.abs(z) @ np.abs(chi[i])
        assert np.all(val <= 1e-9 * scale), name


@pytest.mark.parametrize("name", CASES)
def test_roots_equal_the_statespace_eigenvalues_at_every_instant(name):
    m = make_model(**CASES[name])
    poles, hidden = closed_loop_poles_poly(m)
    eig, ol = _eig(m)
    ref_poles, ref_hidden = closed_loop_poles(m, ol)
    for i in range(m.n):
        _same_set(poles[i], eig[i], 1e-9)
        assert poles[i][hidden[i]] == pytest.approx(ref_poles[i][ref_hidden[i]], abs=1e-9)
    mrp = np.max(np.where(hidden, -np.inf, poles.real), axis=1)
    ref = np.max(np.where(ref_hidden, -np.inf, ref_poles.real), axis=1)
    np.testing.assert_array_equal(mrp < 0, ref < 0)
    assert mrp == pytest.approx(ref, rel=1e-9, abs=1e-9)
    if name == "unstable-instants":
        assert 0 < np.sum(mrp >= 0) < m.n


def test_roots_are_exact_conjugate_pairs():
    m = make_model(**CASES["three-modes-pade6"])
    poles, _ = closed_loop_poles_poly(m)
    for p in poles:
        cplx = p[p.imag != 0]
        assert np.array_equal(np.sort_complex(cplx), np.sort_complex(cplx.conj()))
        assert np.iscomplexobj(p) and np.sum(p.imag > 0) == np.sum(p.imag < 0)


def test_scaled_loop_gain_matches_the_eigenvalues():
    m = make_model(**CASES["integrator-off-windows"])
    k = np.linspace(0.2, 3.0, m.n)
    poles, _ = closed_loop_poles_poly(m, k)
    eig, _ = _eig(m, k)
    for i in range(m.n):
        _same_set(poles[i], eig[i], 1e-9)


def test_fallback_to_the_eigenvalue_solver(monkeypatch):
    """Instants where the iteration does not converge (forced: no sweep allowed) come from
    the state-space eigenvalues instead."""
    m = make_model(**CASES["integrator-off-windows"])
    monkeypatch.setattr(charpoly, "MAX_ITER", 0)
    poles, hidden = closed_loop_poles_poly(m)
    ref, ref_hidden = closed_loop_poles(m, open_loop_statespace(m))
    np.testing.assert_array_equal(poles, ref)
    np.testing.assert_array_equal(hidden, ref_hidden)


@pytest.mark.parametrize("roots", [
    [-1.0, -2.0, -3.0, -4.0],
    [-0.002 * 60 + 60j * np.sqrt(1 - 0.002**2), -0.002 * 60 - 60j * np.sqrt(1 - 0.002**2), -0.43, -300.0],
    [0.5, -0.5 + 2j, -0.5 - 2j, -1e3, -2e3 + 1e3j, -2e3 - 1e3j],
], ids=["real", "lightly-damped-pair", "wide-spread-unstable"])
def test_aberth_finds_known_roots(roots):
    roots = np.array(roots, complex)
    chi = np.poly(roots).real[::-1].copy()[None, :]
    out = np.empty((1, roots.size), complex)
    ok = np.zeros(1, bool)
    z0 = roots * (1 + 0.05) + 0.01  # a rough start, as from a neighbouring instant
    polyroots.aberth_continuation(chi, z0.astype(complex), 60, out, ok)
    assert ok[0]
    _same_set(out[0], roots, 1e-11)


def test_a_root_found_twice_is_refused():
    """Starting values with two copies of one root: whatever the iteration makes of them, an
    accepted result is the true root set (the trace check refuses a double and a miss)."""
    roots = np.array([-1.0, -2.0, -3.0 + 4j, -3.0 - 4j], complex)
    chi = np.poly(roots).real[::-1].copy()[None, :]
    out = np.empty((1, 4), complex)
    ok = np.zeros(1, bool)
    polyroots.aberth_continuation(chi, np.array([-1.0, -1.0, -3.0 + 4j, -3.0 - 4j], complex), 60, out, ok)
    if ok[0]:
        _same_set(out[0], roots, 1e-11)
    assert not polyroots._sums_to_trace(chi[0], np.array([-1.0, -1.0, -3.0 + 4j, -3.0 - 4j], complex))
    assert polyroots._sums_to_trace(chi[0], roots)


def _mp_eigvals(A, dps=40):
    """Eigenvalues of A in 40-digit arithmetic (mpmath), the reference both double-precision
    paths are measured against."""
    import mpmath

    with mpmath.workdps(dps):
        E = mpmath.eig(mpmath.matrix(A.tolist()), left=False, right=False)
    return np.array([complex(x) for x in E])


def _max_rel_err(a, ref):
    b, err = list(ref), 0.0
    for x in a:
        d = np.abs(np.array(b) - x)
        j = int(np.argmin(d))
        err = max(err, d[j] / max(abs(x), 1.0))
        b.pop(j)
    return err


@pytest.mark.parametrize("name, instants", [
    ("three-modes-pade6", (0, 20, 39)),
    # a long delay as a Padé of order 7 in controllable canonical form: badly scaled matrices,
    # where LAPACK's eigenvalues of the state space lose digits and the roots of χ do not
    ("long-delay-pade7", (0, 16, 29)),
])
def test_roots_against_40_digit_eigenvalues(name, instants):
    cases = {**CASES, "long-delay-pade7": dict(
        Ma=1.5, Mb=-3.0, KP=2.0 * (0.5 + S[:30]), KI=0.6, KD=0.9 * (0.5 + S[:30]), plant="detailed", Mq=0.19,
        Za=1.9, Zb=0.06, U=445.0 * (1 + S[:30]), actuator=(27.3, 0.75, 0.0434), gyro=(190.8, 0.53), pade_order=7)}
    m = make_model(**cases[name])
    poles, _ = closed_loop_poles_poly(m)
    A = scaled_closed_loop(open_loop_statespace(m))
    for i in instants:
        ref = _mp_eigvals(A[i])
        assert _max_rel_err(poles[i], ref) <= 1e-11, (name, i)
