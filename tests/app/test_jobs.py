"""The one job mechanism of a session (``app/jobs.py``): the running flag is set while a job is in
flight or waits, the result is applied in one update, an error is reported and clears the flag,
on a real asyncio loop with a stand-in for the Bokeh document."""

from __future__ import annotations

import asyncio
import time

import param
import pytest

from app.jobs import Job
from loop_doc import FakeDoc, run_loop


class Store(param.Parameterized):
    running = param.Boolean(default=False)
    value = param.Parameter(default=None)


def compute(x):
    time.sleep(0.02)
    if x == "bad":
        raise ValueError("bad request")
    return x * 2


def test_flag_follows_the_job_and_the_result_is_applied_once():
    store, errors, updates = Store(), [], []
    store.param.watch(lambda *events: updates.append({e.name: e.new for e in events}), ["running", "value"])

    async def main():
        job = Job(store, compute, lambda r: {"value": r}, "running", errors.append,
                  doc=FakeDoc(asyncio.get_running_loop()))
        job.submit(1)
        assert store.running  # set at once, before the worker starts
        await asyncio.sleep(0.005)  # 1 is in flight now
        job.submit(2)  # 2 waits
        while job.scheduler.busy:
            await asyncio.sleep(0.005)

    run_loop(main)
    assert errors == [] and store.value == 4 and not store.running
    # the result of 1 arrives while 2 waits (flag stays on), then 2 clears it, in the same update
    assert updates[1:] == [{"value": 2}, {"value": 4, "running": False}]


def test_error_is_reported_clears_the_flag_and_keeps_the_result():
    store, errors = Store(value=10), []

    async def main():
        job = Job(store, compute, lambda r: {"value": r}, "running", errors.append,
                  doc=FakeDoc(asyncio.get_running_loop()))
        job.submit("bad")
        while job.scheduler.busy:
            await asyncio.sleep(0.005)

    run_loop(main)
    assert [str(e) for e in errors] == ["bad request"] and store.value == 10 and not store.running


@pytest.mark.parametrize("request_, value, error", [(3, 6, None), ("bad", None, "bad request")])
def test_without_document_the_job_runs_synchronously(request_, value, error):
    store, errors = Store(), []
    job = Job(store, compute, lambda r: {"value": r}, "running", errors.append)
    job.submit(request_)
    assert store.value == value and not store.running and [str(e) for e in errors] == ([error] if error else [])
