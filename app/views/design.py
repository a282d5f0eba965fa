"""LQ design: the Q/R controls (sidebar, visible from every tab) and the LQ design tab."""

from __future__ import annotations

import json
import math
from collections import deque

import numpy as np
import panel as pn
import param
from bokeh.models import CustomJSTickFormatter
from bokeh.events import Tap
from panel.custom import JSComponent

from gcs_core.design.weights import MAX_QALPHA

from .. import palette
from .. import plots
from .base import TabView, bokeh, guarded, markdown


#: Slider positions set from the server whose browser echo a LogSlider still expects (a typed value
#: and an undo close behind it; a position the browser does not echo, one already on its step,
#: stays at most this long).
ECHOES = 2


class LogSlider(pn.viewable.Viewer):
    """A log-scale slider (over log10 of the value, labelled with the value) plus a typed entry.

    ``value`` follows the slider while it moves (the state throttles the work, see
    ``app/throttle.py``); the typed entry accepts any positive number and widens the slider.  A
    typed number ≤ 0 is put back; ``on_invalid(number)``, when given, is told (so that the caller
    can show the core's error for it).
    """

    value = param.Number(default=1.0, bounds=(0, None), inclusive_bounds=(False, True))

    def __init__(self, label: str, value: float, log_range=(-4.0, 4.0), name_key: str = "", on_invalid=None,
                 **params):
        super().__init__(value=value, **params)
        self._on_invalid = on_invalid
        fmt = CustomJSTickFormatter(code="return Math.pow(10, tick).toPrecision(3)")
        lo, hi = log_range
        x = math.log10(value)
        self.slider = pn.widgets.FloatSlider(name=label, start=min(lo, x), end=max(hi, x), step=0.01, value=x,
                                             format=fmt, sizing_mode="stretch_width", margin=(2, 5),
                                             css_classes=[f"gcs-slider-{name_key}"])
        self.entry = pn.widgets.FloatInput(value=value, width=90, margin=(18, 5, 2, 0), css_classes=[f"gcs-entry-{name_key}"], start=1e-12)
        self._guard = False
        #: slider positions set here (a typed value, an undo, a loaded project) whose snapped echo
        #: from the browser may still come back, oldest first; an echo is used up when it arrives
        self._echoes: deque = deque(maxlen=ECHOES)
        self.slider.param.watch(self._from_slider, "value")
        self.entry.param.watch(self._from_entry, "value")

    def _from_slider(self, event):
        if self._guard:
            return
        tol = 0.5 * self.slider.step + 1e-12
        for j, x in enumerate(self._echoes):
            if abs(event.new - x) <= tol:
                # the late echo of a position set here (typed, then undone before the echo came
                # back): not a move of the user's
                del self._echoes[j]
                return
        if abs(event.new - math.log10(self.value)) <= tol:
            # the browser's echo of a value set here (a typed entry), snapped to the slider's step:
            # not a move of the user's, so the typed value stays
            return
        self._set(10.0 ** event.new, source="slider")

    def _from_entry(self, event):
        if self._guard or event.new is None:
            return
        if not event.new > 0:
            self._guard = True
            self.entry.value = self.value
            self._guard = False
            if self._on_invalid is not None:
                self._on_invalid(float(event.new))
            return
        self._set(float(event.new), source="entry")

    def _set(self, v: float, source: str) -> None:
        self._guard = True
        try:
            if source != "entry":
                self.entry.value = float(f"{v:.4g}")
            if source != "slider":
                x = math.log10(v)
                self._show_position(x)
            self.value = v
        finally:
            self._guard = False

    def _show_position(self, x: float) -> None:
        """Move the slider to log10 position ``x`` (inside the guard) and expect its echo."""
        self.slider.start, self.slider.end = min(self.slider.start, x), max(self.slider.end, x)
        self.slider.value = x
        self._echoes.append(x)

    def sync(self, v: float) -> None:
        """Show ``v`` without emitting (a project was loaded)."""
        self._guard = True
        try:
            self._show_position(math.log10(v))
            self.entry.value = float(f"{v:.4g}")
            self.value = v
        finally:
            self._guard = False

    def __panel__(self):
        return pn.Row(self.slider, self.entry, sizing_mode="stretch_width", margin=0)


