"""A session with a tunable filter chain, and a tuner run driven on a real loop (the Tune
job's tests in the server pool, ``test_tune_job.py``, and on a Dask cluster, ``test_app_dask.py``).
No Panel import here."""

from __future__ import annotations

import asyncio

from app.state import ProjectState
from loop_doc import FakeDoc, until
from synthetic import DELETE

NOTCH = {"type": "notch", "name": "notch1", "omega_rad_s": {"value": 20.0, "tune": {"min": 16.0, "max": 26.0}},
         "zeta_zero": 0.05, "zeta_pole": {"value": 0.5, "tune": {"min": 0.2, "max": 0.9}}}
OVER = {"schema_version": 2, "notch": DELETE, "filters": [NOTCH]}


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
