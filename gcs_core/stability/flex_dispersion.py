"""Flex robustness under mode uncertainty: the worst case over each mode's box
(``docs/stability.md`` § mode dispersions).

``analysis.mode_dispersions`` gives, per bending mode i, (min, max) factors on its frequency ωᵢ,
damping ζᵢ, slopes σᵢ, σ'ᵢ and modal gain kᵢ.  The loop sees the slopes and the gain only through
the products kᵢσᵢ and kᵢσ'ᵢ, both scaled by (slope factor)·(gain factor), so the box is
three-dimensional: frequency × damping × coupling c = slope·gain, with c in
[slope_min·gain_min, slope_max·gain_max] (every value in between is a product of the two ranges).
Its samples (:func:`box_samples`) are, in the unit cube u ∈ [0, 1]³ of the dispersed axes:

* the 2³ **vertices**;
* the 6 **face centres** and the **centre**;
* 7 **interior** points of the rank-1 lattice u_k = ((k·(1, 2, 4) mod 7) + ½)/7, k = 0 … 6 (a
  Latin hypercube: each axis takes 7 distinct levels), fixed, so every run gives the same points;
* the **nominal** point (every factor 1) when the box holds it, so that the worst case is never
  better than the nominal figures;

23 points, fewer when an axis is not dispersed (duplicates are dropped).  Mode i's box is sampled
with the other modes nominal.  Every sample is a copy of the vehicle with mode i dispersed; the
flight software (gains, filter chain, including a notch that tracks the mode: it follows the nominal
scheduled ωᵢ) stays nominal, the rule of ``model.shifted_loop_model``.  The samples are stacked as
extra instants of one :class:`~gcs_core.model.LoopModel` and analysed by
:func:`~gcs_core.stability.analyze_model` in a few batches (the same grid, flex figures, poles and
verdict as the nominal loop), so each sample's class follows the nominal rule (``flex.py``); a sample
whose loop is unstable while the nominal loop is stable is class ``unstable`` (the dispersion of the
mode is the only change).

The **worst case** of mode i at an instant is the sample of the most severe class (``unstable`` >
``insufficient`` > ``phase`` > ``gain``), ties broken by the smallest phase distance and then the
highest peak; the **worst peak** is the highest peak over the samples (often the same sample).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import InputError
from ..project import ModeDispersionSpec

__all__ = ["ModeWorstCase", "ModeFrequencyRange", "box_samples", "describe_box", "dispersed_models",
           "mode_frequency_ranges", "mode_worst_case", "worst_case_columns", "CLASS_SEVERITY", "LATTICE"]

#: Severity of a flex class, for the worst case (higher is worse).
CLASS_SEVERITY = {"gain": 0, "phase": 1, "insufficient": 2, "unstable": 3}
#: The interior points: the rank-1 lattice of 7 points with generator (1, 2, 4) (module doc).
LATTICE = (np.outer(np.arange(7), (1, 2, 4)) % 7 + 0.5) / 7.0
#: Largest number of stacked instants (instants × samples) per batch of the analysis.
BATCH_INSTANTS = 2048


def _unit_points() -> np.ndarray:
    """The sample points in the unit cube, in the module doc's order."""
    corners = np.array([[(k >> a) & 1 for a in range(3)] for k in range(8)], float)
    faces = np.full((6, 3), 0.5)
    for a in range(3):
        faces[2 * a, a], faces[2 * a + 1, a] = 0.0, 1.0
    return np.vstack([corners, faces, [[0.5, 0.5, 0.5]], LATTICE])


def _kind(u: np.ndarray) -> str:
    """"vertex", "face centre", "centre" or "interior" of a point ``u`` of the box of the dispersed
    axes (the coordinates of ``u`` on those axes only)."""
    d, ends, half = u.size, int(np.sum((u == 0.0) | (u == 1.0))), int(np.sum(u == 0.5))
    if ends == d:
        return "vertex"
    if half == d:
        return "centre"
    return "face centre" if ends == 1 and half == d - 1 else "interior"