class UndoKeys(JSComponent):
    """Ctrl+Z (⌘Z) undoes a design change, Ctrl+Shift+Z or Ctrl+Y redoes it, unless the focus is in
    a text field (where the browser's own undo of the typing applies)."""

    def __init__(self, state, **params):
        super().__init__(**params)
        self._state = state

    _esm = """
    export function render({ model }) {
      const onkey = (e) => {
        if (!(e.ctrlKey || e.metaKey) || e.altKey) return
        const t = e.composedPath ? e.composedPath()[0] : e.target
        const tag = t && t.tagName ? t.tagName.toLowerCase() : ""
        if (tag === "input" || tag === "textarea" || (t && t.isContentEditable)) return
        const k = e.key.toLowerCase()
        if (k === "z" && !e.shiftKey) { model.send_msg("undo"); e.preventDefault() }
        else if ((k === "z" && e.shiftKey) || k === "y") { model.send_msg("redo"); e.preventDefault() }
      }
      document.addEventListener("keydown", onkey)
      model.on("remove", () => document.removeEventListener("keydown", onkey))
      return document.createElement("span")
    }
    """

    def _handle_msg(self, msg):
        if msg == "undo":
            guarded(self._state, "undo")(self._state.undo)()
        elif msg == "redo":
            guarded(self._state, "redo")(self._state.redo)()


