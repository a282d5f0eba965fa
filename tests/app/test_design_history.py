"""Undo and redo stacks of the design (app/history.py): steps, coalesced slider drags, redo."""

from __future__ import annotations

import pytest

from app.history import Design, DesignHistory


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def design(R, filters=None, edits=()):
    return Design({"Q": [1.0, 1.0, 1.0], "R": R, "design_time": "max_qalpha"}, filters, edits)


@pytest.fixture
def history():
    clock = Clock()
    h = DesignHistory(coalesce_s=0.8, clock=clock)
    h.clock = clock
    return h


def test_undo_redo_round_trip(history):
    assert not history.can_undo and history.undo(design(9)) is None
    history.record(design(1), "R")
    history.clock.t = 5
    history.record(design(2), "R")  # a later drag of the same slider: a step of its own
    assert len(history) == 2
    assert history.undo(design(3)) == design(2)
    assert history.undo(design(2)) == design(1)
    assert history.undo(design(1)) is None
    assert history.redo(design(1)) == design(2)
    assert history.redo(design(2)) == design(3)
    assert not history.can_redo


@pytest.mark.parametrize("kinds, dt, steps, last_step", [
    (["R"] * 20, 0.05, 1, 0),  # one drag: one step, back to where it began
    (["R"] * 3, 2.0, 3, 2),  # three separate changes
    (["R", "Q", "R"], 0.05, 3, 2),  # different sliders
    (["filters[0].zeta_pole"] * 5 + ["filters.add"], 0.05, 2, 5),
])
def test_coalescing(history, kinds, dt, steps, last_step):
    for i, k in enumerate(kinds):
        history.clock.t += dt
        history.record(design(float(i)), k)
    assert len(history) == steps
    assert history.undo(design(99.0)) == design(float(last_step))


def test_a_change_clears_redo_and_undo_breaks_a_drag(history):
    history.record(design(1), "R")
    history.undo(design(2))
    assert history.can_redo
    history.record(design(1), "R")
    assert not history.can_redo
    history.clock.t += 0.1
    history.undo(design(3))
    history.record(design(1), "R")  # right after an undo: a new step even within the window
    assert len(history) == 1


def test_design_restores_only_design_keys():
    data = {"lq": {"R": 1.0}, "filters": [{"type": "notch"}], "montecarlo": {"runs": 5}}
    d = Design.of(data, (("KP", 1.0, 2.0),))
    data["lq"]["R"] = 7.0  # the snapshot is a copy
    assert d.lq == {"R": 1.0}
    other = {"lq": {"R": 3.0}, "montecarlo": {"runs": 9}}
    out = d.data_with(other)
    assert out == {"lq": {"R": 1.0}, "filters": [{"type": "notch"}], "montecarlo": {"runs": 9}}
    assert other == {"lq": {"R": 3.0}, "montecarlo": {"runs": 9}}
    assert "filters" not in Design.of({"lq": {}}, ()).data_with({"lq": {}, "filters": []})
