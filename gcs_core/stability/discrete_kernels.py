"""numba kernels of the sampled-data analysis: the sampled plant Z{ZOH·G·e^(−sτ)} and the whole
sampled loop L at points z = e^{jωT}, and the Illinois refinement of the loop's crossings
(``docs/stability.md`` § sampled-data analysis).

With Φ = Q·H·Qᵀ (H upper Hessenberg, :func:`gcs_core.stability.discrete_loop.hessenberg`) the
plant response at z is::

    G(z) = z^{−d}·[c·(zI − H)⁻¹·(g_new + z⁻¹·g_old) + D·z^{−[f > 0]}],
    c = C·Q,  g_new = Qᵀ·Γ_new,  g_old = Qᵀ·Γ_old

(``gcs_core.digital.plant.ZOHDelayParts.response`` without the n_x³ solve): one Hessenberg
solve per point, O(n_x²), Gaussian elimination with partial pivoting between the two rows that
hold each column's non-zeros (the only candidates in a Hessenberg matrix).  Checked against the
augmented state-space response to 1e-9 in ``tests/core/test_stability_discrete.py``.

The loop (:func:`loop_from_plant`, from the plant's values) is L = k_θ·G_θ + k_ω·G_ω with the
controller in closed form: k_θ = (KP + KI·T·(c·z + 1 − c)/(z − 1))·S(z), k_ω = KD·S(z), S the
product of the discrete sections (b₀ + b₁z⁻¹ + b₂z⁻²)/(1 + a₁z⁻¹ + a₂z⁻²), the formulas of
``DiscreteLoop.controller_response`` (numpy), point by point.
``tests/core/test_stability_discrete_kernels.py`` checks the two against each other to 1e-11.
:func:`refine_crossings` is the Illinois iteration of ``margins._illinois`` bracket by bracket on
that L (the numpy path of ``discrete._crossings`` is its twin).  :func:`store_lookup` and
:func:`sorted_positions` are the searches of ``plant_store`` and of the grid's bisection.

The loop kernels take the loop's data as one tuple ``args`` (:meth:`DiscreteLoop.kernel_args`):
``(H, g_new, g_old, c, D, beta, alpha, KP, KI, KD, feedthrough, sample_s, d, fpos)``.
"""

from __future__ import annotations

import cmath
import math

import numpy as np
from numba import njit

from .loop_kernels import JIT_OPTIONS, illinois_point, illinois_update

__all__ = ["plant_points", "loop_from_plant", "refine_crossings", "store_lookup", "sorted_positions"]


@njit(inline="always", **JIT_OPTIONS)
def _plant_solve(H, g_new, g_old, i, z, zi, M, r):
    """r ← (zI − H_i)⁻¹·(g_new_i + z⁻¹·g_old_i), in place (M, r (nx,) complex work arrays)."""
    nx = H.shape[1]
    for p in range(nx):
        r[p] = g_new[i, p] + zi * g_old[i, p]
        for q in range(nx):
            M[p, q] = -H[i, p, q]
        M[p, p] += z
    # elimination: column k has non-zeros in rows k and k + 1 only
    for k in range(nx - 1):
        a, b = M[k + 1, k], M[k, k]
        if abs(a.real) + abs(a.imag) > abs(b.real) + abs(b.imag):
            for q in range(k, nx):
                tmp = M[k, q]
                M[k, q] = M[k + 1, q]
                M[k + 1, q] = tmp
            tmp = r[k]
            r[k] = r[k + 1]
            r[k + 1] = tmp
        if M[k + 1, k] != 0.0:
            lk = M[k + 1, k] / M[k, k]
            for q in range(k + 1, nx):
                M[k + 1, q] -= lk * M[k, q]
            r[k + 1] -= lk * r[k]
    for k in range(nx - 1, -1, -1):
        acc = r[k]
        for q in range(k + 1, nx):
            acc -= M[k, q] * r[q]
        r[k] = acc / M[k, k]


@njit(inline="always", **JIT_OPTIONS)
def _plant_output(c, D, i, o, r, zf, zd):
    """Output ``o`` of the sampled plant from the solved r: z^{−d}·(c_o·r + D_o·z^{−[f > 0]})."""
    acc = D[i, o] * zf
    for q in range(r.size):
        acc += c[i, o, q] * r[q]
    return acc * zd


