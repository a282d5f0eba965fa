"""Closed-loop characteristic polynomials and their roots, stacked over instants
(``docs/stability.md`` § poles).

The loop of ``docs/stability.md`` is a chain of SISO blocks, so the characteristic polynomial
of the closed loop u = −k·y is, without any cancellation,

    χ(s) = den(s)·Dp(s) + k·num(s)·Np(s),      L₀(s) = num/den,   e^(−sτ) ≈ Np/Dp (Padé),

with L₀ the delay-free part of L, den the product of every block's denominator (s of the
integrator, the rigid plant Dr, each bending mode Dᵢ, the gyro, the actuator, each filter section) and num
the matching numerator (Nr/Dr from ``gcs_core.model.rigid_polynomials``):

    num = (c_PI + c_D)·Nr·ΠDᵢ + Dr·Σᵢ kᵢ(σ'ᵢ·c_PI + σᵢ·c_D)·Π_{l≠i}D_l,   × ω_a² × Π_k section numerator,
    c_PI = (KI + KP·s)·D_g,   c_D = KD·ω_g²·s²   (D_g = 1, ω_g² = 1 without gyro).

χ has the degree of the state-space model (``open_loop_statespace``) and the same roots: the
closed-loop eigenvalues.  Where the integrator is off, KI = 0 and χ = s·q(s); the factor s is
replaced by (s + INTEGRATOR_OFF_POLE), the decoupled placeholder mode of the state-space model.

Roots: :func:`closed_loop_poles_poly` runs the Aberth–Ehrlich iteration of
``polyroots.aberth_continuation`` instant after instant, each instant started from the roots
of the previous one (the roots move little between instants, so 2–4 iterations suffice and
each slot follows one pole along the flight).  Instants where it does not converge fall back to
``np.linalg.eigvals`` of the state-space closed loop.  The tests compare the result with the
eigenvalues of the state-space matrices at every instant.
"""

from __future__ import annotations

import numpy as np

from ..model import LoopModel, open_loop_statespace, pade_coefficients, rigid_polynomials
from ..model.loop import INTEGRATOR_OFF_POLE
from . import polyroots
from .poles import closed_loop_poles, hidden_mask, loop_zeros

__all__ = ["loop_polynomials", "section_polynomials", "closed_loop_polynomial", "closed_loop_poles_poly",
           "loop_zeros_poly", "zeros_roots"]

#: Aberth iterations per instant before the instant falls back to the eigenvalue solver.
MAX_ITER = 60


