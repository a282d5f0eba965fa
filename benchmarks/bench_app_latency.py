"""Latency of the app's Q/R tuning, measured in Debian's Chromium with Playwright.

1. In process: server compute of one Q/R change with **every** view shown (design + stability +
   all views' updates), over the sample project, against the naive python-control way of the
   margins (one ``control.stability_margins`` per instant) — the ratio is printed.
2. One browser session: drag the R slider on the Gain tables tab and release it; the time from
   the release (``pointerup`` in the page) to the KP plot showing the gains of the final R (checked
   against the core's design for the R the server reports), and the server compute time of that
   last update (design, stability, visible views).
3. The same with 10 concurrent sessions tuning at once (each to its own R): latency percentiles,
   and a check that every session shows the gains of its own R (no session sees another's design).

Run: ``.venv/bin/python benchmarks/bench_app_latency.py [--sessions 10] [--drags 6]``.
The Stability tab's first render and an update with every view shown, with the serialisation of
the changes, before and after a commit: ``benchmarks/bench_live_views.py``.
Targets: server compute < 250 ms, browser release → new gain plot < 1 s.
"""

from __future__ import annotations

import argparse
import os
import asyncio
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from server_helpers import FIRST_PAGE_TIMEOUT_S, free_port, get_status, panel_serve_command, port_open  # noqa: E402
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync"]

#: tab → the KP source it shows (the Compare tab also shows the margins: the stability analysis runs).
KP_SOURCE = {"Gain tables": "gains_KP", "Compare": "cmp_KP_current"}

JS_INSTALL = """
(name) => {
  const doc = Bokeh.documents[0];
  const m = doc.get_model_by_name(name);
  window.__kp = [];
  window.__up = [];
  const col = () => (m.data instanceof Map ? m.data.get('y') : m.data.y);
  m.change.connect(() => window.__kp.push([performance.now(), col()[0]]));
  m.properties.data.change.connect(() => window.__kp.push([performance.now(), col()[0]]));
  m.patching.connect(() => window.__kp.push([performance.now(), col()[0]]));
  m.streaming.connect(() => window.__kp.push([performance.now(), col()[0]]));
  document.addEventListener('pointerup', () => window.__up.push(performance.now()), true);
  document.addEventListener('mouseup', () => window.__up.push(performance.now()), true);
  return col()[0];
}
"""
STATUS_RE = re.compile(r"update #(\d+): design (\d+) ms · stability (?:(\d+) ms|off[^·]*) · views (\d+) ms · "
                       r"total (\d+) ms · R = ([0-9.eE+-]+) · change → applied (\d+|nan) ms")


def start_server(port: int):
    """``panel serve app`` on ``port``: poll the port, then one patient GET /app
    (``tests/server_helpers.py``: never retry GET /app on a short timeout)."""
    cmd = panel_serve_command(port)
    log_path = os.environ.get("GCS_BENCH_SERVER_LOG")  # where the server's output goes (default: dropped)
    out = open(log_path, "wb") if log_path else subprocess.DEVNULL
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 60
    while not port_open(port):
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise RuntimeError("the app did not open its port")
        time.sleep(0.1)
    if get_status(f"http://127.0.0.1:{port}/app", FIRST_PAGE_TIMEOUT_S) != 200:
        proc.kill()
        raise RuntimeError("the app did not answer GET /app")
    return proc


# ----------------------------------------------------------------------------- in process
def bench_in_process(n: int = 15) -> dict:
    import panel as pn

    pn.extension("tabulator", notifications=True)
    from app.layout import build_app

    app = build_app()
    st = app._gcs_state
    for v in app._gcs_tabs.all_views():  # every view built and shown: the worst case
        v.show()
    st.run_performance(instants=[st.design_result.lq.t_design_s])
    st.pin()
    totals, parts = [], []
    for R in np.geomspace(0.1, 2.0, n):
        st.set_R(float(R))
        t = st.timing
        totals.append(t["total_ms"])
        parts.append((t["design_ms"], t["stability_ms"], t["views_ms"]))
    # naive: python-control margins instant by instant on the same loops
    import control

    ol = st.stability.loop
    t0 = time.perf_counter()
    for i in range(ol.A.shape[0]):
        sys_i = control.ss(ol.A[i], ol.B[i], ol.C[i], ol.D[i])
        control.stability_margins(sys_i)
    naive_ms = (time.perf_counter() - t0) * 1e3
    p = np.median(np.array(parts), axis=0)
    return {"project": st.project.name, "instants": int(st.design_result.t_s.size),
            "median_total_ms": float(np.median(totals)), "max_total_ms": float(np.max(totals)), "design_ms": p[0], "stability_ms": p[1], "views_ms": p[2],
            "naive_margins_ms": naive_ms, "stability_only_ms": p[1]}