class DesignControls(TabView):
    """Q (three diagonal weights, or a full matrix) and R on log sliders, the design instant."""

    def __init__(self, **params):
        super().__init__(**params)
        s = self.state
        lq = s.project.data["lq"]
        q = np.diag(s.Q_matrix)
        labels = ("Q₁ on θ̇ [1/(rad/s)²]", "Q₂ on θ [1/rad²]", "Q₃ on ∫e [1/(rad·s)²]")
        self.q_sliders = [LogSlider(labels[i], max(q[i], 1e-6), (-4, 3), name_key=f"q{i + 1}") for i in range(3)]
        self.r_slider = LogSlider("R on β [1/rad²]", float(lq["R"]), (-3, 3), name_key="r")
        self.full_q = pn.widgets.TextInput(name="Full Q matrix (JSON 3×3, overrides the diagonal)",
                                           placeholder="[[1,0,0],[0,1,0],[0,0,1]]", sizing_mode="stretch_width")
        self.instant = pn.widgets.RadioButtonGroup(options=["max Qα", "time"], button_type="default",
                                                   value="max Qα", margin=(2, 5))
        self.instant_time = pn.widgets.FloatInput(name="design time t [s]", value=0.0, step=0.5, width=120)
        self.off_diag = markdown("", margin=(0, 5), styles={"font-size": "11px", "color": "#a15c00"})
        for i, sl in enumerate(self.q_sliders):
            sl.param.watch(guarded(s, "Q")(lambda e, i=i: self._q_changed(i, e.new)), "value")
        self.r_slider.param.watch(guarded(s, "R")(lambda e: s.set_R(e.new)), "value")
        self.full_q.param.watch(guarded(s, "Q")(self._full_q), "value")
        self.instant.param.watch(guarded(s, "design instant")(self._instant), "value")
        self.instant_time.param.watch(guarded(s, "design instant")(self._instant), "value")
        self.undo = pn.widgets.Button(name="↶ Undo", width=90, disabled=not s.can_undo, margin=(4, 5),
                                      css_classes=["gcs-undo"], description="Undo the last design change (Ctrl+Z)")
        self.redo = pn.widgets.Button(name="↷ Redo", width=90, disabled=not s.can_redo, margin=(4, 5),
                                      css_classes=["gcs-redo"], description="Redo (Ctrl+Shift+Z or Ctrl+Y)")
        self.undo.on_click(guarded(s, "undo")(lambda e: s.undo()))
        self.redo.on_click(guarded(s, "redo")(lambda e: s.redo()))
        self.keys = UndoKeys(s)
        s.param.watch(self._undo_buttons, ["can_undo", "can_redo"])
        self._syncing = False
        s.param.watch(self._sync, ["loaded_version", "design_restored"])
        s.param.watch(self._sync_instant, ["design_result"])
        self._sync()
        self._layout = pn.Column(
            markdown("**LQ weights** (log scale; drag or type)", margin=(0, 5)),
            *self.q_sliders, self.off_diag, self.full_q, self.r_slider,
            markdown("**Design instant**", margin=(4, 5, 0, 5)),
            pn.Row(self.instant, self.instant_time, margin=0),
            pn.Row(self.undo, self.redo, self.keys, margin=0),
            sizing_mode="stretch_width", margin=0,
        )

    def _undo_buttons(self, *_):
        self.undo.disabled = not self.state.can_undo
        self.redo.disabled = not self.state.can_redo

    def _q_changed(self, i, v):
        Q = self.state.Q_matrix.copy()
        Q[i, i] = v
        self.state.set_Q(Q.tolist() if np.count_nonzero(Q - np.diag(np.diag(Q))) else np.diag(Q).tolist())

    def _full_q(self, event):
        text = (event.new or "").strip()
        if not text:
            return
        try:
            Q = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"the full Q matrix is not valid JSON ({exc.msg})") from None
        self.state.set_Q(Q)
        self._sync()

    def _instant(self, event):
        if self._syncing:
            return
        if self.instant.value == "max Qα":
            self.state.set_design_time(MAX_QALPHA)
        else:
            self.state.set_design_time(float(self.instant_time.value))

    def _sync_instant(self, *_):
        s = self.state
        if s.design_result is None:
            return
        dt = s.project.data["lq"].get("design_time", MAX_QALPHA)
        mode, t = ("max Qα" if dt == MAX_QALPHA else "time"), float(s.design_result.lq.t_design_s)
        if self.instant.value == mode and self.instant_time.value == t:
            return  # nothing to send (the usual case while Q/R change)
        self._syncing = True
        try:
            self.instant.value = mode
            self.instant_time.value = t
        finally:
            self._syncing = False

    def _sync(self, *_):
        s = self.state
        Q = s.Q_matrix
        for i, sl in enumerate(self.q_sliders):
            sl.sync(max(float(Q[i, i]), 1e-6))
        self.r_slider.sync(float(s.project.data["lq"]["R"]))
        off = np.count_nonzero(Q - np.diag(np.diag(Q)))
        self.off_diag.object = ("Q has off-diagonal terms (full matrix): the sliders change the diagonal only."
                                if off else "")
        self._sync_instant()


def lq_summary_markdown(lq) -> str:
    poles = ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" if abs(p.imag) > 1e-12 else f"{p.real:.4g}"
                      for p in lq.closed_loop_poles)
    K = ", ".join(f"{k:.4g}" for k in lq.K_lqr)
    return (
        f"| quantity | value | unit |\n|---|---|---|\n"
        f"| design time t_d | {lq.t_design_s:.4g} | s |\n"
        f"| Mα(t_d) | {lq.M_alpha:.4g} | 1/s² |\n"
        f"| Mβ(t_d) | {lq.M_beta:.4g} | 1/s² |\n"
        f"| K (lqr, [θ̇, θ, ∫e]) | [{K}] | s, –, 1/s |\n"
        f"| KP | {lq.KP:.4g} | rad/rad |\n"
        f"| KI | {lq.KI:.4g} | 1/s |\n"
        f"| KD | {lq.KD:.4g} | s |\n"
        f"| ζ | {lq.zeta:.4g} | – |\n"
        f"| ωd | {lq.omega_d:.4g} | rad/s |\n"
        f"| p0 | {lq.p0:.4g} | 1/s |\n"
        f"| closed-loop poles | {poles} | 1/s |\n"
        + ("\n*All three poles are real (ζ ≥ 1).*" if lq.all_real else "")
    )