def box_samples(spec: ModeDispersionSpec) -> tuple[np.ndarray, tuple[str, ...]]:
    """(factors (K, 4) on (ω, ζ, slope, gain), readable labels) of the samples of one mode's box.

    The coupling axis is carried by the gain factor at the interior points (the loop sees only the
    product); at its two ends the factors are the given (slope, gain) minima or maxima."""
    u = _unit_points()
    ranges = np.array([spec.frequency, spec.damping,
                       (spec.slope[0] * spec.gain[0], spec.slope[1] * spec.gain[1])], float)
    dispersed = ranges[:, 1] > ranges[:, 0]
    u = np.where(dispersed, u, 0.0)
    x = ranges[:, 0] + u * (ranges[:, 1] - ranges[:, 0])
    if np.all((ranges[:, 0] <= 1.0) & (ranges[:, 1] >= 1.0)):  # the nominal point, when inside the box
        x, u = np.vstack([x, np.ones(3)]), np.vstack([u, np.full(3, np.nan)])
    _, first = np.unique(np.round(x, 12), axis=0, return_index=True)
    keep = np.sort(first)
    out, labels = [], []
    for k in keep:
        f, z, c = x[k]
        end = None if not dispersed[2] else (0 if u[k, 2] == 0.0 else 1 if u[k, 2] == 1.0 else None)
        slope, gain = ((spec.slope[end], spec.gain[end]) if end is not None
                       else (1.0, c) if dispersed[2] else (spec.slope[0], spec.gain[0]))
        out.append((f, z, slope, gain))
        parts = []
        if dispersed[0]:
            parts.append(f"ω {100.0 * (f - 1.0):+.3g} %")
        if dispersed[1]:
            parts.append(f"ζ ×{z:.3g}")
        if dispersed[2]:
            both = spec.slope[1] > spec.slope[0] and spec.gain[1] > spec.gain[0]
            if end is not None and both:
                parts.append(f"slope ×{slope:.3g}, gain ×{gain:.3g}")
            else:
                name = "slope·gain" if both else ("slope" if spec.slope[1] > spec.slope[0] else "gain")
                parts.append(f"{name} ×{c:.3g}")
        labels.append("nominal" if np.isnan(u[k, 0]) else f"{_kind(u[k, dispersed])}: " + ", ".join(parts))
    return np.array(out, float), tuple(labels)


def describe_box(spec: ModeDispersionSpec) -> str:
    """One line: ``"ω −10 … +10 %, ζ ×0.5 … 1.5, slope ×0.9 … 1.1"`` (dispersed parameters only)."""
    parts = []
    f = spec.frequency
    if f[1] > f[0]:
        parts.append(f"ω {100 * (f[0] - 1):+.3g} … {100 * (f[1] - 1):+.3g} %")
    for name, r in (("ζ", spec.damping), ("slope", spec.slope), ("gain", spec.gain)):
        if r[1] > r[0]:
            parts.append(f"{name} ×{r[0]:.3g} … {r[1]:.3g}")
    return ", ".join(parts) or "nominal"


@dataclass(frozen=True)
class ModeFrequencyRange:
    """The frequencies bending mode ``mode`` (1-based) takes [rad/s]: ``nominal`` = (min, max) of
    ωᵢ over the flight, and ``lo``–``hi`` that range widened by the mode's
    ``analysis.mode_dispersions`` frequency factors (equal to ``nominal`` without a box)."""

    mode: int
    lo: float
    hi: float
    nominal: tuple[float, float]

    @property
    def dispersed(self) -> bool:
        """True when the box widens the range."""
        return (self.lo, self.hi) != self.nominal


def mode_frequency_ranges(bend_omega, mode_dispersions=()) -> tuple[ModeFrequencyRange, ...]:
    """One :class:`ModeFrequencyRange` per bending mode of ``bend_omega`` (n, N) [rad/s] (the
    schedule grid; non-finite values ignored, a mode without any finite value skipped), widened by
    the :class:`ModeDispersionSpec` frequency factors of ``mode_dispersions``: the bands the
    Filters tab and the report draw over the chain's Bode plot."""
    boxes = {b.mode: b.frequency for b in mode_dispersions}
    w_all = np.atleast_2d(np.asarray(bend_omega, float))
    out = []
    for j in range(w_all.shape[1]):
        w = w_all[:, j][np.isfinite(w_all[:, j])]
        if not w.size:
            continue
        lo, hi = float(w.min()), float(w.max())
        f_lo, f_hi = boxes.get(j + 1, (1.0, 1.0))
        out.append(ModeFrequencyRange(j + 1, lo * f_lo, hi * f_hi, (lo, hi)))
    return tuple(out)


def dispersed_models(model, mode: int, factors: np.ndarray):
    """The loop model with mode ``mode`` (0-based) dispersed by each row of ``factors`` (K, 4),
    stacked sample after sample: instant i of sample k is row k·n + i (n = ``model.n``)."""
    n, K = model.n, factors.shape[0]
    m = model.select(np.tile(np.arange(n), K))
    rep = np.repeat(np.asarray(factors, float), n, axis=0)
    arrays = {}
    for name, col in (("bend_omega", 0), ("bend_zeta", 1), ("bend_slope_gyro", 2), ("bend_slope_att", 2),
                      ("bend_gain", 3)):
        a = np.array(getattr(m, name), float)
        a[:, mode] *= rep[:, col]
        arrays[name] = a
    return replace(m, warnings=(), **arrays)