# ----------------------------------------------------------------------------- browser
def expected_kp0(R: float) -> float:
    from app.state import ProjectState

    s = ProjectState()
    s.load_default()
    s.set_R(R)
    return float(s.design_result.gains.KP[0]), s


async def open_session(browser, url, tab):
    ctx = await browser.new_context(viewport={"width": 1280, "height": 800})
    page = await ctx.new_page()
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    await page.goto(url, timeout=120_000)
    await page.wait_for_selector(".bk-tab", timeout=120_000)
    await page.locator(".bk-tab", has_text=tab).first.click()
    src = KP_SOURCE[tab]
    await page.wait_for_function("(n) => { const m = Bokeh.documents[0].get_model_by_name(n); if (!m) return false;"
                                 " const y = m.data instanceof Map ? m.data.get('y') : m.data.y;"
                                 " return y && y.length > 0; }", arg=src, timeout=120_000)
    await page.evaluate(JS_INSTALL, src)
    page.kp_source = src
    return ctx, page, errors


async def status(page):
    return await page.locator(".gcs-status p").first.inner_text()


async def one_drag(page, dx: float, kp_cache: dict, timeout_s: float = 20.0):
    """Drag the R slider by dx px, release; return (release→final-plot latency [ms], server timing)."""
    handle = page.locator(".gcs-slider-r .noUi-handle").first
    box = await handle.bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    n_before = await page.evaluate("() => window.__up.length")
    await page.mouse.move(x, y)
    await page.mouse.down()
    await page.mouse.move(x + dx, y, steps=10)
    await page.mouse.up()
    deadline = time.monotonic() + timeout_s
    # the server has finished when its status reports the R of the slider's final value (stable)
    last = None
    while time.monotonic() < deadline:
        txt = await status(page)
        m = STATUS_RE.search(txt)
        busy = "busy" in txt
        if m and not busy and m.group(0) == last:
            break
        last = m.group(0) if m else None
        await asyncio.sleep(0.15)
    m = STATUS_RE.search(await status(page))
    if m is None:
        return float("nan"), {"design": 0, "stability": 0, "views": 0, "total": 0, "R": float("nan")}, False
    R = float(m.group(6))
    if R not in kp_cache:
        kp_cache[R] = expected_kp0(R)[0]
    want = kp_cache[R]
    t_up = (await page.evaluate("() => window.__up"))[n_before:]
    t_up = t_up[0] if t_up else None
    hist = await page.evaluate("() => window.__kp")
    hits = [t for t, v in hist if abs(v - want) <= 1e-6 * abs(want) and (t_up is None or t >= t_up - 1)]
    own = None  # checked once every session is idle (run_sessions)
    latency = (hits[0] - t_up) if (hits and t_up is not None) else float("nan")
    if hits and t_up is not None and latency < 0:
        latency = 0.0  # the final value was already shown while dragging
    timing = {"design": int(m.group(2)), "stability": int(m.group(3) or 0), "views": int(m.group(4)),
              "total": int(m.group(5)), "R": R, "server_latency": float(m.group(7))}
    return latency, timing, own


async def wait_idle(page, timeout_s=180.0):
    """Until the status line is the same twice, 0.3 s apart, and not busy; returns the R it reports."""
    deadline, last, txt = time.monotonic() + timeout_s, None, ""
    while time.monotonic() < deadline:
        txt = await status(page)
        m = STATUS_RE.search(txt)
        if m and "busy" not in txt and m.group(0) == last:
            return float(m.group(6))
        last = m.group(0) if m else None
        await asyncio.sleep(0.3)
    raise TimeoutError(f"the session did not become idle within {timeout_s:g} s; its status reads {txt!r}")


async def shows_own_design(page, kp_cache, timeout_s: float = 90.0) -> bool:
    """The KP plot of this page comes to equal the core's gains for the R this session's server
    state reports (polled: under load the browser may still be drawing earlier updates)."""
    R = await wait_idle(page)
    if R not in kp_cache:
        kp_cache[R] = expected_kp0(R)[0]
    want = kp_cache[R]
    deadline = time.monotonic() + timeout_s
    while True:
        shown = await page.evaluate("(n) => { const m = Bokeh.documents[0].get_model_by_name(n);"
                                    " return (m.data instanceof Map ? m.data.get('y') : m.data.y)[0]; }",
                                    page.kp_source)
        if abs(shown - want) <= 1e-6 * abs(want):
            return True
        if time.monotonic() > deadline:
            print(f"session shows KP[0] = {shown!r}, its own R = {R:.10g} gives {want!r}")
            return False
        await asyncio.sleep(0.3)


