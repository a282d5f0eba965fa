"""GCS step 4: time-domain performance evaluation (``docs/simulation.md``).

* :mod:`.scenario` parses the project's ``scenarios`` into frozen dataclasses (SI units).
* :mod:`.wind` wind profile, 1-cosine gust, Dryden turbulence; :mod:`.faults` sensor faults
  (noise per sensor sample or as a density); :mod:`.disturbance` disturbance moments and the
  trim nozzle angle.
* :mod:`.simulator` the batched simulator: :func:`simulate_batch` (n_runs runs at once, per-run
  dispersions in a :class:`RunSet`) → :class:`SimulationResult`; :mod:`.segments` where it
  evaluates the time-varying plant; :mod:`.kernel` its compiled step loop (:mod:`.reference` the
  numpy oracle); :mod:`.expm` the batched matrix exponential.
* :mod:`.indexes` performance indexes and verdicts (``performance.json``).
"""

from dataclasses import dataclass

from .indexes import performance, scenario_performance, step_indexes
from .scenario import Scenario, parse_scenario, parse_scenarios
from .simulator import RunSet, SimulationResult, foh_discretize, simulate_batch

__all__ = ["Scenario", "parse_scenario", "parse_scenarios", "RunSet", "SimulationResult", "simulate",
           "simulate_batch", "foh_discretize", "performance", "scenario_performance", "step_indexes",
           "PerformanceResult", "responses_frame", "responses_arrays"]


@dataclass(frozen=True)
class PerformanceResult:
    """Every scenario of a project simulated once (nominal): ``sims`` (one
    :class:`SimulationResult` per scenario) and ``performance`` (the ``performance.json`` dict:
    ``{"scenarios": [...], "pass": bool}``)."""

    sims: tuple
    performance: dict

    @property
    def passed(self) -> bool:
        return bool(self.performance["pass"])

    def to_pandas(self):
        """One row per scenario with the indexes (no verdict details)."""
        import pandas as pd

        rows = [{k: v for k, v in e.items() if k != "verdict"} for e in self.performance["scenarios"]]
        return pd.DataFrame(rows)


def simulate(design_result, scenarios=None, *, progress=None, **kw) -> PerformanceResult:
    """GCS step 4 on a :class:`~gcs_core.pipeline.DesignResult`: simulate every scenario of the
    project (or the given :class:`Scenario` list), one nominal run each, and evaluate the indexes.

    ``progress`` wraps the scenario iterable (e.g. :func:`gcs_core.cli.common.progress`); other
    keywords go to :func:`simulate_batch`.
    """
    scenarios = parse_scenarios(design_result.project) if scenarios is None else tuple(scenarios)
    it = scenarios if progress is None else progress(scenarios, total=len(scenarios), desc="simulate")
    sims = tuple(simulate_batch(design_result, sc, **kw) for sc in it)
    return PerformanceResult(sims, scenario_performance(sims, design_result.project.requirements))


def responses_frame(sim, run: int = 0):
    """``responses.csv`` content of one scenario (degrees)."""
    return sim.to_pandas(run)


def responses_arrays(sims) -> dict:
    """``responses.npz`` content for many scenarios: ``<name>/t_s`` and ``<name>/<signal>_deg``."""
    out = {}
    for s in sims:
        df = s.to_pandas(0)
        for col in df.columns:
            out[f"{s.scenario.name}/{col}"] = df[col].to_numpy()
    return out
