"""What a view update sends (issue 16 item 4), no browser: a source is sent only when its data
change, and then only its changed columns when the rest stay; a text pane sends its new text alone
and ends up as a pane built afresh with that text; a Q/R change with every view shown sends no
message that repeats what the browser already shows.  The data themselves are checked against
views built afresh in ``test_live_views.py``."""

from __future__ import annotations

import math

import numpy as np
import panel as pn
import pytest
from bokeh.document import Document
from bokeh.document.events import ColumnDataChangedEvent, ModelChangedEvent
from bokeh.models import ColumnDataSource

from app import plots
from app.state import ProjectState
from app.views.base import alert, html, json_pane, markdown
from app.views.compare import CompareView
from app.views.design import DesignView
from app.views.filters import FiltersView
from app.views.gains import GainsView
from app.views.montecarlo import MonteCarloView
from app.views.performance import PerformanceView
from app.views.project import ProjectView
from app.views.stability import StabilityView

NAN = float("nan")


@pytest.mark.parametrize("a, b, same", [
    ([], [], True),
    ([], np.array([]), True),
    ([1.0, 2.0], np.array([1.0, 2.0]), True),
    (np.array([1, 2]), np.array([1.0, 2.0]), True),
    (np.array([1.0, NAN]), np.array([1.0, NAN]), True),
    (np.array([1.0, NAN]), np.array([1.0, 2.0]), False),
    (np.array([1.0, 2.0]), np.array([1.0, 2.0 + 1e-15]), False),
    (np.array([1 + 2j, NAN]), np.array([1 + 2j, NAN]), True),
    (np.array([1 + 2j]), np.array([1 - 2j]), False),
    ([1.0], [1.0, 2.0], False),
    (["a", "b"], ["a", "b"], True),
    (["a", "b"], np.array(["a", "b"]), True),
    (["a"], ["b"], False),
    (np.array(["1"]), np.array([1.0]), False),
    (np.array([True, False]), np.array([True, False]), True),
    ([np.array([1.0, NAN]), np.array([2.0])], [np.array([1.0, NAN]), np.array([2.0])], True),  # multi_line
    ([np.array([1.0, 2.0])], [np.array([1.0, 3.0])], False),
    (np.array([{"a": 1}], dtype=object), np.array([{"a": 1}], dtype=object), False),  # in doubt: sent
])
def test_same_column(a, b, same):
    assert plots.same_column(a, b) is same
    assert plots.same_column(b, a) is same


@pytest.mark.parametrize("x, want", [(1.0, 1.0), (1.01, 1.25), (1.3, 1.5), (2.0, 2.0), (2.6, 3.0), (7.0, 8.0),
                                     (8.5, 10.0), (0.0123, 0.0125), (123.4, 125.0), (4.0e-3, 4.0e-3)])
def test_nice_ceil(x, want):
    got = plots.nice_ceil(x)
    assert got == pytest.approx(want, rel=1e-12)
    assert x <= got < 1.25 * x + 1e-15 or got == pytest.approx(x)


def _live(*models):
    doc = Document()
    for m in models:
        doc.add_root(m)
    events = []
    doc.on_change(events.append)
    return events


def test_set_data_sends_nothing_for_the_same_data():
    src = plots.source("s", t=np.arange(3.0), y=np.array([1.0, NAN, 3.0]), name=["a", "b", "c"])
    events = _live(src)
    assert plots.set_data(src, {"t": [0.0, 1.0, 2.0], "y": np.array([1.0, NAN, 3.0]), "name": ["a", "b", "c"]}) is False
    assert events == []


def test_set_data_sends_the_changed_column_alone():
    src = plots.source("s", t=np.arange(3.0), y=np.zeros(3))
    events = _live(src)
    y = np.array([1.0, 2.0, 3.0])
    assert plots.set_data(src, {"t": np.arange(3.0), "y": y}) is True
    assert len(events) == 1 and isinstance(events[0], ColumnDataChangedEvent) and events[0].cols == ["y"]
    np.testing.assert_array_equal(src.data["y"], y)
    np.testing.assert_array_equal(src.data["t"], np.arange(3.0))


@pytest.mark.parametrize("new", [
    {"t": np.arange(4.0), "y": np.zeros(4)},   # another length: the whole data
    {"t": np.arange(3.0) + 1, "y": np.ones(3)},  # every column changed
    {"t": np.arange(3.0)},  # other columns
])
def test_set_data_replaces_the_whole_data_otherwise(new):
    src = plots.source("s", t=np.arange(3.0), y=np.zeros(3))
    events = _live(src)
    assert plots.set_data(src, new) is True
    assert len(events) == 1 and set(src.data) == set(new)
    assert getattr(events[0], "cols", None) is None  # all of it
    for k, v in new.items():
        np.testing.assert_array_equal(src.data[k], v)


TEXT = "**R** = 0.37 <script>alert(1)</script> & [a](javascript:alert(1))\n\n| a | b |\n|---|---|\n| 1 | 2 |\n"


