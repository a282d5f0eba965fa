"""numba kernels of the stability hot path (``docs/stability.md`` § fast evaluator).

The same formulas as the numpy path of :class:`~gcs_core.stability.fastloop.LoopEvaluator`
(``LoopEvaluator._R``), the Illinois refinement of ``margins._illinois`` and the parabolic peak
search of ``margins.flex_peaks``, written point by point (float64 / complex128), compiled with
``numba.njit(cache=True, nogil=True)`` so that they run while another thread finds the
closed-loop poles; the fused adaptive grid (``grid_rows``), the crossing brackets, and the
batched polynomial products and Aberth root finder of ``charpoly.py``.  The tests check them
against the numpy path to 1e-12 (relative), the roots against LAPACK and 40-digit eigenvalues.

Two cores: :func:`split` runs a kernel on the first half of its instants / brackets in the
calling thread and on the second half in a worker thread of :func:`pool` (the kernels release
the GIL; every item is independent, so the results are bit-identical to one call).  Plain
threads rather than numba's ``parallel=True``: no threading layer (TBB/OpenMP/workqueue) is
needed, concurrent analyses from several threads are safe, and nothing more is compiled.

Layout of the evaluator configuration:

* ``ci`` (tuple of int): [detailed, has_gyro, has_actuator, has_notch, n_modes, i_nr0, i_nr1, i_a0,
  i_a1, i_a2, i_KP, i_KI, i_KD, i_bend0, i_nw2, i_nz, i_np]; bending mode j uses the columns
  i_bend0 + 5j + (bw2, bd, bk, ba, bg);
* ``cf`` (tuple of float): [g2, gd, a2, ad] (gyro ω², 2ζω; actuator ω², 2ζω).
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

#: split the kernels over two threads (False: one call in the calling thread; tests compare)
SPLIT = True
#: fewer items than this run in one call (the thread hand-off costs ~20-50 us)
SPLIT_MIN = 64
_POOL = []


def n_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def pool() -> ThreadPoolExecutor:
    """The two worker threads of the stability analysis (created on first use): the split
    kernels' second halves and the closed-loop poles."""
    if not _POOL:
        _POOL.append(ThreadPoolExecutor(max_workers=2, thread_name_prefix="gcs-stability"))
    return _POOL[0]


def split(n: int, call) -> list:
    """[call(0, h), call(h, n)] with the second call on a worker thread (h = n // 2), or
    [call(0, n)] when n < SPLIT_MIN, SPLIT is off or there is one CPU."""
    if not SPLIT or n < SPLIT_MIN or n_cpus() < 2:
        return [call(0, n)]
    h = n // 2
    job = pool().submit(call, h, n)
    try:
        first = call(0, h)
    finally:
        second = job.result()
    return [first, second]


@njit(inline="always", **_JIT)
def _bend(t, c, w, w2):
    """Dᵢ(jω) = ωᵢ² − ω² + j·2ζᵢωᵢ·ω of the mode whose columns start at ``c``."""
    return complex(t[c] - w2, t[c + 1] * w)


