"""Assemble one session of the app: a :class:`ProjectState`, the sidebar and the tabs."""

from __future__ import annotations

import logging

import panel as pn
import param
from panel.custom import JSComponent

from gcs_core.errors import InputError

from .executor import JobCancelled
from .state import ProjectState
from .throttle import LatestWins
from .usertext import html_text, md_text, public_message
from .views import (
    CompareView,
    DatabaseView,
    DesignControls,
    DesignView,
    FiltersView,
    GainsView,
    MonteCarloView,
    PerformanceView,
    ProjectView,
    ReportView,
    StabilityView,
)
from .views.base import markdown

log = logging.getLogger(__name__)

TAB_NAMES = ("Project", "Database", "LQ design", "Gain tables", "Stability", "Filters", "Performance", "Monte Carlo",
             "Compare", "Report")
#: Tabs that show the stability analysis: the chain computes it only while one of them is visible
#: (the analysis is most of the compute of a Q/R change; see docs/app.md).
STABILITY_TABS = ("Stability", "Filters", "Compare")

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
    worker of the server pool opens the default sample (its files are read once per process,
    ``app.state``) and builds the sidebar and the first tab, then they replace it; every other
    tab is built on its first show (:class:`LazyTabs`).  When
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
        if not pn.state.loaded:
            # The page has not connected yet: Panel would not send a layout change made now
            # (the session starts in ~0.1 s, often before the browser's websocket is open).
            pn.state.onload(lambda: show(built))
        else:
            show(built)

    def show(built):
        app, on_title = built
        on_title()
        root.objects = [app]
        root._gcs_tabs = app._gcs_tabs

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
    lazy = LazyTabs(state, doc)
    tabs = pn.Tabs(*zip(TAB_NAMES, lazy.panes), sizing_mode="stretch_width", dynamic=True, name="tabs")

    def tab_changed(event):
        state.want_stability = TAB_NAMES[event.new] in STABILITY_TABS
        if state.want_stability:
            # the analysis starts now, in the pool, while the tab's view is built (on its first show)
            try:
                state.ensure_stability()
            except InputError:  # a job limit: the view asks again when it is shown, and says so
                pass
        _on_tab(state, lazy, event.old, event.new)

    tabs.param.watch(tab_changed, "active")
    lazy.view(0)  # the first tab is built with the session (a worker thread with a document)
    lazy.show(0)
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
    app._gcs_tabs = lazy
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


def _on_tab(state, lazy, old, new):
    """Only the visible tab updates (see ``TabView``): hide the old one, bring the new one up to
    date (building it on its first show)."""
    if old is not None:
        lazy.hide(old)
    try:
        lazy.show(new)
    except Exception as exc:  # never kill the session
        log.exception("showing a tab failed")
        state.notify("error", str(exc))


#: The view class of each tab of :data:`TAB_NAMES`.
TAB_VIEWS = (ProjectView, DatabaseView, DesignView, GainsView, StabilityView, FiltersView, PerformanceView,
             MonteCarloView, CompareView, ReportView)


class LazyTabs:
    """The tab views of a session, each built on its first show (``docs/app.md``, "Session start").

    ``panes[i]`` is the content of tab ``i``: empty until the tab is first shown, then its view.
    A session opens with the first tab built; the others cost nothing until a user opens them.
    With a document, a view is built in the server's worker pool (its figures and widgets are
    0.05–0.4 s of Python; the event loop every session shares only attaches the finished view);
    when the session's or the server's job slots are all taken by long jobs (Monte Carlo,
    performance runs), the view is built on the event loop instead, since waiting for them could
    take minutes.  Without a document (notebooks, benchmarks) it is built at once.
    """

    def __init__(self, state: ProjectState, doc):
        self.state = state
        self.doc = doc
        self.views: list = [None] * len(TAB_VIEWS)
        self.panes = [pn.Column(sizing_mode="stretch_width", margin=0) for _ in TAB_VIEWS]
        self._building: set[int] = set()
        self._visible: int | None = None

    def view(self, i: int):
        """The view of tab ``i``, built now if it is not yet (synchronously)."""
        if self.views[i] is None:
            self._attach(i, self._build(i))
        return self.views[i]

    def all_views(self) -> list:
        """Every tab's view, building the missing ones (benchmarks: every view shown)."""
        return [self.view(i) for i in range(len(TAB_VIEWS))]

    def show(self, i: int) -> None:
        self._visible = i
        if self.views[i] is not None:
            self.views[i].show()
            return
        if self.doc is None:
            self.view(i)  # shown by _attach
            return
        if i in self._building:
            return
        self._building.add(i)
        self.panes[i].objects = [markdown(f"Building the {TAB_NAMES[i]} tab …", margin=(20, 20),
                                          css_classes=["gcs-tab-building"])]
        try:
            slot = self.state.jobs.reserve(f"{TAB_NAMES[i]} tab")
        except JobCancelled:
            return
        except InputError:  # every slot runs a long job: build here (bounded) rather than wait for one
            self._building.discard(i)
            self._attach(i, self._build(i))
            return

        async def build():
            try:
                view = await self.state.jobs.run(slot, self._build, i)
            except JobCancelled:
                return
            except Exception as exc:
                log.exception("building a tab failed")
                self.doc.add_next_tick_callback(lambda: self._failed(i, exc))
                return
            self.doc.add_next_tick_callback(lambda: self._attach(i, view))

        from bokeh.document import without_document_lock

        self.doc.add_next_tick_callback(without_document_lock(build))

    def hide(self, i: int) -> None:
        if self._visible == i:
            self._visible = None
        if 0 <= i < len(self.views) and self.views[i] is not None:
            self.views[i].hide()

    def _build(self, i: int):
        return TAB_VIEWS[i](state=self.state)

    def _attach(self, i: int, view) -> None:
        """The event loop (document lock held): the built view replaces the tab's placeholder."""
        self._building.discard(i)
        if self.views[i] is not None or self.state.closed:
            return
        self.views[i] = view
        self.panes[i].objects = [view]
        if self._visible == i:
            view.show()

    def _failed(self, i: int, exc: BaseException) -> None:
        self._building.discard(i)
        self.panes[i].objects = []
        self.state.notify("error", f"the {TAB_NAMES[i]} tab could not be built: {exc}")
