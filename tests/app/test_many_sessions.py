"""Many sessions of one real ``panel serve app``, driven at the protocol level by
``tests/app/ws_client.py`` (Bokeh's websocket messages, no browser, all sessions on one loop).

* A session opens with its first tab only; the other tabs' models reach the browser when the
  tab is first shown (lazy tabs, ``app.layout.LazyTabs``).
* Sessions tuning R at the same time each see only their own design: every KP data update a
  session receives is the core's gain table for one of the R values that session sent.
* ``panel serve --num-procs 2`` serves two sessions, each tuning its own R.

The latency figures of many sessions are measured in ``benchmarks/bench_app_sessions.py``; this
file asserts no timings.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import replace

import pytest
from server_helpers import free_port, panel_serve_command, serve
from ws_client import WsSession
from loop_doc import run_loop

GAINS_TAB = 3  # "Gain tables" in app.layout.TAB_NAMES
WAIT_S = 180.0


def sample_R() -> float:
    """The default sample's R (read from the file: the oracle follows the shipped sample)."""
    from gcs_core.project import load_project
    from gcs_core.samples import sample_path

    return float(load_project(sample_path("vls_pitch")).data["lq"]["R"])


def kp0_of(R_values) -> dict:
    """{R: KP[0] of the core's design of the default sample with that R} (the oracle)."""
    from gcs_core.pipeline import design, load_database
    from gcs_core.project import load_project
    from gcs_core.samples import sample_path

    project = load_project(sample_path("vls_pitch"))
    db = load_database(project)
    return {R: float(design(replace(project, data={**project.data, "lq": {**project.data["lq"], "R": R}}),
                            db).gains.KP[0]) for R in R_values}


@pytest.fixture(scope="module")
def warm():
    from gcs_core.warmup import warm_up

    warm_up()  # the kernels land in the on-disk cache: the servers only load them


async def open_on_gains(url: str) -> WsSession:
    s = await WsSession.open(url)
    assert await s.wait(lambda: s.find("gcs-project-save") is not None, WAIT_S), "the first tab never came"
    await s.show_tab(GAINS_TAB)
    assert await s.wait(lambda: s.column("gains_KP", "y") is not None, WAIT_S), "the Gain tables tab never came"
    s.watch_source("gains_KP")
    return s


async def tune(s: WsSession, xs: list[float], oracle: dict) -> list[float]:
    """Send each slider value x = log10(R) and wait for the KP data of that R; the KP[0] values the
    session received meanwhile."""
    slider = s.find("gcs-slider-r")
    for x in xs:
        want = oracle[10.0 ** x]
        n = len(s.data_log)
        await s.set_value(slider, "value", x)
        assert await s.wait(lambda: any(math.isclose(v, want, rel_tol=1e-9) for _, _, v in s.data_log[n:]),
                            WAIT_S), f"R = {10.0 ** x:g} never reached the KP plot"
    return [v for _, _, v in s.data_log]


def run_sessions(url: str, n: int, changes: int) -> None:
    """``n`` sessions tune at once, session k over its own R values; each must see only its own."""
    xs = [[-0.8 + 1.2 * (k + n * j) / (n * changes) for j in range(changes)] for k in range(n)]
    oracle = kp0_of(10.0 ** x for row in xs for x in row)
    initial = kp0_of([sample_R()])[sample_R()]

    async def main():
        sessions = [await open_on_gains(url) for _ in range(n)]
        try:
            for s in sessions:
                assert math.isclose(float(s.column("gains_KP", "y")[0]), initial, rel_tol=1e-9)
            return await asyncio.gather(*(tune(s, xs[k], oracle) for k, s in enumerate(sessions)))
        finally:
            for s in sessions:
                await s.close()

    received = run_loop(main)
    for k, values in enumerate(received):
        own = [initial] + [oracle[10.0 ** x] for x in xs[k]]
        others = [oracle[10.0 ** x] for j, row in enumerate(xs) if j != k for x in row]
        assert values, f"session {k} received no KP update"
        foreign = [v for v in values if not any(math.isclose(v, w, rel_tol=1e-9) for w in own)]
        assert foreign == [], (k, foreign, [v for v in foreign if any(math.isclose(v, w, rel_tol=1e-9)
                                                                        for w in others)])
        assert math.isclose(values[-1], own[-1], rel_tol=1e-9)  # it ends on its own last R


def test_a_session_opens_with_the_first_tab_and_builds_a_tab_when_first_shown(warm, tmp_path):
    with serve(tmp_path / "panel-serve.log") as served:
        async def main():
            s = await WsSession.open(served.base_url)
            try:
                assert await s.wait(lambda: s.find("gcs-project-save") is not None, WAIT_S)
                assert s.find("gcs-entry-r") is not None  # the sidebar comes with it
                # no model of another tab exists in the document yet
                assert s.source_id("gains_KP") is None and s.source_id("stab_nichols") is None
                assert s.source_id("db_coefficients") is None
                await s.show_tab(GAINS_TAB)
                assert await s.wait(lambda: s.column("gains_KP", "y") is not None, WAIT_S)
                assert s.source_id("stab_nichols") is None  # still only the tabs shown
                return s.column("gains_KP", "y")
            finally:
                await s.close()

        kp = run_loop(main)
    assert math.isclose(float(kp[0]), kp0_of([sample_R()])[sample_R()], rel_tol=1e-9)


def test_sessions_tuning_at_once_each_see_only_their_own_design(warm, tmp_path):
    with serve(tmp_path / "panel-serve.log") as served:
        run_sessions(served.base_url, n=4, changes=4)


def test_num_procs_2_serves_two_sessions_each_with_its_own_design(warm, tmp_path):
    port = free_port()
    with serve(tmp_path / "panel-serve.log", cmd=panel_serve_command(port, "--num-procs", "2"), port=port) as served:
        import psutil

        workers = psutil.Process(served.proc.pid).children()
        try:
            assert len(workers) == 2, workers  # Tornado forked two server processes sharing the port
            run_sessions(served.base_url, n=2, changes=3)
        finally:  # the forked workers outlive a terminated parent: stop them too
            for w in workers:
                w.terminate()
            for w in psutil.wait_procs(workers, timeout=10)[1]:
                w.kill()
