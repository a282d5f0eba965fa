"""Nyquist count of the exact-delay loop, from the crossings already found (``docs/stability.md``
§ verdict).

The Nyquist contour runs up the imaginary axis (indented to the right around the open-loop poles
on it) and closes at infinity, where L → 0 (L is strictly proper and |e^(−sτ)| ≤ 1 in the right
half-plane).  With P the open-loop poles of L in the open right half-plane and W the
counter-clockwise encirclements of −1 by L, the closed loop 1 + L = 0 has

    Z = P − W

roots in the right half-plane: a count for the exact delay, not for a Padé approximant.

**W from the crossings of the ray (−∞, −1).**  There the phase of L is −180° + k·360° and |L| > 1;
the curve goes round −1 counter-clockwise when its phase increases through −180° (Im L goes from
+ to −) and clockwise when it decreases.  L(−jω) = conj L(jω): the half ω < 0 crosses the ray as
often, in the same directions.  So, with F(φ) = floor((φ + 180°)/360°) (it steps by +1 where φ
rises through −180° + k·360°),

    W = 2·Σ_(phase crossings at ω > 0 with |L| > 1) sign(dφ/dω) + W₀,

where W₀ is the piece that joins ω = 0⁻ to ω = 0⁺ (below ω_b, the bottom of the low-frequency
extension below).  There L ≈ c/s^κ, κ the number of poles at (or near) s = 0 minus zeros; on the
indentation s = ρe^(jθ), θ from −90° to +90°, L turns clockwise by κ·180°, from the phase at 0⁻
to the phase at 0⁺, at infinite radius when κ ≥ 1.  With ψ = arg c − κ·90° the phase at 0⁺ (a
multiple of 90°, in the branch of the phase φ_b at ω_b), the mirror segment (−ω_b, 0⁻), the arc
and the segment (0⁺, ω_b) turn the phase from S = 2ψ + κ·180° − φ_b to φ_b, so

    W₀ = F(φ_b) − F(S)     when κ ≥ 1, or κ = 0 and |L(0)| > 1 (then L(0) < −1 is a crossing
                            at ω = 0 itself); 0 otherwise.

**Crossings used.**  Above the grid's second frequency ω₁: the refined phase crossings of
``margins.grid_crossings`` with |L| > 1, weighed by their direction.  Between ω_b and ω₁: the
steps of the unwrapped phase (F of consecutive points) on the grid's first interval and on a
low-frequency extension, 2 points a decade from ω_lo down to ω_b = 10⁻³·min(ω_lo, a lower bound
of the smallest non-zero |pole|, the rigid zero, KI/KP), counted where the mean ln|L| of the two
ends is positive.  This also holds for a type-0 loop, whose crossing at ω = 0 (L(0) < −1)
is W₀.

**Poles on the imaginary axis** at ω₀ > 0 (the simplified plant of a stable airframe, s² − Mα,
has no damping) are passed, with the indentation, by a clockwise half-turn at infinity: the phase
of L₀ falls by 180° across ω₀.  The grid takes every step of arg L₀ in (−180°, 180°]; where it
took the step across such a pole as a rise, the count is corrected by −2 (one crossing of the ray
in the wrong direction on each half).

The count assumes, as the margins do, that the grid brackets every crossing above ω_lo.
"""

from __future__ import annotations

import numpy as np

from ..model import LoopModel, rigid_polynomials
from .fastloop import LoopEvaluator
from .grid import FrequencyGrid, wrap_rad
from .margins import CrossingTable

__all__ = ["open_loop_rhp", "nyquist_unstable"]

#: ω_b = the slowest low-frequency feature / BOTTOM_RATIO, the bottom of the extension.
BOTTOM_RATIO = 1000.0
#: Points per decade of the low-frequency extension.
EXTENSION_PER_DECADE = 2