def _pmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Product of polynomials in ascending coefficients, batched: (n, da) × (n, db) → (n, da + db − 1)
    (either may also be a constant (d,) polynomial); ``polyroots.poly_mul_rows``."""
    a = np.ascontiguousarray(np.atleast_2d(np.asarray(a, float)))
    b = np.ascontiguousarray(np.atleast_2d(np.asarray(b, float)))
    out = np.empty((max(a.shape[0], b.shape[0]), a.shape[1] + b.shape[1] - 1))
    polyroots.poly_mul_rows(a, b, out)
    return out


def _padd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    m = max(a.shape[1], b.shape[1])
    out = np.zeros((max(a.shape[0], b.shape[0]), m))
    out[:, :a.shape[1]] += a
    out[:, :b.shape[1]] += b
    return out


def _quad(w2, dw, n):
    """s² + dw·s + w2, (n, 3) ascending."""
    return np.column_stack([np.broadcast_to(w2, (n,)), np.broadcast_to(dw, (n,)), np.ones(n)])


def loop_polynomials(model: LoopModel) -> tuple[np.ndarray, np.ndarray]:
    """(num, den): ascending real coefficients (n, deg + 1) of the delay-free part L₀(s) of L,
    den monic and of the state-space order without the Padé states."""
    m, n = model, model.n
    KP = np.asarray(m.KP, float)
    KI = np.asarray(m.KI, float)  # 0 where the integrator is off (LoopModel)
    KD = np.asarray(m.KD, float)
    Nr, Dr = rigid_polynomials(m)
    if m.rate_gyro is not None:
        g = m.rate_gyro
        Dg = _quad(g.omega**2, 2.0 * g.zeta * g.omega, n)
        g2 = g.omega**2
    else:
        Dg, g2 = np.ones((n, 1)), 1.0
    pi_poly = _pmul(np.column_stack([KI, KP]), Dg)
    rate_poly = np.zeros((n, 3))
    rate_poly[:, 2] = KD * g2
    modes = [_quad(m.bend_omega[:, j]**2, 2.0 * m.bend_zeta[:, j] * m.bend_omega[:, j], n)
             for j in range(m.n_modes)]
    prod = np.ones((n, 1))
    for D in modes:
        prod = _pmul(prod, D)
    num = _pmul(_pmul(_padd(pi_poly, rate_poly), Nr), prod)
    for j in range(m.n_modes):
        others = np.ones((n, 1))
        for l, D in enumerate(modes):
            if l != j:
                others = _pmul(others, D)
        term = _padd(pi_poly * m.bend_slope_att[:, j:j + 1], rate_poly * m.bend_slope_gyro[:, j:j + 1])
        num = _padd(num, _pmul(_pmul(Dr, term * m.bend_gain[:, j:j + 1]), others))
    den = _pmul(_pmul(Dr, prod), np.array([0.0, 1.0]))
    den = _pmul(den, Dg)
    a = m.actuator
    if a is not None:
        num = num * a.omega**2
        den = _pmul(den, np.array([a.omega**2, 2.0 * a.zeta * a.omega, 1.0]))
    if m.has_filters:
        for b, a in section_polynomials(m.filters):
            num, den = _pmul(num, b), _pmul(den, a)
    return num, den


def section_polynomials(chain) -> list[tuple[np.ndarray, np.ndarray]]:
    """(num, den) of each section of a :class:`~gcs_core.model.filters.FilterChain`: ascending
    coefficients (n, order + 1), both divided by the leading denominator coefficient (den monic)."""
    out = []
    for k in range(chain.K):
        d = chain.order(k)
        b, a = chain.num[:, k, ::-1][:, :d + 1], chain.den[:, k, ::-1][:, :d + 1]
        lead = a[:, -1:]
        out.append((np.ascontiguousarray(b / lead), np.ascontiguousarray(a / lead)))
    return out


def closed_loop_polynomial(model: LoopModel, k=1.0) -> np.ndarray:
    """χ(s) of the loop closed by u = −k·y (Padé delay), monic, ascending (n, nx + 1); ``k``
    scalar or (n,).  Integrator off: the root s = 0 of χ is moved to −INTEGRATOR_OFF_POLE."""
    num, den = loop_polynomials(model)
    if model.delay > 0:
        pn, pd = pade_coefficients(model.delay, model.pade_order)
        num, den = _pmul(num, pn[::-1]), _pmul(den, pd[::-1])
    k = np.reshape(np.asarray(k, float), (-1, 1))
    chi = _padd(den, k * num)
    off = ~np.asarray(model.integrator_on, bool)
    if np.any(off):  # χ = s·q: replace s by (s + c)
        q = chi[off, 1:]
        chi[off] = _pmul(q, np.array([INTEGRATOR_OFF_POLE, 1.0]))
    return chi / chi[:, -1:]


def closed_loop_poles_poly(model: LoopModel, k=1.0, chi: np.ndarray | None = None
                           ) -> tuple[np.ndarray, np.ndarray]:
    """(poles (n, nx) complex [rad/s], hidden (n, nx) bool) of the loop closed by u = −k·y, as the
    roots of :func:`closed_loop_polynomial` (``chi`` when given; see the module doc); the same as
    ``poles.closed_loop_poles`` up to rounding, in pole-tracking order."""
    chi = np.ascontiguousarray(closed_loop_polynomial(model, k) if chi is None else chi)
    n, d = chi.shape[0], chi.shape[1] - 1
    out = np.empty((n, d), complex)
    ok = np.zeros(n, np.bool_)
    if n and d:
        z0 = np.roots(chi[0, ::-1]).astype(complex)
        if z0.size == d and np.all(np.isfinite(z0)):
            polyroots.aberth_continuation(chi, z0, MAX_ITER, out, ok)
    bad = np.nonzero(~ok)[0]
    if bad.size:  # the eigenvalue solver where the iteration did not converge
        sub = model.select(bad)
        out[bad] = closed_loop_poles(sub, open_loop_statespace(sub), k if np.ndim(k) == 0 else
                                     np.asarray(k)[bad])[0]
    return out, hidden_mask(model, out)


def loop_zeros_poly(model: LoopModel, nx: int, pole_scale) -> tuple[np.ndarray, np.ndarray]:
    """(zeros (n, nx + 1) complex [rad/s], valid (n, nx + 1) bool) of the Padé loop L of ``model``
    (its ``pade_order``), which has ``nx`` states: :func:`zeros_roots`, and ``poles.loop_zeros``
    (the pencil of the state-space model) at the instants where the iteration did not converge.
    ``tests/core/test_stability_poles.py`` compares both at every instant of the samples."""
    lam, valid, ok = zeros_roots(model, nx, pole_scale)
    bad = np.flatnonzero(~ok)
    if bad.size:
        sub = model.select(bad)
        lam[bad], valid[bad] = loop_zeros(sub, open_loop_statespace(sub), np.asarray(pole_scale, float)[bad])
    return lam, valid


def zeros_roots(model: LoopModel, nx: int, pole_scale) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(zeros (n, nx + 1) complex [rad/s], valid (n, nx + 1) bool, ok (n,) bool) of the Padé loop
    L = num·Np/(den·Dp) with ``nx`` states (``open_loop_statespace``): the roots of num·Np, in the
    layout of ``poles.loop_zeros`` (NaN and invalid where there is no finite zero; |z| above
    ``ZERO_LIMIT_FACTOR``·max(``pole_scale``, 1) is taken as infinite, as there).

    Where the integrator is off, KI = 0 and num = s·q with den = s·p (the integrator's s, which the
    state-space model replaces by its decoupled placeholder): the zeros are the roots of q·Np (a row
    whose num(0) is not exactly 0 there is left to the pencil).  The rows of one degree (trailing
    zero coefficients dropped) run the Aberth–Ehrlich continuation of
    :func:`closed_loop_poles_poly` in runs of consecutive instants; ``ok`` is False where it did
    not converge (the caller takes those rows from the pencil)."""
    from .poles import ZERO_LIMIT_FACTOR

    num, _ = loop_polynomials(model)
    if model.delay > 0:
        pn, _ = pade_coefficients(model.delay, model.pade_order)
        num = _pmul(num, pn[::-1])
    n = model.n
    off = ~np.asarray(model.integrator_on, bool)
    lam = np.full((n, nx + 1), np.nan + 0j)
    ok = np.zeros(n, bool)
    lead = np.abs(num).max(axis=1, initial=0.0)
    first = np.where(off, 1, 0)  # the integrator-off rows drop the root s = 0 (num[:, 0] is 0 there)
    nz = np.abs(num) > 0.0
    deg = np.where(nz.any(axis=1), num.shape[1] - 1 - np.argmax(nz[:, ::-1], axis=1), 0) - first
    key = deg * 2 + off
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    for a, b in zip(starts, np.r_[starts[1:], n]):
        d, f = int(deg[a]), int(first[a])
        if d <= 0:
            ok[a:b] = lead[a:b] > 0.0
            continue
        p = np.ascontiguousarray(num[a:b, f:f + d + 1] / num[a:b, f + d:f + d + 1])
        z0 = np.roots(p[0, ::-1]).astype(complex)
        out, good = np.empty((b - a, d), complex), np.zeros(b - a, np.bool_)
        if z0.size == d and np.all(np.isfinite(z0)):
            polyroots.aberth_continuation(p, z0, MAX_ITER, out, good)
        good &= ~off[a:b] | (num[a:b, 0] == 0.0)
        lam[a:b, :d] = np.where(good[:, None], out, np.nan)
        ok[a:b] = good
    scale = np.maximum(np.asarray(pole_scale, float), 1.0)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(lam) & (np.abs(lam) <= ZERO_LIMIT_FACTOR * scale[:, None])
    return np.where(valid, lam, np.nan + 0j), valid, ok

