"""The tuner's search space (``docs/tuning.md`` § what is searched).

* **Q relative to R.**  The LQ gains depend on Q and R only through Q/R (the Riccati solution
  scales with R, and K = R⁻¹BᵀP), so R stays the project's and the three diagonal weights of Q are
  searched, in log space, over [Q/100, 100·Q] of the project's (a zero weight starts at 10⁻³·R).
  A full 3×3 Q keeps its off-diagonal terms.
* **The design instant** ``lq.design_time`` [s], linear, over ``design_time`` = (min, max): by
  default the window ``DESIGN_TIME_WINDOW_S`` either side of the project's design instant (max Qα
  unless it gives a time), cut to the schedule; ``False`` keeps it fixed.
* **Filter parameters** the project marks tunable (``"tune": {"min": …, "max": …}``,
  :func:`gcs_core.model.filters.tunable_parameters`), log space for frequencies.

The search runs in the unit cube: u ∈ [0, 1]ᵈ maps to each parameter's range, linearly or in log.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

__all__ = ["SearchParameter", "SearchSpace", "search_space", "DESIGN_TIME_WINDOW_S", "Q_DECADES"]

#: Half-width of the default design-instant window [s].
DESIGN_TIME_WINDOW_S = 20.0
#: Decades either side of the project's Q weights.
Q_DECADES = 2.0
#: The key of the design-instant range in errors (``gcs tune --design-time``).
DESIGN_TIME_KEY = "option '--design-time'"


@dataclass(frozen=True)
class SearchParameter:
    """One searched parameter: ``key`` (``lq.Q[0]``, ``lq.design_time``, ``filters[0].zeta_pole``, …),
    the project's ``value``, the range [``min``, ``max``], searched in log space when ``log``."""

    key: str
    value: float
    min: float
    max: float
    log: bool

    def to_unit(self, x: float) -> float:
        if self.log:
            return float((np.log(x) - np.log(self.min)) / (np.log(self.max) - np.log(self.min)))
        return float((x - self.min) / (self.max - self.min))

    def from_unit(self, u: float) -> float:
        u = float(np.clip(u, 0.0, 1.0))
        if self.log:
            return float(np.exp(np.log(self.min) + u * (np.log(self.max) - np.log(self.min))))
        return float(self.min + u * (self.max - self.min))


@dataclass(frozen=True)
class SearchSpace:
    """The parameters of a project's search and how to build the candidate project of a point."""

    project: object
    parameters: tuple[SearchParameter, ...]

    @property
    def dim(self) -> int:
        return len(self.parameters)

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(p.key for p in self.parameters)

    def start(self) -> np.ndarray:
        """The project's own point in the unit cube."""
        return np.array([p.to_unit(p.value) for p in self.parameters])

    def values(self, u) -> dict:
        """Parameter key → value at the unit point ``u``."""
        return {p.key: p.from_unit(x) for p, x in zip(self.parameters, np.asarray(u, float))}

    def project_data(self, values: dict) -> dict:
        """A deep copy of the project's dict with ``values`` set (filter parameters through
        :func:`gcs_core.model.filters.with_parameters`, which keeps their ``tune`` ranges)."""
        data = copy.deepcopy(self.project.data)
        lq = data["lq"]
        q = np.array(lq["Q"], float)
        for i in range(3):
            k = f"lq.Q[{i}]"
            if k in values:
                if q.ndim == 1:
                    q[i] = values[k]
                else:
                    q[i, i] = values[k]
        lq["Q"] = q.tolist()
        if "lq.design_time" in values:
            lq["design_time"] = float(values["lq.design_time"])
        filt = {k: v for k, v in values.items() if not k.startswith("lq.")}
        if filt:
            from ..model.filters import with_parameters

            data = with_parameters(data, filt)
        return data

    def candidate(self, u):
        """The :class:`~gcs_core.project.Project` of the unit point ``u`` (raises
        :class:`~gcs_core.errors.InputError` when the values make an invalid project)."""
        from ..project import parse_project

        p = self.project
        return parse_project(self.project_data(self.values(u)), path=p.path, base_dir=p.base_dir,
                             strict_paths=p.strict_paths)


def _filter_parameters(project) -> tuple[SearchParameter, ...]:
    from ..model.filters import tunable_parameters

    return tuple(SearchParameter(t.key, float(t.value), float(t.min), float(t.max), bool(t.log))
                 for t in tunable_parameters(project))


def search_space(project, database, *, design_time=None) -> SearchSpace:
    """The search space of ``project`` (module doc).  ``design_time``: None for the default
    window, ``False`` to keep the design instant, or (min, max) [s] inside the database."""
    from ..design.weights import parse_q
    from ..pipeline import design_instant, schedule_window

    R = float(project.data["lq"]["R"])
    q = np.diag(parse_q(project.data["lq"]["Q"], source=project.source)).copy()
    params = []
    for i, qi in enumerate(q):
        v = qi if qi > 0 else 1e-3 * R
        params.append(SearchParameter(f"lq.Q[{i}]", float(v), float(v * 10 ** -Q_DECADES),
                                      float(v * 10 ** Q_DECADES), True))
    if design_time is not False:
        t_d = design_instant(project, database)
        lo_db, hi_db = float(database.t_s[0]), float(database.t_s[-1])
        if design_time is None:
            a, b = schedule_window(project)
            lo, hi = max(a, t_d - DESIGN_TIME_WINDOW_S), min(b, t_d + DESIGN_TIME_WINDOW_S)
        else:
            lo, hi = (float(x) for x in design_time)
            if not (np.isfinite(lo) and np.isfinite(hi)):
                raise InputError(f"the design-time range must be finite (got {lo:g}:{hi:g})",
                                 source=project.source, key=DESIGN_TIME_KEY)
            if lo >= hi:
                raise InputError(f"tune min must be < max (got min {lo:g} s ≥ max {hi:g} s)",
                                 source=project.source, key=DESIGN_TIME_KEY)
            if lo < lo_db or hi > hi_db:
                raise InputError(f"the design-time range [{lo:g}, {hi:g}] s is outside the database time range "
                                 f"[{lo_db:g}, {hi_db:g}] s", source=project.source, key=DESIGN_TIME_KEY)
        if hi > lo:
            params.append(SearchParameter("lq.design_time", float(np.clip(t_d, lo, hi)), lo, hi, False))
    params.extend(_filter_parameters(project))
    return SearchSpace(project, tuple(params))
