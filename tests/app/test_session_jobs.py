"""The jobs of a session on the server's bounded pool (``app/executor.py``), on a real asyncio loop
with a stand-in for the Bokeh document: jobs run in the pool's named threads, never on the loop or
in the default executor; past ``max_jobs_per_session`` / ``max_jobs_per_server`` a job is refused
with the limit named and nothing of the session changes, while the recompute chain waits for a slot
and then applies the latest request; a destroyed session's jobs are cancelled (the Monte Carlo's
event set, performance runs stopped at their next check point) and the pool becomes idle."""

from __future__ import annotations

import asyncio
import threading
import time

import pytest

from app.executor import SLOTS, JobCancelled, SessionJobs, server_executor
from app.guard import guarded
from app.state import ProjectState
from app.throttle import LatestWins
from gcs_core.errors import InputError
from gcs_core.limits import current_limits
from loop_doc import FakeDoc, run_loop, until

#: Short frozen-time scenarios: one Monte Carlo run takes a few milliseconds.
SCENARIOS = [{"name": "step at 55 s", "reference": {"type": "step", "amplitude_deg": 1.0, "start_s": 0.2},
              "frozen_time_s": 55.0, "duration_s": 3.0}]


async def opened(project_path, **kw) -> ProjectState:
    """A session on the loop with ``project_path`` open (the load is a job of the pool)."""
    s = ProjectState(doc=FakeDoc(asyncio.get_running_loop()), strict_paths=True, **kw)
    s.load_project_file(project_path)
    await until(lambda: s.project is not None and not s.working)
    return s


def test_jobs_run_in_the_bounded_pool_and_not_on_the_loop():
    seen = []

    def compute(x):
        seen.append(threading.current_thread().name)
        return x

    async def main():
        sched = LatestWins(compute, lambda r: None, lambda e: pytest.fail(str(e)),
                           doc=FakeDoc(asyncio.get_running_loop()))
        for i in range(5):
            sched.submit(i)
            await until(lambda: not sched.busy)
        return threading.current_thread().name

    loop_thread = run_loop(main)
    assert seen and all(name.startswith("gcs-job") for name in seen) and loop_thread not in seen
    assert server_executor()._max_workers == current_limits().max_jobs_per_server
    assert SLOTS.running == 0


def test_slots_are_counted_per_session_and_released_in_the_worker(monkeypatch):
    monkeypatch.setenv("GCS_MAX_JOBS_PER_SESSION", "2")
    monkeypatch.setenv("GCS_MAX_JOBS_PER_SERVER", "3")
    a, b = SessionJobs(), SessionJobs()
    held = [a.reserve("x"), a.reserve("y")]
    with pytest.raises(InputError, match=r"this session already runs 2 job\(s\).*GCS_MAX_JOBS_PER_SESSION"):
        a.reserve("z")
    held.append(b.reserve("x"))
    with pytest.raises(InputError, match=r"the server already runs 3 job\(s\).*GCS_MAX_JOBS_PER_SERVER"):
        b.reserve("y")
    gate = threading.Event()

    async def main():
        task = asyncio.ensure_future(a.run(held[0], lambda _: gate.wait(10), None))
        await asyncio.sleep(0.05)
        assert a.running == 2  # still held while the job runs in its worker
        gate.set()
        await task

    run_loop(main)
    assert a.running == 1  # released by the worker when the job returned
    for slot in held[1:]:
        slot.release()
        slot.release()  # releasing twice is harmless
    assert SLOTS.running == 0
    a.close()
    with pytest.raises(JobCancelled):
        a.reserve("after close")


