"""Live views update, they do not rebuild (issue 16 item 4), on the sample project, no browser.

Every view with figures is built and shown on one session; then R, the selected and the design
instant and a filter parameter change.  After the changes each view still has the same figures,
sources and every other Bokeh model (identity), and its data equal those of a view built afresh
on a second session that was given the same inputs before its views existed: the fresh view's
data come from its first fill, not from the update of a view that showed an older design.
"""

from __future__ import annotations

import numpy as np
import panel as pn
import pytest
from bokeh.models import ColumnDataSource, Model

from app.filters import param_views
from app.state import ProjectState
from app.views.compare import CompareView
from app.views.database import DatabaseView
from app.views.design import DesignView
from app.views.filters import FiltersView
from app.views.gains import GainsView
from app.views.stability import StabilityView

VIEWS = (DatabaseView, DesignView, GainsView, StabilityView, FiltersView, CompareView)
R_NEW = 0.37
FILTER_FACTOR = 1.15


def _filter_key(s: ProjectState):
    pv = next(p for p in param_views(s.filters_data)[0] if p.param.startswith("zeta") and p.form == "constant")
    return pv.key, pv.value * FILTER_FACTOR


def _changes(s: ProjectState, key, value, t_sel):
    s.set_R(R_NEW)
    s.set_filter_parameter(key, value)
    s.set_design_time(float(t_sel))
    s.selected_time = float(s.design_result.t_s[7])


def _figures(view) -> list:
    return [p.object for p in view._layout.select(pn.pane.Bokeh)]


def _models(view) -> dict:
    """Every Bokeh model of the view's figures, by id."""
    out = {}
    for fig in _figures(view):
        for m in fig.references():
            out[m.id] = m
    return out


def _sources(view) -> dict:
    return {m.name: m for m in _models(view).values() if isinstance(m, ColumnDataSource) and m.name}


