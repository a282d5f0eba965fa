"""The tuner: a bounded search of Q/R, the design instant and the tunable filter parameters for a
design that meets every requirement (``docs/tuning.md``).

Search, in the unit cube of :mod:`.space`, within ``max_evals`` evaluations (:mod:`.evaluate`):

1. the project's own design, **full** evaluation (the starting figures; its failing and
   nearly-failing instants join the instants the fast evaluations check);
2. a **screen**: a scrambled Sobol sample of ``screen`` points over the cube (fixed seed: the same
   run gives the same points) plus, per parameter, the two points halfway to its bounds;
3. a bounded **Nelder–Mead** (``scipy.optimize.minimize``) from the best point, simplex edge
   ``SIMPLEX_STEP``, restarted from the best point with a smaller edge when it converges.

The search minimises the violation with a safety margin (``margin``, normalised: every
requirement met with that much to spare, so that the design kept is not on an edge).  A fast
evaluation that meets the margin is confirmed by a full one; the tuner stops at the first design
that passes the full verdict with the margin, else returns the best fully-evaluated design
(``met`` says whether it passes every requirement).  A new best fast design also gets a full
evaluation when ``FULL_EVERY`` fast ones have run since the last full one.  A full evaluation that
fails adds its failing instants to the instants of the fast ones, so the search does not come back
to them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .evaluate import Evaluation, evaluate, search_instants
from .objective import BoundingRequirement
from .space import SearchSpace, search_space

__all__ = ["TuneProgress", "TuneResult", "tune", "DEFAULT_MARGIN", "SIMPLEX_STEP"]

#: The safety margin of the search (normalised slack, e.g. 0.02 = 2 % of a margin's requirement).
DEFAULT_MARGIN = 0.02
#: The first Nelder–Mead simplex edge in the unit cube.
SIMPLEX_STEP = 0.15
#: Instants checked by the fast evaluations' mode-dispersion worst case (before the failing ones).
SEARCH_INSTANTS = 40
#: The nearly-failing instants of a full evaluation added per requirement.
NEAR_INSTANTS = 3
#: A new best fast design this many fast evaluations after the last full one gets a full one.
FULL_EVERY = 20


@dataclass(frozen=True)
class TuneProgress:
    """Reported after each design: evaluations done, the budget, the best violation so far
    (0 when met) and whether that best design meets every requirement."""

    evaluations: int
    max_evals: int
    best_violation: float
    best_met: bool


@dataclass(frozen=True)
class TuneResult:
    """The outcome of :func:`tune`.

    project : the best :class:`~gcs_core.project.Project` (its ``tune`` ranges kept), None when
        no design could be evaluated; design_result, stability, performance: its figures (full
        evaluation).
    met : it meets every requirement (the verdict of ``gcs run``); violation: its total
        violation (0 when met, :mod:`.objective`).
    values : parameter key → value of the best design; start_values the project's.
    bounding : the "bounded by" table (:class:`~.objective.BoundingRequirement`, the most
        limiting first); start_bounding the same for the starting design.
    history : one dict per evaluation (``tune_history.csv``).
    cancelled : the ``cancel`` callback stopped the search.
    evaluations, seconds, designs_per_s : evaluations done, wall time [s], their ratio.
    """

    project: object
    met: bool
    violation: float
    values: dict
    start_values: dict
    bounding: tuple[BoundingRequirement, ...]
    start_bounding: tuple[BoundingRequirement, ...]
    history: tuple[dict, ...]
    cancelled: bool
    evaluations: int
    seconds: float
    design_result: object = field(default=None, repr=False)
    stability: object = field(default=None, repr=False)
    performance: dict | None = field(default=None, repr=False)

    @property
    def designs_per_s(self) -> float:
        return self.evaluations / self.seconds if self.seconds > 0 else float("nan")

    @property
    def Q(self) -> tuple[float, float, float]:
        """The diagonal of the best design's Q."""
        q = np.array(self.project.data["lq"]["Q"], float)
        return tuple(float(x) for x in (q if q.ndim == 1 else np.diag(q)))

    @property
    def R(self) -> float:
        return float(self.project.data["lq"]["R"])

    def to_pandas(self):
        """``tune_history.csv``: one row per evaluation."""
        import pandas as pd

        return pd.DataFrame(list(self.history))

    def bounding_frame(self):
        """``tune_bounds.csv``: the "bounded by" table of the best design."""
        import pandas as pd

        return pd.DataFrame([b.row() for b in self.bounding])

    def summary(self) -> str:
        vals = ", ".join(f"{k} = {v:.4g}" for k, v in self.values.items())
        rate = f"{self.evaluations} designs in {self.seconds:.1f} s ({self.designs_per_s:.2f} designs/s)"
        stop = " (cancelled)" if self.cancelled else ""
        if self.project is None:
            return f"no design could be evaluated{stop}: {rate}"
        if self.met:
            return f"design meeting every requirement found{stop}: {vals}; {rate}"
        return (f"NO design meets every requirement{stop}; the best found (violation {self.violation:.3g}) has "
                f"{vals}; {rate}")