@njit(**JIT_OPTIONS)
def plant_points(H, g_new, g_old, c, D, idx, omega, sample_s, d, fpos, out):
    """``out[m, :]`` = G(e^{jω_m T}) of instant ``idx[m]`` (all outputs).

    H (n, nx, nx) upper Hessenberg; g_new, g_old (n, nx); c (n, ny, nx); D (n, ny); ``idx``
    (m,) int64, ``omega`` (m,) [rad/s]; ``d`` whole samples of delay, ``fpos`` True when the
    fractional part f > 0; ``out`` (m, ny) complex128.
    """
    nx = H.shape[1]
    M = np.empty((nx, nx), dtype=np.complex128)
    r = np.empty(nx, dtype=np.complex128)
    for m in range(idx.size):
        i = idx[m]
        z = cmath.exp(1j * omega[m] * sample_s)
        zi = 1.0 / z
        _plant_solve(H, g_new, g_old, i, z, zi, M, r)
        zd = cmath.exp(-1j * (omega[m] * sample_s * d))
        zf = zi if fpos else 1.0 + 0.0j
        for o in range(c.shape[1]):
            out[m, o] = _plant_output(c, D, i, o, r, zf, zd)


@njit(inline="always", **JIT_OPTIONS)
def _controller_at(beta, alpha, KP, KI, KD, feed, T, i, z, zi):
    """(k_θ, k_ω) of instant i at z (module docstring), from ``args[5:12]`` unpacked once by the
    caller (taking the tuple here costs the reference counting of its arrays at every point)."""
    s = 1.0 + 0.0j
    for k in range(beta.shape[1]):
        s *= ((beta[i, k, 0] + zi * (beta[i, k, 1] + zi * beta[i, k, 2]))
              / (1.0 + zi * (alpha[i, k, 0] + zi * alpha[i, k, 1])))
    kt = KP[i] + 0.0j
    if KI[i] != 0.0:
        kt += KI[i] * T * (feed * z + 1.0 - feed) / (z - 1.0)
    return kt * s, KD[i] * s


@njit(inline="always", **JIT_OPTIONS)
def _loop_at(args, i, w, M, r):
    """L(e^{jωT}) of instant i (module docstring)."""
    H, g_new, g_old, c, D = args[0], args[1], args[2], args[3], args[4]
    T, d, fpos = args[11], args[12], args[13]
    z = cmath.exp(1j * w * T)
    zi = 1.0 / z
    _plant_solve(H, g_new, g_old, i, z, zi, M, r)
    zd = cmath.exp(-1j * (w * T * d))
    zf = zi if fpos else 1.0 + 0.0j
    kt, kr = _controller_at(args[5], args[6], args[7], args[8], args[9], args[10], T, i, z, zi)
    return kt * _plant_output(c, D, i, 0, r, zf, zd) + kr * _plant_output(c, D, i, 1, r, zf, zd)


@njit(**JIT_OPTIONS)
def loop_from_plant(args, idx, omega, G, out):
    """``out[m]`` = L(e^{jω_m T}) of instant ``idx[m]`` from the plant's (θ_m, ω_m)/u there,
    ``G[m, :]`` (:func:`plant_points`): k_θ·G_θ + k_ω·G_ω."""
    beta, alpha, KP, KI, KD, feed, T = args[5], args[6], args[7], args[8], args[9], args[10], args[11]
    for m in range(idx.size):
        z = cmath.exp(1j * omega[m] * T)
        kt, kr = _controller_at(beta, alpha, KP, KI, KD, feed, T, idx[m], z, 1.0 / z)
        out[m] = kt * G[m, 0] + kr * G[m, 1]


@njit(inline="always", **JIT_OPTIONS)
def _crossing_f(L, is_phase, ph_l, L_l, target):
    """The function whose root is the crossing: the phase continued from the bracket's left end
    minus the target [deg], or ln|L|."""
    if is_phase:
        q = L / L_l
        return ph_l + math.atan2(q.imag, q.real) * (180.0 / math.pi) - target
    a = abs(L)
    return math.log(a) if a > 0 else -np.inf


