"""Benchmark of the tuner's evaluations (``docs/tuning.md`` § speed), against the naive way in the
same run.

    .venv/bin/python benchmarks/bench_tune.py [PROJECT] [--evals N]

PROJECT defaults to sample_projects/vls_pitch.json.

* fast evaluation (what the search runs): design, the nominal analysis at every instant, the
  mode-dispersion worst case at the search's instants, every scenario simulated;
* full evaluation (what confirms a design, the verdict of ``gcs run``): the worst case at every
  instant;
* naive: the same design and simulation, and the margins the python-control way — per instant,
  ``control.ss`` of the Padé open loop and ``control.stability_margins``, for the nominal loop and
  for every box sample of ``analysis.mode_dispersions`` (those timed on a subset of instants and
  scaled).  It gives the rigid margins only (no flex classes, no Nyquist cross-check), so the
  ratio understates the work the analysis does;
* a short ``tune`` run (``--evals``, default 20): its designs per second.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: instants of the naive box-sample loop, scaled to every instant
NAIVE_INSTANTS = 8
REPEAT = 3


def naive_margins(model):
    """Per instant: python-control ``stability_margins`` of the Padé open loop (gm, pm)."""
    import warnings

    import control

    from gcs_core.model import open_loop_statespace

    ol = open_loop_statespace(model)
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # python-control's polynomial overflow on unstable samples
        for i in range(model.n):
            out.append(control.stability_margins(control.ss(ol.A[i], ol.B[i], ol.C[i], ol.D[i]))[:2])
    return out


def main(argv):
    from gcs_core import design, load_project
    from gcs_core.model import loop_model_from_design
    from gcs_core.pipeline import load_database
    from gcs_core.simulation import simulate
    from gcs_core.stability.flex_dispersion import box_samples, dispersed_models
    from gcs_core.tuning import evaluate, tune
    from gcs_core.tuning.evaluate import search_instants
    from gcs_core.tuning.search import SEARCH_INSTANTS

    evals = 20
    if "--evals" in argv:
        k = argv.index("--evals")
        evals = int(argv[k + 1])
        argv = argv[:k] + argv[k + 2:]
    path = argv[0] if argv else ROOT / "sample_projects" / "vls_pitch.json"
    project = load_project(path)
    db = load_database(project)
    d = design(project, db)
    n = d.t_s.size
    idx = search_instants(n, SEARCH_INSTANTS)
    evaluate(project, db, instants=idx)  # warm up (numba cache, threads)

    def best(f):
        t_best = np.inf
        for _ in range(REPEAT):
            t = time.perf_counter()
            f()
            t_best = min(t_best, time.perf_counter() - t)
        return t_best

    t_fast = best(lambda: evaluate(project, db, instants=idx))
    t_full = best(lambda: evaluate(project, db))

    # the naive way: design + simulation as the tuner, margins per instant with python-control
    t_design_sim = best(lambda: (simulate(design(project, db))))
    model = loop_model_from_design(d)
    t = time.perf_counter()
    naive_margins(model)
    t_nominal = time.perf_counter() - t
    n_samples = sum(box_samples(s)[0].shape[0] for s in project.analysis.mode_dispersions if not s.empty)
    sub = np.linspace(0, n - 1, NAIVE_INSTANTS).astype(int)
    t_box = 0.0
    for s in project.analysis.mode_dispersions:
        if s.empty:
            continue
        f = box_samples(s)[0]
        t = time.perf_counter()
        naive_margins(dispersed_models(model.select(sub), s.mode - 1, f))
        t_box += (time.perf_counter() - t) / sub.size * n
    t_naive_fast = t_design_sim + t_nominal + t_box * idx.size / n
    t_naive_full = t_design_sim + t_nominal + t_box

    print(f"project: {path}: {n} instants, {n_samples} box samples, search instants {idx.size}")
    print(f"fast evaluation:  {t_fast:7.3f} s   naive (python-control margins per instant): {t_naive_fast:7.2f} s"
          f"   ratio {t_naive_fast / t_fast:.1f}×")
    print(f"full evaluation:  {t_full:7.3f} s   naive: {t_naive_full:7.2f} s   ratio {t_naive_full / t_full:.1f}×")
    print(f"  of which design + simulation {t_design_sim:.3f} s; naive margins nominal {t_nominal:.2f} s, "
          f"box {t_box:.2f} s (scaled from {sub.size} instants)")
    if evals > 0:
        res = tune(project, max_evals=evals, database=db)
        print(f"tune, {res.evaluations} designs: {res.seconds:.1f} s, {res.designs_per_s:.2f} designs/s "
              f"(naive: {1.0 / t_naive_fast:.3f} designs/s, ratio {res.designs_per_s * t_naive_fast:.1f}×); "
              f"{'met' if res.met else 'not met'}")


if __name__ == "__main__":
    main(sys.argv[1:])
