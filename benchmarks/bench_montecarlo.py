"""Monte Carlo throughput and memory.

    .venv/bin/python benchmarks/bench_montecarlo.py [--runs 16] [--chunk 8] [--duration 20]
    .venv/bin/python benchmarks/bench_montecarlo.py --memory [--before main] [--memory-runs 1000]
                                                    [--growth-runs 2000 8000] [--growth-duration 0.5] [--jobs 1]

**Throughput** (the default; ``--no-memory`` runs it alone): runs per second, in-process batched,
on a 2-worker Dask LocalCluster, and a plain loop over single runs (the simulator called run by
run), in the same process.  Sample project sample_projects/vls_pitch.json, its first full-flight
scenario cut to ``--duration`` seconds around max Qα (the full 147.5 s flight costs the same per
step), dispersions on Mα, Mβ, Mq, bending, actuator bandwidth, wind and gust.  Margins off
(``stability: false``) so that the simulation alone is timed; ``--stability`` adds them.

**Memory** (``--memory`` runs it alone; default in ``make bench`` too): the peak RSS
(``resource.getrusage``, ``ru_maxrss``) of ``run_montecarlo(..., out=DIR)``, each case in a fresh
process so that the peak is the run's own, ``--memory-runs`` runs of the whole 147.5 s flight
(73 750 steps each) with the same dispersions and the margins on:

* naive, in the same run: one ``simulate_batch`` call for all runs (chunk size = runs, the batch
  limit ``GCS_MAX_MONTECARLO_BATCH_BYTES`` lifted): every run's wind, faults and histories at once,
  what every chunk did before the batches;
* this tree with chunk size = runs and with the default chunk size (25);
* ``--before REV``: that commit (``git archive``) with the default chunk size.

Each prints its peak, its floor (the peak after importing the compiled kernels, before any run)
and the ratio to the naive peak; the ``montecarlo.csv`` of every case must be the same bytes
(SHA-256).  Then the growth check: ``--growth-runs`` runs of a ``--growth-duration`` s scenario
(chunks of 25, margins off, written to a folder) in this tree (and ``--before``): the peak must
not grow with the run count beyond the result columns kept for the summary.  ``--jobs N`` measures
N cases at once (each is its own process, so each peak is still its own; only the times suffer).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import numpy as np  # noqa: E402

from gcs_core.montecarlo import run_montecarlo  # noqa: E402
from gcs_core.montecarlo.runs import select_scenario, simulate_runs  # noqa: E402
from gcs_core.montecarlo.spec import parse_spec  # noqa: E402
from gcs_core.pipeline import design  # noqa: E402
from gcs_core.project import loads_project  # noqa: E402

DISP = {"M_alpha": {"dist": "normal", "sigma": 0.1}, "M_beta": {"dist": "normal", "sigma": 0.05},
        "M_q": {"dist": "uniform", "low": 0.8, "high": 1.2}, "bend_omega": {"dist": "normal", "sigma": 0.05},
        "actuator_omega": {"dist": "uniform", "low": 0.9, "high": 1.1},
        "wind_profile": {"dist": "uniform", "low": 0.5, "high": 1.5}, "gust_speed": {"dist": "normal", "sigma": 0.2},
        "gust_time_s": {"dist": "uniform", "low": -2.0, "high": 2.0}}


def use_engine(engine):
    """Pin simulate_batch's engine in this process (benchmark only; also run on each Dask worker)."""
    import functools

    import gcs_core.simulation as S
    from gcs_core.simulation.simulator import simulate_batch

    if engine:
        S.simulate_batch = functools.partial(simulate_batch, engine=engine)


SAMPLE = ROOT / "sample_projects" / "vls_pitch.json"


def project_text(runs: int, chunk: int, stability: bool, duration: float | None) -> str:
    """The sample with one scenario, its first full-flight one with wind (cut to ``duration`` s
    around max Qα unless None), and a ``montecarlo`` section with :data:`DISP`."""
    data = json.loads(SAMPLE.read_text())
    sc = next(s for s in data["scenarios"] if "t_start_s" in s and "wind" in s)
    if duration is not None:
        sc = dict(sc, t_start_s=38.0 - duration / 2, t_end_s=38.0 + duration / 2)
        sc["wind"] = dict(sc["wind"], gust=dict(sc["wind"]["gust"], at_s=38.0))
    data["scenarios"] = [sc]
    data["montecarlo"] = {"runs": runs, "seed": 1, "chunk_size": chunk, "stability": stability,
                          "dispersions": DISP}
    return json.dumps(data)