class DesignView(TabView):
    """The LQ design tab: live K, ζ, ωd, p0, closed-loop poles; Mα/Mβ with the design instant
    (tap the plot to design at that time)."""

    def __init__(self, **params):
        super().__init__(**params)
        s = self.state
        self.summary = markdown("", sizing_mode="stretch_width", name="lq-summary",
                                        css_classes=["gcs-lq-summary"])
        self.src_coef = plots.source("lq_coefficients", t=[], M_alpha=[], M_beta=[])
        self.src_td = plots.source("lq_design_time", x=[], name=[])
        self.src_poles = plots.source("lq_poles", re=[], im=[])
        fig = plots.time_figure("Mα and Mβ — tap the plot to design at that instant", "moment coefficient [1/s²]",
                                height=300, tools="tap,pan,wheel_zoom,box_zoom,reset,save")
        plots.line(fig, self.src_coef, "t", "M_alpha", "M_alpha", "Mα")
        plots.line(fig, self.src_coef, "t", "M_beta", "M_beta", "Mβ")
        fig.vspan(x="x", source=self.src_td, line_color=palette.SELECTED, line_width=2, line_dash="dashed")
        from bokeh.models import LabelSet

        fig.add_layout(LabelSet(x="x", y=4, y_units="screen", text="name", source=self.src_td, x_offset=4,
                                text_font_size="8pt"))
        plots.finish_legend(fig, "top_right")
        fig.on_event(Tap, guarded(s, "design instant")(self._tap))
        pfig = plots.time_figure("LQ closed-loop poles (simplified model)", "imaginary part [rad/s]",
                                 x_label="real part [1/s]", height=300)
        from bokeh.models import Range1d

        pfig.x_range = Range1d(-1, 0.1)
        pfig.y_range = Range1d(-1, 1)
        self.pfig = pfig
        pfig.scatter("re", "im", source=self.src_poles, marker="x", size=12, line_width=2, color=palette.COLORS["KP"])
        pfig.add_layout(plots.Span(location=0, dimension="height", line_color="#888888", line_width=1))
        pfig.add_layout(plots.Span(location=0, dimension="width", line_color="#888888", line_width=1))
        self.watch(self._update, ["design_result"])
        self._update()
        self._layout = pn.Row(
            pn.Column(markdown("**LQ design at the design instant** (simplified model, Eq. 4–10)"), self.summary, width=380),
            pn.Column(bokeh(fig), bokeh(pfig), sizing_mode="stretch_width"),
            sizing_mode="stretch_width",
        )

    def _tap(self, event):
        t = float(event.x)
        self.state.set_design_time(t)

    def _update(self, *_):
        design_result = self.state.design_result
        if design_result is None:
            return
        lq = design_result.lq
        self.summary.object = lq_summary_markdown(lq)
        db = design_result.database
        plots.set_data(self.src_coef, {"t": db.t_s, "M_alpha": db["M_alpha"], "M_beta": db["M_beta"]})
        plots.set_data(self.src_td, {"x": [lq.t_design_s], "name": [f"design t = {lq.t_design_s:.4g} s"]})
        p = lq.closed_loop_poles
        plots.set_data(self.src_poles, {"re": p.real, "im": p.imag})
        r = plots.nice_ceil(float(np.max(np.abs(p))) * 1.15)  # a nice radius: the frame holds while R moves a little
        self.pfig.x_range.update(start=-r, end=0.15 * r)
        self.pfig.y_range.update(start=-0.6 * r, end=0.6 * r)
