"""Sessions of one served app (issue 16, items 3 and 5), measured at the protocol level: no
browser, so the figures are the server's and not those of Chromium renderers sharing its cores.

    .venv/bin/python benchmarks/bench_app_sessions.py [--before REV] [--pages 5] [--visitors 5]
                                                      [--sessions 10 30] [--changes 8]

Each tree (this one, and with ``--before REV`` that commit exported with ``git archive`` and run
by the same interpreter) is served with its own ``make serve`` command line (warm-up before the
port opens).  The clients are :class:`tests/app/ws_client.WsSession`: each GETs ``/app`` and
opens the websocket of the session that page created, pulls the document, sends
``document_ready`` and then the same messages as BokehJS (a slider's ``value``, a tab's
``active``), all on one asyncio loop in this process.

1. **A later visitor** (after one first page): the server's CPU time [s] from ``GET /app`` until
   it is idle again with the first tab shown (``process_cpu_s``), and the wall time until the
   first tab is in the client's document; median of ``--pages`` visitors, one after another.
2. **Simultaneous visitors**: ``--visitors`` sessions opened at once; each one's time until its
   first tab is shown.  Target: all within 2 s.
3. **Many sessions tuning** (``--sessions``, default 10 and 30): every session shows the Gain
   tables tab, then all tune at once, each its own R (values no other session uses), one slider
   value at a time with 0.2–0.6 s between them: the time from "value sent" to "the KP plot's data
   equals the core's gains for that R" (p50, p90, p99, max; a change not seen within 20 s is
   lost), and the server's CPU [cores] meanwhile.  Every data update a session receives is
   checked to be one of its own designs (the isolation check).  Target: p90 ≤ 1 s at 10 sessions.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "tests" / "app"))
sys.path.insert(0, str(ROOT))

from bench_startup import tree_env, trees_to_measure  # noqa: E402
from server_helpers import free_port, port_open, process_cpu_s, serve_command, stop  # noqa: E402
from ws_client import WsSession  # noqa: E402

FIRST_TAB = "gcs-project-save"  # a widget of the Project tab, the first one shown
GAINS_TAB = 3  # "Gain tables" in app.layout.TAB_NAMES
CHANGE_TIMEOUT_S = 20.0
IDLE_CORES = 0.1


def expected_kp0(R_values) -> dict:
    """{R: KP[0] of the core's design of the sample with that R} (the oracle of every change)."""
    from gcs_core.pipeline import design, load_database
    from gcs_core.project import load_project
    from gcs_core.samples import sample_path

    project = load_project(sample_path("vls_pitch"))
    db = load_database(project)
    out = {}
    for R in R_values:
        p = replace(project, data={**project.data, "lq": {**project.data["lq"], "R": float(R)}})
        out[R] = float(design(p, db).gains.KP[0])
    return out


class Server:
    """A tree's ``make serve`` command line on a free port."""

    def __init__(self, name: str, tree: Path, work: Path):
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        cmd = serve_command(self.port, tree)
        self.log = work / f"serve_{name}.log"
        with open(self.log, "wb") as fh:
            self.proc = subprocess.Popen(cmd, cwd=tree, env=tree_env(tree), stdout=fh, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL)
        t0 = time.monotonic()
        while not port_open(self.port):
            if self.proc.poll() is not None or time.monotonic() - t0 > 600:
                raise RuntimeError(f"{shlex.join(cmd)} did not open its port:\n{self.log.read_text()[-3000:]}")
            time.sleep(0.05)

    def cpu_s(self) -> float:
        return process_cpu_s(self.proc.pid)

    async def idle(self, timeout_s: float = 60.0) -> None:
        """Until the server uses less than IDLE_CORES over half a second."""
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            c0, t0 = self.cpu_s(), time.monotonic()
            await asyncio.sleep(0.5)
            if (self.cpu_s() - c0) / (time.monotonic() - t0) < IDLE_CORES:
                return

    def close(self) -> None:
        stop(self.proc)


async def open_visitor(url: str) -> tuple[WsSession, float]:
    """A session opened from its page; seconds until its first tab is in the document."""
    t0 = time.monotonic()
    s = await WsSession.open(url)
    if not await s.wait(lambda: s.find(FIRST_TAB) is not None, 120):
        raise RuntimeError("the first tab never arrived")
    return s, time.monotonic() - t0


async def visitors(server: Server, pages: int, simultaneous: int) -> dict:
    first, t_first = await open_visitor(server.url)
    await server.idle()
    cpu, walls, opened = [], [], [first]
    for _ in range(pages):
        c0 = server.cpu_s()
        s, wall = await open_visitor(server.url)
        await server.idle()
        cpu.append(server.cpu_s() - c0)
        walls.append(wall)
        opened.append(s)
    together = await asyncio.gather(*(open_visitor(server.url) for _ in range(simultaneous)))
    opened += [s for s, _ in together]
    for s in opened:
        await s.close()
    await server.idle()
    return {"first_page_s": t_first, "later_cpu_s": statistics.median(cpu), "later_wall_s": statistics.median(walls),
            "simultaneous_s": sorted(w for _, w in together)}


async def tuning(server: Server, n: int, changes: int, seed: int = 0) -> dict:
    """``n`` sessions tuning at once (see the module docstring)."""
    sessions = []
    for _ in range(n):  # opened one after another: opening is not what this measures
        s, _ = await open_visitor(server.url)
        await s.show_tab(GAINS_TAB)
        if not await s.wait(lambda s=s: s.column("gains_KP", "y") is not None, 120):
            raise RuntimeError("the Gain tables tab never arrived")
        s.watch_source("gains_KP")
        sessions.append(s)
    await server.idle()
    # session k tunes R over its own values: x = log10(R) on a grid no other session uses
    xs = [[-1.0 + 1.5 * (k + n * j) / (n * changes) for j in range(changes)] for k in range(n)]
    oracle = expected_kp0(10.0 ** x for row in xs for x in row)
    rng = np.random.default_rng(seed)
    pauses = rng.uniform(0.2, 0.6, size=(n, changes))

    async def tune(k: int, s: WsSession):
        slider = s.find("gcs-slider-r")
        own = {oracle[10.0 ** x] for x in xs[k]} | {float(s.column("gains_KP", "y")[0])}
        out = []
        for j, x in enumerate(xs[k]):
            want = oracle[10.0 ** x]
            n_log = len(s.data_log)
            t0 = time.monotonic()
            await s.set_value(slider, "value", x)
            got = await s.wait(lambda: any(math.isclose(v, want, rel_tol=1e-9)
                                           for _, _, v in s.data_log[n_log:]), CHANGE_TIMEOUT_S)
            hit = next((t for t, _, v in s.data_log[n_log:] if math.isclose(v, want, rel_tol=1e-9)), None)
            out.append(hit - t0 if got and hit is not None else None)
            await asyncio.sleep(pauses[k, j])
        foreign = [v for _, _, v in s.data_log if not any(math.isclose(v, w, rel_tol=1e-9) for w in own)]
        return out, foreign

    c0, t0 = server.cpu_s(), time.monotonic()
    results = await asyncio.gather(*(tune(k, s) for k, s in enumerate(sessions)))
    cores = (server.cpu_s() - c0) / (time.monotonic() - t0)
    for s in sessions:
        await s.close()
    await server.idle()
    lat = [x for out, _ in results for x in out if x is not None]
    lost = sum(1 for out, _ in results for x in out if x is None)
    foreign = sum(len(f) for _, f in results)
    pct = (lambda q: float(np.percentile(lat, q))) if lat else (lambda q: float("nan"))
    return {"p50": pct(50), "p90": pct(90), "p99": pct(99), "max": max(lat) if lat else float("nan"),
            "n": len(lat), "lost": lost, "foreign": foreign, "cores": cores}


def run_tree(name: str, tree: Path, args, work: Path) -> dict:
    server = Server(name, tree, work)
    try:
        fig = asyncio.run(visitors(server, args.pages, args.visitors))
        for n in args.sessions:
            fig[("tuning", n)] = asyncio.run(tuning(server, n, args.changes))
        return fig
    finally:
        server.close()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--before", metavar="REV", help="also measure this commit (e.g. main), same run")
    ap.add_argument("--pages", type=int, default=5, help="later visitors, one after another (median; default 5)")
    ap.add_argument("--visitors", type=int, default=5, help="simultaneous visitors (default 5)")
    ap.add_argument("--sessions", type=int, nargs="*", default=[10, 30], help="sessions tuning at once")
    ap.add_argument("--changes", type=int, default=8, help="R changes per tuning session (default 8)")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="gcs_bench_sessions_"))
    try:
        trees = trees_to_measure(args.before, work)
        figs = {name: run_tree(name, tree, args, work) for name, tree in trees.items()}
    finally:
        shutil.rmtree(work, ignore_errors=True)
    report(figs, args)
    return 0