def project_for(args):
    return loads_project(project_text(args.runs, args.chunk, args.stability, args.duration), base_dir=SAMPLE.parent)


# ---- memory --------------------------------------------------------------------------------
#: One measured case, run as ``python -c CHILD ARGS_JSON`` in a fresh process (``ru_maxrss`` is in
#: KiB on Linux).  Only API that every tree has: ``loads_project`` and ``run_montecarlo(out=)``.
CHILD = r"""
import json, resource, sys, time
a = json.loads(sys.argv[1])
sys.path.insert(0, a["tree"])
peak = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
import gcs_core.simulation.kernel  # noqa: F401  (the compiled kernels: the floor of every run)
from gcs_core.montecarlo import run_montecarlo
from gcs_core.project import loads_project
floor = peak()
project = loads_project(a["project"], base_dir=a["base"])
t = time.perf_counter()
mc = run_montecarlo(project, out=a["out"], batch=True)
print(json.dumps({"floor": floor, "peak": peak(), "elapsed_s": time.perf_counter() - t, "runs": mc.n_done,
                  "sha256": mc.summary["results"]["sha256"]}))
"""


def measure(tree: Path, text: str, out: Path, **env) -> dict:
    """Peak RSS [B] of one ``run_montecarlo`` of project ``text`` in a fresh process of ``tree``."""
    import subprocess

    environ = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    environ.update(env)
    arg = json.dumps({"tree": str(tree), "project": text, "base": str(SAMPLE.parent), "out": str(out)})
    r = subprocess.run([sys.executable, "-c", CHILD, arg], env=environ, cwd=str(out.parent), capture_output=True,
                       text=True)
    if r.returncode != 0:
        raise RuntimeError(f"memory case in {tree} failed:\n{r.stderr[-3000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def _mb(n: float) -> str:
    return f"{n / 1e6:7.0f} MB"


def memory(args) -> int:
    import tempfile

    work = Path(tempfile.mkdtemp(prefix="gcs_bench_mc_memory_"))
    trees = {"after": ROOT}
    if args.before:
        from bench_startup import export_rev

        trees["before"] = export_rev(args.before, work / "before")
    for name, tree in trees.items():  # fill each tree's numba cache (untimed, unmeasured)
        measure(tree, project_text(2, 2, True, 0.2), work / f"warm_{name}")
    n = args.memory_runs
    cases = [("naive: all runs in one simulate_batch", "after", n, {"GCS_MAX_MONTECARLO_BATCH_BYTES": "1024GiB"}),
             (f"after, chunk size {n}", "after", n, {}),
             ("after, chunk size 25", "after", 25, {})]
    if args.before:
        cases.append((f"before ({args.before}), chunk size 25", "before", 25, {}))
    print(f"peak RSS of {n} runs of the full flight (73 750 steps each), margins on, "
          f"montecarlo.csv written (each case a fresh process, {args.jobs} at a time):")
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=args.jobs) as ex:  # each case is its own process: its own peak
        futs = {label: ex.submit(measure, trees[tree], project_text(n, chunk, True, None), work / f"m{i}", **env)
                for i, (label, tree, chunk, env) in enumerate(cases)}
        grow_futs = {(name, runs): ex.submit(measure, tree, project_text(runs, 25, False, args.growth_duration),
                                             work / f"g_{name}_{runs}")
                     for name, tree in trees.items() for runs in args.growth_runs}
        res = {label: f.result() for label, f in futs.items()}
        naive = res[cases[0][0]]["peak"]
        for label, r in res.items():
            print(f"  {label:40s} peak {_mb(r['peak'])}  (floor {_mb(r['floor'])}, "
                  f"{(r['peak'] - r['floor']) / r['runs'] / 1e3:6.1f} kB/run above it)  "
                  f"{r['peak'] / naive:5.3f}x naive  {r['elapsed_s']:6.1f} s", flush=True)
        same = len({r["sha256"] for r in res.values()}) == 1
        print(f"  montecarlo.csv identical in every case (SHA-256): {same}")
        print(f"growth: runs of a {args.growth_duration:g} s scenario, chunks of 25, margins off, written to a "
              "folder:")
        grow = {k: f.result() for k, f in grow_futs.items()}
    for name in trees:
        for runs in args.growth_runs:
            r = grow[(name, runs)]
            print(f"  {name:6s} {runs:7d} runs: peak {_mb(r['peak'])}  (floor {_mb(r['floor'])})  "
                  f"{r['elapsed_s']:6.1f} s")
        lo, hi = min(args.growth_runs), max(args.growth_runs)
        d = grow[(name, hi)]["peak"] - grow[(name, lo)]["peak"]
        print(f"  {name:6s} {lo} -> {hi} runs: peak {d / 1e6:+.1f} MB ({d / (hi - lo):+.0f} B per added run)")
    return 0 if same else 1


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=16)
    ap.add_argument("--chunk", type=int, default=8)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--loop-runs", type=int, default=4, help="single runs timed for the plain loop")
    ap.add_argument("--stability", action="store_true")
    ap.add_argument("--engine", choices=("numba", "numpy"), help="simulate_batch engine (default: its own)")
    ap.add_argument("--memory", action="store_true", help="run the memory figures only")
    ap.add_argument("--no-memory", action="store_true", help="run the throughput figures only")
    ap.add_argument("--before", metavar="REV", help="memory: also measure this commit (e.g. main)")
    ap.add_argument("--memory-runs", type=int, default=1000, help="memory: full-flight runs per case (1000)")
    ap.add_argument("--growth-runs", type=int, nargs="+", default=[2000, 8000], help="memory: growth run counts")
    ap.add_argument("--growth-duration", type=float, default=0.5, help="memory: growth scenario length [s]")
    ap.add_argument("--jobs", type=int, default=1, help="memory: cases measured at once (each its own process)")
    args = ap.parse_args()
    if not args.memory:
        throughput(args)
    return 0 if args.no_memory else memory(args)


