"""Parameter segments of a time-varying run: where the simulator evaluates the plant.

The database is interpolated linearly between its rows (:mod:`gcs_core.tables`), so every
entry of the plant matrices is piecewise linear in time.  Over a segment the simulator takes
the discrete matrices of the plant (and of the filter chain) at the first and at the last step of the
segment and interpolates them linearly in between, step by step (``kernel.advance``): a plant
that follows its own data to second order.  The interpolated matrices are updated every
``every[j]`` steps, at the weight of the group's middle step (:func:`blend_weights`), with
``every[j]`` ≤ ``BLEND_EVERY`` = 32 the largest group over which no monitored entry moves by
more than ``tol``·s_a (below): every step at a hot staging, every 32 steps in a smooth flight.
The gains are not part of this: the kernel takes
them from the gain table at every step or controller sample (``simulator.scheduled_gains``).

The segments follow a documented rule (``docs/simulation.md``).  The monitored quantities are
every entry a(t) of the continuous A, B and C of :func:`~gcs_core.model.statespace.plant_statespace`
(Mα, Mβ, Mq, Zα/U, Zβ/U, g/U, the wind column, −ωᵢ², −2ζᵢωᵢ, the modal gains and slopes) and the
coefficients of every filter section (numerator and denominator divided by the denominator's
leading coefficient: b2, b1, b0, a1, a0 of a monic section, e.g. 2ζ_z·ω, ω², 2ζ_p·ω of a notch),
each measured against its size s_a = max(|a|, FLOOR·max|a|, L_a).  FLOOR keeps
an entry that passes through zero (a modal slope) from being refined without end; L_a is the
scale of the closed loop the entry competes with, from the design's ωd (the natural frequency
of the rigid closed loop): ωd² for the stiffness terms of the q̇ row (Mα, the wind column), ωd
for its damping Mq, ωd for the rates of the α̇ row (Zα/U, Zβ/U, g/U), none for the control power
Mβ, the bending modes and the sensor rows (relative).  So a small term such as Mq (≈ 0.03 1/s
against a closed-loop damping of a few 1/s) is followed as far as it matters to the loop:

1. **Breakpoints** are segment edges: the flight events (at t − Δt too for the extreme time
   shifts of the batch), the integrator-off edges and the scenario's own times (reference start,
   gust start and end, fault onsets, thrust-variant and disturbance windows), each rounded to
   the nearest step.  A step change of the data at a breakpoint is then exact.
2. **Straight line.**  Over a segment [a, b] every entry departs from the straight line between
   its end values by at most ``tol``·s_a.  With the slope changes Δṡ_r of a(t) at the database
   rows t_r inside the segment, the departure is at most (b − a)/4 · Σ_r |Δṡ_r|, and the rule is
   (b − a)·Σ_r max_a |Δṡ_r|/s_a ≤ 4·tol.  Where the data change slope quickly (hot staging,
   tail-off) the segments end at the rows; where they are smooth they are long.
3. **Interpolation stays an exponential.**  Interpolating e^{A·dt} linearly between two bending
   frequencies ω_a, ω_b shrinks the mode's step by (Δω·dt)²/8 in the middle of the segment, a
   false damping.  Over a segment each mode's frequency changes by at most
   Δω_max = √(8·``blend_damping``·ζ·ω/dt), so that this false damping stays below
   ``blend_damping`` (1 %) of the mode's own damping ζ·ω·dt per step (ζ at least 10⁻³).  The
   other entries enter the discrete matrices linearly to first order in dt (the inputs and
   outputs exactly), so rule 2 covers them.
4. ``min_len`` ≤ b − a ≤ ``max_len`` (``min_len`` = ``MIN_STEPS``·dt by default), except where
   two breakpoints are closer than ``min_len``.

A frozen-time scenario has one segment (constant plant), split at the edges of a thrust-variant
window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.loop import build_loop_model
from ..model.statespace import plant_statespace

__all__ = ["Segmentation", "segment_steps", "blend_weights", "chain_entries", "DEFAULT_TOL", "BLEND_DAMPING",
           "DEFAULT_MAX_S",
           "MIN_STEPS", "FLOOR", "BLEND_EVERY"]

#: Default departure of each plant entry from the straight line over a segment (relative).
DEFAULT_TOL = 0.002
#: False damping of the interpolated bending modes allowed, as a fraction of their own damping.
BLEND_DAMPING = 0.01
#: Default longest segment [s].
DEFAULT_MAX_S = 10.0
#: Shortest segment away from breakpoints, in integration steps.
MIN_STEPS = 5
#: Entries are compared with at least FLOOR × their largest magnitude over the run.
FLOOR = 0.05
#: The interpolated matrices are updated at most every BLEND_EVERY steps (64 ms at dt = 2 ms).
BLEND_EVERY = 32


def blend_weights(k_rel, span, every):
    """Interpolation weight (0 at the segment's first step, 1 at its last, ``span`` steps later)
    of step ``k_rel`` of a segment whose matrices are updated every ``every`` steps: that of the
    middle step of its group (0 for a one-step segment)."""
    k_rel = np.asarray(k_rel, float)
    span = np.asarray(span, float)
    every = np.asarray(every, float)
    mid = k_rel - np.mod(k_rel, every) + 0.5 * (every - 1)
    return np.where(span > 0, np.minimum(mid, span) / np.maximum(span, 1.0), 0.0)


@dataclass(frozen=True)
class Segmentation:
    """``edges`` (n_seg + 1,) step indices (0 … n_steps); the plant of segment j is evaluated at
    the mid-points of its first and last steps, ``t_first[j]`` and ``t_last[j]`` [s, scenario
    axis] (equal for a one-step segment) and interpolated in between, updated every
    ``every[j]`` steps; ``seg_of_step`` (n_steps,) segment of each step."""

    edges: np.ndarray
    t_first: np.ndarray
    t_last: np.ndarray
    seg_of_step: np.ndarray
    every: np.ndarray

    @property
    def n(self) -> int:
        return int(self.t_first.size)

    @property
    def t_mid(self) -> np.ndarray:
        return 0.5 * (self.t_first + self.t_last)


def _from_edges(edges, t0, dt, change=None, tol=DEFAULT_TOL) -> Segmentation:
    """The segmentation of the step ``edges``; ``change`` (callable (t_first, t_last) → the
    largest relative change of a monitored entry over each segment) sets the update groups."""
    edges = np.unique(np.asarray(edges, dtype=np.int64))
    first = t0 + dt * (edges[:-1] + 0.5)
    last = t0 + dt * (edges[1:] - 0.5)
    every = np.full(first.size, BLEND_EVERY, dtype=np.int64)
    if change is not None:
        span = np.diff(edges) - 1
        with np.errstate(divide="ignore", invalid="ignore"):
            k = np.floor(np.where(span > 0, 2.0 * tol * span / change(first, last), BLEND_EVERY))
        every = np.clip(np.nan_to_num(k, nan=BLEND_EVERY, posinf=BLEND_EVERY), 1, BLEND_EVERY).astype(np.int64)
    return Segmentation(edges, first, last, np.repeat(np.arange(edges.size - 1), np.diff(edges)), every)


def chain_entries(chain) -> np.ndarray:
    """(n, 6·K): each section's [b2, b1, b0, a2, a1, a0] of a
    :class:`~gcs_core.model.filters.FilterChain` divided by its leading denominator coefficient
    (a2 for a second-order section, a1 for a first-order one), section after section: the
    quantities the segments follow for the chain (entries that never change are dropped there)."""
    lead = np.where(chain.den[:, :, :1] != 0.0, chain.den[:, :, :1], chain.den[:, :, 1:2])
    return np.concatenate([chain.num / lead, chain.den / lead], axis=2).reshape(chain.n, -1)


def _plant_entries(design_result, t_plant, plant, bending):
    """(values (n, n_entries), loop scales (n_entries,), bending ω (n, N), bending ζ (n, N)): the
    entries of A, B and C of the plant and every filter section's coefficients
    (:func:`chain_entries`) at the plant times ``t_plant`` [s],
    the loop scale L_a of each (module docstring; 0 where there is none), and the modes."""
    db = design_result.database
    c = db.at(np.clip(t_plant, db.t_s[0], db.t_s[-1]))
    n = t_plant.size
    zero = np.zeros(n)
    model = build_loop_model(design_result.project, c, zero, zero, zero, np.ones(n, bool), plant=plant,
                             bending=bending)
    ps = plant_statespace(model)
    wd = float(design_result.lq.omega_d)
    sA, sB = np.zeros(ps.A.shape[1:]), np.zeros(ps.B.shape[1:])
    st = ps.states
    q = st.index("theta_dot")
    sA[q, :], sA[q, q] = wd**2, wd  # q̇ row: stiffness terms against ωd², the damping Mq against ωd
    sB[q, ps.inputs.index("alpha_wind")] = wd**2  # (the control power Mβ stays relative)
    if "alpha" in st:
        a = st.index("alpha")
        sA[a, :], sA[a, q], sB[a, :] = wd, 1.0, wd  # α̇ row: rates against ωd
    parts = [ps.A.reshape(n, -1), ps.B.reshape(n, -1), ps.C.reshape(n, -1)]
    scales = [sA.ravel(), sB.ravel(), np.zeros(ps.C[0].size)]
    if model.has_filters:
        coef = chain_entries(model.filters)
        parts.append(coef)
        scales.append(np.zeros(coef.shape[1]))
    return np.concatenate(parts, axis=1), np.concatenate(scales), model.bend_omega, model.bend_zeta


def segment_steps(design_result, scenario, n_steps: int, dt: float, *, breakpoints=(), shifts=(0.0,),
                  tol: float = DEFAULT_TOL, blend_damping: float = BLEND_DAMPING, max_len: float = DEFAULT_MAX_S,
                  min_len: float | None = None, plant=None, bending=None) -> Segmentation:
    """The parameter segments of ``scenario`` (``n_steps`` steps of ``dt`` from ``scenario.t0``).

    ``breakpoints`` [s, scenario axis] are forced edges; ``shifts`` [s] the plant time shifts
    whose data the rule follows (the batch's extremes); ``tol``, ``blend_damping``, ``max_len``
    [s] and ``min_len`` [s] as in the module docstring.
    """
    t0 = scenario.t0
    t1 = t0 + n_steps * dt

    def to_step(t):
        return np.clip(np.rint((np.asarray(t, float) - t0) / dt), 0, n_steps).astype(np.int64)

    if scenario.frozen:
        tv = scenario.thrust_variant
        cuts = [] if tv is None else [c for c in (tv.t0, tv.t1) if t0 < c < t1]
        return _from_edges(np.concatenate([[0, n_steps], to_step(cuts)]), t0, dt)
    min_len = MIN_STEPS * dt if min_len is None else max(min_len, dt)
    max_len = max(max_len, min_len)
    db_t = design_result.database.t_s
    bp_steps = np.unique(np.concatenate([[0, n_steps], to_step([b for b in breakpoints if t0 < b < t1])]))
    p = t0 + bp_steps * dt  # breakpoints on the step grid
    knots = [p]
    for s in shifts:
        rows = db_t - s
        knots.append(rows[(rows > t0) & (rows < t1)])
    T = np.unique(np.concatenate(knots))
    entries = [_plant_entries(design_result, scenario.flight_time(T) + s, plant, bending) for s in shifts]
    vals = np.stack([e[0] for e in entries])
    mag = np.abs(vals)
    floor = np.maximum(FLOOR * mag.max(axis=(0, 1)), entries[0][1])
    live = (floor > 0.0) & (np.ptp(vals, axis=(0, 1)) > 0.0)
    vals, mag, floor = vals[:, :, live], mag[:, :, live], floor[live]
    dT = np.diff(T)
    slope = np.diff(vals, axis=1) / dT[None, :, None]                       # (S, K−1, E)
    # rule 3: each mode's |ω̇|/Δω_max, piecewise constant between knots → Ω(t) = ∫ max_i … dt
    w = np.stack([e[2] for e in entries])                                   # (S, K, N)
    z = np.maximum(np.stack([e[3] for e in entries]), 1e-3)
    dw_max = np.sqrt(8.0 * blend_damping * z * w / dt)
    rate = (np.abs(np.diff(w, axis=1)) / dT[None, :, None]
            / np.minimum(dw_max[:, :-1], dw_max[:, 1:])).max(axis=(0, 2), initial=0.0)
    omega = np.concatenate([[0.0], np.cumsum(rate * dT)]) + 1e-9 * (T - T[0])  # strictly increasing
    # rule 2: slope changes at the interior knots, relative
    kink = np.zeros(T.size)
    kink[1:-1] = (np.abs(np.diff(slope, axis=1)) / np.maximum(mag[:, 1:-1], floor)).max(axis=(0, 2), initial=0.0)
    cum = np.cumsum(kink)  # cum[r] = Σ kinks at knots ≤ r
    edges = [0]
    a_step = 0
    for nxt in bp_steps[1:]:
        p_next = t0 + nxt * dt
        while a_step < nxt:
            a = t0 + a_step * dt
            lim = min(a + max_len, p_next)
            ia = int(np.searchsorted(T, a, side="right"))  # first knot after a
            ib = int(np.searchsorted(T, lim, side="right"))
            # rule 2: b ≤ a + 4·tol/S over (t_{r−1}, t_r], S the kinks strictly between a and t_r
            r = np.arange(ia, ib)
            s_excl = cum[r] - kink[r] - cum[ia - 1]
            with np.errstate(divide="ignore"):
                bound = np.where(s_excl > 0, a + 4.0 * tol / s_excl, np.inf)
            bad = np.flatnonzero(bound < T[r])
            b = lim
            if bad.size:
                i = bad[0]
                b = min(b, max(T[r[i] - 1] if r[i] > ia else a, bound[i]))
            # rule 3
            b = min(b, float(np.interp(np.interp(a, T, omega) + 1.0, omega, T)))
            b = max(b, min(a + min_len, p_next))
            b_step = int(min(max(np.rint((b - t0) / dt), a_step + 1), nxt))
            edges.append(b_step)
            a_step = b_step

    def change(first, last):  # largest relative change of a monitored entry over each segment
        out = np.zeros(first.size)
        for s in shifts:
            ends = [_plant_entries(design_result, scenario.flight_time(x) + s, plant, bending)[0][:, live]
                    for x in (first, last)]
            scale = np.maximum(np.minimum(np.abs(ends[0]), np.abs(ends[1])), floor)
            out = np.maximum(out, (np.abs(ends[1] - ends[0]) / scale).max(axis=1, initial=0.0))
        return out

    return _from_edges(edges, t0, dt, change, tol)
