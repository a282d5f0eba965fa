"""Crossings of L(jω) and the margins built on them (``docs/stability.md`` § margins).

Everything is vectorised: the crossings of all instants are found at once on the
adaptive grid, then refined together by an Illinois (modified regula falsi) iteration on
the *exact* L(jω) (:class:`~gcs_core.stability.fastloop.LoopEvaluator`, exact delay), in log ω
(or in ω where the delay dominates the phase).

Definitions (phases in degrees, unwrapped along ω from the lowest grid frequency, the
first value taken in (−360°, 0.5°]):

* phase crossing: φ(ω) = −180° + 360°·m for an integer m; critical gain k_c = 1/|L(jω)|.
  A type-0 loop (integrator off) whose L(0) is negative real also crosses at ω = 0.
* gain crossing: |L(jω)| = 1; phase margin PM = φ + 180° wrapped to (−180°, 180°].
* stability interval (k_low, k_high): the nearest critical gains below and above 1;
  k_low = 0 (gm_low_db = +inf) and k_high = +inf (gm_high_db = +inf) when there is none.
  gm_low_db = −20·log10(k_low), gm_high_db = 20·log10(k_high).
* pm_deg: the PM of smallest |PM| over all gain crossings (sign kept); +inf without crossing.
* delay margin: min over gain crossings of mod(PM, 360°)/ω [s], the extra delay (on top of
  the actuator delay already in L) that first brings a crossing to −180°; +inf without crossing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import threads
from . import loop_kernels
from .fastloop import LoopEvaluator
from .grid import wrap_rad

__all__ = ["CrossingTable", "Crossings", "unwrapped_phase_deg", "stability_interval", "phase_margins",
           "grid_crossings", "group_extreme", "wrap180"]


def wrap180(x_deg):
    """Wrap degrees to (−180, 180]."""
    return 180.0 - np.mod(180.0 - np.asarray(x_deg, float), 360.0)


def unwrapped_phase_deg(L: np.ndarray) -> np.ndarray:
    """Phase of L (n, n_w) [deg], unwrapped along axis 1, starting in (−360, 0.5]."""
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.nan_to_num(np.angle(L[:, 1:] / L[:, :-1], deg=True))
    p0 = np.angle(L[:, :1], deg=True)
    p0 = np.where(p0 > 0.5, p0 - 360.0, p0)  # a start within 0.5° above 0 stays (DC phase 0)
    return np.concatenate([p0, p0 + np.cumsum(d, axis=1)], axis=1)


@dataclass(frozen=True)
class CrossingTable:
    """Crossings of all instants, one row each: ``instant`` (index), ``t_s``, ``omega`` [rad/s],
    ``gain_db`` and ``phase_deg`` (unwrapped) of L there.  ``kind`` is "phase" (−180° mod 360°)
    or "gain" (0 dB).  ``direction`` (int8, +1 or −1) is the sign of dφ/dω (phase crossings) or of
    d|L|/dω (gain crossings) there; at the ω = 0 crossing of a type-0 loop, that of dφ/dω at 0⁺
    (the Nyquist count, ``nyquist.py``, weighs the crossings by it)."""

    kind: str
    instant: np.ndarray
    t_s: np.ndarray
    omega: np.ndarray
    gain_db: np.ndarray
    phase_deg: np.ndarray
    direction: np.ndarray | None = None

    @property
    def critical_gain(self) -> np.ndarray:
        """k_c = 1/|L| (meaningful for phase crossings)."""
        return 10.0 ** (-self.gain_db / 20.0)

    @property
    def pm_deg(self) -> np.ndarray:
        """φ + 180° wrapped to (−180°, 180°] (meaningful for gain crossings)."""
        return wrap180(self.phase_deg + 180.0)

    def to_pandas(self):
        import pandas as pd

        df = pd.DataFrame({"t_s": self.t_s, "kind": self.kind, "omega_rad_s": self.omega,
                           "gain_db": self.gain_db, "phase_deg": self.phase_deg})
        if self.kind == "phase":
            df["critical_gain"] = self.critical_gain
        else:
            df["pm_deg"] = self.pm_deg
        return df


@dataclass(frozen=True)
class Crossings:
    phase: CrossingTable
    gain: CrossingTable


def _illinois(f, a, b, fa, fb, iters=30, xtol=1e-13, ftol=1e-12):
    """Vectorised Illinois iteration for f(x) = 0 on brackets [a, b] with fa·fb ≤ 0.

    Rows that have converged (|b − a| < xtol or |f(b)| ≤ ftol) are frozen, so a batch of
    brackets that converge at different speeds keeps every bracket."""
    done = (np.abs(b - a) < xtol) | (np.abs(fb) <= ftol)
    for _ in range(iters):
        if np.all(done):
            break
        denom = fb - fa
        ok = np.abs(denom) > 0
        c = np.where(ok, (a * fb - b * fa) / np.where(ok, denom, 1.0), 0.5 * (a + b))
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        c = np.where((c < lo) | (c > hi) | ~np.isfinite(c), 0.5 * (a + b), c)
        fc = f(c)
        flip = fc * fb < 0
        upd = ~done
        a, fa = (np.where(upd & flip, b, a),
                 np.where(upd, np.where(flip, fb, 0.5 * fa), fa))
        b, fb = np.where(upd, c, b), np.where(upd, fc, fb)
        done = done | (np.abs(b - a) < xtol) | (np.abs(fb) <= ftol)
    best = np.abs(fb) <= np.abs(fa)
    return np.where(best, b, a)


def _refine_all(ev: LoopEvaluator, omega, phase, a, lnmag, i, k, target, is_phase, iters):
    """Refine phase and gain crossings in one vectorised Illinois pass on the exact L.

    Bracket r is the grid interval (i, k)…(i, k + 1).  Phase rows solve φ(x) − target = 0 with
    φ continued from the left end: φ_l + wrap(arg L₀(x) − arg L₀_l) − τ(ω − ω_l) (L₀ = L·e^(jωτ),
    exact as long as arg L₀ moves < 180° inside the interval; the delay part is exact); gain rows
    solve ln|L₀(x)| = ln|L(x)| = 0.  The variable is x = ln ω, except on the phase brackets where
    the delay moves the phase more than L₀ does: there φ is almost linear in ω and x = ω/ω_l
    converges in fewer steps.  Returns ω, gain [dB], unwrapped phase [deg] at the roots."""
    if i.size == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    tau_deg = np.rad2deg(ev.tau)
    w_l, w_r, phi_l = omega[i, k], omega[i, k + 1], phase[i, k]
    rot = np.exp(-1j * a[i, k])
    d_arg = np.abs(wrap_rad(a[i, k + 1] - a[i, k]))
    lin = is_phase & (ev.tau * (w_r - w_l) > d_arg)
    xa = np.where(lin, 1.0, np.log(w_l))
    xb = np.where(lin, w_r / w_l, np.log(w_r))

    def to_w(x):
        return np.where(lin, x * w_l, np.exp(np.where(lin, 0.0, x)))

    def phase_of(w, rat):
        return phi_l + np.angle(rat * rot, deg=True) - tau_deg * (w - w_l)

    def f(x):
        w = to_w(x)
        rat = ev.rational(w, i)
        with np.errstate(divide="ignore"):
            return np.where(is_phase, phase_of(w, rat) - target, np.log(np.abs(rat)))

    fa = np.where(is_phase, phase[i, k] - target, lnmag[i, k])
    fb = np.where(is_phase, phase[i, k + 1] - target, lnmag[i, k + 1])
    if ev.jit:  # the same iteration bracket by bracket, in the numba kernel
        out = np.empty((3, i.size))
        pre = (np.ascontiguousarray(i, np.int64), xa, xb, fa, fb, np.ascontiguousarray(lin, np.bool_),
               np.ascontiguousarray(is_phase, np.bool_), np.ascontiguousarray(phi_l, float),
               np.ascontiguousarray(a[i, k], float))
        post = (np.ascontiguousarray(w_l, float), np.ascontiguousarray(target, float))
        threads.split(i.size, lambda lo, hi: loop_kernels.refine_crossings(
            ev.table, ev.ci, ev.cf, *(x[lo:hi] for x in pre), float(tau_deg), *(x[lo:hi] for x in post),
            int(iters), 1e-13, 1e-12, out[0, lo:hi], out[1, lo:hi], out[2, lo:hi]))
        return out[0], out[1], out[2]
    w = to_w(_illinois(f, xa, xb, fa, fb, iters))
    rat = ev.rational(w, i)
    return w, 20.0 * np.log10(np.abs(rat)), phase_of(w, rat)


def _brackets_numpy(phase, lnmag):
    """(ip, kp, target, ig, kg): the phase brackets (interval (ip, kp), target phase [deg]) and
    the gain brackets (ig, kg) of :func:`grid_crossings`, row-major."""
    # -- phase brackets: floor((φ + 180)/360) changes across an interval ----------------------
    m = np.floor((phase + 180.0) / 360.0)
    dm = m[:, 1:] - m[:, :-1]
    ip, kp = np.nonzero(dm)
    lo = np.minimum(m[ip, kp], m[ip, kp + 1])
    cnt = np.abs(dm[ip, kp]).astype(int)
    if cnt.size and cnt.max() > 1:
        rep = np.repeat(np.arange(ip.size), cnt)
        j = np.arange(rep.size) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        ip, kp, target = ip[rep], kp[rep], 360.0 * (lo[rep] + 1 + j) - 180.0
    else:
        target = 360.0 * (lo + 1) - 180.0
    # -- gain brackets: sign change of ln|L| --------------------------------------------------
    pos = lnmag > 0
    ig, kg = np.nonzero(pos[:, 1:] != pos[:, :-1])
    return ip, kp, target, ig, kg


def grid_crossings(ev: LoopEvaluator, omega, phase, a, lnmag, iters: int = 30) -> Crossings:
    """Every −180° (mod 360°) and 0 dB crossing: brackets from the grid (``phase`` unwrapped
    [deg], ``a`` = arg L₀ [rad] with L₀ = L·e^(jωτ), ``lnmag`` = ln|L|), all refined in one pass.  An interval whose
    phase passes several −180° + 360°·j (possible only where |L| < −80 dB, where the grid is not
    refined) gets one bracket per crossing."""
    model = ev.model
    t = model.t_s
    if ev.jit:  # the same brackets from the numba kernel (a counting pass, then a filling one)
        ph_, lm_ = np.ascontiguousarray(phase), np.ascontiguousarray(lnmag)
        types = (np.int64, np.int64, float, np.int64, np.int64)
        cp, cg = loop_kernels.crossing_brackets(ph_, lm_, False, *(np.empty(0, d) for d in types))
        ip, kp, target, ig, kg = (np.empty(c, d) for c, d in zip((cp, cp, cp, cg, cg), types))
        loop_kernels.crossing_brackets(ph_, lm_, True, ip, kp, target, ig, kg)
    else:
        ip, kp, target, ig, kg = _brackets_numpy(phase, lnmag)
    i = np.concatenate([ip, ig])
    k = np.concatenate([kp, kg])
    is_phase = np.arange(i.size) < ip.size
    tg = np.concatenate([target, np.zeros(ig.size)])
    w, g, ph = _refine_all(ev, omega, phase, a, lnmag, i, k, tg, is_phase, iters)
    i_p, k_p, w_p, g_p, ph_p = i[is_phase], k[is_phase], w[is_phase], g[is_phase], ph[is_phase]
    d_p = np.where(phase[ip, kp + 1] >= phase[ip, kp], 1, -1).astype(np.int8)
    d_g = np.where(lnmag[ig, kg + 1] >= lnmag[ig, kg], 1, -1).astype(np.int8)
    # -- the ω = 0 crossing of a type-0 loop with L(0) < 0 -------------------------------------
    type0 = np.nonzero(~model.integrator_on | (model.KI == 0))[0]
    if type0.size:
        L0 = ev.L(omega[type0, 0] * 1e-6, type0)
        dc = (L0.real < 0) & (np.abs(L0.imag) <= 1e-3 * np.abs(L0)) & np.isfinite(L0)
        d_idx = type0[dc]
        if d_idx.size:
            # drop a grid crossing in the first interval of such an instant (the same crossing)
            keep = ~(np.isin(i_p, d_idx) & (k_p == 0))
            i_p, w_p, ph_p, g_p, d_p = i_p[keep], w_p[keep], ph_p[keep], g_p[keep], d_p[keep]
            i_p = np.concatenate([i_p, d_idx])
            w_p = np.concatenate([w_p, np.zeros(d_idx.size)])
            ph_p = np.concatenate([ph_p, np.full(d_idx.size, -180.0)])
            g_p = np.concatenate([g_p, 20.0 * np.log10(np.abs(L0[dc]))])
            # dφ/dω at 0⁺: the phase leaves −180° upwards when the first grid value lies above it
            d_p = np.concatenate([d_p, np.where(phase[d_idx, 0] >= -180.0, 1, -1).astype(np.int8)])
    o = np.lexsort((w_p, i_p))
    phase_tab = CrossingTable("phase", i_p[o], t[i_p[o]], w_p[o], g_p[o], ph_p[o], d_p[o])
    gm = ~is_phase
    gain_tab = CrossingTable("gain", i[gm], t[i[gm]], w[gm], g[gm], ph[gm], d_g)
    return Crossings(phase_tab, gain_tab)


def group_extreme(instant: np.ndarray, key: np.ndarray, n: int, mode: str = "min") -> np.ndarray:
    """Per instant 0…n−1, the row index of the smallest (or largest) ``key``; −1 for none.  Ties go
    to the first row, a NaN key counts only where the instant has no other (the order of a stable
    sort by (instant, key), NaN last): ``loop_kernels.group_extreme_rows``, one pass."""
    out = np.full(n, -1, dtype=np.int64)
    if instant.size == 0:
        return out
    loop_kernels.group_extreme_rows(np.ascontiguousarray(instant, np.int64), np.ascontiguousarray(key, float),
                                    1.0 if mode == "min" else -1.0, out)
    return out


def stability_interval(ph: CrossingTable, n: int):
    """(k_low, k_high, omega_low, omega_high) per instant from the phase crossings.

    k_low = largest k_c < 1 (0 if none), k_high = smallest k_c > 1 (+inf if none);
    ω of those crossings, NaN where there is none (documented: no crossing, no frequency).
    """
    kc = ph.critical_gain
    below, above = kc < 1.0, kc > 1.0
    k_low, k_high = np.zeros(n), np.full(n, np.inf)
    w_low, w_high = np.full(n, np.nan), np.full(n, np.nan)
    r = group_extreme(ph.instant[below], kc[below], n, "max")
    has = r >= 0
    k_low[has] = kc[below][r[has]]
    w_low[has] = ph.omega[below][r[has]]
    r = group_extreme(ph.instant[above], kc[above], n, "min")
    has = r >= 0
    k_high[has] = kc[above][r[has]]
    w_high[has] = ph.omega[above][r[has]]
    return k_low, k_high, w_low, w_high


def phase_margins(gc: CrossingTable, n: int):
    """(pm_deg, omega_pm, delay_margin_s, omega_dm) per instant from the gain crossings."""
    pm = gc.pm_deg
    pm_deg, w_pm = np.full(n, np.inf), np.full(n, np.nan)
    dm, w_dm = np.full(n, np.inf), np.full(n, np.nan)
    r = group_extreme(gc.instant, np.abs(pm), n, "min")
    has = r >= 0
    pm_deg[has], w_pm[has] = pm[r[has]], gc.omega[r[has]]
    dmi = np.deg2rad(np.mod(pm, 360.0)) / gc.omega
    r = group_extreme(gc.instant, dmi, n, "min")
    has = r >= 0
    dm[has], w_dm[has] = dmi[r[has]], gc.omega[r[has]]
    return pm_deg, w_pm, dm, w_dm