async def run_sessions(url: str, n_sessions: int, drags: int, tab: str = "Gain tables"):
    from playwright.async_api import async_playwright

    async with async_playwright() as p:
        browser = await p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        sessions = []
        for _ in range(n_sessions):  # open one after the other (page build is not what we measure)
            sessions.append(await open_session(browser, url, tab))
        kp_cache: dict = {}
        rng = np.random.default_rng(1)

        async def tune(k, page):
            out = []
            for d in range(drags):
                dx = float(rng.choice([-1, 1]) * (20 + 8 * k + 5 * d))
                out.append(await one_drag(page, dx, kp_cache))
            return out

        t0 = time.perf_counter()
        results = await asyncio.gather(*(tune(k, page) for k, (_, page, _) in enumerate(sessions)))
        wall = time.perf_counter() - t0
        # isolation: once every session is idle, each one shows the gains of its own final R
        own_final = [await shows_own_design(page, kp_cache) for _, page, _ in sessions]
        finals = [await wait_idle(page) for _, page, _ in sessions]
        results = [[(lat, timing, own_final[k]) for lat, timing, _ in rs] + [] for k, rs in enumerate(results)]
        for k, rs in enumerate(results):
            if rs:
                lat, timing, _ = rs[-1]
                rs[-1] = (lat, {**timing, "R": finals[k]}, own_final[k])
        errors = [e for _, _, errs in sessions for e in errs]
        await browser.close()
    return results, wall, errors


def summarize(label, results, wall, errors):
    lat = [r[0] for rs in results for r in rs if np.isfinite(r[0])]
    tot = [r[1]["total"] for rs in results for r in rs]
    own = all(r[2] for rs in results for r in rs)
    Rs = [rs[-1][1]["R"] for rs in results]
    print(f"\n== {label}: {len(results)} session(s), {sum(len(r) for r in results)} slider releases, {wall:.1f} s wall")
    if lat:
        print(f"release → new KP plot [ms]: median {statistics.median(lat):.0f}, p90 {np.percentile(lat, 90):.0f}, "
              f"max {max(lat):.0f}  (target < 1000)")
    print(f"server compute of the final update [ms]: median {statistics.median(tot):.0f}, max {max(tot)} "
          f"(design+stability+visible views; target < 250)")
    srv = [r[1].get("server_latency", float("nan")) for rs in results for r in rs]
    srv = [x for x in srv if np.isfinite(x)]
    if srv:
        print(f"server: last slider value received → result applied [ms]: median {statistics.median(srv):.0f}, "
              f"p90 {np.percentile(srv, 90):.0f}, max {max(srv):.0f} (queueing + compute; the rest is transport "
              f"and drawing in the browser)")
    n_lost = sum(1 for rs in results for r in rs if not np.isfinite(r[0]))
    if n_lost:
        print(f"{n_lost} release(s) not matched to a final plot within the 20 s window")
    print(f"every session shows the gains of its own R: {own}; {len(set(Rs))} distinct final R: "
          + ", ".join(f"{r:.4g}" for r in Rs))
    if errors:
        print("page errors:", errors[:5])
    return lat, tot, own


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sessions", type=int, default=10)
    ap.add_argument("--drags", type=int, default=5)
    ap.add_argument("--tabs", nargs="+", default=["Gain tables", "Compare"], choices=list(KP_SOURCE),
                    help="the tab each session tunes on (Compare also shows the margins: the stability "
                         "analysis runs on every change)")
    args = ap.parse_args()
    ip = bench_in_process()
    print(f"== in process ({ip['project']}, {ip['instants']} instants), every view shown:")
    print(f"Q/R change total {ip['median_total_ms']:.0f} ms median, {ip['max_total_ms']:.0f} ms max "
          f"(design {ip['design_ms']:.1f}, stability {ip['stability_ms']:.0f}, views {ip['views_ms']:.0f} ms)")
    print(f"naive python-control margins, one stability_margins per instant: {ip['naive_margins_ms']:.0f} ms; "
          f"ratio naive / app stability analysis = {ip['naive_margins_ms'] / ip['stability_only_ms']:.1f}×")
    port = free_port()
    proc = start_server(port)
    try:
        url = f"http://127.0.0.1:{port}/app"
        res = {}
        for tab in args.tabs:
            for n in (1, args.sessions):
                r, w, e = asyncio.run(run_sessions(url, n, args.drags + (3 if n == 1 else 0), tab))
                res[(tab, n)] = summarize(f"{tab} tab, {n} session(s)", r, w, e)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    lat1, _, own1 = res[(args.tabs[0], 1)]
    isolated = all(v[2] for v in res.values())
    ok = ip["max_total_ms"] < 250 and bool(lat1) and max(lat1) < 1000 and isolated
    print(f"\nverdict: server < 250 ms (all views) {ip['max_total_ms'] < 250}; 1 session release→plot < 1 s "
          f"{bool(lat1) and max(lat1) < 1000}; sessions isolated {isolated}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
