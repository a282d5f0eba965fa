"""Server time of the live views (issue 16 item 4), in process, no browser:

    .venv/bin/python benchmarks/bench_live_views.py [--before REV] [--rounds 2] [--repeat 5] [--updates 15]

1. **The Stability tab's first render** on the sample project, the way the server does it: the
   session's state has the first design and no stability analysis (no tab showed it yet) — the
   sample's design as every session opens it, and ("own R") after an R change of its own, a
   design no other session analysed; the
   tab's view is built (a job of the pool in the server), attached to a live Bokeh document
   (Panel creates the models), then shown: the recompute chain analyses the design and the view
   fills its sources.  Every document change is serialised as the ``PATCH-DOC`` message the
   server sends (``bokeh.protocol``), and that is timed too.  Printed: build, attach (models +
   their serialisation), analysis (design + stability), fill (the views' updates + their
   serialisation), and the total, the median of ``--repeat`` fresh sessions; and the process's CPU
   time over the same steps (every thread: the analysis splits its kernels over the CPUs), which
   the machine's load inflates less than the wall times.
2. **An update with every view shown**: every tab's view built and shown (each in a document of its
   own, as the visible tab of a session is), a
   performance run and a pinned design (so the Performance and Compare views have curves), then
   ``--updates`` R changes: design, stability, views and the serialisation of the changes, median.
   ``--profile-views`` adds the breakdown per view: the time of its updates (its own, without
   the views its update set off) and of the serialisation of its document's changes, and the
   number of ``PATCH-DOC`` messages it sends, per R change (median), and how much of the
   Stability view's time is the core's (results computed on first access: the loop zeros of
   every instant, the root locus at the selected one); "app" is the document of
   the sidebar and the first tab (Project).  A view's time includes its updates set off by the
   end of the request (``pending``: the gain table), which the state's "views" figure does not.

``--before REV`` exports that commit (``git archive``, ``bench_startup.trees_to_measure``) and runs
the same measurement on it in a subprocess of the same interpreter, ``--rounds`` times in turn with
this tree, so each figure is printed before and after with the ratio.  The machine's load average is printed with the figures.
Targets (issue 16 item 4): first render < 500 ms, update ≤ 100 ms median.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _setup(tree: Path):
    sys.path.insert(0, str(tree))
    import panel as pn

    pn.extension("tabulator", notifications=True)


class PatchTimer:
    """Collects the changes of a Bokeh document and serialises them as the server would: one
    ``PATCH-DOC`` message per change (``ServerSession`` sends each event as it happens)."""

    def __init__(self, doc):
        from bokeh.protocol.messages.patch_doc import patch_doc

        self.doc, self._create = doc, patch_doc.create
        self.events: list = []
        doc.on_change(lambda event: self.events.append(event))

    def flush(self) -> float:
        """Serialise the collected changes; returns the time [ms]."""
        t0 = time.perf_counter()
        for event in self.events:
            self._create([event])
        self.events.clear()
        return (time.perf_counter() - t0) * 1e3


def _live_document(root):
    """``root`` (a Panel layout) in a Bokeh document, serialised once as the first page is."""
    from bokeh.document import Document

    doc = Document()
    doc.add_root(root.get_root(doc))
    doc.to_json()
    doc.models.flush_synced()
    return doc


def first_render(R: float | None = None) -> dict:
    """One Stability tab first render in a fresh session (see the module docstring) [ms]; with
    ``R``, the session first changes R (its own design: no other session analysed it)."""
    import panel as pn

    from app.state import ProjectState
    from app.views.stability import StabilityView

    s = ProjectState(want_stability=False)
    s.load_default()
    if R is not None:
        s.set_R(R)
    holder = pn.Column()
    doc = _live_document(holder)
    patches = PatchTimer(doc)
    c0, t0 = time.process_time(), time.perf_counter()
    view = StabilityView(state=s)
    t1 = time.perf_counter()
    holder.objects = [view]
    t2 = time.perf_counter()
    attach_ser = patches.flush()
    c3, t3 = time.process_time(), time.perf_counter()
    s.want_stability = True  # the tab change
    view.show()  # no document: the chain runs synchronously, then the views update
    t4 = time.perf_counter()
    fill_ser = patches.flush()
    c5 = time.process_time()
    assert s.stability is not None and s.timing, "the stability analysis did not run"
    analysis = s.timing["design_ms"] + s.timing["stability_ms"]
    shown = (t4 - t3) * 1e3
    out = {"build": (t1 - t0) * 1e3, "attach": (t2 - t1) * 1e3 + attach_ser, "analysis": analysis,
           "fill": shown - analysis + fill_ser}
    out["total"] = sum(out.values())
    out["views' part (build + attach + fill)"] = out["total"] - analysis
    # CPU time of the process (every thread): what the render costs the server, whatever the load
    out["CPU build + attach"] = (c3 - c0) * 1e3
    out["CPU analysis + fill"] = (c5 - c3) * 1e3
    out["CPU total"] = (c5 - c0) * 1e3
    return out


class ViewTimer:
    """Time of each view's updates [ms] (``TabView._request``, the one door of a state change into
    a view), exclusive: an update that sets off another view's counts for that one; and, as
    "core", the time of the core's results computed on first access inside the Stability view
    (the loop zeros of every instant, the root locus at the selected one)."""

    def __init__(self):
        import app.views.stability as stability_view
        from app.views.base import TabView
        from gcs_core.stability.analysis import StabilityResult

        self.ms: dict[str, float] = {}
        self._stack: list[list] = []
        request = TabView._request
        timer = self

        def core(fn):
            def timed_core(*args, **kw):
                t0 = time.perf_counter()
                try:
                    return fn(*args, **kw)
                finally:
                    timer.ms["core"] = timer.ms.get("core", 0.0) + (time.perf_counter() - t0) * 1e3
            return timed_core

        StabilityResult._zeros = core(StabilityResult._zeros)
        stability_view.root_locus = core(stability_view.root_locus)

        def timed(view, fn):
            t0 = time.perf_counter()
            timer._stack.append([type(view).__name__, 0.0])
            try:
                request(view, fn)
            finally:
                name, inner = timer._stack.pop()
                dt = (time.perf_counter() - t0) * 1e3
                timer.ms[name] = timer.ms.get(name, 0.0) + dt - inner
                if timer._stack:
                    timer._stack[-1][1] += dt

        TabView._request = timed

    def take(self) -> dict:
        out, self.ms = self.ms, {}
        return out


def updates(n: int, per_view: bool = False) -> dict:
    """``n`` R changes with every view shown (see the module docstring) [ms], medians; with
    ``per_view``, also the breakdown per view."""
    import numpy as np

    from app.layout import build_app

    import panel as pn

    timer = ViewTimer() if per_view else None
    app = build_app()
    st = app._gcs_state
    views = app._gcs_tabs.all_views()
    names = ["app"] + [type(v).__name__.removesuffix("View") for v in views[1:]]
    # each view in a document of its own, with the sidebar in the first: in the server the tabs are
    # dynamic (a session's document holds the visible tab only), and serialising a change costs
    # in proportion to the models of its document
    patches = [PatchTimer(_live_document(app))]
    patches += [PatchTimer(_live_document(pn.Column(v))) for v in views[1:]]
    for v in views:
        v.show()
    st.run_performance(instants=[st.design_result.lq.t_design_s])
    st.pin()
    for p in patches:
        p.flush()
    if timer:
        timer.take()
    rows = []
    for R in np.geomspace(0.1, 2.0, n):
        st.set_R(float(R))
        n_messages = [len(p.events) for p in patches]
        sers = [p.flush() for p in patches]
        ser = sum(sers)
        t = st.timing
        row = {"design": t["design_ms"], "stability": t["stability_ms"], "views": t["views_ms"],
               "serialise": ser, "total": t["total_ms"] + ser}
        if timer:
            ms = timer.take()
            row["Stability: of which core (loop zeros, root locus)"] = ms.pop("core", 0.0)
            for name, v, k, ser_ms in zip(names, views, n_messages, sers):
                own = ms.pop(type(v).__name__, 0.0) if name != "app" else 0.0
                row[f"{name}: view"] = own
                row[f"{name}: serialise"] = ser_ms
                row[f"{name}: messages"] = float(k)
            row["app: view"] = sum(ms.values())  # the sidebar's controls and the first tab (Project)
        rows.append(row)
    return {k: statistics.median(r[k] for r in rows) for k in rows[0]}


def measure(repeat: int, n_updates: int, per_view: bool = False) -> dict:
    first_render()  # warm: imports, numba kernels, the shared sample (and its analysed design)
    out = {}
    for label, R in (("first render", None), ("first render, own R", 0.3)):
        renders = [first_render(None if R is None else R + 0.01 * k) for k in range(repeat)]
        out.update({f"{label}: {k}": statistics.median(r[k] for r in renders) for k in renders[0]})
    out.update({f"update: {k}": v for k, v in updates(n_updates, per_view).items()})
    out["load average"] = os.getloadavg()[0]
    return out


def measure_trees(trees: dict, rounds: int, repeat: int, n_updates: int, per_view: bool = False) -> dict:
    """:func:`measure_tree` on every tree, ``rounds`` times in turn (so that a change of the
    machine's load hits every tree alike); the median of the rounds."""
    runs = {name: [] for name in trees}
    for _ in range(rounds):
        for name, tree in trees.items():
            runs[name].append(measure_tree(tree, repeat, n_updates, per_view))
    return {name: {k: statistics.median(r[k] for r in rs) for k in rs[0]} for name, rs in runs.items()}


def measure_tree(tree: Path, repeat: int, n_updates: int, per_view: bool = False) -> dict:
    """:func:`measure` on ``tree`` in a fresh process of this interpreter."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    r = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--tree", str(tree), "--json",
                        "--repeat", str(repeat), "--updates", str(n_updates)]
                       + (["--profile-views"] if per_view else []),
                       env=env, cwd=tree, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"the measurement of {tree} failed:\n{r.stderr[-3000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--before", metavar="REV", help="also measure this commit (e.g. main), same run")
    ap.add_argument("--repeat", type=int, default=5, help="fresh sessions of the first render")
    ap.add_argument("--updates", type=int, default=15, help="R changes with every view shown")
    ap.add_argument("--rounds", type=int, default=2, help="fresh processes per tree, the trees in turn")
    ap.add_argument("--profile-views", action="store_true",
                    help="the update's time, serialisation and messages per view")
    ap.add_argument("--tree", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.json:  # one tree, in this process
        _setup(args.tree or ROOT)
        print(json.dumps(measure(args.repeat, args.updates, args.profile_views)))
        return 0
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_startup import trees_to_measure

    with tempfile.TemporaryDirectory(prefix="gcs-bench-views-") as work:
        trees = trees_to_measure(args.before, Path(work))
        res = measure_trees(trees, args.rounds, args.repeat, args.updates, args.profile_views)
    names = list(res)
    print(f"vls_pitch, in process, server time [ms], medians ({args.rounds} rounds of: first render of {args.repeat} "
          f"fresh sessions, {args.updates} R changes with every view shown)"
          + (f"; before = {args.before}, after = this tree" if args.before else ""))
    width = max(len(k) for k in res[names[-1]]) + 2
    print(f"{'':{width}s}" + "".join(f"{n:>10s}" for n in names) + ("     after/before" if len(names) == 2 else ""))
    for key in res[names[-1]]:
        if not all(key in res[n] for n in names):  # a figure the other tree does not measure
            continue
        vals = [res[n][key] for n in names]
        line = f"{key:{width}s}" + "".join(f"{v:10.1f}" for v in vals)
        if len(vals) == 2 and key != "load average" and vals[0] > 0:
            line += f"     {vals[1] / vals[0]:6.2f}x"
        print(line)
    after = res["after"]
    print(f"targets: Stability first render {after['first render: total']:.0f} ms, "
          f"{after['first render, own R: total']:.0f} ms after an R change (< 500); update with every view "
          f"shown {after['update: total']:.0f} ms median (≤ 100)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
