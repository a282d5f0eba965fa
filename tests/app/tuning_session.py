"""A session with a tunable filter chain, and a tuner run driven on a real loop (the Tune
job's tests in the server pool, ``test_tune_job.py``, and on a Dask cluster, ``test_app_dask.py``).
No Panel import here."""

from __future__ import annotations

import asyncio

import numpy as np

from app.state import ProjectState
from loop_doc import FakeDoc, run_loop, until
from synthetic import DELETE

NOTCH = {"type": "notch", "name": "notch1", "omega_rad_s": {"value": 20.0, "tune": {"min": 16.0, "max": 26.0}},
         "zeta_zero": 0.05, "zeta_pole": {"value": 0.5, "tune": {"min": 0.2, "max": 0.9}}}
OVER = {"schema_version": 2, "notch": DELETE, "filters": [NOTCH]}
#: ``OVER`` with a gain margin no design reaches: the search runs its whole budget, so a test that
#: stops it mid-run (cancel, close, a killed worker) never races a search that already finished
#: (``OVER`` meets every requirement after about 12 designs, 0.4 s).
UNREACHABLE = {**OVER, "requirements.gm_high_db": 60.0}


async def tuning(path, designs: int, stop) -> tuple:
    """On the loop: open ``path``, start a tuner of at most ``designs`` designs, wait for two
    progress reports, then ``stop(state)`` (an awaitable that returns once the tuner is gone);
    returns (state, progress reports)."""
    s = ProjectState(doc=FakeDoc(asyncio.get_running_loop()), strict_paths=True)
    s.load_project_file(path)
    await until(lambda: s.project is not None and not s.working)
    seen = []
    s.param.watch(lambda e: seen.append(e.new), "tune_progress")
    s.tune(max_evals=designs)
    assert s.tune_running
    await until(lambda: len(seen) >= 2, timeout_s=120)
    await stop(s)
    return s, seen


def cancelled_tuning(path) -> ProjectState:
    """A tuner of at most 400 designs on ``path``, cancelled after two progress reports: the
    checks every executor of the job must pass (the best design so far kept, every design
    reported, a notification saying so, the session idle); returns the state."""

    async def cancel(s):
        s.cancel_tune()
        await until(lambda: not s.tune_running, timeout_s=120)

    s, seen = run_loop(lambda: tuning(path, 400, cancel))
    done = s.tune_done
    assert done is not None and done.result.cancelled
    assert seen[-1].evaluations < 400 and len(done.result.history) == seen[-1].evaluations
    assert done.design_result is not None and np.isfinite(done.result.violation)
    assert any(m[0] in ("warning", "success") and "cancelled" in m[1] for m in s.messages), s.messages
    assert not s.working, [job.scheduler.busy for job in s._jobs]
    return s
