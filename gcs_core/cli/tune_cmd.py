"""``gcs tune PROJECT [--out DIR]``: search Q/R, the design instant and the tunable filter
parameters until every requirement is met (``docs/tuning.md``)."""

from __future__ import annotations

import copy
import math
import os
from pathlib import Path

from .common import add_out_arg, add_project_arg, add_strict_arg, info, open_project, output_set, write_frame, write_json

__all__ = ["register", "tuned_project_data", "bounds_lines", "parse_design_time"]

#: Rows of the "bounded by" table printed (``tune_bounds.csv`` holds every requirement).
PRINTED_BOUNDS = 6


def register(sub):
    p = sub.add_parser(
        "tune",
        help="search Q/R, the design instant and the tunable filter parameters until every requirement is met",
        description="Search the diagonal of Q relative to R (the LQ gains depend only on Q/R), the design "
        "instant and every filter parameter the project marks tunable ('tune': {'min', 'max'}) for a design "
        "that meets every requirement of the project: the stability margins and flex-mode classes over the "
        "whole flight, their worst case over analysis.mode_dispersions, and the scenario indexes.  A coarse "
        "screen, then a bounded Nelder-Mead in log space for the weights and frequencies; each kept design "
        "passes the full verdict of 'gcs run'.  Writes tune_history.csv (one row per design), "
        "<name>_tuned.json (the best project), performance.json of the best design and tune_bounds.csv "
        "(which requirement bounded it).  See docs/tuning.md.",
    )
    add_project_arg(p)
    add_out_arg(p)
    p.add_argument("--max-evals", type=int, default=200, metavar="N",
                   help="maximum number of designs evaluated (default 200)")
    p.add_argument("--design-time", default=None, metavar="MIN:MAX|fixed",
                   help="the design-instant range searched, in seconds (default: 20 s either side of the "
                   "project's design instant, inside the schedule), or 'fixed' to keep it")
    add_strict_arg(p, "no design meets every requirement")
    p.set_defaults(func=run)


def parse_design_time(text: str | None):
    """``--design-time``: None (default window), False (``fixed``) or (min, max) [s]."""
    from ..errors import InputError

    if text is None:
        return None
    if text.strip().lower() == "fixed":
        return False
    parts = text.split(":")
    try:
        lo, hi = (float(x) for x in parts)
    except ValueError:
        raise InputError(f"must be MIN:MAX in seconds or 'fixed' (got {text!r})", key="option '--design-time'") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise InputError(f"must be finite (got {text!r})", key="option '--design-time'")
    if lo >= hi:
        raise InputError(f"tune min must be < max (got min {lo:g} s ≥ max {hi:g} s)", key="option '--design-time'")
    return lo, hi


def tuned_project_data(project, data: dict, out: Path) -> dict:
    """``data`` (a tuned copy of ``project``'s dict) with its file paths (database, gain table)
    rewritten relative to ``out``, where it is saved."""
    data = copy.deepcopy(data)
    db = data["database"]
    entries = [(db["mat"], "file", "database.mat.file")] if "mat" in db else \
        [(db, k, f"database.{k}") for k in ("coefficients", "physical") if k in db]
    if data.get("gains"):
        entries.append((data["gains"], "table", "gains.table"))
    for node, k, key in entries:
        full = project.resolve(node[k], key)
        node[k] = os.path.relpath(full, Path(out).resolve()).replace(os.sep, "/")
    return data


def _fmt(x) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def bounds_lines(rows, limit: int = PRINTED_BOUNDS) -> list[str]:
    """The "bounded by" table as text: the ``limit`` most limiting requirements."""
    shown = [b for b in rows if math.isfinite(b.normalized)][:limit]
    if not shown:
        return []
    w = max(len(b.name) for b in shown)
    lines = [f"  {'bounded by':<{w}}  {'value':>10}  {'required':>12}  {'slack':>10}  where"]
    for b in shown:
        lines.append(f"  {b.name:<{w}}  {_fmt(b.value):>10}  {b.sense + ' ' + _fmt(b.required):>12}  "
                     f"{_fmt(b.slack):>10}  {b.where}")
    return lines


def run(args) -> int:
    from ..cli import EXIT_REQUIREMENT
    from ..errors import InputError
    from ..project import parse_project, save_project
    from ..tuning import tune

    if args.max_evals < 1:
        raise InputError("must be ≥ 1", key="option '--max-evals'")
    design_time = parse_design_time(args.design_time)
    project = open_project(args.project)
    if project.data.get("gains"):
        raise InputError("the project uses the gain table of 'gains.table', which gcs tune does not change (it "
                         "searches the LQ weights Q and R); remove 'gains' to tune the LQ design",
                         source=project.source, key="key 'gains'")
    out = Path(args.out)
    bar = None
    import sys

    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=args.max_evals, desc="tune", leave=False)

    def tick(p):
        if bar is not None:
            bar.n = min(p.evaluations, bar.total)
            bar.set_postfix(best=f"{p.best_violation:.3g}", met=p.best_met)
            bar.refresh()

    res = tune(project, max_evals=args.max_evals, progress=tick, design_time=design_time)
    if bar is not None:
        bar.close()
    stem = Path(project.path).stem if project.path else "project"
    with output_set(args.out, "tune", res.design_result) as stage:
        write_frame(stage / "tune_history.csv", res.to_pandas())
        if res.project is not None:
            path = stage / f"{stem}_tuned.json"
            tuned = parse_project(tuned_project_data(project, res.project.data, out), path=path)
            save_project(tuned, path)
            write_frame(stage / "tune_bounds.csv", res.bounding_frame())
        if res.performance is not None:
            write_json(stage / "performance.json", res.performance)
    info(f"{project.name}: {res.summary()} -> {out}")
    for line in bounds_lines(res.bounding):
        info(line)
    if not res.met:
        info("no design meets all requirements: widen the tune ranges of the filter parameters, add a filter "
             "section, or allow more designs (--max-evals); see tune_bounds.csv")
    if args.strict and not res.met:
        return EXIT_REQUIREMENT
    return 0
