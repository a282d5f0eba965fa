"""Assemble one session of the app: a :class:`ProjectState`, the sidebar and the tabs."""

from __future__ import annotations

import logging

import panel as pn
import param
from panel.custom import JSComponent

from .state import ProjectState
from .throttle import LatestWins
from .usertext import html_text, md_text, public_message
from .views import (
    CompareView,
    DatabaseView,
    DesignControls,
    DesignView,
    GainsView,
    MonteCarloView,
    PerformanceView,
    ProjectView,
    ReportView,
    StabilityView,
)
from .views.base import markdown

log = logging.getLogger(__name__)

TAB_NAMES = ("Project", "Database", "LQ design", "Gain tables", "Stability", "Performance", "Monte Carlo", "Compare",
             "Report")
#: Tabs that show the stability analysis: the chain computes it only while one of them is visible
#: (the analysis is most of the compute of a Q/R change; see docs/app.md).
STABILITY_TABS = ("Stability", "Compare")

CSS = """
.gcs-header { background: #1f3b57; color: white; padding: 0 12px; }
.gcs-header h2 { margin: 6px 0; font-size: 18px; }
.gcs-status { font-family: monospace; font-size: 11px; color: #444; }
"""


def _notifier(area=None):
    """``notify(level, message)`` for a session: ``area`` is its NotificationArea (taken while the
    session is built, on the event loop; else looked up at each call).  Notyf inserts a message as
    HTML: the message is escaped here, the one place every notification passes."""

    def notify(level: str, message: str) -> None:
        n = area if area is not None else pn.state.notifications
        if n is None:
            return
        text = html_text(message)
        if level == "error":
            n.error(text, duration=10000)
        elif level == "warning":
            n.warning(text, duration=6000)
        elif level == "success":
            n.success(text, duration=3000)
        else:
            n.info(text, duration=3000)

    return notify


def build_app(doc=None) -> pn.viewable.Viewable:
    """The app of one browser session (``doc`` is the session's Bokeh document).

    With a document the session starts off the event loop: the page shows "Opening …" while a
    worker of the server pool opens the default sample and builds the views (about 2 s of Bokeh
    model construction that would otherwise stall every session), then the views replace it.  When
    the session is destroyed (``pn.state.on_session_destroyed``) its jobs are cancelled
    (:meth:`ProjectState.close`).  Without a document (notebooks, benchmarks) it is built at once.
    """
    area = pn.state.notifications if doc is not None else None
    state = ProjectState(doc=doc, strict_paths=True, notifier=_notifier(area), want_stability=False)
    if doc is None:
        state.load_default()
        app, _ = _session(state, None)
        return app
    note = markdown("Opening the sample project …", margin=(20, 20), name="gcs-starting")
    root = pn.Column(note, sizing_mode="stretch_width", stylesheets=[CSS])
    root._gcs_state = state

    def start(_):  # a worker thread; nothing of the session is in the document yet
        state.load_default(now=True)
        return _session(state, doc)

    def attach(built):  # the event loop, document lock held
        app, on_title = built
        on_title()
        root.objects = [app]
        root._gcs_views = app._gcs_views

    def failed(exc):
        log.error("the session could not start: %s", exc, exc_info=exc)
        note.object = f"**GCS Studio could not start:** {md_text(public_message(exc))}"

    def waiting(exc):
        note.object = f"Opening the sample project … waiting for the server: {md_text(public_message(exc))}"

    starter = LatestWins(start, attach, failed, doc=doc, jobs=state.jobs, what="session start",
                         wait_for_slot=True, on_wait=waiting)
    state.jobs.on_close(starter.close)
    pn.state.on_session_destroyed(lambda session_context: state.close())
    starter.submit(None)
    return root


def _session(state: ProjectState, doc):
    """The header, the sidebar and the tabs of a session whose project is open; returns the layout
    and ``on_title()``, which also sets the browser tab's title (to be called on the event loop)."""
    header = pn.pane.HTML(_title_html(state.title), css_classes=["gcs-title"], margin=(0, 10),
                          sizing_mode="stretch_width")
    tab_title = BrowserTitle(title=state.title)
    status = markdown("", css_classes=["gcs-status"], margin=(0, 10), name="status")

    def on_title(*_):
        header.object = _title_html(state.title)
        tab_title.title = state.title
        if doc is not None:
            doc.title = state.title

    def on_timing(*_):
        t = state.timing
        if not t:
            return
        stab = f"{t['stability_ms']:.0f} ms" if state.stability is not None else "off (no tab shows it)"
        status.object = (f"update #{t['version']}: design {t['design_ms']:.0f} ms · stability "
                         f"{stab} · views {t['views_ms']:.0f} ms · total {t['total_ms']:.0f} ms"
                         f" · R = {t['R']:.10g} · change → applied {t['latency_ms']:.0f} ms"
                         f" · {state.scheduler.dropped} stale request(s) dropped"
                         + (" · busy" if state.pending else ""))

    state.param.watch(on_title, ["modified", "project"])
    state.param.watch(on_timing, ["timing", "pending"])
    on_timing()
    views = [ProjectView(state=state), DatabaseView(state=state), DesignView(state=state), GainsView(state=state),
             StabilityView(state=state), PerformanceView(state=state), MonteCarloView(state=state),
             CompareView(state=state), ReportView(state=state)]
    tabs = pn.Tabs(*[(name, v) for name, v in zip(TAB_NAMES, views)], sizing_mode="stretch_width",
                   dynamic=True, name="tabs")

    def tab_changed(event):
        state.want_stability = TAB_NAMES[event.new] in STABILITY_TABS
        _on_tab(state, views, event.old, event.new)

    tabs.param.watch(tab_changed, "active")
    views[0].show()
    controls = DesignControls(state=state)
    rule = pn.pane.HTML("", height=1, margin=(6, 5), sizing_mode="stretch_width",
                        styles={"border-top": "1px solid #dde"})  # not pn.layout.Divider: its CSS comes from a CDN
    sidebar = pn.Column(controls, rule, status, width=330, margin=(5, 5),
                        styles={"background": "#f6f7f9", "border-right": "1px solid #dde"})
    app = pn.Column(
        pn.Row(header, tab_title, sizing_mode="stretch_width", css_classes=["gcs-header"],
               styles={"background": "#1f3b57"}),
        pn.Row(sidebar, tabs, sizing_mode="stretch_width"),
        sizing_mode="stretch_width",
        stylesheets=[CSS],
    )
    app._gcs_state = state  # for benchmarks and debugging in a notebook
    app._gcs_views = views
    return app, on_title


class BrowserTitle(JSComponent):
    """Keeps the browser tab's title equal to ``title``.  Panel serves the page with
    ``use_for_title=False``, so a later ``doc.title`` never reaches the tab; this sets
    ``document.title``, which takes plain text (nothing in it is parsed as HTML)."""

    title = param.String(default="")

    _esm = """
    export function render({ model }) {
      const set = () => { document.title = model.title }
      set()
      model.on("title", set)
    }
    """


def _title_html(title: str) -> str:
    return (f'<h1 style="color:white;font-size:19px;font-weight:600;margin:8px 0;font-family:sans-serif">'
            f'{html_text(title)}</h1>')


def _on_tab(state, views, old, new):
    """Only the visible tab updates (see ``TabView``): hide the old one, bring the new one up to date."""
    if old is not None and 0 <= old < len(views):
        views[old].hide()
    try:
        views[new].show()
    except Exception as exc:  # never kill the session
        log.exception("showing a tab failed")
        state.notify("error", str(exc))