def _same_column(a, b, where: str) -> None:
    if isinstance(a, (list, tuple)) and a and isinstance(a[0], (np.ndarray, list)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _same_column(x, y, f"{where}[{i}]")
        return
    x, y = np.asarray(a), np.asarray(b)
    assert x.shape == y.shape, f"{where}: shape {x.shape} != {y.shape}"
    if x.dtype.kind in "fc" or y.dtype.kind in "fc":
        np.testing.assert_array_equal(x.astype(complex), y.astype(complex), err_msg=where)
    else:
        assert x.tolist() == y.tolist(), where


@pytest.fixture(scope="module")
def sessions():
    """(updated state, its views and their models before the changes, fresh state, fresh views)."""
    live = ProjectState(doc=None, strict_paths=True)
    live.load_default()
    live.pin()
    views = [cls(state=live) for cls in VIEWS]
    for v in views:
        v.show()
    before = [(v, _models(v), _figures(v)) for v in views]
    key, value = _filter_key(live)
    t_sel = live.design_result.t_s[40]
    _changes(live, key, value, t_sel)

    fresh = ProjectState(doc=None, strict_paths=True)
    fresh.load_default()
    fresh.pin()
    _changes(fresh, key, value, t_sel)
    fresh_views = [cls(state=fresh) for cls in VIEWS]
    for v in fresh_views:
        v.show()
    return live, before, fresh, fresh_views


def test_the_changes_change_the_design(sessions):
    live, _, fresh, _ = sessions
    assert live.design_result.lq.R == R_NEW and live.stability is not None
    np.testing.assert_array_equal(live.design_result.gains.KP, fresh.design_result.gains.KP)
    assert live.pinned is not None and not np.array_equal(live.pinned.design_result.gains.KP,
                                                          live.design_result.gains.KP)


@pytest.mark.parametrize("i", range(len(VIEWS)), ids=[c.__name__ for c in VIEWS])
def test_an_update_keeps_every_figure_and_model(sessions, i):
    _, before, _, _ = sessions
    view, models0, figures0 = before[i]
    assert figures0, "the view has figures"
    assert [id(f) for f in _figures(view)] == [id(f) for f in figures0]
    models1 = _models(view)
    assert models1.keys() == models0.keys(), "an update added or replaced Bokeh models"
    assert all(models1[k] is models0[k] for k in models0)
    for fig in figures0:
        for r in fig.renderers:
            src = getattr(r, "data_source", None)
            assert src is None or src.id in models0


@pytest.mark.parametrize("i", range(len(VIEWS)), ids=[c.__name__ for c in VIEWS])
def test_updated_data_equal_a_freshly_built_view(sessions, i):
    _, before, _, fresh_views = sessions
    view = before[i][0]
    got, want = _sources(view), _sources(fresh_views[i])
    assert got.keys() == want.keys()
    assert any(len(next(iter(s.data.values()), [])) for s in got.values()), "the view shows data"
    for name, src in got.items():
        assert src.data.keys() == want[name].data.keys(), name
        for col in src.data:
            _same_column(src.data[col], want[name].data[col], f"{type(view).__name__} {name}.{col}")


def test_stability_texts_and_ranges_equal_a_fresh_view(sessions):
    _, before, _, fresh_views = sessions
    v = next(b[0] for b in before if isinstance(b[0], StabilityView))
    f = next(x for x in fresh_views if isinstance(x, StabilityView))
    assert v.nic.title.text == f.nic.title.text and v.verdict.object == f.verdict.object
    assert v.margin_note.object == f.margin_note.object and v.jump.options == f.jump.options
    assert (v.time.start, v.time.end, v.time.value) == (f.time.start, f.time.end, f.time.value)
    for a, b in ((v.nic, f.nic), (v.pz, f.pz), (v.ff, f.ff)):
        assert (a.x_range.start, a.x_range.end, a.y_range.start, a.y_range.end) == \
               (b.x_range.start, b.x_range.end, b.y_range.start, b.y_range.end)


def test_the_z_plane_map_is_built_on_first_show_with_the_current_poles(sessions):
    live, before, _, _ = sessions
    v = next(b[0] for b in before if isinstance(b[0], StabilityView))
    assert live.stability.discrete is not None and v.plane.visible
    n0 = len(_models(v))
    assert v.zp is None, "the z-plane figure is built when the user first picks it"
    v.plane.value = "z-plane"
    try:
        assert v.zp is not None and v.zp.visible and not v.pz.visible
        src = next(r.data_source for r in v.zp.renderers if r.data_source is v.src_zpoles)
        d = live.stability.discrete
        assert len(src.data["re"]) == int(np.sum(~d.poles_hidden))
        zp = v.zp
        v.plane.value = "s-plane"
        v.plane.value = "z-plane"
        assert v.zp is zp, "built once"
        assert len(_models(v)) > n0
    finally:
        v.plane.value = "s-plane"


def test_a_view_in_a_live_document_sends_data_changes_only():
    """The server's order: the Stability view is built and attached to the session's document
    before the analysis exists; its first fill and a later update then change source data, ranges
    and texts only, and never add a model (which would make Bokeh walk the whole document and
    send new models)."""
    from bokeh.document import Document
    from bokeh.document.events import ModelChangedEvent

    s = ProjectState(doc=None, strict_paths=True, want_stability=False)
    s.load_default()
    assert s.stability is None
    v = StabilityView(state=s)
    doc = Document()
    doc.add_root(pn.Column(v).get_root(doc))
    ids = {m.id for m in doc.models}
    events = []
    doc.on_change(events.append)
    s.want_stability = True
    v.show()  # the tab's first show: the analysis, then the first fill
    assert s.stability is not None and len(v.src_flex.data["t"]) == s.stability.t_s.size
    s.set_R(R_NEW)
    assert events
    assert {m.id for m in doc.models} == ids, "a fill added Bokeh models to the live document"
    for e in events:
        if isinstance(e, ModelChangedEvent):
            assert not isinstance(e.new, Model) and not (
                isinstance(e.new, (list, tuple)) and any(isinstance(x, Model) for x in e.new)), e.attr


def test_the_stability_tab_first_show_analyses_once_while_its_view_is_built():
    """On a real loop (the server's order): the tab change submits the analysis at once, the view
    is built in the pool meanwhile, and its first show does not ask for a second one; the view ends
    up showing that one analysis."""
    import asyncio

    from app.layout import TAB_NAMES, _session
    from loop_doc import FakeDoc, run_loop, until

    async def main():
        s = ProjectState(doc=FakeDoc(asyncio.get_running_loop()), strict_paths=True, want_stability=False)
        s.load_default()
        await until(lambda: s.design_result is not None and not s.working)
        app, _ = _session(s, s._doc)
        tabs, lazy = app.select(pn.Tabs)[0], app._gcs_tabs
        i = TAB_NAMES.index("Stability")
        n0 = len(s.timings)
        tabs.active = i
        assert s.pending and lazy.views[i] is None, "the analysis starts before the view exists"
        await until(lambda: lazy.views[i] is not None and s.stability is not None and not s.working)
        await asyncio.sleep(0.2)  # a second request would be submitted by now
        return s, lazy.views[i], len(s.timings) - n0

    s, view, n_runs = run_loop(main)
    assert n_runs == 1 and not s.pending
    np.testing.assert_array_equal(view.src_m.data["t"], s.stability.t_s)
    np.testing.assert_array_equal(view.src_m.data["pm"], np.minimum(np.abs(s.stability.pm_deg), 180.0))


def test_the_bode_plot_is_not_resent_on_a_q_r_change_and_follows_a_filter_edit():
    """Q, R and the design instant do not change the filter chain: the Filters tab's Bode sources
    are left as they are (no change sent); a filter edit replaces them with the new chain's."""
    from bokeh.document import Document

    s = ProjectState(doc=None, strict_paths=True)
    s.load_default()
    v = FiltersView(state=s)
    v.show()
    doc = Document()
    doc.add_root(pn.Column(v).get_root(doc))
    events = []
    doc.on_change(events.append)
    bode = {v.src_bode.id, v.src_sections.id, v.src_bands.id, v.src_nyquist.id, v.src_t.id}
    mag0 = np.array(v.src_bode.data["mag_db"])
    s.set_R(R_NEW)
    s.set_design_time(float(s.design_result.t_s[30]))
    assert s.design_result.lq.R == R_NEW
    assert not [e for e in events if getattr(getattr(e, "model", None), "id", None) in bode]
    assert [e for e in events if getattr(getattr(e, "model", None), "id", None) == v.src_m.id], "margins follow"
    key, value = _filter_key(s)
    s.set_filter_parameter(key, value)
    assert not np.array_equal(v.src_bode.data["mag_db"], mag0)
    fresh = FiltersView(state=s)
    fresh.show()
    for src in ("src_bode", "src_sections", "src_bands"):
        for col, val in getattr(fresh, src).data.items():
            _same_column(getattr(v, src).data[col], val, f"{src}.{col}")


def test_new_requirements_and_events_reach_the_stability_view():
    """The requirement bands, events and exclusion zones are set only when they change: opening a
    project with other requirements and events updates them like a freshly built view."""
    import json

    from gcs_core.samples import sample_path

    s = ProjectState(doc=None, strict_paths=False)
    s.load_default()
    v = StabilityView(state=s)
    v.show()
    data = json.loads(sample_path("vls_pitch").read_text())
    data["database"]["physical"] = str(sample_path("vls_pitch").parent / data["database"]["physical"])
    req = data["requirements"]
    req.update({k: float(req[k]) + 1.5 for k in ("gm_low_db", "pm_deg") if k in req})
    events = data.setdefault("events", [])
    events.append({"name": "extra event", "t_s": float(s.design_result.t_s[20])})
    bands0 = dict(v.src_band["gm"].data), dict(v.src_zone.data), list(v.src_events.data["name"])
    s.load_project_text(json.dumps(data))
    fresh = StabilityView(state=s)
    fresh.show()
    assert (dict(v.src_band["gm"].data), dict(v.src_zone.data), list(v.src_events.data["name"])) != bands0
    for name, src in _sources(fresh).items():
        for col, val in src.data.items():
            _same_column(_sources(v)[name].data[col], val, f"{name}.{col}")
