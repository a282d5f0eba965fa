"""A coefficient CSV uploaded over the sample: it has no flight events, and the sample's
integrator-off windows are given relative to events (lift-off, the stage 2 and 3 burnouts).
The table keeps the events of the database it replaces, and the user is told so."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_core.design.gains import resolve_integrator_off

from app.state import ProjectState


@pytest.fixture
def sample_state():
    s = ProjectState(doc=None, want_stability=False)
    s.load_default()
    return s


def test_an_uploaded_csv_keeps_the_previous_events_and_says_so(sample_state):
    state = sample_state
    events = state.database.events
    assert events and any(isinstance(w, dict) for w in state.project.data["schedule"]["integrator_off"])
    windows = resolve_integrator_off(state.project.data["schedule"]["integrator_off"], events)
    state.upload_database(state.database_csv().encode(), "edited.csv")
    assert state.project.data["database"] == {"coefficients": "edited.csv"}
    assert state.database.events == events
    # the resolved windows, hence the gains, are the ones of the sample
    np.testing.assert_array_equal(resolve_integrator_off(state.project.data["schedule"]["integrator_off"],
                                                         state.database.events), windows)
    off = ~state.design_result.gains.integrator_on
    t = state.design_result.gains.t_s
    assert np.all(off == np.any([(t >= a) & (t <= b) for a, b in windows], axis=0))
    warnings = [m for level, m in state.messages if level == "warning"]
    assert any("edited.csv has no flight events" in m and events[0].name in m for m in warnings), state.messages