@njit(**_JIT)
def _r_point(t, ci, cf, w):
    """R(jω) of the row ``t`` of the coefficient table (see LoopEvaluator._R); ``ci``, ``cf``
    tuples (no per-call reference counting)."""
    w2 = w * w
    detailed = ci[0] != 0
    if detailed:
        nr = complex(t[ci[5]], t[ci[6]] * w)
        dr = complex(t[ci[7]] - t[ci[9]] * w2, (t[ci[8]] - w2) * w)
    else:
        nr = complex(t[ci[5]], 0.0)
        dr = complex(t[ci[7]] - w2, t[ci[8]] * w)
    KP, KI, KD = t[ci[10]], t[ci[11]], t[ci[12]]
    has_gyro = ci[1] != 0
    if has_gyro:
        g2, gd = cf[0], cf[1]
        dg = complex(g2 - w2, gd * w)
        P = dg * complex(KI, KP * w)
        Rr = (-KD * g2) * w2
    else:
        dg = complex(1.0, 0.0)
        P = complex(KI, KP * w)
        Rr = -KD * w2
    num_common = P + Rr
    N = ci[4]
    if N:
        b0 = ci[13]
        prodD = _bend(t, b0, w, w2)
        for j in range(1, N):
            prodD = prodD * _bend(t, b0 + 5 * j, w, w2)
        # Π_{l≠j} D_l = pre_j · suf_j, pre_j = D_0⋯D_{j−1}, suf_j = D_{N−1}⋯D_{j+1} (same order as numpy)
        suf = complex(0.0, 0.0)
        modal = complex(0.0, 0.0)
        for j in range(N - 1, -1, -1):
            c = b0 + 5 * j
            term = P * t[c + 3] + Rr * t[c + 4]
            term = term * t[c + 2]
            if j > 0:
                pre = _bend(t, b0, w, w2)
                for l in range(1, j):
                    pre = pre * _bend(t, b0 + 5 * l, w, w2)
                term = term * (pre * suf if j < N - 1 else pre)
            elif j < N - 1:
                term = term * suf
            modal = term if j == N - 1 else modal + term
            Dj = _bend(t, c, w, w2)
            suf = Dj if j == N - 1 else suf * Dj
        num = num_common * nr * prodD + dr * modal
        den = dr * prodD
    else:
        num = num_common * nr
        den = dr
    den = den * complex(0.0, w)
    if has_gyro:
        den = den * dg
    if ci[2] != 0:
        a2, ad = cf[2], cf[3]
        num = num * a2
        den = den * complex(a2 - w2, ad * w)
    if ci[3] != 0:
        re = t[ci[14]] - w2
        num = num * complex(re, t[ci[15]] * w)
        den = den * complex(re, t[ci[16]] * w)
    return num / den


@njit(inline="always", **_JIT)
def _log_abs(r):
    """ln|r| as ½·ln(re² + im²) (no hypot), by way of |r| where the square under- or overflows."""
    x2 = r.real * r.real + r.imag * r.imag
    if x2 > 1e-290 and x2 < 1e290:
        return 0.5 * math.log(x2)
    return math.log(abs(r)) if r != 0 else -np.inf


@njit(**_JIT)
def eval_points(table, ci, cf, w, idx, out):
    """out[p] = R(j·w[p]) of instant idx[p] (1-D arrays)."""
    for p in range(w.size):
        out[p] = _r_point(table[idx[p]], ci, cf, w[p])


@njit(**_JIT)
def eval_rows(table, ci, cf, w, out):
    """out[i, k] = R(j·w[i, k]) of instant i (2-D arrays, one row per instant)."""
    for i in range(w.shape[0]):
        t = table[i]
        for k in range(w.shape[1]):
            out[i, k] = _r_point(t, ci, cf, w[i, k])


@njit(inline="always", **_JIT)
def _crossing_w(x, lin, w_l):
    """ω of the iteration variable: x = ω/ω_l (``lin``) or x = ln ω."""
    return x * w_l if lin else math.exp(x)


@njit(inline="always", **_JIT)
def _crossing_f(t, ci, cf, x, lin, is_phase, phi_l, rot, tau_deg, w_l, target):
    w = _crossing_w(x, lin, w_l)
    r = _r_point(t, ci, cf, w)
    if is_phase:
        z = r * rot
        return phi_l + math.atan2(z.imag, z.real) * (180.0 / math.pi) - tau_deg * (w - w_l) - target
    ar = abs(r)
    return math.log(ar) if ar > 0 else -np.inf


