"""Adaptive frequency grid, one row per instant (``docs/stability.md`` § grid).

Each instant gets

1. a base logarithmic grid from ``w_lo`` (well below the slowest plant/controller
   feature) to ``w_hi`` (ten times the fastest actuator/gyro/bending/filter/delay feature),
   ``per_decade`` points a decade;
2. a dense cluster around every bending frequency ωᵢ(t) and the centre frequency of every
   lightly damped filter section (smallest ζ of its zeros and poles below
   :data:`LIGHT_SECTION_ZETA`: a notch, a resonant low-pass or biquad), spaced like ζ·sinh(u):
   about 0.3·ζ·ω apart at the centre, reaching ±30 % of ω, so that a mode with ζ down to 0.002
   has ~7 points inside its half-power band (a section that sits on a mode whose cluster is at
   least as dense, as a tracking notch does, shares that cluster);
3. adaptive passes: wherever the phase of L moves by more than ``max_dphase_deg`` or the
   gain by more than ``max_ddb`` between two neighbours (and the gain is above −80 dB), the
   geometric midpoint is inserted.  Rows are padded with copies of ``w_hi`` (zero-length
   intervals, which never hold a crossing), so the grid stays a rectangular (n, n_w) array.

The grid only has to *bracket* every crossing; crossings are then refined by root finding
on the exact L(jω) (``margins.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import threads
from ..model import LoopModel
from . import loop_kernels
from .fastloop import LoopEvaluator

__all__ = ["FrequencyGrid", "base_grid", "adaptive_grid", "feature_band", "unwrap_phase_deg", "wrap_rad"]

#: Half-width of the dense cluster around each bending mode and filter section, relative to ω.
CLUSTER_SPAN = 0.3
#: A filter section whose smallest damping (zeros and poles) is below this gets its own cluster.
LIGHT_SECTION_ZETA = 0.5
#: Room for new (bisection) points per base point in a row of the fused grid kernel; a row
#: that needs more is computed again with four times the room.
ROW_ROOM = 1.0


@dataclass(frozen=True)
class FrequencyGrid:
    """``omega`` [rad/s] (n, n_w), sorted along axis 1 (padded rows repeat their last value);
    on it the delay-free rational part ``rational`` = L₀ of L (complex, L = L₀·e^(−jωτ), ``tau``
    [s]), the unwrapped phase of L ``phase_deg`` (first value in (−360°, 0.5°]) and ``lnmag`` =
    ln|L|.  ``L`` (the exact complex L) is computed on first access."""

    omega: np.ndarray
    rational: np.ndarray
    phase_deg: np.ndarray
    lnmag: np.ndarray
    tau: float = 0.0
    #: arg L₀ [rad] on the grid
    arg_rational: np.ndarray | None = None

    @property
    def L(self) -> np.ndarray:
        if "_L" not in self.__dict__:
            L = self.rational if not self.tau else self.rational * np.exp(-1j * self.tau * self.omega)
            object.__setattr__(self, "_L", L)
        return self.__dict__["_L"]


def feature_band(model: LoopModel) -> tuple[np.ndarray, np.ndarray]:
    """(w_lo, w_hi) [rad/s] per instant: 1/50 of the slowest feature and 10× the fastest."""
    n = model.n
    big = np.full(n, np.inf)
    slow = [np.sqrt(np.abs(model.M_alpha)), np.abs(model.M_q)]
    if model.plant == "detailed":
        slow += [np.abs(model.Z_alpha) / model.U, model.g / model.U]
    kp = np.where(np.abs(model.KP) > 0, np.abs(model.KP), np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        slow.append(np.abs(model.KI) / kp)
        slow.append(np.abs(model.KP) / np.where(np.abs(model.KD) > 0, np.abs(model.KD), np.nan))
    lo = big.copy()
    for v in slow:
        v = np.asarray(v, float)
        lo = np.fmin(lo, np.where(v > 0, v, np.inf))
    lo = np.where(np.isfinite(lo), lo, 1.0)
    w_lo = np.clip(lo / 50.0, 1e-6, 0.05)
    fast = [np.sqrt(np.abs(model.M_alpha)), np.full(n, 1.0)]
    if model.actuator is not None:
        fast.append(np.full(n, model.actuator.omega))
        if model.delay > 0:
            fast.append(np.full(n, 3.0 / model.delay))
    if model.rate_gyro is not None:
        fast.append(np.full(n, model.rate_gyro.omega))
    if model.n_modes:
        fast.append(np.max(model.bend_omega, axis=1))
    if model.has_filters:
        fast.append(np.max(model.filters.centre_rad_s(), axis=1))
    hi = np.max(np.vstack(fast), axis=0)
    w_hi = 10.0 * hi
    return w_lo, w_hi


def _cluster_offsets(zeta, m):
    """Relative offsets δ (…, m) of a cluster, dense (∝ ζ) at the centre, ±CLUSTER_SPAN at the ends."""
    z = np.maximum(np.asarray(zeta, float), 1e-4)[..., None]
    u = np.linspace(-1.0, 1.0, m)
    return z * np.sinh(u * np.arcsinh(CLUSTER_SPAN / z))


def _on_a_mode(model: LoopModel, omega, zeta) -> bool:
    """True when, at every instant, the section centre ``omega`` (n,) sits on a bending mode
    (within a tenth of that mode's cluster spacing at the centre) whose cluster is at least as
    dense there (mode ζ ≤ the section's ``zeta`` (n,)): the section then needs no cluster of its
    own (a tracking notch)."""
    if not model.n_modes:
        return False
    wb, zb = model.bend_omega, np.maximum(model.bend_zeta, 1e-4)
    near = np.abs(omega[:, None] / wb - 1.0) <= 0.1 * zb
    return bool(np.all(np.any(near & (zb <= np.asarray(zeta)[:, None]), axis=1)))


def base_grid(model: LoopModel, per_decade: int = 30, cluster_points: int = 41,
              frequency_range: tuple[float, float] | None = None) -> np.ndarray:
    """The non-adaptive grid (n, n_w) [rad/s]: log base grid plus the mode and filter clusters."""
    n = model.n
    if frequency_range is not None:
        w_lo = np.full(n, float(frequency_range[0]))
        w_hi = np.full(n, float(frequency_range[1]))
    else:
        w_lo, w_hi = feature_band(model)
    decades = np.log10(w_hi / w_lo)
    nb = int(np.ceil(np.max(decades) * per_decade)) + 1
    u = np.linspace(0.0, 1.0, nb)
    rows = [w_lo[:, None] * (w_hi / w_lo)[:, None] ** u[None, :]]
    if model.n_modes:
        off = _cluster_offsets(model.bend_zeta, cluster_points)  # (n, N, m)
        rows.append((model.bend_omega[:, :, None] * (1.0 + off)).reshape(n, -1))
    if model.has_filters:
        centre, zeta = model.filters.centre_rad_s(), np.abs(model.filters.min_zeta())
        for k in range(model.filters.K):
            z = zeta[:, k]
            if np.any(z < LIGHT_SECTION_ZETA) and not _on_a_mode(model, centre[:, k], z):
                rows.append(centre[:, k:k + 1] * (1.0 + _cluster_offsets(z, cluster_points)))
    w = np.concatenate(rows, axis=1)
    w = np.clip(w, w_lo[:, None], w_hi[:, None])
    return np.sort(w, axis=1)


def wrap_rad(x):
    """Angles [rad] wrapped to [−π, π] (the grid's steps of arg L₀ and the refinement's)."""
    return x - 2.0 * np.pi * np.round(x / (2.0 * np.pi))


def _step_flags(wl, wr, al, ar, ll, lr, tau, max_dphase_deg, max_ddb):
    """Intervals to bisect: the phase of L moves by more than ``max_dphase_deg`` or its gain by
    more than ``max_ddb`` (where |L| > −80 dB); ``a`` = arg L₀ [rad], ``l`` = ln|L₀|."""
    dphi = np.abs(wrap_rad(ar - al) - tau * (wr - wl))
    ddb = np.abs(lr - ll) * (20.0 / np.log(10.0))
    with np.errstate(invalid="ignore"):
        return (((dphi > np.deg2rad(max_dphase_deg)) | (ddb > max_ddb))
                & (np.maximum(ll, lr) > _LN_MINUS_80DB) & (wr > wl * (1 + 1e-9)))


_LN_MINUS_80DB = np.log(1e-4)


def _merge_points(w, rat, a, lm, ii, wn, rat_new, an, lmn):
    """Insert the points (row ii, ω wn, …) into the rows of (w, L₀, arg L₀, ln|L₀|), sorted by ω;
    rows are padded at the end with copies of their last point.  No sort of the full grid:
    the destination of every point is its rank (searchsorted on row-offset log ω keys)."""
    # a new point goes after the `base_before` base points ≤ it; base point j after the new
    # points whose base_before ≤ j
    n, m = w.shape
    counts = np.bincount(ii, minlength=n)
    c = int(counts.max())
    span = 2.0 * (float(np.max(np.log(w[:, -1]))) - float(np.min(np.log(w[:, 0])))) + 1.0
    kb = (np.log(w) + span * np.arange(n)[:, None]).ravel()
    kn = np.log(wn) + span * ii
    o = np.argsort(kn, kind="stable")
    ii, kn = ii[o], kn[o]
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank_new = np.arange(ii.size) - start[ii]            # rank among the new points of the row
    base_before = np.searchsorted(kb, kn, side="right") - ii * m  # base points ≤ it in the row
    col_new = rank_new + base_before
    hist = np.bincount(ii * (m + 1) + base_before, minlength=n * (m + 1)).reshape(n, m + 1)
    nb_before = np.cumsum(hist[:, :m], axis=1)           # new points before base point j
    col_base = np.arange(m)[None, :] + nb_before          # new points < it in the row
    rows = np.broadcast_to(np.arange(n)[:, None], (n, m))
    out = []
    for base, new in ((w, wn), (rat, rat_new), (a, an), (lm, lmn)):
        full = np.empty((n, m + c), base.dtype)
        full[:] = base[:, -1:]
        full[rows, col_base] = base
        full[ii, col_new] = new[o]
        out.append(full)
    return out


def unwrap_phase_deg(omega, a, tau):
    """Unwrapped phase of L = L₀·e^(−jωτ) [deg] from a = arg L₀ [rad] along each row: wrapped
    steps of arg L₀ minus the exact delay steps, started in (−360°, 0.5°]."""
    d = wrap_rad(np.diff(a, axis=1)) - tau * np.diff(omega, axis=1)
    p0 = np.rad2deg(wrap_rad(a[:, :1] - tau * omega[:, :1]))
    p0 = np.where(p0 > 0.5, p0 - 360.0, p0)
    out = np.empty(a.shape)
    out[:, :1] = p0
    out[:, 1:] = p0 + np.rad2deg(np.cumsum(d, axis=1))
    return out


def adaptive_grid(model: LoopModel, *, per_decade: int = 10, cluster_points: int = 21,
                  max_dphase_deg: float = 20.0, max_ddb: float = 3.0, passes: int = 12,
                  frequency_range: tuple[float, float] | None = None, evaluator=None) -> FrequencyGrid:
    """Base grid plus up to ``passes`` bisection passes where L moves too fast (see module doc).

    Only the flagged intervals are bisected and only their halves are checked again, so the
    cost is the base grid plus a few points per fast region."""
    if not 0 <= int(passes) <= 20:
        raise ValueError(f"adaptive_grid: passes = {passes} is outside 0…20 (each level halves the intervals)")
    ev = evaluator or LoopEvaluator(model)
    tau = ev.tau
    w = base_grid(model, per_decade, cluster_points, frequency_range)
    if ev.jit:
        return _adaptive_grid_jit(ev, w, max_dphase_deg, max_ddb, passes)
    rat, lm, a = ev.rational_logabs_angle(w)
    flag = _step_flags(w[:, :-1], w[:, 1:], a[:, :-1], a[:, 1:], lm[:, :-1], lm[:, 1:], tau,
                       max_dphase_deg, max_ddb)
    i, k = np.nonzero(flag)
    new = []
    iv = [w[i, k], w[i, k + 1], rat[i, k], rat[i, k + 1], a[i, k], a[i, k + 1], lm[i, k], lm[i, k + 1]]
    for _ in range(passes):
        if i.size == 0:
            break
        wl, wr, rl, rr, al, ar, ll, lr = iv
        wm = np.sqrt(wl * wr)
        rm, lmm, am = ev.rational_logabs_angle(wm, i)
        new.append((i, wm, rm, am, lmm))
        i2 = np.concatenate([i, i])
        iv = [np.concatenate(p) for p in ((wl, wm), (wm, wr), (rl, rm), (rm, rr), (al, am), (am, ar),
                                          (ll, lmm), (lmm, lr))]
        f = _step_flags(iv[0], iv[1], iv[4], iv[5], iv[6], iv[7], tau, max_dphase_deg, max_ddb)
        i = i2[f]
        iv = [x[f] for x in iv]
    if new:
        cat = [np.concatenate(x) for x in zip(*new)]
        w, rat, a, lm = _merge_points(w, rat, a, lm, *cat)
    return FrequencyGrid(w, rat, unwrap_phase_deg(w, a, tau), lm, tau, a)


def _adaptive_grid_jit(ev, w, max_dphase_deg, max_ddb, passes) -> FrequencyGrid:
    """:func:`adaptive_grid` in the fused numba kernel ``loop_kernels.grid_rows`` (evaluation,
    bisection, in-place sorted insertion and unwrapping, row by row, rows split over the threads
    of ``gcs_core.threads``).  The output rows have room for ``ROW_ROOM`` new points per base point; rows that
    need more are computed again with four times the room."""
    n, m = w.shape
    w = np.ascontiguousarray(w)
    opts = (float(ev.tau), float(np.deg2rad(max_dphase_deg)), float(max_ddb), float(_LN_MINUS_80DB),
            int(passes))
    extra = max(1, int(np.ceil(ROW_ROOM * m)))
    rows = np.arange(n)
    out = None
    while rows.size:
        cap = m + extra
        o = (np.empty((rows.size, cap)), np.empty((rows.size, cap), complex), np.empty((rows.size, cap)),
             np.empty((rows.size, cap)), np.empty((rows.size, cap)))
        cnt = np.empty(rows.size, np.int64)
        t, wr = np.ascontiguousarray(ev.table[rows]), w[rows]
        threads.split(rows.size, lambda lo, hi: loop_kernels.grid_rows(
            t[lo:hi], ev.ci, ev.cf, wr[lo:hi], *opts, *(x[lo:hi] for x in o), cnt[lo:hi]))
        if out is None:
            out, count = list(o), cnt
        else:  # the rows that overflowed, into wider arrays
            width = max(out[0].shape[1], cap)
            out = [np.concatenate([x, np.empty((n, width - x.shape[1]), x.dtype)], axis=1)
                   if x.shape[1] < width else x for x in out]
            for x, y in zip(out, o):
                x[rows, :cap] = y
            count[rows] = cnt
        rows = rows[cnt < 0]
        extra *= 4
    width = int(count.max())
    loop_kernels.pad_rows(count, width, *out)
    w, rat, a, lm, ph = (x[:, :width] for x in out)
    return FrequencyGrid(w, rat, ph, lm, ev.tau, a)
