"""The Tune button's job (``ProjectState.tune``): the core's tuner in the session's worker pool,
its progress reaching the state after each design, Cancel stopping it between designs with the
best so far kept, and the result offered to pin on the Compare tab and to adopt (undoable).

The oracle of the result is the core itself, called another way: the tuned project designed and
analysed directly, and the tuner's own ``TuneResult``."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_core.errors import InputError
from gcs_core.pipeline import design
from gcs_core.stability import analyze

from app.state import ProjectState
from app.views.filters import FiltersView
from loop_doc import run_loop, until
from tuning_session import OVER, UNREACHABLE, cancelled_tuning, tuning



def test_tune_progress_pin_and_adopt_undoable(project_file):
    s = ProjectState(doc=None, strict_paths=True)
    s.load_project_file(project_file(OVER))
    before = s.project
    view = FiltersView(state=s)
    view.show()
    seen = []
    s.param.watch(lambda e: seen.append(e.new), "tune_progress")
    view.max_evals.value = 6
    view.tune.clicks += 1
    done = s.tune_done
    assert done is not None and not s.tune_running
    res = done.result
    # the tab shows the result's figures and offers it
    assert f"{res.evaluations} designs evaluated (budget 6)" in view.progress_text.object
    assert f"{res.violation:.4g}" in view.progress_text.object or res.violation == 0
    assert len(view.bounding.value) == len(res.bounding) and view.bounding.visible == bool(res.bounding)
    assert not view.pin_tuned.disabled and not view.adopt.disabled and view.cancel.disabled
    assert seen and [p.evaluations for p in seen] == sorted(p.evaluations for p in seen)
    # at most max_evals designs, plus one full check of the best fast design (gcs_core.tuning.tune)
    assert seen[-1].evaluations <= 6 + 1 and all(p.max_evals == 6 for p in seen)
    best = [p.best_violation for p in seen]
    assert all(b2 <= b1 + 1e-12 for b1, b2 in zip(best, best[1:])), "the best violation never grows"
    assert res.project is not None and s.project is before, "tuning does not change the session's design"
    # the offered design is the tuned project, designed and analysed on the session's database
    want = design(res.project, s.database)
    np.testing.assert_allclose(done.design_result.gains.KP, want.gains.KP)
    np.testing.assert_allclose(done.stability.gm_low_db, analyze(want).gm_low_db, equal_nan=True)
    s.pin_tuned()
    assert s.pinned.design_result is done.design_result and "tuned" in s.pinned.label
    s.adopt_tuned()
    assert s.project.data["lq"] == res.project.data["lq"]
    assert s.project.data["filters"] == res.project.data["filters"]
    np.testing.assert_allclose(s.design_result.gains.KP, want.gains.KP)
    s.undo()
    assert s.project.data["lq"] == before.data["lq"] and s.project.data["filters"] == before.data["filters"]
    assert not s.modified


def test_tune_without_result_cannot_be_pinned_or_adopted(project_file):
    s = ProjectState(doc=None, strict_paths=True)
    s.load_project_file(project_file(OVER))
    for f in (s.pin_tuned, s.adopt_tuned):
        with pytest.raises(InputError, match="Tune"):
            f()
    for bad in (0, -3, 1.5, "x", 10**6):
        with pytest.raises(InputError, match="max evaluations"):
            s.tune(max_evals=bad)
    assert s.tune_done is None and not s.tune_running


def test_tune_in_the_pool_reports_progress_and_cancel_keeps_the_best(project_file):
    cancelled_tuning(project_file(UNREACHABLE))


def test_a_closed_session_stops_its_tuner(project_file):
    from app.executor import SLOTS

    async def close(s):
        s.close()
        await until(lambda: SLOTS.running == 0, timeout_s=120)  # the pool falls idle: the tuner stopped

    s, seen = run_loop(lambda: tuning(project_file(UNREACHABLE), 400, close))
    assert s.tune_done is None and seen[-1].evaluations < 400
