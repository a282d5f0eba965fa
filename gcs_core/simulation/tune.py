"""Automatic Q/R iteration (paper section 3.4: "Q and R are adjusted until the performance
indexes are inside an admissible range").

The LQ gains only depend on Q/R, so the search runs over the three diagonal weights relative to
R, in log space: p = log10(diag(Q)/R), R kept at the project's value.  Search: a coarse grid
(factors 0.1, 1, 10 per weight around the project's Q, the project's own point first), then
``scipy.optimize`` Nelder–Mead from the best point, all bounded by ``max_iter`` evaluations.
Each evaluation designs (steps 1–2), checks the stability margins over the whole flight
(step 3, ``margins_fn``) and simulates every scenario (step 4).  The objective is the total
normalised requirement violation (0 when every requirement is met); the search stops at the
first design that meets every requirement.
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass

import numpy as np

from ..errors import GCSError
from ..project import parse_project

__all__ = ["TuneResult", "tune", "stability_minima", "violation"]

#: Penalty of an unstable (or diverged, or failed) design.
BIG = 10.0


def stability_minima(design_result) -> dict:
    """Minimum margins over the flight from :func:`gcs_core.stability.analyze`:
    ``{"gm_low_db", "gm_high_db", "pm_deg", "stable"}``.  The rigid margins only: the worst case
    over ``analysis.mode_dispersions`` (flex figures, which these minima do not hold) is skipped."""
    from ..stability import analyze

    st = analyze(design_result, zeros=False, limit_cycle_instants=[], mode_dispersions=False)
    m = st.minima()
    return {"gm_low_db": m["gm_low_db"][0], "gm_high_db": m["gm_high_db"][0], "pm_deg": m["pm_deg"][0],
            "stable": bool(np.all(st.stable))}


def violation(margins: dict | None, perf: dict, req) -> tuple[float, dict]:
    """Total normalised violation and its parts (0 ⇔ every requirement met)."""
    parts = {}
    if margins is not None:
        if not margins.get("stable", True):
            parts["unstable"] = BIG
        for k in ("gm_low_db", "gm_high_db", "pm_deg"):
            r = getattr(req, k)
            if r is not None and r > 0:
                v = margins[k]
                parts[k] = 0.0 if v >= r else (BIG if not np.isfinite(v) else (r - v) / r)
    for e in perf["scenarios"]:
        for name, ver in e["verdict"].items():
            if ver["pass"]:
                continue
            key = f"{e['scenario']}:{name}"
            val, r = ver["value"], ver["required"]
            if name == "stable" or val is None:
                parts[key] = BIG
            elif name == "rise_time_s":
                lo, hi = r
                parts[key] = (max(lo - val, val - hi, 0.0) / (hi - lo)) + 0.01
            elif name == "nozzle_max_deg":
                parts[key] = max(val - r, 0.0) / r + (0.5 if e["saturated"] else 0.0) + 0.01
            else:
                parts[key] = max(val - r, 0.0) / max(abs(r), 1e-9) + 0.01
    return float(sum(parts.values())), parts


@dataclass(frozen=True)
class TuneResult:
    """Outcome of :func:`tune`: the best Q (diagonal) and R, whether it meets every requirement,
    the best design, project and performance, and the history of every iteration."""

    Q: tuple[float, float, float]
    R: float
    met: bool
    violation: float
    project: object
    design_result: object
    performance: dict
    margins: dict | None
    history: tuple[dict, ...]

    def to_pandas(self):
        """``tune_history.csv``: one row per iteration."""
        import pandas as pd

        return pd.DataFrame(list(self.history))

    def summary(self) -> str:
        q = ", ".join(f"{v:.4g}" for v in self.Q)
        if self.met:
            return f"design meeting every requirement found after {len(self.history)} iterations: Q = [{q}], R = {self.R:.4g}"
        return (f"NO design meets every requirement after {len(self.history)} iterations; the best found "
                f"(violation {self.violation:.3g}) has Q = [{q}], R = {self.R:.4g}")


def _with_q(project, q, R):
    data = copy.deepcopy(project.data)
    data["lq"]["Q"] = [float(v) for v in q]
    data["lq"]["R"] = float(R)
    return parse_project(data, path=project.path, base_dir=project.base_dir, strict_paths=project.strict_paths)


def tune(project, *, max_iter: int = 40, margins_fn=stability_minima, grid: bool = True,
         progress=None) -> TuneResult:
    """Search diagonal Q (R fixed) for a design that meets every requirement of ``project``.

    ``margins_fn(design_result) -> {"gm_low_db", "gm_high_db", "pm_deg", "stable"}`` gives the
    minimum margins over the flight (``None`` skips the stability check).  At most ``max_iter``
    designs are evaluated; ``progress(i, max_iter)`` is called after each.
    """
    from scipy.optimize import minimize

    from ..design.weights import parse_q
    from ..pipeline import design, load_database
    from . import simulate

    req = project.requirements
    R = float(project.data["lq"]["R"])
    q0 = np.diag(parse_q(project.data["lq"]["Q"], source=project.source)).copy()
    q0 = np.where(q0 > 0, q0, 1e-3 * R)
    p0 = np.log10(q0 / R)
    db = load_database(project)
    history: list[dict] = []
    best = {"v": np.inf}
    cache = {}

    class _Done(Exception):
        pass

    def evaluate(p):
        key = tuple(np.round(p, 6))
        if key in cache:
            return cache[key]
        if len(history) >= max_iter:
            raise _Done
        q = R * 10.0 ** np.asarray(p)
        row = {"iteration": len(history) + 1, "Q1": q[0], "Q2": q[1], "Q3": q[2], "R": R}
        try:
            proj = _with_q(project, q, R)
            design_result = design(proj, db)
            lq = design_result.lq
            row.update(KP=lq.KP, KI=lq.KI, KD=lq.KD, zeta=lq.zeta, omega_d=lq.omega_d, p0=lq.p0)
            margins = margins_fn(design_result) if margins_fn is not None else None
            if margins is not None:
                row.update({f"min_{k}": margins[k] for k in ("gm_low_db", "gm_high_db", "pm_deg")},
                           stable=margins["stable"])
            perf = simulate(design_result).performance
            for e in perf["scenarios"]:
                for k in ("rise_time_s", "overshoot_pct", "max_nozzle_deg", "max_attitude_error_deg"):
                    row[f"{e['scenario']}:{k}"] = e.get(k)
            v, parts = violation(margins, perf, req)
            row["error"] = ""
        except GCSError as exc:
            design_result = perf = margins = proj = None
            v, parts = BIG * 10, {}
            row["error"] = str(exc)
        row["violation"] = v
        row["failed"] = ";".join(sorted(k for k, x in parts.items() if x > 0))
        row["pass"] = bool(v == 0.0)
        history.append(row)
        if progress is not None:
            progress(len(history), max_iter)
        if v < best["v"]:
            best.update(v=v, p=np.asarray(p, float), proj=proj, design_result=design_result, perf=perf,
                        margins=margins)
        cache[key] = v
        if v == 0.0:
            raise _Done
        return v

    try:
        evaluate(p0)
        if grid:
            for d in itertools.product((0.0, -1.0, 1.0), repeat=3):
                if any(d):
                    evaluate(p0 + np.array(d))
        minimize(evaluate, best["p"], method="Nelder-Mead",
                 options={"maxfev": max(1, max_iter), "xatol": 1e-2, "fatol": 1e-4, "initial_simplex":
                          best["p"] + np.vstack([np.zeros(3), 0.5 * np.eye(3)])})
    except _Done:
        pass
    q = R * 10.0 ** best["p"]
    return TuneResult(Q=tuple(float(x) for x in q), R=R, met=bool(best["v"] == 0.0), violation=float(best["v"]),
                      project=best["proj"], design_result=best["design_result"], performance=best["perf"],
                      margins=best["margins"], history=tuple(history))