class _Stop(Exception):
    pass


def _failing_instants(ev: Evaluation, near: int = NEAR_INSTANTS) -> np.ndarray:
    """Instant indices where a stability requirement fails, plus the ``near`` lowest-slack
    instants of each per-instant requirement."""
    out = []
    n = ev.stability.n if ev.stability is not None else 0
    for r in ev.slacks:
        s = np.asarray(r.normalized, float)
        if s.size != n or n == 0:
            continue
        out.append(np.flatnonzero(s < 0))
        out.append(np.argsort(s, kind="stable")[:near])
    return np.unique(np.concatenate(out)) if out else np.zeros(0, int)


def _history_row(i: int, phase: str, space: SearchSpace, values: dict, ev: Evaluation, margin: float) -> dict:
    row = {"evaluation": i, "phase": phase, "full": bool(ev.full)}
    row.update(values)
    row["R"] = float(space.project.data["lq"]["R"])
    if ev.design_result is not None:
        lq = ev.design_result.lq
        row.update(KP=lq.KP, KI=lq.KI, KD=lq.KD, zeta=lq.zeta, omega_d=lq.omega_d, p0=lq.p0)
    rows = ev.bounding
    row["violation"] = ev.violation()
    row["search_violation"] = ev.violation(margin)
    row["met"] = bool(ev.met)
    row["failed"] = ";".join(b.name for b in rows if not b.met)
    row["bounded_by"] = rows[0].name if rows else ""
    row["min_normalized_slack"] = rows[0].normalized if rows else float("nan")
    for r in ev.slacks:
        w = r.worst()
        if r.key in ("gm_low_db", "gm_high_db", "pm_deg", "delay_margin_s"):
            row[f"min_{r.key}"] = w.value
        row[f"slack_{r.key}"] = w.normalized
    row["seconds"] = ev.seconds
    row["error"] = ev.error
    return row


