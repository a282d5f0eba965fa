"""Benchmark of the worst case over the mode dispersions (``docs/stability.md`` § mode dispersions):
the box samples batched as extra instants of one analysis, against one analysis per sample and a
naive python-control loop, in the same run.

    .venv/bin/python benchmarks/bench_mode_dispersions.py [PROJECT]

PROJECT defaults to sample_projects/vls_pitch.json (its ``analysis.mode_dispersions``, or ω ±10 %,
ζ ×0.5–1.5, slope and gain ×0.9–1.1 on every mode when it has none).

* batched: ``mode_worst_case`` (every sample of every mode's box, stacked, a few ``analyze_model``
  calls);
* per sample: ``analyze_model`` once per sample of each box (the same figures, checked equal);
* naive: per sample and instant, a python-control ``ss`` of the Padé open loop, its frequency
  response on a 2 000-point grid of the mode's band (the peak |L|) and the poles of
  ``feedback`` (a peak and a pole check only, less than the analysis computes); timed on a
  subset of instants and scaled to the whole box.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DEFAULT_BOX = {"frequency_pct": 10.0, "damping_factor": [0.5, 1.5], "slope_factor": [0.9, 1.1],
               "gain_factor": [0.9, 1.1]}
#: instants of the naive loop (every sample of mode 1 at each), scaled to the whole box
NAIVE_INSTANTS = 12
#: repeats of the batched and the per-sample figures (best of)
REPEAT = 3


def main(argv):
    from gcs_core import design, load_project
    from gcs_core.model import loop_model_from_design, open_loop_statespace
    from gcs_core.stability import analyze_model
    from gcs_core.stability.flex_dispersion import box_samples, dispersed_models, mode_worst_case

    path = argv[0] if argv else ROOT / "sample_projects" / "vls_pitch.json"
    project = load_project(path)
    d = design(project)
    model = loop_model_from_design(d)
    specs = project.analysis.mode_dispersions
    if not specs:
        project = project.updated("analysis.mode_dispersions",
                                  [{"mode": j + 1, **DEFAULT_BOX} for j in range(model.n_modes)])
        specs = project.analysis.mode_dispersions
    req = project.requirements
    samples = [box_samples(s)[0] for s in specs]
    n_loops = sum(f.shape[0] for f in samples) * model.n
    print(f"project: {path}: {model.n} instants, {len(specs)} mode box(es), "
          f"{sum(f.shape[0] for f in samples)} samples: {n_loops} loops")

    mode_worst_case(model.select(slice(0, 4)), specs, req)  # compile / warm up

    def per_sample():
        peaks = []
        for s, f in zip(specs, samples):
            j = s.mode - 1
            per = [analyze_model(dispersed_models(model, j, f[k:k + 1]), req, zeros=False, limit_cycle_instants=[])
                   for k in range(f.shape[0])]
            peaks.append(np.max([r.bend_peak_db[:, j] for r in per], axis=0))
        return peaks

    t_batched, t_per_sample = np.inf, np.inf
    for _ in range(REPEAT):  # best of REPEAT, alternating (a shared machine slows one run in several)
        t = time.perf_counter()
        mw = mode_worst_case(model, specs, req)
        t_batched = min(t_batched, time.perf_counter() - t)
        t = time.perf_counter()
        peaks = per_sample()
        t_per_sample = min(t_per_sample, time.perf_counter() - t)
    for s, p in zip(specs, peaks):
        np.testing.assert_allclose(mw.peak_db[:, s.mode - 1], p, rtol=0, atol=1e-9)

    import control

    s0, f0 = specs[0], samples[0]
    idx = np.linspace(0, model.n - 1, NAIVE_INSTANTS).astype(int)
    t = time.perf_counter()
    for k in range(f0.shape[0]):
        m = dispersed_models(model.select(idx), s0.mode - 1, f0[k:k + 1])
        ol = open_loop_statespace(m)
        for i in range(m.n):
            sys_i = control.ss(ol.A[i], ol.B[i], ol.C[i], ol.D[i])
            wb = m.bend_omega[i, s0.mode - 1]
            w = np.linspace(0.75 * wb, 1.25 * wb, 2000)
            np.max(np.abs(sys_i(1j * w)))
            control.poles(control.feedback(sys_i, 1))
    t_naive = (time.perf_counter() - t) / (f0.shape[0] * idx.size) * n_loops

    print(f"batched (mode_worst_case):      {t_batched:8.2f} s  ({t_batched / n_loops * 1e6:6.0f} µs per loop)")
    print(f"one analyze_model per sample:   {t_per_sample:8.2f} s  (ratio {t_per_sample / t_batched:.1f}×)")
    print(f"naive python-control (scaled):  {t_naive:8.2f} s  (ratio {t_naive / t_batched:.1f}×; peak and poles only)")


if __name__ == "__main__":
    main(sys.argv[1:])