@njit(**_JIT)
def refine_crossings(table, ci, cf, idx, a, b, fa, fb, lin, is_phase, phi_l, a_l, tau_deg, w_l, target,
                     iters, xtol, ftol, w_out, gain_db, phase_deg):
    """The Illinois iteration of ``margins._illinois`` bracket by bracket (x = ω/ω_l where
    ``lin``, else x = ln ω), then ω, 20·log10|R| and the continued phase at the root
    (``margins._refine_all``)."""
    for r in range(idx.size):
        t = table[idx[r]]
        rot = complex(math.cos(-a_l[r]), math.sin(-a_l[r]))
        xa, xb, ya, yb = a[r], b[r], fa[r], fb[r]
        ph = is_phase[r]
        li = lin[r]
        done = (abs(xb - xa) < xtol) or (abs(yb) <= ftol)
        for _ in range(iters):
            if done:
                break
            denom = yb - ya
            if abs(denom) > 0:
                c = (xa * yb - xb * ya) / denom
            else:
                c = 0.5 * (xa + xb)
            lo, hi = min(xa, xb), max(xa, xb)
            if (c < lo) or (c > hi) or not np.isfinite(c):
                c = 0.5 * (xa + xb)
            yc = _crossing_f(t, ci, cf, c, li, ph, phi_l[r], rot, tau_deg, w_l[r], target[r])
            if yc * yb < 0:
                xa, ya = xb, yb
            else:
                ya = 0.5 * ya
            xb, yb = c, yc
            done = (abs(xb - xa) < xtol) or (abs(yb) <= ftol)
        x = xb if abs(yb) <= abs(ya) else xa
        w = _crossing_w(x, li, w_l[r])
        rx = _r_point(t, ci, cf, w)
        w_out[r] = w
        ar = abs(rx)
        gain_db[r] = 20.0 * math.log10(ar) if ar > 0 else -np.inf
        z = rx * rot
        phase_deg[r] = phi_l[r] + math.atan2(z.imag, z.real) * (180.0 / math.pi) - tau_deg * (w - w_l[r])


@njit(**_JIT)
def parabolic_peaks(table, ci, cf, inst, x0, x1, x2, g0, g1, g2, iters):
    """The safeguarded successive parabolic interpolation of ``margins.flex_peaks`` on
    g = 1/|R|², all rows in lock step (the batch stops when no vertex moves), in place."""
    n = x1.size
    gr = (3.0 - math.sqrt(5.0)) / 2.0
    v = np.empty(n)
    for _ in range(iters):
        conv = True
        for r in range(n):
            d1, d2 = x1[r] - x0[r], x1[r] - x2[r]
            p = d1 * d1 * (g1[r] - g2[r]) - d2 * d2 * (g1[r] - g0[r])
            q = d1 * (g1[r] - g2[r]) - d2 * (g1[r] - g0[r])
            vr = x1[r] - 0.5 * p / q
            tol = 1e-13 * x1[r]
            if x2[r] - x1[r] > x1[r] - x0[r]:
                golden = x1[r] + gr * (x2[r] - x1[r])
            else:
                golden = x1[r] - gr * (x1[r] - x0[r])
            if (not np.isfinite(vr)) or (vr <= x0[r] + tol) or (vr >= x2[r] - tol):
                vr = golden
            if abs(vr - x1[r]) < tol:
                vr = x1[r] + (tol if x2[r] - x1[r] > x1[r] - x0[r] else -tol)
            v[r] = vr
            if not (abs(vr - x1[r]) <= 1e-10 * x1[r]):
                conv = False
        if conv:
            break
        for r in range(n):
            vr = v[r]
            rv = _r_point(table[inst[r]], ci, cf, vr)
            av = abs(rv)
            gv = 1.0 / (av * av)
            right, better = vr > x1[r], gv < g1[r]
            if right and better:
                x0[r], g0[r] = x1[r], g1[r]
            elif (not right) and (not better):
                x0[r], g0[r] = vr, gv
            if (not right) and better:
                x2[r], g2[r] = x1[r], g1[r]
            elif right and (not better):
                x2[r], g2[r] = vr, gv
            if better:
                x1[r], g1[r] = vr, gv


@njit(inline="always", **_JIT)
def _step_flag(wl, wr, al, ar, ll, lr, tau, max_dphase_rad, max_ddb, ln_floor):
    """grid._step_flags for one interval."""
    x = ar - al
    x = x - 2.0 * np.pi * np.rint(x / (2.0 * np.pi))
    dphi = abs(x - tau * (wr - wl))
    ddb = abs(lr - ll) * (20.0 / np.log(10.0))
    return (((dphi > max_dphase_rad) or (ddb > max_ddb)) and (max(ll, lr) > ln_floor)
            and (wr > wl * (1 + 1e-9)))


_EPS = 2.220446049250313e-16
#: a sweep whose every correction is below this (relative) ends the Aberth iteration: the
#: convergence is cubic, so the error after such a step is at the rounding level
_ABERTH_STEP = 1e-8