@njit(**JIT_OPTIONS)
def refine_crossings(args, idx, a, b, fa, fb, is_phase, ph_l, L_l, target, iters, xtol, ftol, w_out, L_out):
    """The Illinois iteration of ``margins._illinois`` on x = ln ω, bracket by bracket: bracket r
    of instant ``idx[r]`` is [a[r], b[r]] with f(a) = fa[r], f(b) = fb[r] (``_crossing_f`` with the
    left end's phase ``ph_l`` [deg] and loop value ``L_l``); ``w_out[r]`` [rad/s] and ``L_out[r]``
    the root and L there."""
    nx = args[0].shape[1]
    M = np.empty((nx, nx), dtype=np.complex128)
    r_ = np.empty(nx, dtype=np.complex128)
    for r in range(idx.size):
        i = idx[r]
        xa, xb, ya, yb = a[r], b[r], fa[r], fb[r]
        done = (abs(xb - xa) < xtol) or (abs(yb) <= ftol)
        for _ in range(iters):
            if done:
                break
            x = illinois_point(xa, xb, ya, yb)
            yc = _crossing_f(_loop_at(args, i, math.exp(x), M, r_), is_phase[r], ph_l[r], L_l[r], target[r])
            xa, xb, ya, yb = illinois_update(xa, xb, ya, yb, x, yc)
            done = (abs(xb - xa) < xtol) or (abs(yb) <= ftol)
        x = xb if abs(yb) <= abs(ya) else xa
        w_out[r] = math.exp(x)
        L_out[r] = _loop_at(args, i, w_out[r], M, r_)


@njit(inline="always", **JIT_OPTIONS)
def _before(i, w, qi, qw):
    """The point (i, w) comes before (qi, qw) in the order (instant, ω).  Scalars: an inlined
    helper that takes the arrays costs their reference counting at every call (about 10× the
    search itself)."""
    return i < qi or (i == qi and w < qw)


@njit(inline="always", **JIT_OPTIONS)
def _lower_bound(idx, omega, qi, qw, lo, fresh):
    """The first point of (``idx``, ``omega``), sorted by (instant, ω), that does not come before
    (qi, qw): a binary search over all of them when ``fresh``, else galloping on from ``lo``
    (a query after the last one: every point before ``lo`` comes before it too)."""
    n = idx.size
    if fresh:
        lo, hi = 0, n
    else:
        step, hi = 1, lo
        while hi < n and _before(idx[hi], omega[hi], qi, qw):
            lo = hi + 1
            hi = lo + step
            step *= 2
        hi = min(hi, n)
    while lo < hi:
        mid = (lo + hi) // 2
        if _before(idx[mid], omega[mid], qi, qw):
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(**JIT_OPTIONS)
def sorted_positions(idx, omega, q_idx, q_omega, out):
    """``out[m]`` = where the point (``q_idx[m]``, ``q_omega[m]``) goes in the points (``idx``,
    ``omega``) sorted by (instant, ω): the number of points before it in that order (exact
    comparisons).  While the queries come sorted the same way (a grid's points) the search
    gallops on from the last one; a query before the last one starts afresh."""
    lo = 0
    for m in range(q_idx.size):
        fresh = m == 0 or _before(q_idx[m], q_omega[m], q_idx[m - 1], q_omega[m - 1])
        lo = _lower_bound(idx, omega, q_idx[m], q_omega[m], lo, fresh)
        out[m] = lo


@njit(**JIT_OPTIONS)
def store_lookup(s_idx, s_omega, s_G, q_idx, q_omega, G, hit):
    """The points of ``plant_store.PlantPointStore`` (``s_idx``, ``s_omega`` sorted by (instant,
    ω), values ``s_G``): for each query m, ``G[m, :]`` ← the values of the held point with the
    same instant and the same ω (exactly) and ``hit[m]`` ← True, else ``hit[m]`` ← False.  The
    search is :func:`sorted_positions`'."""
    lo = 0
    n = s_idx.size
    for m in range(q_idx.size):
        fresh = m == 0 or _before(q_idx[m], q_omega[m], q_idx[m - 1], q_omega[m - 1])
        lo = _lower_bound(s_idx, s_omega, q_idx[m], q_omega[m], lo, fresh)
        hit[m] = lo < n and s_idx[lo] == q_idx[m] and s_omega[lo] == q_omega[m]
        if hit[m]:
            for o in range(s_G.shape[1]):
                G[m, o] = s_G[lo, o]
