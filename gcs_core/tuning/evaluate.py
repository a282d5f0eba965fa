"""One design of the tuner: steps 1–4 of a candidate project and its requirement slacks
(``docs/tuning.md`` § evaluation).

Two depths:

* **full** (``instants=None``): exactly the verdict of ``gcs run`` — :func:`gcs_core.stability.analyze`
  (the worst case over ``analysis.mode_dispersions`` at every instant, the sampled-data analysis
  with ``controller.sample_s``) and every scenario simulated;
* **fast** (``instants`` given): the nominal analysis at every instant, but the mode-dispersion
  worst case (about 20 box samples per mode, most of the cost of a full analysis) only at the
  given instant indices; the simulation is the same.  The tuner searches with it and confirms
  every design it keeps with a full evaluation.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..errors import GCSError
from .objective import bounding_rows, performance_slacks, stability_slacks, violation

__all__ = ["Evaluation", "evaluate", "search_instants"]


@dataclass(frozen=True)
class Evaluation:
    """A candidate design and its figures.

    project, design_result, stability (``StabilityResult``), performance (the ``performance.json``
    dict) are None where the step failed (``error`` then holds the one-line message);
    ``slacks`` the requirements (:mod:`.objective`); ``met`` the verdict (every requirement met:
    for a fast evaluation, at the instants it looked at); ``full`` whether it is a full evaluation;
    ``seconds`` its wall time."""

    project: object
    design_result: object
    stability: object
    performance: dict | None
    slacks: tuple
    met: bool
    full: bool
    seconds: float
    error: str = ""

    def violation(self, margin: float = 0.0) -> float:
        """The total violation (:func:`.objective.violation`); ``inf`` for a design that failed."""
        return np.inf if self.error else violation(self.slacks, margin)

    @property
    def bounding(self):
        return bounding_rows(self.slacks) if not self.error else ()


def search_instants(n: int, target: int = 60) -> np.ndarray:
    """Every k-th instant index of n (k = ⌈n/target⌉), the last one included."""
    k = max(1, int(np.ceil(n / max(target, 1))))
    return np.unique(np.append(np.arange(0, n, k), n - 1)) if n else np.zeros(0, int)


def evaluate(project, database, *, instants=None) -> Evaluation:
    """Design, analyse and simulate ``project`` (its ``database`` already loaded); see the module
    doc for ``instants``.  Bad parameters (a :class:`~gcs_core.errors.GCSError` anywhere) give an
    evaluation with ``error`` set, not an exception."""
    from ..pipeline import design
    from ..stability import analyze
    from ..stability.flex_dispersion import mode_worst_case

    t0 = time.perf_counter()
    try:
        d = design(project, database)
        if instants is None:
            st = analyze(d, zeros=False, limit_cycle_instants=[])
            slacks = stability_slacks(st)
            met = st.passed
        else:
            idx = np.asarray(instants, int)
            st = analyze(d, zeros=False, limit_cycle_instants=[], mode_dispersions=False)
            mw = mode_worst_case(st.model.select(idx), project.analysis.mode_dispersions, project.requirements,
                                 nominal_stable=st.stable[idx], frequency_range=project.analysis.frequency_range,
                                 source=project.source)
            slacks = stability_slacks(st, mw, idx) if mw is not None else stability_slacks(st)
            met = None
        perf = {"scenarios": [], "pass": True}
        if project.scenarios:
            from ..simulation import simulate

            perf = simulate(d).performance
        slacks = tuple(slacks) + tuple(performance_slacks(perf))
        if met is None:
            met = all(float(np.min(r.normalized)) >= 0 for r in slacks if np.asarray(r.normalized).size)
        else:
            met = bool(met and perf["pass"])
        return Evaluation(project, d, st, perf, slacks, bool(met), instants is None, time.perf_counter() - t0)
    except GCSError as exc:
        return Evaluation(project, None, None, None, (), False, instants is None, time.perf_counter() - t0,
                          error=str(exc))

