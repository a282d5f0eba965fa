"""Shared pieces of the views: the tab base class, the error guard, Markdown, table and plot panes.

Every Markdown pane of the app comes from :func:`markdown` (or :func:`alert`): it renders no raw
HTML, links no bare URLs and typesets no math, so user text that reaches it unescaped still cannot
run a script; user text is escaped on the way in anyway (``app.usertext``).
"""

from __future__ import annotations

import panel as pn
import param

from ..guard import guarded
from ..state import ProjectState
from ..usertext import html_text

__all__ = ["guarded", "TabView", "markdown", "alert", "html", "json_pane", "choice_options", "table", "bokeh",
           "SAFE_MARKDOWN"]


class TabView(pn.viewable.Viewer):
    """Base of a tab: holds the state; subclasses build ``self._layout`` once.

    Views update lazily: a state change reaches a hidden tab as a pending update, run when the
    tab is shown (``show``).  The tabs are dynamic, so a hidden tab has no models in the browser;
    the server only spends time on the visible one.  ``always_active`` views (the sidebar) update
    at once.
    """

    state = param.ClassSelector(class_=ProjectState)
    active = param.Boolean(default=False)
    always_active = False

    def watch(self, fn, names) -> None:
        """Run ``fn`` when any of the state parameters ``names`` changes (now if shown, else on show)."""
        self.state.param.watch(lambda *events: self._request(fn), list(names))

    def _request(self, fn) -> None:
        if self.active or self.always_active:
            fn()
        else:
            pending = self.__dict__.setdefault("_pending_updates", [])
            if fn not in pending:
                pending.append(fn)

    def show(self) -> None:
        self.active = True
        pending = self.__dict__.pop("_pending_updates", [])
        for fn in pending:
            fn()
        hook = getattr(self, "on_show", None)
        if hook is not None:
            hook()

    def hide(self) -> None:
        self.active = False

    def __panel__(self):
        return self._layout


#: Options of every Markdown pane: markdown-it with raw HTML off (``<script>`` shows as text; its
#: link validation already refuses ``javascript:`` URLs), no linkify, no MathJax on ``$$``.
SAFE_MARKDOWN = {"renderer": "markdown-it", "renderer_options": {"html": False, "linkify": False},
                 "disable_math": True}


class _TextOnly:
    """A text pane whose new ``object`` sends its text alone.

    On a change of ``object`` Panel's text panes set every property of their Bokeh model again
    (and make new stylesheet models to compare): ≈ 0.45 ms a change, against ≈ 0.1 ms for the text
    alone, and a Q/R change updates about ten texts.  The text is made by the pane's own
    ``_transform_object`` and ``_process_param_change`` (the same rendering and escaping); a change
    of any other rendering parameter takes Panel's full path.  ``priority = False``: ``pn.panel``
    never picks these classes for an object."""

    priority = False
    _text_only = False

    def _update_pane(self, *events) -> None:
        self._text_only = all(e.name == "object" for e in events)
        try:
            super()._update_pane(*events)
        finally:
            self._text_only = False

    def _update(self, ref, model) -> None:
        if self._text_only:
            model.update(**self._process_param_change({"object": self.object}))
        else:
            super()._update(ref, model)


class _Markdown(_TextOnly, pn.pane.Markdown):
    pass


class _Alert(_TextOnly, pn.pane.Alert):
    pass


class _HTML(_TextOnly, pn.pane.HTML):
    pass


class _JSON(_TextOnly, pn.pane.JSON):
    pass


def markdown(text: str = "", **kw) -> pn.pane.Markdown:
    """A Markdown pane that cannot run scripts (see the module docstring)."""
    return _Markdown(text, **SAFE_MARKDOWN, **kw)


def alert(text: str = "", **kw) -> pn.pane.Alert:
    """An Alert (a Markdown pane in a coloured box) that cannot run scripts."""
    return _Alert(text, **SAFE_MARKDOWN, **kw)


def html(text: str = "", **kw) -> pn.pane.HTML:
    """An HTML pane for text the app writes (user text in it must be escaped: ``app.usertext``)."""
    return _HTML(text, **kw)


def json_pane(obj, **kw) -> pn.pane.JSON:
    """A JSON pane (a collapsible tree of ``obj``)."""
    return _JSON(obj, **kw)


def choice_options(labels_to_values: dict) -> dict:
    """Options of a ``MultiChoice`` with HTML-escaped labels: Choices.js (Bokeh's MultiChoice)
    inserts labels as HTML, so a scenario or event name must not reach it raw."""
    return {html_text(label): value for label, value in labels_to_values.items()}


#: Compact tables (Tabulator's default font is large beside the plots).
TABLE_CSS = [":host .tabulator { font-size: 12px; } :host .tabulator .tabulator-cell { padding: 2px 6px; }"]


def table(value=None, **kw) -> pn.widgets.Tabulator:
    return pn.widgets.Tabulator(value, stylesheets=TABLE_CSS, show_index=False, layout="fit_data_table", **kw)


def bokeh(fig, **kw) -> pn.pane.Bokeh:
    return pn.pane.Bokeh(fig, sizing_mode="stretch_width", **kw)