def _quadratic_roots(c, b) -> np.ndarray:
    """The two roots (…, 2) of s² + b·s + c (closed form: c = 0 gives an exact root 0, and a pair
    on the imaginary axis, b = 0 and c > 0, has real part exactly 0)."""
    c, b = np.asarray(c, float), np.asarray(b, float)
    disc = np.sqrt((b * b - 4.0 * c).astype(complex))
    r1 = 0.5 * (-b - np.where(b >= 0, 1.0, -1.0) * disc)  # the larger root, without cancellation
    with np.errstate(divide="ignore", invalid="ignore"):
        r2 = np.where(r1 != 0, c / r1, 0.0)
    return np.stack([r1, r2], axis=-1)


def _roots_rhp(roots: np.ndarray):
    """(P, axis, slow) of given roots (n, m): the count in Re > 0, the positive frequencies of the
    non-zero roots on the imaginary axis (|Re| ≤ 1e-12·|s|, NaN elsewhere), the smallest non-zero
    modulus (inf if none).  Roots at s = 0 belong to the indentation: neither counted nor listed."""
    mag = np.abs(roots)
    tol = 1e-12 * mag
    P = np.sum(roots.real > tol, axis=1)
    axis = np.where((mag > 0) & (np.abs(roots.real) <= tol) & (roots.imag > tol), roots.imag, np.nan)
    slow = np.min(np.where(mag > 0, mag, np.inf), axis=1, initial=np.inf)
    return P, axis, slow