def throughput(args):
    use_engine(args.engine)
    project = project_for(args)
    design_result = design(project)
    spec = parse_spec(project)
    sc = select_scenario(project, None)
    simulate_runs(design_result, spec, sc, [0])  # warm-up (compiled kernels, caches): single run and batch
    simulate_runs(design_result, spec, sc, np.arange(args.chunk))

    t = time.perf_counter()
    for r in range(args.loop_runs):
        simulate_runs(design_result, spec, sc, [r])
    loop_rate = args.loop_runs / (time.perf_counter() - t)

    t = time.perf_counter()
    mc = run_montecarlo(project, design_result=design_result)
    batch_rate = mc.n_done / (time.perf_counter() - t)

    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      host="127.0.0.1", silence_logs=40) as cl, Client(cl) as client:
        client.run(use_engine, args.engine)
        run_montecarlo(project, scheduler=client, runs=2 * args.chunk)  # warm the workers (design, kernels)
        t = time.perf_counter()
        md = run_montecarlo(project, scheduler=client)
        dask_rate = md.n_done / (time.perf_counter() - t)
    same = all(np.allclose(np.asarray(mc.columns[k], float), np.asarray(md.columns[k], float), rtol=1e-12,
                           equal_nan=True) for k in mc.columns)
    print(f"scenario {sc.name!r} cut to {args.duration:g} s ({sc.duration / sc.dt:.0f} steps/run), "
          f"{args.runs} runs, chunks of {args.chunk}, stability {'on' if args.stability else 'off'}, "
          f"engine {args.engine or 'default'}")
    print(f"  plain loop of single runs   : {loop_rate:8.2f} runs/s   (1.00x)")
    print(f"  in-process batched          : {batch_rate:8.2f} runs/s   ({batch_rate / loop_rate:.2f}x)")
    print(f"  Dask LocalCluster, 2 workers: {dask_rate:8.2f} runs/s   ({dask_rate / loop_rate:.2f}x loop, "
          f"{dask_rate / batch_rate:.2f}x in-process)")
    print(f"  Dask results equal in-process (rtol 1e-12): {same}")


if __name__ == "__main__":
    sys.exit(main())