def test_a_session_past_its_quota_is_refused_and_the_chain_waits(project_file, monkeypatch):
    """Quota 1: while a Monte Carlo runs, a report is refused (notification naming the limit, no
    state change), a Q/R change waits for the slot (told once) and is applied when the run ends."""
    monkeypatch.setenv("GCS_MAX_JOBS_PER_SESSION", "1")

    async def main():
        s = await opened(project_file({"scenarios": SCENARIOS}))
        R0 = s.design_result.lq.R
        s.run_montecarlo(runs=300, chunk_size=5)
        await until(lambda: s.mc_progress > 0)
        report_before = s.report_files
        guarded(s, "report")(s.build_report)()
        assert s.messages[-1][0] == "error"
        assert "GCS_MAX_JOBS_PER_SESSION" in s.messages[-1][1] and "report" in s.messages[-1][1]
        assert not s.report_running and s.report_files is report_before
        s.set_R(2.0 * R0)
        await until(lambda: any("waits for a free job slot" in m for _, m in s.messages), 10)
        assert s.design_result.lq.R == R0  # not yet: the Monte Carlo holds the session's slot
        s.cancel_montecarlo()
        await until(lambda: not s.working, 60)
        assert s.design_result.lq.R == 2.0 * R0 and s.mc_run is not None and s.mc_run.result.cancelled
        assert sum("waits for a free job slot" in m for _, m in s.messages) == 1

    run_loop(main)
    assert SLOTS.running == 0


def test_a_full_server_refuses_another_sessions_job(project_file, monkeypatch):
    monkeypatch.setenv("GCS_MAX_JOBS_PER_SERVER", "1")

    async def main():
        a = await opened(project_file({"scenarios": SCENARIOS}, folder="a"))
        b = await opened(project_file({"scenarios": SCENARIOS}, folder="b"))
        a.run_montecarlo(runs=300, chunk_size=5)
        await until(lambda: a.mc_progress > 0)
        with pytest.raises(InputError, match="the server already runs 1 job.*GCS_MAX_JOBS_PER_SERVER"):
            b.run_montecarlo(runs=4, chunk_size=4)
        assert not b.mc_running and b.mc_run is None and b.mc_progress == 0.0
        a.cancel_montecarlo()
        await until(lambda: not a.working, 60)
        b.run_montecarlo(runs=4, chunk_size=4)  # a slot is free again
        await until(lambda: not b.working, 60)
        assert b.mc_run is not None and b.mc_run.result.n_done == 4

    run_loop(main)
    assert SLOTS.running == 0


def test_a_destroyed_session_cancels_its_jobs_and_the_pool_becomes_idle(project_file):
    """A long Monte Carlo and a long performance run in flight, a pending pin: ``close`` (what
    ``on_session_destroyed`` calls) sets the run's cancel event, the runs stop at their next check
    point, every slot is released, and nothing is applied to the closed session any more."""

    async def main():
        s = await opened(project_file({"scenarios": SCENARIOS}))
        t = s.design_result.t_s
        s.run_performance(instants=[float(x) for x in t[10:190]], duration_s=60.0)
        s.run_montecarlo(runs=2000, chunk_size=5)
        await until(lambda: s.mc_progress > 0)
        assert s.perf_running and 0 < s.perf_progress < 0.5
        assert SLOTS.running_in(s.jobs.session_id) == 2
        event = s._mc_cancels[0]
        version, messages = s.version, list(s.messages)
        t0 = time.monotonic()
        s.close()
        assert event.is_set() and s.jobs.cancelled.is_set()
        waited = await until(lambda: SLOTS.running == 0, 60)
        s.set_R(3.0)  # a closed session computes nothing
        await asyncio.sleep(0.3)
        assert SLOTS.running == 0 and s.version == version
        assert s.mc_run is None and s.scenario_results == {} and s.messages == messages
        return waited, time.monotonic() - t0

    waited, _ = run_loop(main)
    assert waited < 60
    assert not [th for th in threading.enumerate() if th.name.startswith("gcs-job") and _busy(th)]


def _busy(thread) -> bool:
    """A pool thread is idle when it waits on the pool's work queue."""
    import sys
    import traceback

    frame = sys._current_frames().get(thread.ident)
    if frame is None:
        return False
    return not any(f.name in ("_worker",) and "get" in (f.line or "") for f in traceback.extract_stack(frame))
