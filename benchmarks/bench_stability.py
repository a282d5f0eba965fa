"""Benchmark of GCS step 3: the vectorised full-flight stability analysis vs a naive
python-control loop, in the same run.

    .venv/bin/python benchmarks/bench_stability.py [PROJECT|synthetic ...]

PROJECT defaults to sample_projects/vls_pitch.json when it exists; ``synthetic`` is the
synthetic vehicle (tests/synthetic.py: 300 instants, 1 bending mode, a notch section, actuator with
delay, rate gyro).  Several arguments run one after the other.  The hot path times what
``analyze_model`` computes eagerly (poles, grid, every crossing, all margins, flex figures, the
exact-delay Nyquist count and the Padé order of each instant, requirements); zeros and limit
cycles are computed on first access, and a second figure forces them.
The naive way builds a python-control ``ss`` per instant from the same Padé matrices and calls
``stability_margins`` and ``poles(feedback(...))``.  Also prints the cost growth with the
number of instants and of base-grid frequencies (expected linear).
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))


def _project(arg):
    from gcs_core.project import load_project

    if arg and arg != "synthetic":
        return load_project(arg), arg
    sample = ROOT / "sample_projects" / "vls_pitch.json"
    if arg is None and sample.exists():
        return load_project(sample), str(sample.relative_to(ROOT))
    from synthetic import write_project

    d = tempfile.mkdtemp(prefix="gcs-bench-")
    p = write_project(d, overrides={"filters": [{"type": "notch", "omega_rad_s": 20.0, "zeta_zero": 0.05,
                                                 "zeta_pole": 0.5}],
                                    "schedule.step_s": 100.0 / 299})
    return load_project(p), "synthetic (tests/synthetic.py, notch, 1 mode)"


#: repeats of the ~10 ms vectorised analysis (its best is the estimate of the undisturbed cost, as
#: with timeit; on a shared VM one repeat in several is slowed by the neighbours); the ~0.7 s
#: naive loop averages such noise over its 296 instants and is repeated 3 times
FAST_REPEAT = 15


def best_of(f, repeat=5):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times), statistics.median(times)


def naive(model):
    """Per instant: python-control ss, stability_margins, poles of the closed loop."""
    import control

    from gcs_core.model import open_loop_statespace

    ol = open_loop_statespace(model)
    out = []
    for i in range(model.n):
        sys_i = control.ss(ol.A[i], ol.B[i], ol.C[i], ol.D[i])
        gm, pm, _, wpc, wgc, _ = control.stability_margins(sys_i)
        p = control.poles(control.feedback(sys_i, 1))
        out.append((gm, pm, np.max(p.real)))
    return out


def naive_tf(model):
    """Per instant, the PACA-style script: python-control tf blocks (plant Eq. 1/2, bending,
    actuator × Padé, gyro, each filter section, PI + rate) composed into L, then stability_margins, the
    closed-loop poles and the zeros of L.  It writes the plant as a user's script would, apart
    from ``gcs_core`` (the timing baseline, not a second implementation)."""
    import control

    s = control.tf("s")
    out = []
    act, gyro = model.actuator, model.rate_gyro
    pade = control.tf(*control.pade(act.delay, model.pade_order)) if act is not None and act.delay else 1
    for i in range(model.n):
        Ma, Mb, Mq = model.M_alpha[i], model.M_beta[i], model.M_q[i]
        if model.plant == "detailed":
            za, zb = model.Z_alpha[i] / model.U[i], model.Z_beta[i] / model.U[i]
            g_th = -(Mb * s + (Mb * za - Ma * zb)) / (s**3 + (Mq + za) * s**2 + (Mq * za - Ma) * s
                                                       + Ma * model.g / model.U[i])
        else:
            g_th = -Mb / (s**2 + Mq * s - Ma)
        g_rate = s * g_th
        for j in range(model.n_modes):
            w, z, k = model.bend_omega[i, j], model.bend_zeta[i, j], model.bend_gain[i, j]
            eta = k / (s**2 + 2 * z * w * s + w**2)
            g_th = g_th + model.bend_slope_att[i, j] * eta
            g_rate = g_rate + model.bend_slope_gyro[i, j] * s * eta
        if gyro is not None:
            g_rate = g_rate * gyro.omega**2 / (s**2 + 2 * gyro.zeta * gyro.omega * s + gyro.omega**2)
        L = (model.KP[i] + model.KI[i] / s) * g_th + model.KD[i] * g_rate
        if act is not None:
            L = L * pade * act.omega**2 / (s**2 + 2 * act.zeta * act.omega * s + act.omega**2)
        for k in range(model.filters.K if model.has_filters else 0):
            (b2, b1, b0), (a2, a1, a0) = model.filters.num[i, k], model.filters.den[i, k]
            L = L * (b2 * s**2 + b1 * s + b0) / (a2 * s**2 + a1 * s + a0)
        L = control.minreal(L, verbose=False)
        gm, pm, _, wpc, wgc, _ = control.stability_margins(L)
        p = control.poles(control.feedback(L, 1))
        zz_ = control.zeros(L)
        out.append((gm, pm, np.max(p.real), zz_.size))
    return out


def run(project, name):
    import warnings

    from gcs_core.model import loop_model_from_design
    from gcs_core.pipeline import design
    from gcs_core.stability import analyze_model

    design_result = design(project)
    model = loop_model_from_design(design_result)
    req = project.requirements
    print(f"project: {name}: {model.n} instants, {model.n_modes} bending mode(s), "
          f"filters={list(model.filters.types) if model.has_filters else []}, "
          f"delay={model.delay * 1e3:g} ms, gyro={model.rate_gyro is not None}")

    def hot():  # poles, grid, every crossing, margins, flex, Nyquist, requirements (zeros/limit cycles lazy)
        return analyze_model(model, req)

    def everything():  # the same plus the zeros and the limit cycles at every instant, forced
        st = analyze_model(model, req)
        st.zeros, st.limit_cycles, st.nichols()
        return st

    t0 = time.perf_counter()
    hot()  # warm up: the numba kernels compile (or load from the on-disk cache) on the first call
    cold = time.perf_counter() - t0
    fast, fast_med = best_of(hot, repeat=FAST_REPEAT)
    from gcs_core import threads
    from gcs_core.stability import loop_kernels

    threads.SPLIT = False  # the same with every kernel in the calling thread (poles still overlapped)
    try:
        one, one_med = best_of(hot, repeat=FAST_REPEAT)
    finally:
        threads.SPLIT = True
    c0 = time.process_time()
    for _ in range(5):
        hot()
    cpu = (time.process_time() - c0) / 5
    full, full_med = best_of(everything, repeat=5)
    st = hot()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        slow, slow_med = best_of(lambda: naive(model), repeat=3)
        t = time.perf_counter()
        naive_tf(model)
        slow_tf = time.perf_counter() - t
    orders = np.unique(st.pade_order)
    print(f"vectorised analyze (poles at Padé order {'/'.join(str(o) for o in orders)}, grid {st.omega.shape[1]} "
          f"pts/instant, all {st.crossings.phase.omega.size} phase + {st.crossings.gain.omega.size} gain crossings, "
          f"margins, flex, Nyquist count; zeros and limit cycles on first access): {fast * 1e3:.1f} ms "
          f"(median {fast_med * 1e3:.1f} ms)")
    print(f"  kernels in one thread (threads.SPLIT off): {one * 1e3:.1f} ms (median {one_med * 1e3:.1f} ms); "
          f"CPU time per call (all threads): {cpu * 1e3:.1f} ms; {threads.n_cpus()} CPUs, load average "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    cached = sum(loop_kernels.grid_rows.stats.cache_hits.values()) > 0
    print(f"  first (cold) call, numba kernels {'loaded from the on-disk cache' if cached else 'JIT-compiled'}: "
          f"{cold * 1e3:.0f} ms (not part of the warm figure above)")
    print(f"  + zeros, limit cycles at every instant and Nichols data forced: {full * 1e3:.1f} ms "
          f"(median {full_med * 1e3:.1f} ms)")
    print(f"naive python-control loop (ss + stability_margins + poles per instant): {slow * 1e3:.1f} ms "
          f"(best of 3, median {slow_med * 1e3:.1f} ms)")
    print(f"naive python-control tf script (tf blocks composed, minreal, stability_margins, poles, "
          f"zeros per instant): {slow_tf * 1e3:.1f} ms")
    print(f"ratio: {slow / fast:.0f}x faster than the ss loop (best vs best; {slow_med / fast_med:.0f}x median vs "
          f"median; {slow / full:.0f}x with zeros + limit cycles forced), {slow_tf / fast:.0f}x faster than the "
          f"tf script; target >= 50x and < 300 ms for ~300 instants")
    print("growth with the number of instants (copies of the flight):")
    base = None
    for reps in (1, 2, 4):
        idx = np.tile(np.arange(model.n), reps)
        m = model.select(idx)
        m = type(m)(**{**m.__dict__, "t_s": np.arange(idx.size, dtype=float)})
        tt, _ = best_of(lambda: analyze_model(m, req), repeat=3)
        base = base or tt / idx.size
        print(f"  {idx.size:5d} instants: {tt * 1e3:7.1f} ms  ({tt / idx.size * 1e6:.0f} us/instant, "
              f"x{tt / idx.size / base:.2f} of the first)")
    print("growth with the base-grid density (points per decade; default 10):")
    for pd_ in (10, 20, 40, 80):
        tt, _ = best_of(lambda: analyze_model(model, req, grid_options={"per_decade": pd_}), repeat=3)
        nw = analyze_model(model, req, grid_options={"per_decade": pd_}).omega.shape[1]
        print(f"  {pd_:4d}/decade -> {nw:5d} frequencies: {tt * 1e3:7.1f} ms ({tt / nw * 1e6:.0f} us/frequency)")


def main(argv):
    args = argv[1:] or [None]
    for a in args:
        project, name = _project(a)
        run(project, name)
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
