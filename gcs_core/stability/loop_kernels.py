"""numba kernels of the stability hot path: the loop L(jω) = L₀(jω)·e^(−jωτ) (L₀ its rational
part, the delay apart), the adaptive grid and the crossings (``docs/stability.md`` § fast
evaluator).

The same formulas as the numpy path of :class:`~gcs_core.stability.fastloop.LoopEvaluator`
(``LoopEvaluator._rational``) and the Illinois refinement of ``margins._illinois``, written point
by point (float64 / complex128) and compiled with ``numba.njit(cache=True, nogil=True)``, so that
:func:`gcs_core.threads.split` runs them on several threads: the fused adaptive grid
(:func:`grid_rows`), the crossing brackets and their refinement.
``tests/core/test_stability_fastloop.py`` checks them against the numpy path to 1e-12
(relative).  The flex-mode figures (:func:`flex_modes`, the rule of ``stability.flex``) have no
numpy twin: ``tests/core/test_stability_flex.py`` checks them against dense evaluations of L.

Every kernel reads the per-instant coefficient table of the evaluator (one row per instant) and
two tuples that say where things are (tuples, not arrays: no per-call reference counting):

* ``ci`` (ints, length :data:`N_CI`): the flags and the table columns named by the ``CI_*``
  constants below.  The rigid plant's columns ``CI_NUM0`` … ``CI_DEN2`` hold the ascending
  coefficients of ``gcs_core.model.rigid_polynomials`` (−1 where the simplified plant has none);
  bending mode j uses the :data:`N_MODE_COLS` columns from ``ci[CI_MODE0] + N_MODE_COLS·j``, in
  the order of the ``MODE_*`` offsets, and filter section k (of ``ci[CI_N_SECTIONS]``) the
  :data:`N_SEC_COLS` columns from ``ci[CI_SEC0] + N_SEC_COLS·k`` (``SEC_*``: its [b2, b1, b0] and
  [a2, a1, a0]);
* ``cf`` (floats, length :data:`N_CF`): the constant components named by the ``CF_*`` constants.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: compile options of every stability kernel (``polyroots`` uses them too)
JIT_OPTIONS = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")
_JIT = JIT_OPTIONS

# ci: flags, then table columns
(CI_DETAILED, CI_HAS_GYRO, CI_HAS_ACTUATOR, CI_N_SECTIONS, CI_N_MODES, CI_NUM0, CI_NUM1, CI_DEN0, CI_DEN1,
 CI_DEN2, CI_KP, CI_KI, CI_KD, CI_MODE0, CI_SEC0, N_CI) = range(16)
# columns of bending mode j, from ci[CI_MODE0] + N_MODE_COLS·j: ω², 2ζω, gain, σ' (attitude), σ (gyro)
MODE_W2, MODE_2ZW, MODE_GAIN, MODE_SLOPE_ATT, MODE_SLOPE_GYRO, N_MODE_COLS = range(6)
# columns of filter section k, from ci[CI_SEC0] + N_SEC_COLS·k: num [b2, b1, b0], den [a2, a1, a0]
SEC_B2, SEC_B1, SEC_B0, SEC_A2, SEC_A1, SEC_A0, N_SEC_COLS = range(7)
# cf: rate gyro ω_g², 2ζ_gω_g; actuator ω_a², 2ζ_aω_a [rad²/s², rad/s]
CF_GYRO_W2, CF_GYRO_2ZW, CF_ACT_W2, CF_ACT_2ZW, N_CF = range(5)

__all__ = ["JIT_OPTIONS", "eval_points", "eval_rows", "grid_rows", "pad_rows", "crossing_brackets",
           "refine_crossings", "flex_modes", "group_extreme_rows"]


@njit(inline="always", **_JIT)
def _bend(t, c, w, w2):
    """Dᵢ(jω) = ωᵢ² − ω² + j·2ζᵢωᵢ·ω of the mode whose columns start at ``c``."""
    return complex(t[c + MODE_W2] - w2, t[c + MODE_2ZW] * w)


@njit(**_JIT)
def _rational_at(t, ci, cf, w):
    """The rational part of L at jω (L with its delay removed; ``LoopEvaluator._rational``) for
    the row ``t`` of the coefficient table."""
    w2 = w * w
    detailed = ci[CI_DETAILED] != 0
    if detailed:  # Nr = num0 + j·num1·ω, Dr = (den0 − den2·ω²) + j(den1 − ω²)·ω
        nr = complex(t[ci[CI_NUM0]], t[ci[CI_NUM1]] * w)
        dr = complex(t[ci[CI_DEN0]] - t[ci[CI_DEN2]] * w2, (t[ci[CI_DEN1]] - w2) * w)
    else:  # Nr = num0, Dr = (den0 − ω²) + j·den1·ω
        nr = complex(t[ci[CI_NUM0]], 0.0)
        dr = complex(t[ci[CI_DEN0]] - w2, t[ci[CI_DEN1]] * w)
    KP, KI, KD = t[ci[CI_KP]], t[ci[CI_KI]], t[ci[CI_KD]]
    has_gyro = ci[CI_HAS_GYRO] != 0
    if has_gyro:  # the PI term (KI + jKP·ω)·D_g and the rate term −KD·ω_g²·ω² (real)
        g2, gd = cf[CF_GYRO_W2], cf[CF_GYRO_2ZW]
        dg = complex(g2 - w2, gd * w)
        pi_term = dg * complex(KI, KP * w)
        rate_term = (-KD * g2) * w2
    else:
        dg = complex(1.0, 0.0)
        pi_term = complex(KI, KP * w)
        rate_term = -KD * w2
    num_common = pi_term + rate_term
    n_modes = ci[CI_N_MODES]
    if n_modes:
        b0 = ci[CI_MODE0]
        prod_d = _bend(t, b0, w, w2)
        for j in range(1, n_modes):
            prod_d = prod_d * _bend(t, b0 + N_MODE_COLS * j, w, w2)
        # Π_{l≠j} D_l = pre_j · suf_j, pre_j = D_0⋯D_{j−1}, suf_j = D_{N−1}⋯D_{j+1} (same order as numpy)
        suf = complex(0.0, 0.0)
        modal = complex(0.0, 0.0)
        last = n_modes - 1
        for j in range(last, -1, -1):
            c = b0 + N_MODE_COLS * j
            term = pi_term * t[c + MODE_SLOPE_ATT] + rate_term * t[c + MODE_SLOPE_GYRO]
            term = term * t[c + MODE_GAIN]
            if j > 0:
                pre = _bend(t, b0, w, w2)
                for l in range(1, j):
                    pre = pre * _bend(t, b0 + N_MODE_COLS * l, w, w2)
                term = term * (pre * suf if j < last else pre)
            elif j < last:
                term = term * suf
            modal = term if j == last else modal + term
            d_j = _bend(t, c, w, w2)
            suf = d_j if j == last else suf * d_j
        num = num_common * nr * prod_d + dr * modal
        den = dr * prod_d
    else:
        num = num_common * nr
        den = dr
    den = den * complex(0.0, w)
    if has_gyro:
        den = den * dg
    if ci[CI_HAS_ACTUATOR] != 0:
        a2, ad = cf[CF_ACT_W2], cf[CF_ACT_2ZW]
        num = num * a2
        den = den * complex(a2 - w2, ad * w)
    for k in range(ci[CI_N_SECTIONS]):  # (b0 − b2·ω²) + j·b1·ω over (a0 − a2·ω²) + j·a1·ω
        c = ci[CI_SEC0] + N_SEC_COLS * k
        num = num * complex(t[c + SEC_B0] - t[c + SEC_B2] * w2, t[c + SEC_B1] * w)
        den = den * complex(t[c + SEC_A0] - t[c + SEC_A2] * w2, t[c + SEC_A1] * w)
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
    """out[p] = the rational part of L at j·w[p] of instant idx[p] (1-D arrays)."""
    for p in range(w.size):
        out[p] = _rational_at(table[idx[p]], ci, cf, w[p])


@njit(**_JIT)
def eval_rows(table, ci, cf, w, out):
    """out[i, k] = the rational part of L at j·w[i, k] of instant i (2-D arrays, one row per instant)."""
    for i in range(w.shape[0]):
        t = table[i]
        for k in range(w.shape[1]):
            out[i, k] = _rational_at(t, ci, cf, w[i, k])


@njit(inline="always", **_JIT)
def _crossing_w(x, lin, w_l):
    """ω of the iteration variable: x = ω/ω_l (``lin``) or x = ln ω."""
    return x * w_l if lin else math.exp(x)


@njit(inline="always", **_JIT)
def _crossing_f(t, ci, cf, x, lin, is_phase, phi_l, rot, tau_deg, w_l, target):
    w = _crossing_w(x, lin, w_l)
    r = _rational_at(t, ci, cf, w)
    if is_phase:
        z = r * rot
        return phi_l + math.atan2(z.imag, z.real) * (180.0 / math.pi) - tau_deg * (w - w_l) - target
    ar = abs(r)
    return math.log(ar) if ar > 0 else -np.inf


@njit(inline="always", **_JIT)
def illinois_point(xa, xb, ya, yb):
    """The next point of the Illinois iteration on the bracket [xa, xb] (f(xa) = ya, f(xb) = yb,
    xb the newest): the secant's root, the midpoint where the secant leaves the bracket."""
    denom = yb - ya
    if abs(denom) > 0:
        c = (xa * yb - xb * ya) / denom
    else:
        c = 0.5 * (xa + xb)
    lo, hi = min(xa, xb), max(xa, xb)
    if (c < lo) or (c > hi) or not np.isfinite(c):
        c = 0.5 * (xa + xb)
    return c