@njit(**_JIT)
def _aberth(a, absa, z, maxit):
    """Aberth–Ehrlich iteration (Gauss–Seidel updates) for the roots of the real polynomial
    with ascending coefficients ``a`` (monic), from the approximations ``z`` (in place).
    The iteration ends after a sweep in which every root's correction was below
    ``_ABERTH_STEP``·|z_r| or |p(z_r)| was at the rounding level of Horner's rule,
    4·d·ε·Σ|a_k||z_r|^k (z_r is then an exact root of a polynomial whose coefficients differ by
    that relative amount).  Returns the sweeps used, or −1 without convergence."""
    d = a.size - 1
    for it in range(maxit):
        moved = False
        for r in range(d):
            x = z[r]
            ax = abs(x)
            p = complex(a[d], 0.0)
            dp = complex(0.0, 0.0)
            bound = absa[d]
            for k in range(d - 1, -1, -1):
                dp = dp * x + p
                p = p * x + a[k]
                bound = bound * ax + absa[k]
            if p == 0:
                continue
            if dp == 0:
                return -1
            ratio = p / dp
            sr = 0.0
            si = 0.0
            for j in range(d):
                if j != r:  # 1/(x − z_j) = conj(δ)/|δ|²
                    dr = x.real - z[j].real
                    di = x.imag - z[j].imag
                    q = 1.0 / (dr * dr + di * di)
                    sr += dr * q
                    si -= di * q
            w = ratio / (1.0 - ratio * complex(sr, si))
            if not (math.isfinite(w.real) and math.isfinite(w.imag)):
                return -1
            z[r] = x - w
            if abs(w) > _ABERTH_STEP * ax and abs(p) > 4.0 * d * _EPS * bound:
                moved = True
        if not moved:
            return it + 1
    return -1


@njit(**_JIT)
def _conjugate_pairs(z, rel):
    """Make the roots of a real polynomial exactly conjugate-symmetric: |Im| ≤ rel·|z| is real;
    every root with Im > 0 is paired with the nearest root to its conjugate.  False when the
    roots cannot be paired (the caller then falls back to the eigenvalue solver)."""
    d = z.size
    used = np.zeros(d, np.bool_)
    for r in range(d):
        if abs(z[r].imag) <= rel * abs(z[r]):
            z[r] = complex(z[r].real, 0.0)
            used[r] = True
    for r in range(d):
        if used[r] or z[r].imag < 0:
            continue
        best, bd = -1, np.inf
        c = z[r].conjugate()
        for j in range(d):
            if not used[j] and j != r and z[j].imag < 0:
                dj = abs(z[j] - c)
                if dj < bd:
                    best, bd = j, dj
        if best < 0 or bd > 1e-6 * abs(z[r]):
            return False
        m = 0.5 * (z[r] + z[best].conjugate())
        z[r], z[best] = m, m.conjugate()
        used[r] = used[best] = True
    for r in range(d):
        if not used[r]:
            return False
    return True


@njit(**_JIT)
def _sums_to_trace(a, z):
    """Σ z = −a[d−1] (monic): a root found twice and another missed shows here."""
    d = z.size
    s = complex(0.0, 0.0)
    scale = 0.0
    for r in range(d):
        s += z[r]
        scale += abs(z[r])
    return abs(s + a[d - 1]) <= 1e-9 * max(scale, 1.0)


@njit(**_JIT)
def aberth_continuation(chi, z0, maxit, out, ok):
    """Roots of the polynomials chi (n, d + 1) (ascending, monic) row after row, each row started
    from the roots of the previous rows (``z0`` for the first; after two converged rows in a
    row, their linear extrapolation, which halves the first correction's size again): out
    (n, d), ok (n,) False where the iteration did not converge, the roots could not be paired
    or do not sum to the trace (the next row then starts from the last converged roots)."""
    n, m = chi.shape
    d = m - 1
    z = z0.copy()
    zp = z0.copy()
    streak = 0
    absa = np.empty(m)
    trial = np.empty(d, np.complex128)
    for i in range(n):
        a = chi[i]
        for k in range(m):
            absa[k] = abs(a[k])
        for r in range(d):
            trial[r] = 2.0 * z[r] - zp[r] if streak >= 2 else z[r]
        it = _aberth(a, absa, trial, maxit)
        if it < 0 and streak >= 2:  # the extrapolation was a bad start: from the last roots
            for r in range(d):
                trial[r] = z[r]
            it = _aberth(a, absa, trial, maxit)
        good = it >= 0 and _conjugate_pairs(trial, 1e-12) and _sums_to_trace(a, trial)
        ok[i] = good
        for r in range(d):
            out[i, r] = trial[r]
        if good:
            for r in range(d):
                zp[r] = z[r]
                z[r] = trial[r]
            streak += 1
        else:
            streak = 0


