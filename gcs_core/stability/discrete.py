"""Sampled-data stability analysis at every instant (issue 13 item 2; ``docs/stability.md``
§ sampled-data analysis).

>>> from gcs_core.stability.discrete import analyze_discrete
>>> d = analyze_discrete(model, project.digital_controller, project.requirements)
>>> d.columns()            # the d_ columns of stability.csv

The discrete open loop L(z) of :mod:`.discrete_loop` is evaluated on the unit circle
z = e^{jωT}, 0 < ω < π/T, on a grid per instant (log base grid, clusters at the apparent —
folded — frequency of every bending mode and at the discrete sections' poles and zeros, then
bisection wherever the phase moves by more than 20° or the gain by more than 3 dB).  The
crossings are refined by the Illinois iteration on the exact L (``margins._illinois``) and
the margins follow the continuous definitions (``margins.stability_interval``,
``margins.phase_margins``), with two end points of the discrete frequency axis: ω = 0 (z = 1,
a type-0 loop with L(1) < 0) and ω = π/T (z = −1, where L is real: L(−1) < 0 is a −180°
crossing with k_c = 1/|L(−1)|).  The closed-loop poles are the eigenvalues of the augmented
stacked model (batched), stable iff every |z| < 1 (the integrator-off placeholder z = e^{−T}
hidden).  Everything is vectorised over instants and points.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import threads
from ..digital import DigitalControllerSpec
from ..model import LoopModel
from ..model.loop import INTEGRATOR_OFF_POLE
from ..model.statespace import closed_loop_matrix
from ..project import Requirements
from .grid import feature_band
from . import discrete_kernels
from .margins import CrossingTable, Crossings, _illinois, group_extreme, phase_margins, stability_interval, wrap180
from .discrete_loop import DiscreteLoop, discrete_loop

__all__ = ["DiscreteStabilityResult", "AliasedMode", "DiscreteGrid", "analyze_discrete", "discrete_grid", "discrete_columns",
           "check_rate_against_crossover", "folded_rad_s"]

#: Points of the dense cluster around each apparent mode / section feature, and its half-width
#: relative to the frequency (as the continuous grid).
CLUSTER_POINTS = 21
CLUSTER_SPAN = 0.3
#: Gain below which the grid is not refined [ln|L|] (−80 dB, as the continuous grid).
QUIET_LN = -80.0 * np.log(10.0) / 20.0


def folded_rad_s(omega_rad_s, sample_s: float) -> np.ndarray:
    """The apparent frequency in (0, π/T] of a continuous frequency ω after sampling at T:
    |((ω + π/T) mod 2π/T) − π/T| [rad/s]."""
    wn = np.pi / sample_s
    return np.abs(np.mod(np.asarray(omega_rad_s, float) + wn, 2.0 * wn) - wn)


@dataclass(frozen=True)
class DiscreteGrid:
    """The evaluation points of every instant, flattened and sorted by (instant, ω): ``idx``
    (m,) instant, ``omega`` (m,) [rad/s] in (0, π/T), ``L`` (m,) complex, ``phase_deg`` unwrapped
    along each row (first value in (−360°, 0.5°]), ``lnmag`` = ln|L|; ``start`` (n,) the first
    point of each instant."""

    idx: np.ndarray
    omega: np.ndarray
    L: np.ndarray
    phase_deg: np.ndarray
    lnmag: np.ndarray
    start: np.ndarray

    def row(self, i: int):
        """(omega, L, phase_deg) of instant i."""
        s = slice(self.start[i], self.start[i + 1] if i + 1 < self.start.size else self.idx.size)
        return self.omega[s], self.L[s], self.phase_deg[s]

    def padded(self):
        """(omega, L) as (n, n_w) arrays, each row padded at the end by repeating its last point."""
        n = self.start.size
        cnt = np.diff(np.append(self.start, self.idx.size))
        w = cnt.max()
        col = np.minimum(np.arange(w)[None, :], cnt[:, None] - 1) + self.start[:, None]
        return self.omega[col], self.L[col]


def _features(loop: DiscreteLoop):
    """(centre, sigma) [rad/s] (n, k): apparent frequency and decay rate of every lightly damped
    feature of the discrete loop: the bending modes (folded) and the poles and zeros of the
    discrete sections."""
    model, T = loop.model, loop.sample_s
    cen, sig = [], []
    if model.n_modes:
        lam = model.bend_omega * (-model.bend_zeta + 1j * np.sqrt(np.clip(1.0 - model.bend_zeta**2, 0.0, None)))
        cen.append(folded_rad_s(lam.imag, T))
        sig.append(np.maximum(-lam.real, 1e-4 * model.bend_omega))
    for sec in loop.controller.sections:
        if sec.order != 2:
            continue
        for c2, c1, c0 in ((sec.beta[:, 0], sec.beta[:, 1], sec.beta[:, 2]),
                           (np.ones(sec.n), sec.alpha[:, 0], sec.alpha[:, 1])):
            disc = np.sqrt((c1 * c1 - 4.0 * c2 * c0).astype(complex))
            with np.errstate(divide="ignore", invalid="ignore"):
                r = (-c1 + disc) / (2.0 * c2)
                ln = np.log(r) / T
            ok = np.isfinite(ln)
            cen.append(np.where(ok, np.abs(ln.imag), np.nan))
            sig.append(np.where(ok, np.maximum(np.abs(ln.real), 1e-4 * np.abs(ln.imag)), np.nan))
    if not cen:
        return np.zeros((model.n, 0)), np.zeros((model.n, 0))
    return np.column_stack(cen), np.column_stack(sig)


def _unwrap(idx, L, start):
    """Unwrapped phase [deg] along each row of the flattened grid."""
    first = np.zeros(idx.size, bool)
    first[start] = True
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.nan_to_num(np.angle(L[1:] / L[:-1], deg=True))
    d = np.concatenate([[0.0], d])
    d[first] = 0.0
    cum = np.cumsum(d)
    p0 = np.angle(L[start], deg=True)
    p0 = np.where(p0 > 0.5, p0 - 360.0, p0)
    return cum - cum[start][idx] + p0[idx]


def discrete_grid(loop: DiscreteLoop, per_decade: int = 20, passes: int = 12, max_dphase_deg: float = 20.0,
                  max_ddb: float = 3.0, frequency_range=None) -> DiscreteGrid:
    """The grid of every instant (module docstring), evaluated; bisection passes evaluate only
    the new midpoints and insert them in place (no sort)."""
    n, T = loop.n, loop.sample_s
    top = loop.nyquist_rad_s * (1.0 - 1e-7)
    if frequency_range is not None:
        w_lo = np.full(n, float(frequency_range[0]))
    else:
        w_lo = np.minimum(feature_band(loop.model)[0], 0.05)
    k = int(np.ceil(per_decade * np.log10(top / w_lo.min()))) + 1
    base = np.exp(np.log(w_lo)[:, None] + np.log(top / w_lo)[:, None] * np.linspace(0.0, 1.0, k)[None, :])
    cen, sig = _features(loop)
    pts = [base]
    if cen.shape[1]:
        u_max = np.arcsinh(CLUSTER_SPAN * cen / sig)
        u = np.linspace(-1.0, 1.0, CLUSTER_POINTS)
        cl = cen[:, :, None] + sig[:, :, None] * np.sinh(u_max[:, :, None] * u[None, None, :])
        pts.append(cl.reshape(n, -1))
    W = np.concatenate(pts, axis=1)
    W = np.where(np.isfinite(W) & (W >= w_lo[:, None]) & (W <= top), W, np.inf)
    W.sort(axis=1)  # row by row: the flattened points are sorted by (instant, ω)
    ok = np.isfinite(W)
    idx, w = np.broadcast_to(np.arange(n)[:, None], W.shape)[ok], W[ok]
    keep = np.ones(idx.size, bool)
    keep[1:] = (idx[1:] != idx[:-1]) | (w[1:] > w[:-1] * (1.0 + 1e-12))
    idx, w = idx[keep], w[keep]
    L = loop.L(idx, w)
    lim_ph, lim_ln = max_dphase_deg, max_ddb * np.log(10.0) / 20.0

    def too_fast(wl, wr, Ll, Lr):
        """The intervals (of one row each) where L moves more than the limits."""
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = Lr / Ll
            loud = np.log(np.maximum(np.abs(Ll), np.abs(Lr))) > QUIET_LN
            fast = (np.abs(np.angle(ratio, deg=True)) > lim_ph) | (np.abs(np.log(np.abs(ratio))) > lim_ln)
        return loud & fast & (wr > wl * (1.0 + 1e-9))

    j = np.flatnonzero((idx[1:] == idx[:-1]) & too_fast(w[:-1], w[1:], L[:-1], L[1:]))
    ii, wl, wr, Ll, Lr = idx[j], w[j], w[j + 1], L[j], L[j + 1]
    new = []
    for _ in range(passes):  # the intervals to split, by their ends; only their halves are checked again
        if ii.size == 0:
            break
        wm = np.sqrt(wl * wr)
        Lm = loop.L(ii, wm)
        new.append((ii, wm, Lm))
        ii, wl, wr, Ll, Lr = (np.concatenate(x) for x in ((ii, ii), (wl, wm), (wm, wr), (Ll, Lm), (Lm, Lr)))
        f = too_fast(wl, wr, Ll, Lr)
        ii, wl, wr, Ll, Lr = ii[f], wl[f], wr[f], Ll[f], Lr[f]
    if new:  # every midpoint into place at once (each lies strictly between two points of its row)
        ni, nw, nL = (np.concatenate(x) for x in zip(*new))
        o = np.lexsort((nw, ni))
        ni, nw, nL = ni[o], nw[o], nL[o]
        at = np.empty(ni.size, np.int64)
        discrete_kernels.sorted_positions(idx, w, ni, nw, at)
        idx, w, L = np.insert(idx, at, ni), np.insert(w, at, nw), np.insert(L, at, nL)
    start = np.flatnonzero(np.concatenate([[True], idx[1:] != idx[:-1]]))
    with np.errstate(divide="ignore"):
        lnmag = np.log(np.abs(L))
    return DiscreteGrid(idx, w, L, _unwrap(idx, L, start), lnmag, start)


def _refine(loop: DiscreteLoop, ii, xa, xb, fa, fb, is_phase, ph_l, L_l, target, iters, jit=True):
    """(ω [rad/s], L) at the roots of the brackets [xa, xb] (x = ln ω) of instants ``ii``: phase
    rows solve φ_l + arg(L/L_l) − target = 0 [deg] (the phase continued from the bracket's left
    end), gain rows ln|L| = 0.  The Illinois iteration bracket by bracket in the kernel
    ``discrete_kernels.refine_crossings``; ``jit=False`` runs its numpy twin ``margins._illinois``
    on :meth:`DiscreteLoop.L_numpy`."""
    if ii.size == 0:
        return np.zeros(0), np.zeros(0, complex)
    if jit:
        w, L = np.empty(ii.size), np.empty(ii.size, complex)
        args = loop.kernel_args()
        vec = [np.ascontiguousarray(x) for x in (np.asarray(ii, np.int64), xa, xb, fa, fb,
                                                   np.asarray(is_phase, np.bool_), ph_l, L_l, target)]
        threads.split(ii.size, lambda lo, hi: discrete_kernels.refine_crossings(
            args, *(x[lo:hi] for x in vec), int(iters), 1e-13, 1e-12, w[lo:hi], L[lo:hi]), min_part=256)
        return w, L

    def f(x):
        Lx = loop.L_numpy(ii, np.exp(x))
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(is_phase, ph_l + np.angle(Lx / L_l, deg=True) - target, np.log(np.abs(Lx)))

    w = np.exp(_illinois(f, xa, xb, fa, fb, iters))
    return w, loop.L_numpy(ii, w)


def _crossings(loop: DiscreteLoop, g: DiscreteGrid, iters: int = 40, jit: bool = True) -> Crossings:
    """Every −180° (mod 360°) and 0 dB crossing on (0, π/T], refined on the exact L, plus the
    end points ω = 0 (type-0 loop, L(1) < 0) and ω = π/T (L(−1) < 0).  ``jit=False``: the numpy
    refinement (:func:`_refine`)."""
    model = loop.model
    n, t = model.n, model.t_s
    idx, w, ph, lnm = g.idx, g.omega, g.phase_deg, g.lnmag
    same = idx[1:] == idx[:-1]
    m = np.floor((ph + 180.0) / 360.0)
    dm = (m[1:] - m[:-1]) * same
    jp = np.flatnonzero(dm)
    cnt = np.abs(dm[jp]).astype(int)
    lo = np.minimum(m[jp], m[jp + 1])
    rep = np.repeat(np.arange(jp.size), cnt)
    off = np.arange(rep.size) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    jp, target = jp[rep], 360.0 * (lo[rep] + 1 + off) - 180.0
    pos = lnm > 0
    jg = np.flatnonzero(same & (pos[1:] != pos[:-1]))
    j = np.concatenate([jp, jg])
    is_phase = np.arange(j.size) < jp.size
    tg = np.concatenate([target, np.zeros(jg.size)])
    ii = idx[j]
    Ll = g.L[j]

    fa = np.where(is_phase, ph[j] - tg, lnm[j])
    fb = np.where(is_phase, ph[j + 1] - tg, lnm[j + 1])
    wr, Lr = _refine(loop, ii, np.log(w[j]), np.log(w[j + 1]), fa, fb, is_phase, ph[j], Ll, tg, iters, jit)
    gr = 20.0 * np.log10(np.abs(Lr))
    pr = np.where(is_phase, tg, ph[j] + np.angle(Lr / Ll, deg=True))
    dr = np.where(is_phase, np.where(ph[j + 1] >= ph[j], 1, -1), np.where(lnm[j + 1] >= lnm[j], 1, -1)).astype(np.int8)
    pi_, pw, pg, pp, pd = ii[is_phase], wr[is_phase], gr[is_phase], pr[is_phase], dr[is_phase]
    # ω = π/T: L(−1) is real; negative → a −180° (mod 360°) crossing there
    last = np.append(g.start[1:], idx.size) - 1
    wn = loop.nyquist_rad_s
    Ln = loop.L(np.arange(n), np.full(n, wn))
    at_n = (Ln.real < 0) & (np.abs(Ln.imag) <= 1e-6 * np.abs(Ln))
    kn = np.flatnonzero(at_n)
    ph_n = 360.0 * np.round((ph[last][kn] + 180.0) / 360.0) - 180.0
    # ω = 0: a type-0 loop (integrator off) with L(1) < 0
    type0 = np.flatnonzero(~model.integrator_on | (model.KI == 0))
    L0 = loop.L(type0, w[g.start[type0]] * 1e-6)
    dc = (L0.real < 0) & (np.abs(L0.imag) <= 1e-3 * np.abs(L0)) & np.isfinite(L0)
    k0 = type0[dc]
    if k0.size:  # the same crossing may appear in the first interval of the row: keep one
        first_iv = np.isin(pi_, k0) & (np.isin(j[is_phase], g.start[k0]))
        pi_, pw, pg, pp, pd = (a[~first_iv] for a in (pi_, pw, pg, pp, pd))
    pi_ = np.concatenate([pi_, kn, k0])
    pw = np.concatenate([pw, np.full(kn.size, wn), np.zeros(k0.size)])
    pg = np.concatenate([pg, 20.0 * np.log10(np.abs(Ln[kn])), 20.0 * np.log10(np.abs(L0[dc]))])
    pp = np.concatenate([pp, ph_n, np.full(k0.size, -180.0)])
    pd = np.concatenate([pd, np.ones(kn.size, np.int8), np.where(ph[g.start[k0]] >= -180.0, 1, -1).astype(np.int8)])
    o = np.lexsort((pw, pi_))
    phase_tab = CrossingTable("phase", pi_[o], t[pi_[o]], pw[o], pg[o], pp[o], pd[o])
    gm = ~is_phase
    gain_tab = CrossingTable("gain", ii[gm], t[ii[gm]], wr[gm], gr[gm], pr[gm], dr[gm])
    return Crossings(phase_tab, gain_tab)


def _poles(loop: DiscreteLoop, split: bool = True):
    """Closed-loop poles z (n, N) of u = −y (batched ``numpy.linalg.eigvals``, the instants split
    over the threads unless ``split`` is False: a task of the pool must not wait for others) and the
    hidden mask (the integrator-off placeholder z = e^{−T·INTEGRATOR_OFF_POLE})."""
    A = closed_loop_matrix(loop.statespace().as_stacked())
    poles = (threads.map_rows(np.linalg.eigvals, A) if split else np.linalg.eigvals(A)).astype(complex)
    hidden = np.zeros(poles.shape, bool)
    off = np.flatnonzero(~loop.model.integrator_on)
    if off.size:
        zp = np.exp(-INTEGRATOR_OFF_POLE * loop.sample_s)
        hidden[off, np.argmin(np.abs(poles[off] - zp), axis=1)] = True
    return poles, hidden


@dataclass(frozen=True)
class DiscreteFlex:
    """Per instant and bending mode (n, N): ``apparent_rad_s`` the folded frequency of ωᵢ in
    (0, π/T], ``aliased`` ωᵢ > π/T, ``gain_db`` |L| at the apparent frequency, and the flex figures
    of ``flex.py``'s rule around the apparent frequency: ``peak_db``, ``peak_omega``,
    ``attenuated``, ``pm_deg`` (smallest distance of the phase from −180° + k·360° over the
    region where |L| > flex_gain_db, +inf without a region), ``cls``."""

    apparent_rad_s: np.ndarray
    aliased: np.ndarray
    gain_db: np.ndarray
    peak_db: np.ndarray
    peak_omega: np.ndarray
    attenuated: np.ndarray
    pm_deg: np.ndarray
    cls: np.ndarray


def _flex(loop: DiscreteLoop, g: DiscreteGrid, poles, hidden, flex_gain_db, flex_pm_deg) -> DiscreteFlex:
    model, T = loop.model, loop.sample_s
    n, N = model.n, model.n_modes
    wn = loop.nyquist_rad_s
    wa = folded_rad_s(model.bend_omega, T)
    wa = np.clip(wa, 1e-9 * wn, wn)
    aliased = model.bend_omega > wn
    shape = (n, N)
    gain_db = np.zeros(shape)
    peak_db, peak_w = np.zeros(shape), np.zeros(shape)
    att, pmd = np.zeros(shape, bool), np.full(shape, np.inf)
    cls = np.full(shape, "gain", dtype=object)
    if N == 0:
        return DiscreteFlex(wa, aliased, gain_db, peak_db, peak_w, att, pmd, cls)
    idx, w, lnm, ph = g.idx, g.omega, g.lnmag, g.phase_deg
    same_l = np.concatenate([[False], idx[1:] == idx[:-1]])
    same_r = np.concatenate([idx[1:] == idx[:-1], [False]])
    thr = flex_gain_db * np.log(10.0) / 20.0
    dist = np.abs(wrap180(ph + 180.0))
    mm = np.floor((ph + 180.0) / 360.0)
    # the closed-loop pole of each mode: the one nearest its open-loop pole e^{λT}
    lam = model.bend_omega * (-model.bend_zeta + 1j * np.sqrt(np.clip(1.0 - model.bend_zeta**2, 0.0, None)))
    zol = np.exp(lam * T)
    pv = np.where(hidden, np.inf, poles)
    near = np.argmin(np.abs(pv[:, None, :] - zol[:, :, None]), axis=2)
    mode_unstable = np.abs(np.take_along_axis(poles, near, axis=1)) >= 1.0
    with np.errstate(divide="ignore"):  # |L| = 0 exactly (a zero on the unit circle) is −inf dB
        gain_db = 20.0 * np.log10(np.abs(loop.L(np.broadcast_to(np.arange(n)[:, None], shape), wa)))
    for i in range(N):
        lo, hi = 0.75 * wa[:, i], np.minimum(1.25 * wa[:, i], wn)
        for l in range(N):  # cut the band at the geometric mean with another mode inside it
            if l == i:
                continue
            other = wa[:, l]
            cut = np.sqrt(wa[:, i] * other)
            inside = (other > lo) & (other < hi) & (other != wa[:, i])
            lo = np.where(inside & (other < wa[:, i]), np.maximum(lo, cut), lo)
            hi = np.where(inside & (other > wa[:, i]), np.minimum(hi, cut), hi)
        inb = (w >= lo[idx]) & (w <= hi[idx])
        inl = np.concatenate([[False], inb[:-1]]) & same_l
        inr = np.concatenate([inb[1:], [False]]) & same_r
        lm_l = np.concatenate([[-np.inf], lnm[:-1]])
        lm_r = np.concatenate([lnm[1:], [-np.inf]])
        interior = inb & inl & inr & (lnm > lm_l) & (lnm >= lm_r)
        cand = np.flatnonzero(interior)
        r = group_extreme(idx[cand], lnm[cand], n, "max")
        has = r >= 0
        pk = np.full(n, -1)
        pk[has] = cand[r[has]]
        # refine the peak: vertex of the parabola through the three points in (ω, ln|L|)
        h = np.flatnonzero(has)
        p = pk[h]
        x0, x1, x2 = w[p - 1], w[p], w[p + 1]
        y0, y1, y2 = lnm[p - 1], lnm[p], lnm[p + 1]
        den = (x0 - x1) * (x0 - x2) * (x1 - x2)
        with np.errstate(divide="ignore", invalid="ignore"):
            A = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
            B = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / den
            xv = np.where((A < 0) & np.isfinite(A), -B / (2.0 * A), x1)
        xv = np.clip(xv, x0, x2)
        lv = np.log(np.abs(loop.L(h, xv)))
        better = lv > y1
        peak_w[h, i] = np.where(better, xv, x1)
        peak_db[h, i] = np.where(better, lv, y1) * (20.0 / np.log(10.0))
        att[:, i] = ~has
        peak_db[~has, i] = gain_db[~has, i]
        peak_w[~has, i] = wa[~has, i]
        # the reference point of the region: the peak, or the grid point nearest the apparent ω
        cb = np.flatnonzero(inb)
        rn = group_extreme(idx[cb], np.abs(w[cb] - wa[idx[cb], i]), n, "min")
        ref = np.where(has, pk, np.where(rn >= 0, cb[np.maximum(rn, 0)], -1))
        # the region: the run of in-band points above flex_gain_db that holds the reference point
        above = inb & (lnm > thr)
        run_start = above & ~(np.concatenate([[False], above[:-1]]) & same_l)
        run = np.cumsum(run_start) - 1
        figure = peak_db[:, i]
        loud = (figure > flex_gain_db) & (ref >= 0)
        k = np.flatnonzero(loud)
        if k.size:
            refk = ref[k]
            ok = above[refk]
            rid = np.where(ok, run[refk], -1)
            nrun = int(run.max()) + 1 if above.any() else 0
            dmin = np.full(max(nrun, 1), np.inf)
            np.minimum.at(dmin, run[above], dist[above])
            both = above[1:] & above[:-1] & same_l[1:]
            crossing = both & (mm[1:] != mm[:-1])
            zero = np.zeros(max(nrun, 1), bool)
            zero[run[1:][crossing]] = True
            dmin = np.where(zero, 0.0, dmin)
            # the peak itself (refined between grid points) belongs to the region
            pk_dist = np.where(has[k], np.abs(wrap180(np.angle(loop.L(k, peak_w[k, i]), deg=True) + 180.0)), np.inf)
            pmd[k, i] = np.where(rid >= 0, np.minimum(dmin[np.maximum(rid, 0)], pk_dist), pk_dist)
        cls[:, i] = np.where(figure <= flex_gain_db, "gain",
                             np.where(pmd[:, i] >= flex_pm_deg, "phase", "insufficient"))
    cls = np.where(mode_unstable, "unstable", cls).astype(object)
    return DiscreteFlex(wa, aliased, gain_db, peak_db, peak_w, att, pmd, cls)


@dataclass(frozen=True)
class AliasedMode:
    """A bending mode above the Nyquist frequency: ``mode`` (1-based), the first and last such
    instant ``t_first_s``/``t_last_s`` [s] and their count ``n_instants``, the folded frequency
    range ``folded_min_rad_s``/``folded_max_rad_s`` [rad/s], the largest loop gain there
    ``max_gain_db`` [dB], and ``classes`` ((class, instants), …) of its flex figures."""

    mode: int
    t_first_s: float
    t_last_s: float
    n_instants: int
    folded_min_rad_s: float
    folded_max_rad_s: float
    max_gain_db: float
    classes: tuple


@dataclass(frozen=True)
class DiscreteStabilityResult:
    """Sampled-data figures at each of n instants ((n,) arrays unless said), the discrete
    counterparts of :class:`~gcs_core.stability.analysis.StabilityResult`'s:

    stable : every visible closed-loop pole |z| < 1 (``max_abs_pole``).
    gm_low_db, gm_high_db, k_low, k_high, omega_gm_low, omega_gm_high : the stability interval
        from the phase crossings on (0, π/T] and its end points.
    pm_deg, omega_pm : the phase margin of smallest |PM| [deg]; delay_margin_s, omega_dm: the
        extra delay min mod(PM, 360°)/ω [s]; delay_margin_samples = delay_margin_s/T.
    flex : :class:`DiscreteFlex` (apparent/folded frequency, aliasing, loop gain there, classes).
    poles (n, N) complex z, poles_hidden; crossings; passes (requirement → (n,) bool).
    """

    t_s: np.ndarray
    sample_s: float
    compute_delay_s: float
    stable: np.ndarray
    max_abs_pole: np.ndarray
    gm_low_db: np.ndarray
    gm_high_db: np.ndarray
    k_low: np.ndarray
    k_high: np.ndarray
    omega_gm_low: np.ndarray
    omega_gm_high: np.ndarray
    pm_deg: np.ndarray
    omega_pm: np.ndarray
    delay_margin_s: np.ndarray
    omega_dm: np.ndarray
    flex: DiscreteFlex
    poles: np.ndarray
    poles_hidden: np.ndarray
    crossings: Crossings
    passes: dict
    loop: DiscreteLoop = field(repr=False, compare=False)
    grid: DiscreteGrid = field(repr=False, compare=False)

    @property
    def n(self) -> int:
        return int(self.t_s.size)

    @property
    def nyquist_rad_s(self) -> float:
        return float(np.pi / self.sample_s)

    @property
    def delay_margin_samples(self) -> np.ndarray:
        return self.delay_margin_s / self.sample_s

    def aliased_modes(self) -> tuple[AliasedMode, ...]:
        """Each bending mode that is above the Nyquist frequency at some instant, summarised over
        those instants (reports and the app format these)."""
        f = self.flex
        out = []
        for j in range(f.aliased.shape[1]):
            a = np.asarray(f.aliased[:, j], bool)
            if np.any(a):
                cls, counts = np.unique(f.cls[a, j].astype(str), return_counts=True)
                t = self.t_s[a]
                out.append(AliasedMode(j + 1, float(t[0]), float(t[-1]), int(a.sum()),
                                       float(np.min(f.apparent_rad_s[a, j])), float(np.max(f.apparent_rad_s[a, j])),
                                       float(np.max(f.gain_db[a, j])), tuple(zip(cls.tolist(), counts.tolist()))))
        return tuple(out)

    @property
    def passed(self) -> bool:
        return bool(np.all(self.passes["all"]))

    def columns(self) -> dict:
        """The ``d_`` columns of ``stability.csv`` (name → (n,) array)."""
        cols = {
            "d_sample_s": np.full(self.n, self.sample_s), "d_stable": self.stable.astype(int),
            "d_max_abs_pole": self.max_abs_pole, "d_gm_low_db": self.gm_low_db, "d_gm_high_db": self.gm_high_db,
            "d_omega_gm_low_rad_s": self.omega_gm_low, "d_omega_gm_high_rad_s": self.omega_gm_high,
            "d_pm_deg": self.pm_deg, "d_omega_pm_rad_s": self.omega_pm, "d_delay_margin_s": self.delay_margin_s,
            "d_delay_margin_samples": self.delay_margin_samples, "d_omega_dm_rad_s": self.omega_dm,
        }
        fx = self.flex
        for j in range(fx.aliased.shape[1]):
            b = f"d_bend{j + 1}"
            cols[f"{b}_aliased"] = fx.aliased[:, j].astype(int)
            cols[f"{b}_folded_rad_s"] = fx.apparent_rad_s[:, j]
            cols[f"{b}_folded_gain_db"] = fx.gain_db[:, j]
            cols[f"{b}_peak_db"] = fx.peak_db[:, j]
            cols[f"{b}_peak_omega_rad_s"] = fx.peak_omega[:, j]
            cols[f"{b}_attenuated"] = fx.attenuated[:, j].astype(int)
            cols[f"{b}_pm_deg"] = fx.pm_deg[:, j]
            cols[f"{b}_class"] = fx.cls[:, j]
        for k, v in self.passes.items():
            cols[f"d_pass_{k}"] = v.astype(int)
        return cols

    def comparison(self, continuous) -> dict:
        """Discrete minus continuous margins per instant (name → (n,)): ``d_delta_gm_low_db``,
        ``d_delta_gm_high_db``, ``d_delta_pm_deg`` (|PM| difference), ``d_delta_delay_margin_s``;
        inf − inf is reported as 0 (no crossing in either), inf − finite as ±inf."""
        out = {}
        for name, d, c in (("gm_low_db", self.gm_low_db, continuous.gm_low_db),
                           ("gm_high_db", self.gm_high_db, continuous.gm_high_db),
                           ("pm_deg", np.abs(self.pm_deg), np.abs(continuous.pm_deg)),
                           ("delay_margin_s", self.delay_margin_s, continuous.delay_margin_s)):
            with np.errstate(invalid="ignore"):
                delta = d - c
            out[f"d_delta_{name}"] = np.where(np.isinf(d) & np.isinf(c) & (np.sign(d) == np.sign(c)), 0.0, delta)
        return out

    def aliasing(self):
        """One row per (instant, bending mode above Nyquist): t_s, mode, omega_rad_s, folded_rad_s,
        gain_db (|L| at the folded frequency)."""
        import pandas as pd

        fx = self.flex
        i, j = np.nonzero(fx.aliased)
        return pd.DataFrame({"t_s": self.t_s[i], "mode": j + 1, "omega_rad_s": self.loop.model.bend_omega[i, j],
                             "folded_rad_s": fx.apparent_rad_s[i, j], "gain_db": fx.gain_db[i, j]})

    def loops_arrays(self) -> dict:
        """The discrete open loop for ``loops.npz``: ``Ad``, ``Bd``, ``Cd``, ``Dd`` (stacked, u → y,
        closed loop u = −y), ``sample_s``, ``d_states``, ``compute_delay_s``."""
        ss = self.loop.statespace()
        return {"Ad": ss.A, "Bd": ss.B, "Cd": ss.C, "Dd": ss.D, "sample_s": np.array(self.sample_s),
                "d_states": np.array(ss.states), "compute_delay_s": np.array(self.compute_delay_s)}

    def summary(self) -> str:
        """One line: the discrete verdict and the smallest margins."""
        bad = int(np.sum(~self.stable))
        head = (f"sampled at {1e3 * self.sample_s:g} ms: " +
                (f"stable (|z| < 1) at all {self.n} instants" if bad == 0 else f"UNSTABLE at {bad}/{self.n} instants"))
        parts = []
        for name, v, unit in (("gm_low", self.gm_low_db, "dB"), ("gm_high", self.gm_high_db, "dB"),
                              ("|pm|", np.abs(self.pm_deg), "deg")):
            i = int(np.argmin(v))
            parts.append(f"{name} {v[i]:.2f} {unit} @ {self.t_s[i]:g} s")
        i = int(np.argmin(self.delay_margin_s))
        parts.append(f"delay margin {self.delay_margin_samples[i]:.2f} samples @ {self.t_s[i]:g} s")
        n_al = int(np.sum(np.any(self.flex.aliased, axis=1)))
        fails = {k: int(np.sum(~v)) for k, v in self.passes.items() if k != "all" and not np.all(v)}
        req = "requirements met" if not fails else "requirements FAILED: " + ", ".join(
            f"{k} ({v} instants)" for k, v in fails.items())
        return head + "; min " + ", ".join(parts) + f"; aliased bending modes at {n_al} instants; {req}"


def check_rate_against_crossover(spec: DigitalControllerSpec, model: LoopModel, continuous) -> None:
    """Refuse a period whose Nyquist frequency is not above the rigid crossover: the highest
    continuous 0 dB crossing below 0.75× the first bending mode (all crossings without modes)."""
    gc = continuous.crossings.gain
    if gc.instant.size == 0:
        return
    first = model.bend_omega.min(axis=1) if model.n_modes else np.full(model.n, np.inf)
    rigid = gc.omega < 0.75 * first[gc.instant]
    w = np.zeros(model.n)
    np.maximum.at(w, gc.instant[rigid], gc.omega[rigid])
    spec.check_nyquist_above(w, "key 'controller.sample_s'", model.t_s, what="the rigid crossover")


def analyze_discrete(model: LoopModel, spec: DigitalControllerSpec, requirements: Requirements | None = None,
                     *, continuous=None, grid_options: dict | None = None) -> DiscreteStabilityResult:
    """The sampled-data analysis of ``model`` with the digital controller ``spec`` at every
    instant (module docstring).  ``continuous`` (a StabilityResult of the same model), when
    given, is used to refuse a Nyquist frequency below the rigid crossover (InputError naming
    ``controller.sample_s`` and the first such instant)."""
    from .analysis import _requirement_values, requirement_passes  # the continuous analysis' rules

    if continuous is not None:
        check_rate_against_crossover(spec, model, continuous)
    loop = discrete_loop(model, spec)
    n = model.n
    # the poles (LAPACK, GIL released) in a worker of the pool while this thread builds the grid
    # and the crossings, as the continuous analysis does
    poles_job = threads.pool().submit(_poles, loop, False)
    try:
        g = discrete_grid(loop, **(grid_options or {}))
        cr = _crossings(loop, g)
    finally:
        poles, hidden = poles_job.result()
    k_low, k_high, w_low, w_high = stability_interval(cr.phase, n)
    with np.errstate(divide="ignore"):
        gm_low = -20.0 * np.log10(k_low)
        gm_high = 20.0 * np.log10(k_high)
    pm, w_pm, dm, w_dm = phase_margins(cr.gain, n)
    mag = np.where(hidden, 0.0, np.abs(poles))
    max_abs = mag.max(axis=1)
    stable = max_abs < 1.0
    req = _requirement_values(requirements)
    fx = _flex(loop, g, poles, hidden, req["flex_gain_db"], req["flex_pm_deg"])
    passes = requirement_passes(req, stable, gm_low, gm_high, pm, dm, fx.cls)
    return DiscreteStabilityResult(
        t_s=model.t_s, sample_s=spec.sample_s, compute_delay_s=spec.compute_delay_s, stable=stable,
        max_abs_pole=max_abs, gm_low_db=gm_low, gm_high_db=gm_high, k_low=k_low, k_high=k_high,
        omega_gm_low=w_low, omega_gm_high=w_high, pm_deg=pm, omega_pm=w_pm, delay_margin_s=dm, omega_dm=w_dm,
        flex=fx, poles=poles, poles_hidden=hidden, crossings=cr, passes=passes, loop=loop, grid=g)


def discrete_columns(result) -> dict:
    """The ``d_`` columns a StabilityResult adds to ``stability.csv`` (empty without a sampled
    controller): :meth:`DiscreteStabilityResult.columns` and the comparison with the continuous
    margins (:meth:`DiscreteStabilityResult.comparison`)."""
    d = getattr(result, "discrete", None)
    if d is None:
        return {}
    return {**d.columns(), **d.comparison(result)}