@dataclass(frozen=True)
class ModeWorstCase:
    """The worst case over each mode's box, per instant (arrays (n, N); modes without a box hold
    NaN and empty strings, ``dispersed[j]`` False).

    peak_db : the highest |L| figure [dB] (``flex.FlexFigures.peak_db``) over the samples, at
        ``peak_corner`` (a sample label).
    pm_deg : the smallest phase distance [deg] over the samples (+inf where no sample has a region).
    cls : the class of the worst sample (module doc), at ``corner``.
    samples : per mode, the labels of its samples (empty without a box).
    """

    dispersed: np.ndarray
    peak_db: np.ndarray
    peak_corner: np.ndarray
    pm_deg: np.ndarray
    cls: np.ndarray
    corner: np.ndarray
    samples: tuple[tuple[str, ...], ...]

    @property
    def n_modes(self) -> int:
        return int(self.dispersed.size)


def mode_worst_case(model, specs, requirements=None, *, nominal_stable=None, frequency_range=None,
                    grid_options=None, source: str = "project") -> ModeWorstCase | None:
    """The worst case of every mode that has a non-empty box in ``specs``
    (:class:`~gcs_core.project.ModeDispersionSpec`), or None when none has (module doc).

    ``nominal_stable`` (n,) bool is the nominal verdict (a sample that turns an unstable loop stable
    is not the point; one that destabilises a stable loop is class ``unstable``)."""
    from .analysis import analyze_model

    specs = [s for s in specs if not s.empty]
    n, N = model.n, model.n_modes
    for s in specs:
        if not 1 <= s.mode <= N:
            raise InputError(f"mode {s.mode} is not a bending mode of the loop, which has {N}",
                             source=source, key=f"key 'analysis.mode_dispersions[{s.index}].mode'")
    if not specs or n == 0:
        return None
    nominal_stable = np.ones(n, bool) if nominal_stable is None else np.asarray(nominal_stable, bool)
    shape = (n, N)
    peak, pm = np.full(shape, np.nan), np.full(shape, np.nan)
    peak_at, cls, at = (np.full(shape, "", dtype=object) for _ in range(3))
    dispersed = np.zeros(N, bool)
    labels = [()] * N
    per_batch = max(1, BATCH_INSTANTS // n)
    for s in specs:
        j = s.mode - 1
        factors, names = box_samples(s)
        K = factors.shape[0]
        c_k, p_k, d_k = (np.empty((K, n), dtype=t) for t in ("<U12", float, float))
        for a in range(0, K, per_batch):
            b = min(a + per_batch, K)
            r = analyze_model(dispersed_models(model, j, factors[a:b]), requirements, zeros=False,
                              limit_cycle_instants=[], frequency_range=frequency_range, grid_options=grid_options)
            c = r.bend_class[:, j].copy()
            c[~r.stable & np.tile(nominal_stable, b - a)] = "unstable"
            c_k[a:b], p_k[a:b] = c.reshape(b - a, n), r.bend_peak_db[:, j].reshape(b - a, n)
            d_k[a:b] = r.bend_pm_deg[:, j].reshape(b - a, n)
        rank = np.vectorize(CLASS_SEVERITY.__getitem__, otypes=[int])(c_k)
        worst = np.lexsort((p_k, -d_k, rank), axis=0)[-1]
        top = np.argmax(p_k, axis=0)
        cols = np.arange(n)
        names = np.array(names, dtype=object)
        peak[:, j], peak_at[:, j] = p_k[top, cols], names[top]
        pm[:, j] = np.min(d_k, axis=0)
        cls[:, j], at[:, j] = c_k[worst, cols], names[worst]
        dispersed[j] = True
        labels[j] = tuple(names)
    return ModeWorstCase(dispersed, peak, peak_at, pm, cls.astype(str), at, tuple(labels))


def worst_case_columns(mw: ModeWorstCase | None) -> dict:
    """The ``bendN_worst_*`` columns of ``stability.csv`` (modes with a box only)."""
    cols = {}
    if mw is None:
        return cols
    for j in np.flatnonzero(mw.dispersed):
        b = f"bend{j + 1}_worst"
        cols[f"{b}_peak_db"] = mw.peak_db[:, j]
        cols[f"{b}_peak_corner"] = mw.peak_corner[:, j]
        cols[f"{b}_pm_deg"] = mw.pm_deg[:, j]
        cols[f"{b}_class"] = mw.cls[:, j]
        cols[f"{b}_corner"] = mw.corner[:, j]
    return cols