def report(figs: dict, args) -> None:
    names = list(figs)
    print(f"bench_app_sessions: {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}"
          + (f"; before = {args.before}, after = this tree" if args.before else ""))

    def row(label, key, fmt="{:8.2f}s", target=None):
        vals = [figs[n][key] if not callable(key) else key(figs[n]) for n in names]
        line = f"{label:58s}" + "".join(fmt.format(v) for v in vals)
        if len(vals) == 2 and vals[0]:
            line += f"  after/before {vals[1] / vals[0]:6.2f}x"
        if target is not None:
            line += f"  target <= {target:g}s: {'met' if vals[-1] <= target else 'NOT met'}"
        print(line)

    print(f"{'':58s}" + "".join(f"{n:>9s}" for n in names))
    row("first page: GET /app -> first tab shown [s wall]", "first_page_s")
    row("later visitor: server CPU, GET /app -> first tab, idle [s]", "later_cpu_s", target=0.5)
    row("later visitor: GET /app -> first tab shown [s wall]", "later_wall_s")
    row(f"{args.visitors} simultaneous visitors: slowest first tab [s wall]", lambda f: f["simultaneous_s"][-1],
        target=2.0)
    for n in names:
        print(f"  {n}: each visitor's first tab [s]: " + ", ".join(f"{w:.2f}" for w in figs[n]["simultaneous_s"]))
    for k in args.sessions:
        print(f"-- {k} sessions tuning at once, {args.changes} R changes each (value sent -> patched KP data "
              f"received):")
        for stat in ("p50", "p90", "p99", "max"):
            row(f"   {stat} [s]", lambda f, stat=stat: f[("tuning", k)][stat],
                target=1.0 if (stat == "p90" and k == 10) else None)
        row("   server CPU while tuning [cores]", lambda f: f[("tuning", k)]["cores"], fmt="{:8.2f} ")
        for n in names:
            t = figs[n][("tuning", k)]
            print(f"  {n}: {t['n']} changes seen, {t['lost']} lost (> {CHANGE_TIMEOUT_S:g} s), "
                  f"{t['foreign']} data updates of another session's design (must be 0)")


if __name__ == "__main__":
    sys.exit(main())