def _quadratic_rhp(c, b):
    """(P, axis, slow) of the factors s² + b·s + c, columns of (n, m) arrays, in real arithmetic
    (:func:`_roots_rhp`): roots in Re > 0: 1 where c < 0, 2 where c > 0 and b < 0, 1 where c = 0
    and b < 0; a pair ±j√c on the axis where b = 0 < c; smallest non-zero modulus √c for a
    complex pair, |c/r₁| (r₁ the larger real root) for real ones, |b| where c = 0."""
    P = np.sum(np.where(c < 0, 1, np.where(b < 0, np.where(c > 0, 2, np.where(c == 0, 1, 0)), 0)), axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        axis = np.where((b == 0) & (c > 0), np.sqrt(c), np.nan)
        disc = b * b - 4.0 * c
        r1 = 0.5 * (np.abs(b) + np.sqrt(np.maximum(disc, 0.0)))  # |larger real root|
        mod = np.where(c == 0, np.where(b != 0, np.abs(b), np.inf),
                       np.where(disc < 0, np.sqrt(np.abs(c)), np.abs(c) / r1))
    return P, axis, np.min(mod, axis=1, initial=np.inf)


def _cubic_rhp(d0, d1, d2):
    """(P, axis, slow) of s³ + d2·s² + d1·s + d0 per row (:func:`_roots_rhp`).  Routh: the roots in
    Re > 0 are the sign changes of (1, d2, d1 − d0/d2, d0); a pair on the imaginary axis makes
    that column degenerate.  slow: the Cauchy bound |s| ≥ |d0|/(|d0| + max(|d1|, |d2|, 1)) (a
    lower bound is all the extension needs).  Rows with d0 = 0 (a root at s = 0: the quadratic
    s² + d2·s + d1 is left) or a zero in the Routh column: from the roots."""
    n = d0.size
    with np.errstate(divide="ignore", invalid="ignore"):
        r2 = d1 - d0 / d2
    col = np.column_stack([np.ones(n), d2, r2, d0])
    P = np.sum(np.signbit(col[:, 1:]) != np.signbit(col[:, :-1]), axis=1)
    axis = np.full((n, 2), np.nan)  # a cubic has at most one pair on the axis, a quadratic two roots
    slow = np.abs(d0) / (np.abs(d0) + np.maximum(np.maximum(np.abs(d1), np.abs(d2)), 1.0))
    origin = d0 == 0
    if np.any(origin):
        P[origin], axis[origin], slow[origin] = _roots_rhp(_quadratic_roots(d1[origin], d2[origin]))
    odd = ~origin & ((d2 == 0) | (r2 == 0) | ~np.isfinite(r2))
    if np.any(odd):
        comp = np.zeros((int(odd.sum()), 3, 3))
        comp[:, 1, 0] = comp[:, 2, 1] = 1.0
        comp[:, :, 2] = -np.column_stack([d0[odd], d1[odd], d2[odd]])
        pr, ax, sl = _roots_rhp(np.linalg.eigvals(comp))
        P[odd], slow[odd] = pr, sl
        axis[odd, 0] = np.nanmax(np.where(np.isnan(ax), -np.inf, ax), axis=1)
        axis[odd & ~np.isfinite(axis[:, 0]), 0] = np.nan
    return P, axis, slow


def open_loop_rhp(model: LoopModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(P (n,) int, axis (n, m) [rad/s], slow (n,) [rad/s]) of the open-loop poles of L₀, factor by
    factor (rigid plant, bending modes, gyro, actuator, every filter section's den; the exact delay has none): P the
    poles in Re > 0, axis the positive frequencies of the poles on the imaginary axis other than
    s = 0 (NaN elsewhere), slow a lower bound of the smallest non-zero pole modulus.  The poles
    at s = 0 (the integrator, the rigid plant with Mα = 0) are the indentation's."""
    n = model.n
    _, den = rigid_polynomials(model)  # ascending, monic
    if den.shape[1] == 3:  # s² + d1·s + d0
        P, axis, slow = _roots_rhp(_quadratic_roots(den[:, 0], den[:, 1]))
        axes = [axis]
    else:
        P, axis, slow = _cubic_rhp(den[:, 0], den[:, 1], den[:, 2])
        axes = [axis]
    quads = [(model.bend_omega[:, j] ** 2, 2.0 * model.bend_zeta[:, j] * model.bend_omega[:, j])
             for j in range(model.n_modes)]
    for spec in (model.rate_gyro, model.actuator):
        if spec is not None:
            quads.append((np.full(n, spec.omega**2), np.full(n, 2.0 * spec.zeta * spec.omega)))
    chain = model.filters if model.has_filters else None
    for k in range(chain.K if chain is not None else 0):
        a2, a1, a0 = chain.den[:, k, 0], chain.den[:, k, 1], chain.den[:, k, 2]
        if chain.order(k) == 2:  # s² + (a1/a2)·s + a0/a2
            quads.append((a0 / a2, a1 / a2))
        else:  # the real pole −a0/a1 (not at s = 0: a section's den is Hurwitz)
            r = -a0 / a1
            P = P + (r > 0.0)
            slow = np.fmin(slow, np.where(r != 0.0, np.abs(r), np.inf))
    if quads:
        c = np.column_stack([q[0] for q in quads])
        b = np.column_stack([q[1] for q in quads])
        pq, aq, sq = _quadratic_rhp(c, b)
        P, slow = P + pq, np.fmin(slow, sq)
        axes.append(aq)
    return np.asarray(P, int), np.concatenate(axes, axis=1), slow


def _bottom(model: LoopModel, slow: np.ndarray, w_lo: np.ndarray) -> np.ndarray:
    """ω_b (n,) [rad/s]: 1/BOTTOM_RATIO of the slowest of ω_lo, the non-zero poles (``slow``), the
    rigid zero and KI/KP."""
    num, _ = rigid_polynomials(model)
    with np.errstate(divide="ignore", invalid="ignore"):
        if num.shape[1] == 2:
            z = np.abs(num[:, 0] / num[:, 1])
            slow = np.fmin(slow, np.where(z > 0, z, np.inf))
        pi = np.abs(np.asarray(model.KI, float) / np.asarray(model.KP, float))
        slow = np.fmin(slow, np.where(pi > 0, pi, np.inf))
    return np.fmin(w_lo, slow) / BOTTOM_RATIO


def _sector(phi_deg):
    """F(φ) = floor((φ + 180°)/360°)."""
    return np.floor((np.asarray(phi_deg, float) + 180.0) / 360.0)


def nyquist_unstable(ev: LoopEvaluator, grid: FrequencyGrid, phase: CrossingTable) -> np.ndarray:
    """Z (n,) int: the closed-loop poles in Re > 0 of the exact-delay loop, Z = P − W (module doc)."""
    model = ev.model
    n = model.n
    rows = np.arange(n)
    P, axis, slow = open_loop_rhp(model)
    om, ph, lm, arg = grid.omega, grid.phase_deg, grid.lnmag, grid.arg_rational
    # -- refined crossings above the grid's first interval ------------------------------------
    w1 = om[phase.instant, 1]
    use = (phase.gain_db > 0.0) & (phase.omega > w1)
    W = 2.0 * np.bincount(phase.instant[use], weights=phase.direction[use].astype(float), minlength=n)
    # -- the grid's first interval, from its two ends -------------------------------------------
    W += 2.0 * (_sector(ph[:, 1]) - _sector(ph[:, 0])) * (lm[:, 0] + lm[:, 1] > 0)
    # -- the low-frequency extension ω_lo·10^(−q/4), q = 1 … Q, down to ω_b ---------------------
    w_lo = om[:, 0]
    w_b = _bottom(model, slow, w_lo)
    q_n = np.maximum(2, np.ceil(EXTENSION_PER_DECADE * np.log10(w_lo / w_b))).astype(int)
    idx = np.repeat(rows, q_n)
    start = np.cumsum(q_n) - q_n
    q = np.arange(idx.size) - np.repeat(start, q_n) + 1
    w_x = w_lo[idx] * 10.0 ** (-q / EXTENSION_PER_DECADE)
    rat = ev.rational(w_x, idx)
    with np.errstate(divide="ignore"):
        lm_x = np.log(np.abs(rat))
    a_x = np.angle(rat)
    first = q == 1
    a_prev = np.where(first, arg[idx, 0], np.roll(a_x, 1))
    w_prev = np.where(first, w_lo[idx], np.roll(w_x, 1))
    lm_prev = np.where(first, lm[idx, 0], np.roll(lm_x, 1))
    step = np.rad2deg(wrap_rad(a_x - a_prev) - ev.tau * (w_x - w_prev))  # phase change going down
    cum = np.cumsum(step)
    ph_x = ph[idx, 0] + cum - np.repeat(cum[start] - step[start], q_n)
    ph_prev = np.where(first, ph[idx, 0], np.roll(ph_x, 1))
    seg = (_sector(ph_prev) - _sector(ph_x)) * (lm_x + lm_prev > 0)  # rising with ω: F(upper) − F(lower)
    W += 2.0 * np.bincount(idx, weights=seg, minlength=n)
    # -- the indentation: L ≈ c/s^κ below ω_b ----------------------------------------------------
    last = start + q_n - 1
    with np.errstate(invalid="ignore"):
        slope = (lm_x[last] - lm_x[last - 1]) / np.log(10.0 ** (1.0 / EXTENSION_PER_DECADE))
    kappa = np.where(np.isfinite(slope), np.rint(np.where(np.isfinite(slope), slope, 0.0)), -1).astype(int)  # L ≡ 0: no arc
    phi_b = ph_x[last]
    psi = 90.0 * np.rint(phi_b / 90.0)
    S = 2.0 * psi + 180.0 * kappa - phi_b
    joins = (kappa >= 1) | ((kappa == 0) & (lm_x[last] > 0))
    W += np.where(joins, _sector(phi_b) - _sector(S), 0.0)
    # -- poles on the imaginary axis whose grid step of arg L₀ was taken as a rise --------------
    for c in range(axis.shape[1]):
        w0 = axis[:, c]
        has = np.isfinite(w0)
        if not np.any(has):
            continue
        r = rows[has]
        k = np.sum(om[r] < w0[has, None], axis=1) - 1
        inside = (k >= 0) & (k < om.shape[1] - 1)
        r, k = r[inside], k[inside]
        rise = wrap_rad(arg[r, k + 1] - arg[r, k]) > 0
        np.subtract.at(W, r[rise], 2.0)
    return (P - np.rint(W)).astype(int)
