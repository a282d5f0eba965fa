"""Benchmark of the batched simulator against scipy ``solve_ivp`` (RK45) on the same model.

Full flight (the schedule window: lift-off to the end of attitude control), one bending mode,
actuator with its delay, a 1-cosine gust strong enough to saturate the nozzle.

    .venv/bin/python benchmarks/bench_simulate.py [PROJECT] [--runs 1000] [--ivp-runs 2]

PROJECT defaults to sample_projects/vls_pitch.json when it exists, else a synthetic project
(tests/synthetic.py) written to a temporary folder.  The solve_ivp reference integrates the same
continuous blocks (P: actuator + plant + bending + gyro, C: controller + filter chain) with the same
nozzle limits (rate-limited, hard-stopped actuator state), the delay as Padé(2) (solve_ivp has no delay), the plant constant
per parameter segment at its mid-point (the simulator interpolates it within the segment: the
difference is printed), the gains of each segment's mid-point; it is timed on a few runs and
the 1000-run time is extrapolated (said in the output).
Cold times (a fresh process: JIT compile with an empty numba cache, then loading the cache) are
measured in subprocesses and printed apart; the targets apply to the warm runs.  The batch is
also timed with every kernel call in one thread (``gcs_core.threads.SPLIT`` off) on a part of
the runs, for the gain of the thread split.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from gcs_core.pipeline import design  # noqa: E402
from gcs_core.project import load_project  # noqa: E402
from gcs_core.simulation import RunSet, parse_scenario, simulate_batch  # noqa: E402
from gcs_core.simulation.simulator import (  # noqa: E402
    _breakpoints, _c_continuous, _model_blocks, _step_grid, chain_statespace, scheduled_gains)
from gcs_core.simulation.segments import segment_steps  # noqa: E402
from gcs_core.design.gains import integrator_windows  # noqa: E402


def load(path):
    if path is None:
        sample = ROOT / "sample_projects" / "vls_pitch.json"
        if sample.exists():
            path = sample
        else:
            from synthetic import write_project

            path = write_project(Path(tempfile.mkdtemp(prefix="gcs_bench_")))
            print(f"(sample project not found: synthetic project {path})")
    return design(load_project(path)), Path(path)


def flight_scenario(design_result, gust_mps):
    s = design_result.project.data["schedule"]
    t0, t1 = float(s["t_start_s"]), float(s["t_end_s"])
    t_gust = float(design_result.lq.t_design_s)
    return parse_scenario({"name": "full_flight", "reference": {"type": "none"}, "t_start_s": t0, "t_end_s": t1,
                           "wind": {"gust": {"speed_mps": gust_mps, "half_length_m": 150.0, "at_s": t_gust}}})


def ivp_reference(design_result, scen, gust_scale=1.0):
    """θ(t) by solve_ivp RK45 on the same continuous model (delay as Padé(2))."""
    from scipy.integrate import solve_ivp
    from scipy.signal import tf2ss

    from gcs_core.model import pade_coefficients
    from gcs_core.simulation.wind import wind_speed

    project = design_result.project
    dt, n_steps, tau, _, _ = _step_grid(project, scen)
    segs = segment_steps(design_result, scen, n_steps, dt,
                         breakpoints=_breakpoints(design_result, scen, (0.0,), integrator_windows(design_result)))
    t_mid = segs.t_mid
    edges_t = scen.t0 + segs.edges * dt
    blk, model = _model_blocks(design_result, scen, t_mid, RunSet.nominal(1), dt, None, None)
    g = scheduled_gains(design_result, scen.flight_time(t_mid))
    Ac, Bc, Cc, Dc = _c_continuous(g.KP, g.KI, g.KD, g.integrator_on, chain_statespace(model))
    if tau > 0:
        Ad, Bd, Cd, Dd = (np.atleast_2d(m) for m in tf2ss(*pade_coefficients(float(tau), 2)))
    else:
        Ad, Bd, Cd, Dd = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1))
    db = design_result.database
    tt = np.linspace(scen.t0, scen.t1, 20001)
    U = np.maximum(np.interp(tt, db.t_s, db["U"]), project.analysis.min_velocity)
    Vw = wind_speed(scen.wind, tt, U, np.zeros_like(tt), gust_scale=gust_scale)[0]
    aw = Vw / U
    lim = project.max_deflection_rad
    act = project.actuator
    rate = act.max_rate if act is not None else np.inf
    npx, nc, nd = blk.A.shape[1], Ac.shape[1], Ad.shape[0]

    def rhs(t, z):
        j = min(int(np.searchsorted(edges_t, t, side="right")) - 1, len(t_mid) - 1)
        xp, xc, xd = z[:npx], z[npx:npx + nc], z[npx + nc:]
        theta_ref = scen.reference(t)
        meas = blk.C[j, :2] @ xp
        inp = np.array([theta_ref, meas[0], meas[1]])
        uc = Cc[j] @ xc + Dc[j] @ inp
        ud = (Cd @ xd + Dd[:, 0] * uc)[0]
        a_w = np.interp(t, tt, aw)
        dxp = blk.A[j] @ xp + blk.B[j] @ np.array([ud, 0.0, a_w, 0.0])
        # nozzle limits as in the simulator: rate-limited position, hard stop at ±lim
        rate_eff = min(max(xp[1], -rate), rate)
        if (xp[0] >= lim and rate_eff > 0) or (xp[0] <= -lim and rate_eff < 0):
            rate_eff = 0.0
        dxp[0] = rate_eff
        dxc = Ac[j] @ xc + Bc[j] @ inp
        dxd = Ad @ xd + Bd[:, 0] * uc
        return np.concatenate([dxp, dxc, dxd])

    if act is None:
        raise SystemExit("the benchmark needs an actuator (with its delay) in the project")
    z0 = np.zeros(npx + nc + nd)
    sol = solve_ivp(rhs, (scen.t0, scen.t1), z0, method="RK45", rtol=1e-6, atol=1e-9, max_step=0.01,
                    dense_output=False, t_eval=np.linspace(scen.t0, scen.t1, 2001))
    return sol.t, sol.y[2]


_COLD = """
import sys, time
sys.path.insert(0, {root!r}); sys.path.insert(0, {bench!r})
import numpy as np
from bench_simulate import load, flight_scenario
from gcs_core.simulation import RunSet, simulate_batch
design_result, _ = load({path!r})
scen = flight_scenario(design_result, {gust!r})
t = time.perf_counter()
simulate_batch(design_result, scen)
simulate_batch(design_result, scen, RunSet.from_arrays(gust_scale=np.linspace(0.5, 1.5, 8)))
print(time.perf_counter() - t)
"""


def cold_times(path, gust):
    """(s, s): first 1-run + 8-run full flights in a fresh process with an empty numba cache
    (JIT compile included), then in another fresh process loading that cache."""
    import os
    import subprocess

    code = _COLD.format(root=str(ROOT), bench=str(ROOT / "benchmarks"), path=str(path), gust=gust)
    with tempfile.TemporaryDirectory(prefix="gcs_numba_") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        out = [float(subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True,
                                    text=True).stdout.split()[-1]) for _ in range(2)]
    return out[0], out[1]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("project", nargs="?", default=None)
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--ivp-runs", type=int, default=2)
    ap.add_argument("--gust", type=float, default=60.0, help="gust speed [m/s] (default 60: saturates the nozzle)")
    args = ap.parse_args(argv)
    design_result, path = load(args.project)
    scen = flight_scenario(design_result, args.gust)
    print(f"project {path.name}: full flight {scen.t0:g} → {scen.t1:g} s, gust {args.gust:g} m/s at "
          f"{scen.wind.gust.at:g} s")

    cold_compile, cold_cache = cold_times(path, args.gust)
    print(f"cold (fresh process, first full-flight run): {cold_compile:.2f} s with an empty numba cache "
          f"(JIT compile of the kernel), {cold_cache:.2f} s with the cache (cache=True)")
    simulate_batch(design_result, scen)  # warm-up (imports, compiled kernels)
    simulate_batch(design_result, scen, RunSet.from_arrays(gust_scale=np.linspace(0.5, 1.5, 8)))
    times = []
    for _ in range(3):
        t = time.perf_counter()
        one = simulate_batch(design_result, scen)
        times.append(time.perf_counter() - t)
    t_one = float(np.median(times))
    print(f"1 run (warm, median of 3): {t_one:.3f} s (dt = {one.dt * 1e3:.3g} ms, {int(round(scen.duration / one.dt))} steps, "
          f"{one.n_segments} parameter segments; "
          f"max nozzle {np.rad2deg(one.max_nozzle[0]):.3f} deg, saturated {one.time_saturated[0]:.3f} s)")

    rng = np.random.default_rng(0)
    runs = RunSet.from_arrays(gust_scale=rng.uniform(0.5, 1.5, args.runs),
                              gust_shift_s=rng.uniform(-5.0, 5.0, args.runs))
    t = time.perf_counter()
    batch = simulate_batch(design_result, scen, runs)
    t_batch = time.perf_counter() - t
    print(f"{args.runs} runs (warm): {t_batch:.3f} s batched ({t_batch / args.runs * 1e3:.2f} ms/run; "
          f"{int(np.sum(batch.time_saturated > 0))} runs saturate)")
    from gcs_core import threads

    part = runs.select(np.arange(min(args.runs, 200)))
    t = time.perf_counter()
    simulate_batch(design_result, scen, part)
    t_split = time.perf_counter() - t
    threads.SPLIT = False
    try:
        t = time.perf_counter()
        simulate_batch(design_result, scen, part)
        t_serial = time.perf_counter() - t
    finally:
        threads.SPLIT = True
    print(f"  {part.n} of those runs: {t_split:.3f} s split over {threads.n_cpus()} CPUs, {t_serial:.3f} s with "
          f"threads.SPLIT off ({t_serial / t_split:.2f}x)")

    t = time.perf_counter()
    for i in range(args.ivp_runs):
        ti, thi = ivp_reference(design_result, scen, gust_scale=1.0)
    t_ivp = (time.perf_counter() - t) / args.ivp_runs
    err = np.max(np.abs(np.interp(ti, one.t_s, one["theta"][0]) - thi))
    print(f"solve_ivp RK45: {t_ivp:.3f} s per run (timed on {args.ivp_runs} runs; "
          f"{args.runs} runs extrapolated: {t_ivp * args.runs:.0f} s); max |Δθ| vs ours "
          f"{np.rad2deg(err):.2e} deg (Padé(2) vs exact delay, plant constant vs interpolated per segment)")
    print(f"ratio single run: {t_ivp / t_one:.1f}x; throughput ratio at {args.runs} runs: "
          f"{t_ivp * args.runs / t_batch:.0f}x")
    print("targets: single < 0.5 s: " + ("met" if t_one < 0.5 else "NOT met")
          + f"; {args.runs} runs < 30 s: " + ("met" if t_batch < 30 else "NOT met")
          + "; throughput >= 100x: " + ("met" if t_ivp * args.runs / t_batch >= 100 else "NOT met"))


if __name__ == "__main__":
    main()
