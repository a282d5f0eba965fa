"""Robustness cases: trajectory time shifts and coefficient dispersions (paper § 4.2).

A *time shift* Δt evaluates the vehicle (rigid plant and bending modes) at t + Δt while the
flight software (gains, integrator windows, filter chain) stays on t (the shift between the real and the
anticipated trajectory; ``model.shifted_loop_model``); a *dispersion* scales M_α and M_β of the
vehicle by the given factors.  The cases come from ``analysis.time_shifts_s`` and
``analysis.dispersions`` ([{"name", "M_alpha", "M_beta"}]).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import threads
from .analysis import StabilityResult, analyze

__all__ = ["RobustnessCase", "RobustnessResult", "robustness_cases", "run_robustness", "analyze_with_robustness"]


@dataclass(frozen=True)
class RobustnessCase:
    """``name``; ``time_shift_s`` [s]; ``scale`` (column → factor)."""

    name: str
    time_shift_s: float = 0.0
    scale: tuple = ()


@dataclass(frozen=True)
class RobustnessResult:
    """One :class:`StabilityResult` per case (``results``, same order as ``cases``)."""

    cases: tuple[RobustnessCase, ...]
    results: tuple[StabilityResult, ...]

    def to_pandas(self):
        """Long table: case, time_shift_s, M_alpha/M_beta factors, then the stability.csv columns."""
        import pandas as pd

        frames = []
        for c, r in zip(self.cases, self.results):
            df = r.to_pandas()
            sc = dict(c.scale)
            df.insert(0, "M_beta_factor", sc.get("M_beta", 1.0))
            df.insert(0, "M_alpha_factor", sc.get("M_alpha", 1.0))
            df.insert(0, "time_shift_s", c.time_shift_s)
            df.insert(0, "case", c.name)
            frames.append(df)
        return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()

    def summary_frame(self):
        """One row per case: stable everywhere, the smallest margins and where, all requirements met."""
        import pandas as pd

        rows = []
        for c, r in zip(self.cases, self.results):
            row = {"case": c.name, "time_shift_s": c.time_shift_s, "all_stable": bool(np.all(r.stable)),
                   "passed": r.passed}
            for k, (v, t) in r.minima().items():
                row[f"min_{k}"] = v
                row[f"t_min_{k}"] = t
            rows.append(row)
        return pd.DataFrame(rows)


def robustness_cases(project) -> tuple[RobustnessCase, ...]:
    """The cases the project asks for (``analysis.time_shifts_s`` and ``analysis.dispersions``)."""
    an = project.analysis
    cases = [RobustnessCase(f"shift {dt:+g} s", time_shift_s=float(dt)) for dt in an.time_shifts]
    for i, d in enumerate(an.dispersions):
        scale = tuple((k, float(d[k])) for k in ("M_alpha", "M_beta") if k in d)
        name = d.get("name") or "dispersion " + ", ".join(f"{k}×{v:g}" for k, v in scale) or f"dispersion {i + 1}"
        cases.append(RobustnessCase(name, scale=scale))
    return tuple(cases)


def _case_calls(design_result, cases, kw):
    kw = {"zeros": False, **kw}
    return [lambda c=c: analyze(design_result, time_shift_s=c.time_shift_s, scale=dict(c.scale) or None, **kw)
            for c in cases]


def run_robustness(design_result, cases=None, **kw) -> RobustnessResult:
    """:func:`analyze` for each case (default: the project's; zeros left out unless ``kw`` says),
    the cases at the same time (:func:`gcs_core.threads.concurrently`); ``kw`` goes to ``analyze``."""
    cases = robustness_cases(design_result.project) if cases is None else tuple(cases)
    return RobustnessResult(cases, tuple(threads.concurrently(_case_calls(design_result, cases, kw))))


def analyze_with_robustness(design_result, cases=None, **kw) -> tuple[StabilityResult, RobustnessResult]:
    """(``analyze(design_result, **kw)``, ``run_robustness(design_result, cases, **kw)``), all the
    analyses at the same time: what ``gcs analyze`` and ``gcs run`` report."""
    cases = robustness_cases(design_result.project) if cases is None else tuple(cases)
    results = threads.concurrently([lambda: analyze(design_result, **kw)] + _case_calls(design_result, cases, kw))
    return results[0], RobustnessResult(cases, tuple(results[1:]))