def _props(model) -> dict:
    """The property values of a Bokeh model (stylesheets by what they load, not by identity)."""
    out = {}
    for k, v in model.properties_with_values(include_defaults=True).items():
        if k in ("id", "name", "subscribed_events"):
            continue
        if k == "stylesheets":
            v = [getattr(s, "url", None) or getattr(s, "css", None) or s for s in v]
        out[k] = v
    return out


@pytest.mark.parametrize("make, first, last", [
    (lambda x: markdown(x, sizing_mode="stretch_width", margin=(0, 5)), "", TEXT),
    (lambda x: alert(x, alert_type="warning"), "old", TEXT),
    (lambda x: html(x, sizing_mode="stretch_width"), "<b>old</b>", "<b style='color:red'>FAIL</b> &lt;x&gt;"),
    (lambda x: json_pane(x, depth=2), {"a": 1}, {"a": 2, "b": ["<script>"]}),
])
def test_a_text_pane_update_ends_as_a_pane_built_with_the_text(make, first, last):
    pane = make(first)
    doc = Document()
    doc.add_root(pn.Column(pane).get_root(doc))
    model = pane._models[next(iter(pane._models))][0]
    events = []
    doc.on_change(events.append)
    pane.object = last
    assert events and all(isinstance(e, ModelChangedEvent) and e.attr == "text" for e in events)
    fresh = make(last)
    fdoc = Document()
    fdoc.add_root(pn.Column(fresh).get_root(fdoc))
    want = fresh._models[next(iter(fresh._models))][0]
    assert _props(model) == _props(want)
    if isinstance(last, str):  # the JSON pane's text is JSON for its viewer, not HTML
        assert "<script>" not in model.text


def test_a_text_pane_takes_the_full_path_when_more_than_its_text_changes():
    pane = markdown("a")
    doc = Document()
    doc.add_root(pn.Column(pane).get_root(doc))
    model = pane._models[next(iter(pane._models))][0]
    pane.param.update(object="**c**", css_classes=["gcs-x"])
    fresh = markdown("**c**", css_classes=["gcs-x"])
    fdoc = Document()
    fdoc.add_root(pn.Column(fresh).get_root(fdoc))
    assert _props(model) == _props(fresh._models[next(iter(fresh._models))][0])
    assert "gcs-x" in model.css_classes and "strong" in model.text


def test_panel_never_picks_the_app_text_panes():
    assert type(pn.panel("**bold**")) is pn.pane.Markdown
    assert type(pn.panel({"a": 1})) is not type(json_pane({"a": 1}))


# ------------------------------------------------------------------ a Q/R change with every view shown
VIEWS = (ProjectView, DesignView, GainsView, StabilityView, FiltersView, PerformanceView, MonteCarloView,
         CompareView)


def _values(x):
    """A column as plain Python values, NaN as a marker (an oracle of its own: no ``plots`` code)."""
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_values(y) for y in (x.tolist() if isinstance(x, np.ndarray) else x)]
    if isinstance(x, complex):
        return ("complex", _values(x.real), _values(x.imag))
    if isinstance(x, float) and math.isnan(x):
        return "nan"
    return x


@pytest.fixture(scope="module")
def shown():
    """A session on the sample with every view shown, each in a live document of its own, a
    performance run and a pinned design; its documents' events from now on."""
    s = ProjectState(doc=None, strict_paths=True)
    s.load_default()
    s.run_performance(instants=[s.design_result.lq.t_design_s])
    s.pin()
    views = [cls(state=s) for cls in VIEWS]
    events = []
    for v in views:
        doc = Document()
        doc.add_root(pn.Column(v).get_root(doc))
        doc.on_change(events.append)
        v.show()
    return s, views, events


def _shown_data(views) -> dict:
    out = {}
    for v in views:
        for p in v._layout.select(pn.pane.Bokeh):
            for m in p.object.references():
                if isinstance(m, ColumnDataSource):
                    out[m.id] = {k: _values(c) for k, c in m.data.items()}
    return out


@pytest.mark.parametrize("R", [0.37, 0.41])
def test_a_q_r_change_sends_no_source_the_browser_already_shows(shown, R):
    s, views, events = shown
    before = _shown_data(views)
    events.clear()
    s.set_R(R)
    assert s.design_result.lq.R == R
    data_events = [e for e in events if isinstance(e, (ColumnDataChangedEvent, ModelChangedEvent))
                   and getattr(e, "attr", "data") == "data" and isinstance(e.model, ColumnDataSource)]
    assert data_events, "the change moved the plots"
    names = set()
    for e in data_events:
        src = e.model
        cols = e.cols if isinstance(e, ColumnDataChangedEvent) and e.cols else list(src.data)
        old = before.get(src.id, {})
        changed = [c for c in cols if old.get(c) != _values(src.data[c])]
        if isinstance(e, ColumnDataChangedEvent) and e.cols:  # some columns: each of them changed
            assert changed == cols, f"{src.name}: sent {cols}, changed {changed}"
        else:  # the whole data: something in it changed
            assert changed, f"{src.name}: sent {cols} unchanged"
        names.add(src.name)
    assert {"gains_KP", "stab_margins", "cmp_KP_current"} <= names
    assert "gains_events" not in names and "stab_events" not in names, "events do not change with R"
