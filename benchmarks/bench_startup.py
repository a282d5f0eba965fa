"""Start-up benchmark (issue 16, items 1–2): what a user waits for around the kernels.

    .venv/bin/python benchmarks/bench_startup.py [--before REV] [--repeat 5] [--cold-repeat 1] [--pages 3]
                                                 [--no-cold] [--no-serve]

Measured in fresh processes, each figure the median of ``--repeat`` runs, against the baseline
``python -c "import numpy, scipy.linalg"`` timed in the same run (interleaved with the others,
so that the machine's load hits both alike):

* ``gcs design vls_pitch``, ``gcs analyze vls_pitch`` and ``gcs simulate vls_pitch`` wall time,
  with a warm numba cache (one untimed run first); and ``gcs analyze`` of the sample without its
  four robustness cases and its two mode boxes (the nominal continuous and sampled-data analyses
  alone: the sample's full analysis is about 235 nominal-sized ones);
* the first call after an install with an empty numba cache (``NUMBA_CACHE_DIR`` set to an empty
  temporary folder): ``gcs analyze`` (what a user who skipped ``gcs warmup`` waits for) and
  ``gcs warmup`` itself (the one-time compile that ``make`` runs);
* the first page of ``make serve`` against a later page: the ``panel serve`` command line of the
  tree's ``make serve`` (``make -n serve``), the time until its port accepts connections, then one
  patient GET /app (never retried on a short timeout: each GET builds a whole session) and
  ``--pages`` more, one after another.  On loopback the GET's wall time is the server's time: the
  page is built inside the request.

``--before REV`` exports that commit (``git archive``) to a temporary folder and measures it in
the same run with the same interpreter (``PYTHONPATH`` puts its ``gcs_core`` and ``app`` first),
so every figure is printed before and after with the ratio.  Targets (issue 16 "Done when"):
design ≤ 3× the baseline, analyze (warm) ≤ 5× the baseline, first page ≤ 2× a later page.
"""

from __future__ import annotations

import argparse
import os
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from server_helpers import free_port, port_open, serve_command, stop  # noqa: E402

PY = sys.executable
BASELINE = [PY, "-c", "import numpy, scipy.linalg"]
PAGE_TIMEOUT_S = 300.0  # one patient GET
PORT_TIMEOUT_S = 600.0  # a cold server compiles the kernels before it binds its port


