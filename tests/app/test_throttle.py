"""The latest-wins scheduler of the recompute chain, on a real asyncio loop with a stand-in for the
Bokeh document (its next-tick callbacks run on the loop, like Bokeh's)."""

from __future__ import annotations

import asyncio
import threading
import time

import pytest

from app.throttle import LatestWins
from loop_doc import FakeDoc, run_loop


@pytest.mark.parametrize("compute_s,gap_s,n", [(0.04, 0.004, 25), (0.01, 0.0, 40), (0.002, 0.01, 8)])
def test_latest_wins_never_queues_stale_work(compute_s, gap_s, n):
    applied, computed_in = [], []
    loop_thread = []

    def compute(x):
        computed_in.append(threading.get_ident())
        time.sleep(compute_s)
        return x

    def apply(x):
        loop_thread.append(threading.get_ident())
        applied.append(x)

    async def main():
        sched = LatestWins(compute, apply, on_error=lambda e: pytest.fail(str(e)), doc=FakeDoc(asyncio.get_running_loop()))
        for i in range(n):
            sched.submit(i)
            await asyncio.sleep(gap_s)
        while sched.busy:
            await asyncio.sleep(0.005)
        return sched, threading.get_ident()

    sched, loop_ident = run_loop(main)
    assert applied[-1] == n - 1, "the newest request is always computed and applied"
    assert applied == sorted(applied) and len(set(applied)) == len(applied), "results arrive in order, once"
    assert sched.computed == len(applied) and sched.computed + sched.dropped == sched.submitted == n
    # at most one compute in flight: the computations never outnumber the compute slots of the run time
    if gap_s < compute_s:
        assert sched.computed < n
    assert all(t != loop_ident for t in computed_in), "compute runs off the event loop"
    assert all(t == loop_ident for t in loop_thread), "apply runs on the event loop (document lock)"


def test_errors_are_reported_and_the_scheduler_recovers():
    errors, applied = [], []

    def compute(x):
        if x == 1:
            raise ValueError("bad request 1")
        return x

    async def main():
        sched = LatestWins(compute, applied.append, errors.append, doc=FakeDoc(asyncio.get_running_loop()))
        sched.submit(1)
        while sched.busy:
            await asyncio.sleep(0.005)
        sched.submit(2)
        while sched.busy:
            await asyncio.sleep(0.005)

    run_loop(main)
    assert [str(e) for e in errors] == ["bad request 1"] and applied == [2]


def test_without_document_computes_synchronously():
    out = []
    sched = LatestWins(lambda x: x * 2, out.append, lambda e: None)
    for i in range(3):
        sched.submit(i)
    assert out == [0, 2, 4] and not sched.busy