@njit(**_JIT)
def grid_rows(table, ci, cf, wb, tau, max_dphase_rad, max_ddb, ln_floor, passes,
              ow, oR, oa, olm, oph, count):
    """The whole adaptive grid of ``grid.adaptive_grid`` row by row, in one pass: R, ln|R| and
    arg R on the base row ``wb[i]``; every flagged interval bisected depth first (at most
    ``passes`` levels: the geometric midpoint of a flagged interval is evaluated and its halves
    checked again) and its new points sorted and written in place after its left end, so the output row is sorted without a merge; then the unwrapped
    phase of L [deg] (``grid.unwrap_phase_deg``).  Writes ``count[i]`` points to row i of the
    outputs (n, cap), or count[i] = −1 when cap is too small."""
    n, m = wb.shape
    cap = ow.shape[1]
    bR = np.empty(m, np.complex128)
    ba = np.empty(m)
    bl = np.empty(m)
    nmax = (1 << passes) - 1 if passes > 0 else 0
    nw = np.empty(nmax)
    nR = np.empty(nmax, np.complex128)
    na = np.empty(nmax)
    nl = np.empty(nmax)
    sw = np.empty((passes + 1, 7))
    two_pi = 2.0 * np.pi
    for i in range(n):
        t = table[i]
        for k in range(m):
            r = _r_point(t, ci, cf, wb[i, k])
            bR[k] = r
            bl[k] = _log_abs(r)
            ba[k] = math.atan2(r.imag, r.real)
        o = 0
        over = False
        for k in range(m):
            if o >= cap:
                over = True
                break
            ow[i, o], oR[i, o], oa[i, o], olm[i, o] = wb[i, k], bR[k], ba[k], bl[k]
            o += 1
            if k == m - 1 or passes <= 0:
                continue
            if not _step_flag(wb[i, k], wb[i, k + 1], ba[k], ba[k + 1], bl[k], bl[k + 1], tau,
                              max_dphase_rad, max_ddb, ln_floor):
                continue
            cnt = 0
            sw[0, 0], sw[0, 1], sw[0, 2], sw[0, 3] = wb[i, k], wb[i, k + 1], ba[k], ba[k + 1]
            sw[0, 4], sw[0, 5], sw[0, 6] = bl[k], bl[k + 1], 0.0
            top = 1
            while top:
                top -= 1
                wl, wr, al, ar, ll, lr, lev = (sw[top, 0], sw[top, 1], sw[top, 2], sw[top, 3],
                                               sw[top, 4], sw[top, 5], sw[top, 6])
                if lev >= passes:
                    continue
                wm = math.sqrt(wl * wr)
                rm = _r_point(t, ci, cf, wm)
                lmm = _log_abs(rm)
                am = math.atan2(rm.imag, rm.real)
                nw[cnt], nR[cnt], na[cnt], nl[cnt] = wm, rm, am, lmm
                cnt += 1
                if _step_flag(wm, wr, am, ar, lmm, lr, tau, max_dphase_rad, max_ddb, ln_floor):
                    sw[top, 0], sw[top, 1], sw[top, 2], sw[top, 3] = wm, wr, am, ar
                    sw[top, 4], sw[top, 5], sw[top, 6] = lmm, lr, lev + 1
                    top += 1
                if _step_flag(wl, wm, al, am, ll, lmm, tau, max_dphase_rad, max_ddb, ln_floor):
                    sw[top, 0], sw[top, 1], sw[top, 2], sw[top, 3] = wl, wm, al, am
                    sw[top, 4], sw[top, 5], sw[top, 6] = ll, lmm, lev + 1
                    top += 1
            for p in range(1, cnt):  # insertion sort by ω (the points are distinct)
                x, xr, xa, xl = nw[p], nR[p], na[p], nl[p]
                q = p - 1
                while q >= 0 and nw[q] > x:
                    nw[q + 1], nR[q + 1], na[q + 1], nl[q + 1] = nw[q], nR[q], na[q], nl[q]
                    q -= 1
                nw[q + 1], nR[q + 1], na[q + 1], nl[q + 1] = x, xr, xa, xl
            if o + cnt > cap:
                over = True
                break
            for p in range(cnt):
                ow[i, o], oR[i, o], oa[i, o], olm[i, o] = nw[p], nR[p], na[p], nl[p]
                o += 1
        if over:
            count[i] = -1
            continue
        count[i] = o
        x = oa[i, 0] - tau * ow[i, 0]
        x = x - two_pi * np.rint(x / two_pi)
        p0 = x * (180.0 / np.pi)
        if p0 > 0.5:
            p0 -= 360.0
        oph[i, 0] = p0
        acc = 0.0
        for k in range(1, o):
            d = oa[i, k] - oa[i, k - 1]
            d = d - two_pi * np.rint(d / two_pi)
            acc += d - tau * (ow[i, k] - ow[i, k - 1])
            oph[i, k] = p0 + acc * (180.0 / np.pi)


