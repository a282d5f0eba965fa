"""A stand-in for a session's Bokeh document on a real asyncio loop: its next-tick callbacks run
on the loop, like Bokeh's (a coroutine returned by a callback becomes a task).  With it the app's
schedulers and jobs run as in the server: computations in the worker pool, results applied on the
loop."""

from __future__ import annotations

import asyncio
import inspect
import time


class FakeDoc:
    def __init__(self, loop):
        self.loop = loop
        self.locked_calls = 0

    def add_next_tick_callback(self, cb):
        def run():
            out = cb()
            if inspect.isawaitable(out):
                self.loop.create_task(out)
            else:
                self.locked_calls += 1

        self.loop.call_soon(run)


async def until(predicate, timeout_s: float = 60.0, poll_s: float = 0.01) -> float:
    """Wait (on the loop) until ``predicate()`` is true; the seconds waited.  Fails after ``timeout_s``."""
    t0 = time.monotonic()
    while not predicate():
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"not true after {timeout_s:g} s: {predicate}")
        await asyncio.sleep(poll_s)
    return time.monotonic() - t0


def run_loop(main):
    """``asyncio.run(main())`` in a thread of its own, and its result (or its exception).

    A fresh thread has no running loop even when the test's thread has one: the sync Playwright
    API of the UI tests keeps a loop running in the thread of the xdist worker that ran them, and
    ``asyncio.run`` refuses to start beside it."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="test-loop") as ex:
        return ex.submit(asyncio.run, main()).result()