def tune(project, *, max_evals: int = 200, progress=None, cancel=None, design_time=None,
         margin: float = DEFAULT_MARGIN, screen: int = 16, database=None) -> TuneResult:
    """Search Q/R, the design instant and the project's tunable filter parameters for a design
    that meets every requirement (module doc).

    ``progress(TuneProgress)`` is called after each design; ``cancel() -> bool`` is checked
    between designs (when True the search stops and returns the best design so far, with
    ``cancelled`` set).  ``design_time``: None (default window), False (fixed) or (min, max) [s]
    (:func:`.space.search_space`).  At most ``max_evals`` designs are evaluated, plus one full
    check of the best fast design when the budget ends before it was confirmed.
    """
    from scipy.optimize import minimize
    from scipy.stats import qmc

    from ..errors import InputError
    from ..pipeline import load_database

    if max_evals < 1:
        raise InputError("max_evals must be ≥ 1", key="max_evals")
    db = load_database(project) if database is None else database
    space = search_space(project, db, design_time=design_time)
    t0 = time.perf_counter()
    history: list[dict] = []
    cache: dict = {}
    state = {"best_full": None, "best_fast": None, "cancelled": False,
             "instants": np.zeros(0, int), "n": None, "since_full": 0}

    def report():
        if progress is not None:
            b, f = state["best_full"], state["best_fast"]
            v = min(b.violation() if b is not None else np.inf, f[0].violation() if f is not None else np.inf)
            progress(TuneProgress(len(history), max_evals, float(v), bool(b.met) if b is not None else False))

    def run(u, phase, full=False) -> Evaluation:
        if cancel is not None and cancel():
            state["cancelled"] = True
            raise _Stop
        if len(history) >= max_evals:
            raise _Stop
        u = np.clip(np.asarray(u, float), 0.0, 1.0)
        values = space.values(u)
        try:
            cand = space.candidate(u)
        except InputError as exc:
            ev = Evaluation(None, None, None, None, (), False, full, 0.0, error=str(exc))
        else:
            ev = evaluate(cand, db, instants=None if full or state["n"] is None else state["instants"])
        history.append(_history_row(len(history) + 1, phase, space, values, ev, margin))
        if ev.stability is not None and state["n"] is None:
            state["n"] = ev.stability.n
            state["instants"] = search_instants(ev.stability.n, SEARCH_INSTANTS)
        if ev.full and not ev.error:
            if ev.stability is not None:
                state["instants"] = np.union1d(state["instants"], _failing_instants(ev))
            b = state["best_full"]
            if b is None or _better(ev, b, margin):
                state["best_full"], state["best_full_u"] = ev, u
        elif not ev.error:
            b = state["best_fast"]
            if b is None or ev.violation(margin) < b[0].violation(margin):
                state["best_fast"] = (ev, u)
        report()
        return ev

    def confirmed(ev: Evaluation) -> bool:
        return ev.full and ev.met and ev.violation(margin) == 0.0

    def objective(u, phase):
        u = np.clip(np.asarray(u, float), 0.0, 1.0)
        key = tuple(np.round(u, 6))
        if key in cache:
            return cache[key]
        ev = run(u, phase)
        v = ev.violation(margin)
        state["since_full"] += 1
        if not ev.full and (v == 0.0 or (state["since_full"] >= FULL_EVERY and state["best_fast"] is not None
                                         and state["best_fast"][0] is ev)):
            # meets the margin on the search's instants, or the best for a while: the full verdict,
            # whose failing instants join the fast evaluations'
            full = run(u, "verify", full=True)
            state["since_full"] = 0
            if confirmed(full):
                raise _Stop
            v = full.violation(margin)
        elif confirmed(ev):
            raise _Stop
        v = float(min(v, 1e6))
        cache[key] = v
        return v

    u0 = space.start()
    first = None
    try:
        first = run(u0, "start", full=True)
        if confirmed(first):
            raise _Stop
        cache[tuple(np.round(u0, 6))] = first.violation(margin)
        if space.dim:
            pts = [np.where(np.arange(space.dim) == i, 0.5 * (u0[i] + b), u0)
                   for i in range(space.dim) for b in (0.0, 1.0)]
            if screen > 0:
                pts += list(qmc.Sobol(space.dim, scramble=True, seed=20261216).random(int(screen)))
            for p in pts:
                objective(p, "screen")
            step = SIMPLEX_STEP
            while True:
                done = len(history)
                best_u = min(cache, key=cache.get)
                x = np.array(best_u)
                simplex = np.vstack([x] + [np.clip(x + step * e if x[i] + step <= 1 else x - step * e, 0, 1)
                                           for i, e in enumerate(np.eye(space.dim))])
                minimize(objective, x, args=("search",), method="Nelder-Mead", bounds=[(0.0, 1.0)] * space.dim,
                         options={"maxfev": max_evals, "xatol": 2e-3, "fatol": 1e-6, "initial_simplex": simplex})
                if len(history) == done:  # converged onto points already evaluated
                    break
                step = max(step / 2.0, 0.02)
    except _Stop:
        pass
    # the best fast design may not have had its full check (a budget that ended first)
    bf = state["best_fast"]
    bfull = state["best_full"]
    if bf is not None and (bfull is None or bf[0].violation(margin) < bfull.violation(margin)) and not (
            bfull is not None and confirmed(bfull)):
        ev = evaluate(bf[0].project, db)
        history.append(_history_row(len(history) + 1, "verify", space, space.values(bf[1]), ev, margin))
        if bfull is None or _better(ev, bfull, margin):
            bfull = ev
            state["best_full"], state["best_full_u"] = ev, bf[1]
        report()
    seconds = time.perf_counter() - t0
    start_rows = first.bounding if first is not None else ()
    if bfull is None:
        return TuneResult(None, False, float("inf"), {}, space.values(u0), (), start_rows, tuple(history),
                          state["cancelled"], len(history), seconds)
    return TuneResult(bfull.project, bool(bfull.met), float(bfull.violation()), space.values(state["best_full_u"]),
                      space.values(u0), bfull.bounding, start_rows, tuple(history), state["cancelled"],
                      len(history), seconds, bfull.design_result, bfull.stability, bfull.performance)


def _better(a: Evaluation, b: Evaluation, margin: float) -> bool:
    """a is a better full design than b: met first, then the smaller violation with the margin."""
    return (a.met, -a.violation(margin)) > (b.met, -b.violation(margin))