@njit(inline="always", **_JIT)
def illinois_update(xa, xb, ya, yb, c, yc):
    """The bracket after f(c) = yc: c replaces xb; xa becomes the old xb where the sign changed,
    else its value is halved (the Illinois modification)."""
    if yc * yb < 0:
        xa, ya = xb, yb
    else:
        ya = 0.5 * ya
    return xa, c, ya, yc


@njit(**_JIT)
def refine_crossings(table, ci, cf, idx, a, b, fa, fb, lin, is_phase, phi_l, a_l, tau_deg, w_l, target,
                     iters, xtol, ftol, w_out, gain_db, phase_deg):
    """The Illinois iteration of ``margins._illinois`` bracket by bracket (x = ω/ω_l where
    ``lin``, else x = ln ω), then ω, 20·log10|L₀| and the continued phase at the root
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
            c = illinois_point(xa, xb, ya, yb)
            yc = _crossing_f(t, ci, cf, c, li, ph, phi_l[r], rot, tau_deg, w_l[r], target[r])
            xa, xb, ya, yb = illinois_update(xa, xb, ya, yb, c, yc)
            done = (abs(xb - xa) < xtol) or (abs(yb) <= ftol)
        x = xb if abs(yb) <= abs(ya) else xa
        w = _crossing_w(x, li, w_l[r])
        rx = _rational_at(t, ci, cf, w)
        w_out[r] = w
        ar = abs(rx)
        gain_db[r] = 20.0 * math.log10(ar) if ar > 0 else -np.inf
        z = rx * rot
        phase_deg[r] = phi_l[r] + math.atan2(z.imag, z.real) * (180.0 / math.pi) - tau_deg * (w - w_l[r])


@njit(inline="always", **_JIT)
def _step_flag(wl, wr, al, ar, ll, lr, tau, max_dphase_rad, max_ddb, ln_floor):
    """grid._step_flags for one interval."""
    x = ar - al
    x = x - 2.0 * np.pi * np.rint(x / (2.0 * np.pi))
    dphi = abs(x - tau * (wr - wl))
    ddb = abs(lr - ll) * (20.0 / np.log(10.0))
    return (((dphi > max_dphase_rad) or (ddb > max_ddb)) and (max(ll, lr) > ln_floor)
            and (wr > wl * (1 + 1e-9)))


@njit(**_JIT)
def grid_rows(table, ci, cf, wb, tau, max_dphase_rad, max_ddb, ln_floor, passes,
              ow, o_rat, oa, olm, oph, count):
    """The whole adaptive grid of ``grid.adaptive_grid`` row by row, in one pass: L₀, ln|L₀| and
    arg L₀ on the base row ``wb[i]``; every flagged interval bisected depth first (at most
    ``passes`` levels: the geometric midpoint of a flagged interval is evaluated and its halves
    checked again) and its new points sorted and written in place after its left end, so the
    output row is sorted without a merge; then the unwrapped phase of L [deg]
    (``grid.unwrap_phase_deg``).  Writes ``count[i]`` points to row i of the outputs (n, cap),
    or count[i] = −1 when cap is too small."""
    n, m = wb.shape
    cap = ow.shape[1]
    b_rat = np.empty(m, np.complex128)
    ba = np.empty(m)
    bl = np.empty(m)
    nmax = (1 << passes) - 1 if passes > 0 else 0
    nw = np.empty(nmax)
    n_rat = np.empty(nmax, np.complex128)
    na = np.empty(nmax)
    nl = np.empty(nmax)
    sw = np.empty((passes + 1, 7))
    two_pi = 2.0 * np.pi
    for i in range(n):
        t = table[i]
        for k in range(m):
            r = _rational_at(t, ci, cf, wb[i, k])
            b_rat[k] = r
            bl[k] = _log_abs(r)
            ba[k] = math.atan2(r.imag, r.real)
        o = 0
        over = False
        for k in range(m):
            if o >= cap:
                over = True
                break
            ow[i, o], o_rat[i, o], oa[i, o], olm[i, o] = wb[i, k], b_rat[k], ba[k], bl[k]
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
                rm = _rational_at(t, ci, cf, wm)
                lmm = _log_abs(rm)
                am = math.atan2(rm.imag, rm.real)
                nw[cnt], n_rat[cnt], na[cnt], nl[cnt] = wm, rm, am, lmm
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
                x, xr, xa, xl = nw[p], n_rat[p], na[p], nl[p]
                q = p - 1
                while q >= 0 and nw[q] > x:
                    nw[q + 1], n_rat[q + 1], na[q + 1], nl[q + 1] = nw[q], n_rat[q], na[q], nl[q]
                    q -= 1
                nw[q + 1], n_rat[q + 1], na[q + 1], nl[q + 1] = x, xr, xa, xl
            if o + cnt > cap:
                over = True
                break
            for p in range(cnt):
                ow[i, o], o_rat[i, o], oa[i, o], olm[i, o] = nw[p], n_rat[p], na[p], nl[p]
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
def pad_rows(count, width, ow, o_rat, oa, olm, oph):
    """Pad row i from count[i] to ``width`` with copies of its last point."""
    for i in range(count.size):
        c = count[i]
        for k in range(c, width):
            ow[i, k], o_rat[i, k], oa[i, k] = ow[i, c - 1], o_rat[i, c - 1], oa[i, c - 1]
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


_RAD2DEG = 180.0 / math.pi
_TWO_PI = 2.0 * math.pi


@njit(inline="always", **_JIT)
def _phase_from(t, ci, cf, x, w_k, a_k, ph_k, tau_deg):
    """(unwrapped phase of L [deg], ln|L₀|) at ω = x, continued from the grid point ω_k (arg L₀ =
    a_k [rad], unwrapped phase ph_k [deg]) of the interval [ω_k, ω_(k+1)] that holds x: arg L₀
    moves by less than 180° inside a grid interval, and the delay part is exact."""
    r = _rational_at(t, ci, cf, x)
    d = math.atan2(r.imag, r.real) - a_k
    d = d - _TWO_PI * np.rint(d / _TWO_PI)
    return ph_k + d * _RAD2DEG - tau_deg * (x - w_k), _log_abs(r)


@njit(inline="always", **_JIT)
def _distance_180(ph):
    """Distance [deg] of the phase ph [deg] from the nearest −180° + k·360°."""
    u = ph + 180.0
    u = abs(u - 360.0 * np.rint(u / 360.0))
    return u


@njit(inline="always", **_JIT)
def _sector(ph):
    """floor((φ + 180°)/360°): changes exactly where φ passes −180° + k·360° (``crossing_brackets``)."""
    return math.floor((ph + 180.0) / 360.0)


@njit(**_JIT)
def _level_root(t, ci, cf, wa, wb, fa, fb, level, iters):
    """ω in [wa, wb] where ln|L₀| = level (fa, fb the residuals ln|L₀| − level at the ends, of
    opposite signs or zero): the Illinois iteration of ``refine_crossings`` in x = ln ω."""
    xa, xb, ya, yb = math.log(wa), math.log(wb), fa, fb
    done = (abs(xb - xa) < 1e-13) or (abs(yb) <= 1e-12)
    for _ in range(iters):
        if done:
            break
        denom = yb - ya
        c = (xa * yb - xb * ya) / denom if abs(denom) > 0 else 0.5 * (xa + xb)
        if (c < min(xa, xb)) or (c > max(xa, xb)) or not np.isfinite(c):
            c = 0.5 * (xa + xb)
        yc = _log_abs(_rational_at(t, ci, cf, math.exp(c))) - level
        if yc * yb < 0:
            xa, ya = xb, yb
        else:
            ya = 0.5 * ya
        xb, yb = c, yc
        done = (abs(xb - xa) < 1e-13) or (abs(yb) <= 1e-12)
    return math.exp(xb if abs(yb) <= abs(ya) else xa)


@njit(**_JIT)
def _parabolic_max(t, ci, cf, x0, x1, x2, g0, g1, g2, iters):
    """Safeguarded successive parabolic interpolation of g = 1/|L₀|² on [x0, x2] from the grid
    maximum x1 (g1 ≤ g0, g2; near a resonance g is almost a parabola): (x, g) of the minimum,
    when the vertex moves less than 1e-10 relative or after ``iters`` steps."""
    gr = (3.0 - math.sqrt(5.0)) / 2.0
    for _ in range(iters):
        d1, d2 = x1 - x0, x1 - x2
        p = d1 * d1 * (g1 - g2) - d2 * d2 * (g1 - g0)
        q = d1 * (g1 - g2) - d2 * (g1 - g0)
        v = x1 - 0.5 * p / q if q != 0 else np.nan
        tol = 1e-13 * x1
        right_longer = x2 - x1 > x1 - x0
        if (not np.isfinite(v)) or (v <= x0 + tol) or (v >= x2 - tol):
            v = x1 + gr * (x2 - x1) if right_longer else x1 - gr * (x1 - x0)
        if abs(v - x1) < tol:
            v = x1 + (tol if right_longer else -tol)
        if abs(v - x1) <= 1e-10 * x1:
            break
        av = abs(_rational_at(t, ci, cf, v))
        gv = 1.0 / (av * av)
        right, better = v > x1, gv < g1
        if right and better:
            x0, g0 = x1, g1
        elif (not right) and (not better):
            x0, g0 = v, gv
        if (not right) and better:
            x2, g2 = x1, g1
        elif right and (not better):
            x2, g2 = v, gv
        if better:
            x1, g1 = v, gv
    return x1, g1


@njit(**_JIT)
def flex_modes(table, ci, cf, omega, lnmag, arg, phase, count, lo, hi, w_mode, level, tau_deg, iters,
               peak_lm, peak_w, attenuated, dist_deg, w_left, w_right):
    """The flex-mode figures of ``stability.flex`` for every instant i and mode j (in place).

    * The peak: the largest **interior local maximum** of ln|L| on row i of the grid inside the
      mode's band [lo, hi] (a grid point above its left neighbour and not below its right one,
      both neighbours inside the band), refined between its neighbours by parabolic interpolation
      of 1/|L₀|²: ``peak_lm`` (ln|L|) and ``peak_w`` [rad/s].  Without one the mode is
      ``attenuated``: ln|L| at the mode frequency ``w_mode``.
    * Where peak_lm > ``level`` (ln of flex_gain_db): the region, the interval around the peak
      (or ω_mode) where ln|L| > level, followed along the grid on both sides to the point where
      |L| falls to the level (refined by Illinois) or to the band edge: ``w_left``, ``w_right``
      [rad/s]; and ``dist_deg``, the smallest distance of the phase from −180° + k·360° over the
      region (its grid points, the peak and the two ends; 0 where the phase passes −180° + k·360°
      between two of them).  Elsewhere dist_deg = +inf and the ends are NaN.

    ``count[i]`` is the number of valid grid points of row i (the rest is padding); the band is
    clipped to [omega[i, 0], omega[i, count[i] − 1]] by the caller: where nothing is left of it
    (a frequency range that cuts the mode off) a mode above the level gets dist_deg = 0 (no
    phase figure, so not phase-stabilised)."""
    n = omega.shape[0]
    n_modes = w_mode.shape[1]
    for i in range(n):
        t = table[i]
        m = count[i]
        for j in range(n_modes):
            a, b = lo[i, j], hi[i, j]
            # -- the largest interior local maximum inside the band -----------------------
            kb = -1
            best = -np.inf
            for k in range(1, m - 1):
                w = omega[i, k]
                if w > b:
                    break
                if omega[i, k - 1] < a or omega[i, k + 1] > b:
                    continue
                v = lnmag[i, k]
                if v > lnmag[i, k - 1] and v >= lnmag[i, k + 1] and v > best:
                    best, kb = v, k
            if kb >= 0:
                g1 = math.exp(-2.0 * best)
                x, g = _parabolic_max(t, ci, cf, omega[i, kb - 1], omega[i, kb], omega[i, kb + 1],
                                      math.exp(-2.0 * lnmag[i, kb - 1]), g1,
                                      math.exp(-2.0 * lnmag[i, kb + 1]), iters)
                if g < g1:
                    xc, lc = x, -0.5 * math.log(g)
                else:
                    xc, lc = omega[i, kb], best
                attenuated[i, j] = False
            else:
                xc = w_mode[i, j]
                lc = _log_abs(_rational_at(t, ci, cf, xc))
                attenuated[i, j] = True
            peak_lm[i, j], peak_w[i, j] = lc, xc
            if not lc > level:
                dist_deg[i, j], w_left[i, j], w_right[i, j] = np.inf, np.nan, np.nan
                continue
            if not a < b:  # the band lies outside the grid (a frequency range that cuts it off):
                dist_deg[i, j], w_left[i, j], w_right[i, j] = 0.0, xc, xc  # no phase figure: insufficient
                continue
            # -- the region around xc where ln|L| > level, inside the band -----------------
            kc = 0  # the last grid point ≤ xc
            lo_k, hi_k = 0, m - 1
            while hi_k - lo_k > 1:
                mid = (lo_k + hi_k) // 2
                if omega[i, mid] <= xc:
                    lo_k = mid
                else:
                    hi_k = mid
            kc = hi_k if omega[i, hi_k] <= xc else lo_k
            ph_c, _ = _phase_from(t, ci, cf, xc, omega[i, kc], arg[i, kc], phase[i, kc], tau_deg)
            dmin = _distance_180(ph_c)
            # left: grid points kc, kc − 1, … while inside the band and above the level
            prev_w, prev_ph, prev_l = xc, ph_c, lc
            k = kc
            while True:
                w = omega[i, k]
                if w < a or lnmag[i, k] <= level:
                    x = max(w, a)
                    if w < a:
                        ph_x, l_x = _phase_from(t, ci, cf, a, w, arg[i, k], phase[i, k], tau_deg)
                    else:
                        ph_x, l_x = phase[i, k], lnmag[i, k]
                    if l_x <= level:  # |L| falls to the level in (x, prev_w)
                        x = _level_root(t, ci, cf, x, prev_w, l_x - level, prev_l - level, level, 30)
                        ph_x, _ = _phase_from(t, ci, cf, x, w, arg[i, k], phase[i, k], tau_deg)
                    end_w, end_ph = x, ph_x
                    break
                if k == 0:
                    end_w, end_ph = w, phase[i, k]
                    break
                if _sector(phase[i, k]) != _sector(prev_ph):
                    dmin = 0.0
                dmin = min(dmin, _distance_180(phase[i, k]))
                prev_w, prev_ph, prev_l = w, phase[i, k], lnmag[i, k]
                k -= 1
            if _sector(end_ph) != _sector(prev_ph):
                dmin = 0.0
            dmin = min(dmin, _distance_180(end_ph))
            w_left[i, j] = end_w
            # right: grid points kc + 1, kc + 2, … (the interval of a point x is [ω_(k−1), ω_k])
            prev_w, prev_ph, prev_l = xc, ph_c, lc
            k = kc + 1
            while True:
                if k >= m:
                    end_w, end_ph = prev_w, prev_ph
                    break
                w = omega[i, k]
                if w > b or lnmag[i, k] <= level:
                    x = min(w, b)
                    if w > b:
                        ph_x, l_x = _phase_from(t, ci, cf, b, omega[i, k - 1], arg[i, k - 1], phase[i, k - 1],
                                                tau_deg)
                    else:
                        ph_x, l_x = phase[i, k], lnmag[i, k]
                    if l_x <= level:
                        x = _level_root(t, ci, cf, prev_w, x, prev_l - level, l_x - level, level, 30)
                        ph_x, _ = _phase_from(t, ci, cf, x, omega[i, k - 1], arg[i, k - 1], phase[i, k - 1],
                                              tau_deg)
                    end_w, end_ph = x, ph_x
                    break
                if _sector(phase[i, k]) != _sector(prev_ph):
                    dmin = 0.0
                dmin = min(dmin, _distance_180(phase[i, k]))
                prev_w, prev_ph, prev_l = w, phase[i, k], lnmag[i, k]
                k += 1
            if _sector(end_ph) != _sector(prev_ph):
                dmin = 0.0
            dmin = min(dmin, _distance_180(end_ph))
            w_right[i, j] = end_w
            dist_deg[i, j] = dmin


@njit(**_JIT)
def group_extreme_rows(instant, key, sign, out):
    """``out[i]`` ← the row r of instant i (``instant[r]`` = i) of the smallest ``sign``·``key[r]``:
    the first such row in row order; a NaN key only where every key of the instant is NaN (its
    first row).  ``out`` (n,) comes filled with −1, which stays where an instant has no row.
    One pass (``margins.group_extreme``)."""
    best = np.empty(out.size)
    for r in range(instant.size):
        i = instant[r]
        k = sign * key[r]
        if out[i] < 0 or k < best[i] or (best[i] != best[i] and k == k):
            out[i] = r
            best[i] = k
