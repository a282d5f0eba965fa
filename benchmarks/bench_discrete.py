"""Speed of the sampled-data stability analysis (``gcs_core.stability.discrete``) against the
naive python-control way, same loops, same run.

Ours: ``analyze_discrete`` at n instants of the sample project's pitch loop (detailed plant, two
bending modes, actuator, gyro, tracking notch), T = 10 ms, compute delay 3 ms (τ = 15 ms =
1.5 T: a fractional delay, sampled exactly): the grid, every crossing refined, the stability
interval, PM, delay margin, flex figures and aliasing, and the z-plane closed-loop poles.

Naive, per instant: ``control.c2d(plant, T, 'zoh')`` of the continuous plant u → (θ_m, ω_m)
(python-control cannot take the fractional delay: it is given the delay rounded to whole
samples as z^(−d), which makes its work a lower bound), the controller by ``c2d(…, 'tustin')``
(PI, and the notch prewarped at its frequency), the loop as one discrete state space,
``control.stability_margins`` (gain margin, phase margin, crossings) and
``control.poles(feedback)``.  That is less than ours computes (no stability interval beyond
the first crossing pair, no flex figures, no aliasing), so the ratio is a lower bound.

Growth: ours at n = 74, 148, 296 (every 4th, every 2nd, all instants), 592 and 1184 (the flight
repeated); time per instant printed (flat = linear).

Each size is timed with the kernel calls split over the worker threads (``threads.SPLIT``) and
in one thread; on a loaded machine the split runs wait for busy cores, so the best is used.

Run: ``.venv/bin/python benchmarks/bench_discrete.py [--quick]``.  Ratios > 1 mean ours is faster.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import control  # noqa: E402
from bench_digital import best  # noqa: E402

from gcs_core import design, load_project, threads  # noqa: E402
from gcs_core.digital import parse_digital_controller  # noqa: E402
from gcs_core.model import loop_model_from_design  # noqa: E402
from gcs_core.stability.discrete import analyze_discrete  # noqa: E402
from gcs_core.stability.discrete_loop import sampler_plant  # noqa: E402

T = 0.01
SPEC = {"sample_s": T, "compute_delay_s": 0.003}


def naive(model, spec, instants):
    plant = sampler_plant(model, spec)
    d = int(round((spec.compute_delay_s + model.delay) / spec.sample_s))
    delay = control.tf([1.0], [1.0] + [0.0] * d, spec.sample_s)
    out = []
    for i in instants:
        gd = control.c2d(control.ss(plant.A[i], plant.B[i], plant.C[i], plant.D[i]), spec.sample_s, "zoh")
        pi = control.c2d(control.tf([model.KP[i], model.KI[i]], [1.0, 0.0]), spec.sample_s, "tustin")
        ps = control.ss(pi)
        ctrl = control.ss(ps.A, np.hstack([ps.B, np.zeros((ps.nstates, 1))]), ps.C,
                          np.hstack([ps.D, [[model.KD[i]]]]), spec.sample_s)
        L = ctrl * gd * control.ss(delay)
        for k in range(model.filters.K if model.has_filters else 0):  # each section by Tustin at its centre
            f = control.c2d(control.tf(model.filters.num[i, k], model.filters.den[i, k]), spec.sample_s, "tustin",
                            prewarp_frequency=model.filters.centre_rad_s()[i, k])
            L = control.ss(f) * L
        gm, pm, sm, wpc, wgc, wms = control.stability_margins(L, returnall=True)
        cl = control.poles(control.feedback(L, 1))
        out.append((gm, pm, np.max(np.abs(cl))))
    return out


def main(quick=False):
    dr = design(load_project(ROOT / "sample_projects" / "vls_pitch.json"))
    model = loop_model_from_design(dr)
    spec = parse_digital_controller(SPEC)
    req = dr.project.requirements
    analyze_discrete(model, spec, req)  # compile / load the kernel, start the worker threads
    n_all = model.n
    print(f"sampled-data analysis, VLS pitch loop, T = {T * 1e3:g} ms, compute delay "
          f"{SPEC['compute_delay_s'] * 1e3:g} ms + actuator {model.delay * 1e3:g} ms")
    # the flight at every 4th and 2nd instant, whole, and repeated 2 and 4 times: the same mix
    # of instants at every size, so the time per instant shows the growth
    subsets = {n_all // 4: np.arange(0, n_all, 4)[:n_all // 4], n_all // 2: np.arange(0, n_all, 2)[:n_all // 2],
               n_all: np.arange(n_all), 2 * n_all: np.tile(np.arange(n_all), 2),
               4 * n_all: np.tile(np.arange(n_all), 4)}
    sizes = sorted(subsets) if not quick else [n_all // 4, n_all]
    times = {}
    for n in sizes:
        sub = model.select(subsets[n])
        row = []
        for split in (True, False):  # kernel calls split over the worker threads, or all in this one
            threads.SPLIT = split
            row.append(best(lambda: analyze_discrete(sub, spec, req), repeat=2 if quick else 5))
        threads.SPLIT = True
        times[n] = min(row)
        print(f"   ours   n = {n:4d}: {row[0] * 1e3:8.1f} ms split, {row[1] * 1e3:8.1f} ms one thread   "
              f"{times[n] / n * 1e6:7.0f} µs/instant (best)")
    m = 20 if quick else 40
    inst = np.linspace(0, n_all - 1, m).astype(int)
    per = best(lambda: naive(model, spec, inst), repeat=1 if quick else 2) / m
    naive_all = per * n_all
    print(f"   naive  (c2d + stability_margins + poles, {m} instants timed): {per * 1e3:7.2f} ms/instant, "
          f"{naive_all * 1e3:8.1f} ms for {n_all}")
    print(f"   ratio at n = {n_all}: {naive_all / times[n_all]:6.1f}x")
    return naive_all / times[n_all]


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