def export_rev(rev: str, dest: Path) -> Path:
    """The tree of commit ``rev`` of this repository, extracted into ``dest``."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
    dest.mkdir(parents=True, exist_ok=True)
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def trees_to_measure(before: str | None, work: Path) -> dict:
    """{"before": the exported tree of commit ``before`` (when given), "after": this tree}."""
    trees = {"before": export_rev(before, work / "before")} if before else {}
    trees["after"] = ROOT
    return trees


def tree_env(tree: Path, **extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(tree)
    env.update(extra)
    return env


def wall(cmd, env=None, cwd=None) -> float:
    """Wall time [s] of one run of ``cmd`` (in ``cwd``, by default a neutral folder: ``python -m``
    puts the working folder first on ``sys.path``)."""
    cwd = cwd or tempfile.gettempdir()
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"{shlex.join(cmd)} exited with {r.returncode}:\n{r.stderr[-3000:]}")
    return dt


def gcs(*args, out: Path | None = None) -> list[str]:
    """``gcs ARGS [--out OUT]`` run by this interpreter (the tree comes from ``PYTHONPATH``)."""
    return [PY, "-m", "gcs_core.cli", *args] + (["--out", str(out)] if out is not None else [])


def nominal_project(name: str, tree: Path, work: Path) -> Path:
    """The tree's ``vls_pitch`` without robustness cases and mode boxes (``analysis.time_shifts_s``,
    ``dispersions`` and ``mode_dispersions`` empty), next to a link to the tree's sample data: the
    nominal continuous and sampled-data analyses alone."""
    import json

    folder = work / f"nominal_{name}"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "data").symlink_to(tree / "sample_projects" / "data", target_is_directory=True)
    project = json.loads((tree / "sample_projects" / "vls_pitch.json").read_text())
    project["analysis"].update(time_shifts_s=[], dispersions=[], mode_dispersions=[])
    path = folder / "vls_pitch_nominal.json"
    path.write_text(json.dumps(project))
    return path


def cli_figures(trees: dict, repeat: int, work: Path) -> dict:
    """{(tree, what): median wall [s]} for the baseline and the warm CLI commands."""
    samples: dict = {}
    cmds = {}
    for name, tree in trees.items():  # warm the numba cache of each tree (untimed)
        cmds[name] = {"design": ("design", "vls_pitch"), "analyze": ("analyze", "vls_pitch"),
                      "analyze_nominal": ("analyze", str(nominal_project(name, tree, work))),
                      "simulate": ("simulate", "vls_pitch")}
        wall(gcs("analyze", "vls_pitch", out=work / f"{name}_warm"), env=tree_env(tree))
        wall(gcs("simulate", "vls_pitch", out=work / f"{name}_warm"), env=tree_env(tree))
    for _ in range(repeat):
        for name, tree in trees.items():
            samples.setdefault((name, "baseline"), []).append(wall(BASELINE, env=tree_env(tree)))
            for what, args in cmds[name].items():
                samples.setdefault((name, what), []).append(
                    wall(gcs(*args, out=work / f"{name}_{what}"), env=tree_env(tree)))
    return {k: statistics.median(v) for k, v in samples.items()}


def cold_figures(trees: dict, repeat: int, work: Path) -> dict:
    """The first call with an empty numba cache (median of ``repeat``, the trees alternated), and
    ``gcs warmup`` with an empty cache where the tree has it."""
    samples: dict = {}
    for _ in range(repeat):
        for name, tree in trees.items():
            env = tree_env(tree, NUMBA_CACHE_DIR=tempfile.mkdtemp(prefix=f"numba_{name}_", dir=work))
            samples.setdefault((name, "analyze_cold"), []).append(
                wall(gcs("analyze", "vls_pitch", out=work / f"{name}_cold"), env=env))
            if (tree / "gcs_core" / "cli" / "warmup_cmd.py").exists():
                env = tree_env(tree, NUMBA_CACHE_DIR=tempfile.mkdtemp(prefix=f"numba_{name}_w_", dir=work))
                samples.setdefault((name, "warmup_cold"), []).append(wall(gcs("warmup", "--quiet"), env=env))
    return {k: statistics.median(v) for k, v in samples.items()}


def serve_figures(name: str, tree: Path, pages: int, work: Path) -> dict:
    port = free_port()
    cmd = serve_command(port, tree)
    log = work / f"serve_{name}.log"
    t0 = time.perf_counter()
    with open(log, "wb") as fh:
        proc = subprocess.Popen(cmd, cwd=tree, env=tree_env(tree), stdout=fh, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)
    try:
        while not port_open(port):
            if proc.poll() is not None or time.perf_counter() - t0 > PORT_TIMEOUT_S:
                raise RuntimeError(f"{shlex.join(cmd)} did not open its port:\n{log.read_text()[-3000:]}")
            time.sleep(0.05)
        t_port = time.perf_counter() - t0
        times = []
        for _ in range(1 + pages):
            t1 = time.perf_counter()
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/app", timeout=PAGE_TIMEOUT_S) as r:
                r.read()
                if r.status != 200:
                    raise RuntimeError(f"GET /app answered {r.status}")
            times.append(time.perf_counter() - t1)
    finally:
        stop(proc)
    return {(name, "port_open"): t_port, (name, "first_page"): times[0],
            (name, "later_page"): statistics.median(times[1:])}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", metavar="REV", help="also measure this commit (e.g. 8a2a229), same run")
    ap.add_argument("--repeat", type=int, default=5, help="runs per CLI figure (median; default 5)")
    ap.add_argument("--pages", type=int, default=3, help="later pages after the first (median; default 3)")
    ap.add_argument("--cold-repeat", type=int, default=1, help="runs per empty-cache figure (median; default 1)")
    ap.add_argument("--no-cold", action="store_true", help="skip the empty-cache runs (15-30 s each)")
    ap.add_argument("--no-serve", action="store_true", help="skip the panel serve figures")
    args = ap.parse_args(argv)

    work = Path(tempfile.mkdtemp(prefix="gcs_bench_startup_"))
    try:
        trees = trees_to_measure(args.before, work)
        fig = cli_figures(trees, args.repeat, work)
        if not args.no_cold:
            fig.update(cold_figures(trees, args.cold_repeat, work))
        if not args.no_serve:
            for name, tree in trees.items():
                fig.update(serve_figures(name, tree, args.pages, work))
        report(fig, list(trees), args)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


ROWS = [  # (key, label, ratio against: "baseline", "later_page" or None, target ratio)
    ("baseline", 'python -c "import numpy, scipy.linalg"', None, None),
    ("design", "gcs design vls_pitch", "baseline", 3.0),
    ("analyze", "gcs analyze vls_pitch (warm cache)", "baseline", 5.0),
    ("analyze_nominal", "  the same, no cases, no mode boxes", "baseline", None),
    ("simulate", "gcs simulate vls_pitch (warm cache)", "baseline", None),
    ("analyze_cold", "gcs analyze, empty numba cache", "baseline", None),
    ("warmup_cold", "gcs warmup, empty numba cache", "baseline", None),
    ("port_open", "make serve: launch -> port open", None, None),
    ("first_page", "make serve: first GET /app", "later_page", 2.0),
    ("later_page", "make serve: later GET /app (median)", None, None),
]


def report(fig: dict, names: list[str], args) -> None:
    print(f"bench_startup: {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}, median of {args.repeat} runs"
          + (f"; before = {args.before}, after = this tree" if args.before else ""))
    head = f"{'':40s}" + "".join(f"{n:>10s} {'ratio':>8s}" for n in names)
    if len(names) == 2:
        head += f" {'after/before':>13s}"
    print(head + "  target")
    for key, label, against, target in ROWS:
        if not any((n, key) in fig for n in names):
            continue
        line = f"{label:40s}"
        for n in names:
            v = fig.get((n, key))
            r = v / fig[(n, against)] if v is not None and against and (n, against) in fig else None
            line += f"{v:9.2f}s" if v is not None else f"{'-':>10s}"
            line += f" {r:7.2f}x" if r is not None else f" {'':8s}"
        if len(names) == 2 and all((n, key) in fig for n in names):
            line += f" {fig[('after', key)] / fig[('before', key)]:12.2f}x"
        elif len(names) == 2:
            line += f" {'':13s}"
        if target is not None and ("after", key) in fig:
            r = fig[("after", key)] / fig[("after", against)]
            line += f"  <= {target:g}x: {'met' if r <= target else 'NOT met'}"
        print(line)


if __name__ == "__main__":
    sys.exit(main())