@njit(**_JIT)
def pad_rows(count, width, ow, oR, oa, olm, oph):
    """Pad row i from count[i] to ``width`` with copies of its last point."""
    for i in range(count.size):
        c = count[i]
        for k in range(c, width):
            ow[i, k], oR[i, k], oa[i, k] = ow[i, c - 1], oR[i, c - 1], oa[i, c - 1]
            olm[i, k], oph[i, k] = olm[i, c - 1], oph[i, c - 1]


@njit(**_JIT)
def crossing_brackets(phase, lnmag, fill, ip, kp, target, ig, kg):
    """The brackets of ``margins.grid_crossings``: the intervals (i, k) where
    floor((φ + 180°)/360°) changes (one bracket per −180° + 360°·j passed, target j) and where
    ln|L| changes sign.  Returns (number of phase brackets, number of gain brackets); with
    ``fill`` it also writes them (row-major order)."""
    n, m = phase.shape
    cp = 0
    cg = 0
    for i in range(n):
        ml = math.floor((phase[i, 0] + 180.0) / 360.0)
        pl = lnmag[i, 0] > 0
        for k in range(m - 1):
            mr = math.floor((phase[i, k + 1] + 180.0) / 360.0)
            pr = lnmag[i, k + 1] > 0
            if mr != ml and math.isfinite(mr) and math.isfinite(ml):
                lo = min(ml, mr)
                for j in range(int(abs(mr - ml))):
                    if fill:
                        ip[cp], kp[cp], target[cp] = i, k, 360.0 * (lo + 1 + j) - 180.0
                    cp += 1
            if pr != pl:
                if fill:
                    ig[cg], kg[cg] = i, k
                cg += 1
            ml, pl = mr, pr
    return cp, cg


@njit(**_JIT)
def poly_mul_rows(a, b, out):
    """out[i] = a[i]·b[i] (polynomials in ascending coefficients, rows broadcast when a or b has
    one row): out (n, da + db − 1), zeroed here."""
    n = out.shape[0]
    da, db = a.shape[1], b.shape[1]
    for i in range(n):
        ai = a[0] if a.shape[0] == 1 else a[i]
        bi = b[0] if b.shape[0] == 1 else b[i]
        for k in range(out.shape[1]):
            out[i, k] = 0.0
        for p in range(da):
            for q in range(db):
                out[i, p + q] += ai[p] * bi[q]


@njit(**_JIT)
def band_argmax(omega, lnmag, centre, band, k_out):
    """k_out[i, j] = the grid index of the largest ln|L| of row i inside
    centre[i, j]·[1 − band, 1 + band] (the first index of the row when the band holds no point,
    like numpy's argmax of an all −inf row)."""
    n, m = omega.shape
    for i in range(n):
        for j in range(centre.shape[1]):
            lo, hi = centre[i, j] * (1.0 - band), centre[i, j] * (1.0 + band)
            best, kb = -np.inf, 0
            for k in range(m):
                w = omega[i, k]
                if w >= lo and w <= hi and lnmag[i, k] > best:
                    best, kb = lnmag[i, k], k
            k_out[i, j] = kb
