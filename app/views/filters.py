"""Filters tab: edit the project's filter chain and see what it does, live.

Left: the sections in the order they run (after the PI + rate law): add (notch, lowpass,
lead–lag, biquad), remove, move up and down; for each ω, ζ and tracking ratio a log slider with a
typed entry, and a "tune" box with the range the tuner may move it in.  Below, the tuner (Tune,
Cancel, progress, the result to pin on the Compare tab or adopt).  Right: the Bode plot of the
chain at a chosen instant (default max Qα) with the bending-mode bands (each mode's ω over the
flight, widened by its ``analysis.mode_dispersions`` box), and the margins and flex peaks against
flight time, which follow every edit (the stability analysis runs while this tab is shown).

Every change goes through :class:`~app.state.ProjectState` (validated there; undoable).  Bad input
is a notification with the core's one-line error, and the widgets return to the design kept.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import panel as pn
from bokeh.models import LabelSet, Range1d

from gcs_core.model.filters import SECTION_TYPES, chain_response

from .. import palette
from .. import plots
from ..filters import mode_bands, param_views
from ..usertext import html_text, md_code, md_text, public_message
from .base import TabView, bokeh, guarded, html, markdown, table
from .design import LogSlider
from .stability import MARGIN_CEILING_DB, MARGIN_CEILING_DEG, finite_or, verdict_html

#: Frequencies of the Bode plot [rad/s]: from here to past the highest mode band.
BODE_W_MIN = 0.3
BODE_POINTS = 600
SECTION_COLORS = palette.SERIES


class SectionEditor(pn.viewable.Viewer):
    """The widgets of one section (built again when the chain's structure changes)."""

    def __init__(self, view: "FiltersView", index: int, section: dict, views, n_sections: int):
        super().__init__()
        self.view, self.index = view, index
        s = view.state
        name = section.get("name", f"section{index + 1}")
        stype = section.get("type", "?")
        title = markdown(f"**{index + 1}. {md_text(name)}** ({md_text(stype)})", margin=(0, 5),
                         sizing_mode="stretch_width")
        up = pn.widgets.Button(name="↑", width=32, margin=(0, 2), disabled=index == 0,
                               css_classes=[f"gcs-filter-up-{index}"])
        down = pn.widgets.Button(name="↓", width=32, margin=(0, 2), disabled=index == n_sections - 1,
                                 css_classes=[f"gcs-filter-down-{index}"])
        remove = pn.widgets.Button(name="✕", width=32, margin=(0, 2), button_type="light",
                                   css_classes=[f"gcs-filter-remove-{index}"])
        up.on_click(guarded(s, "filters")(lambda e: s.move_filter(index, -1)))
        down.on_click(guarded(s, "filters")(lambda e: s.move_filter(index, +1)))
        remove.on_click(guarded(s, "filters")(lambda e: s.remove_filter(index)))
        rows = [pn.Row(title, up, down, remove, sizing_mode="stretch_width", margin=0)]
        self.sliders: dict[str, LogSlider] = {}
        self.tunes: dict[str, tuple] = {}
        for pv in views:
            rows.extend(self._param_rows(pv))
        if stype == "biquad":
            self.coef = {}
            for k in ("num", "den"):
                w = pn.widgets.TextInput(name=f"{k} [b2, b1, b0]" if k == "num" else f"{k} [a2, a1, a0]",
                                         value=json.dumps(section.get(k)), width=200,
                                         css_classes=[f"gcs-filter-{k}-{index}"])
                w.param.watch(guarded(s, "filters")(lambda e, k=k: view._set_coefficients(index, k, e.new)),
                              "value")
                self.coef[k] = w
            rows.append(pn.Row(self.coef["num"], self.coef["den"], margin=0))
        self._layout = pn.Column(*rows, sizing_mode="stretch_width", margin=(2, 0, 6, 0),
                                 styles={"border-left": f"3px solid {SECTION_COLORS[index % len(SECTION_COLORS)]}",
                                         "padding-left": "4px"})

    def _param_rows(self, pv):
        view = self.view
        cls = f"f{pv.section}-{pv.param}"
        if pv.form == "scheduled":
            return [markdown(f"{md_text(pv.label)}: scheduled by a time table (edit the project file)",
                             margin=(0, 5), styles={"font-size": "12px"})]
        rows = []
        slider = LogSlider(pv.slider_label, max(pv.value, 1e-12), pv.log_range, name_key=cls,
                           on_invalid=lambda v, pv=pv: view._set_value(pv.key, v))
        slider.param.watch(lambda e, pv=pv: view._set_value(pv.key, e.new), "value")
        self.sliders[pv.key] = slider
        rows.append(slider)
        tune = pn.widgets.Checkbox(name="tune in", value=pv.tune is not None, width=70, margin=(6, 5),
                                   css_classes=[f"gcs-tune-{cls}"])
        lo = pn.widgets.FloatInput(value=pv.tune[0] if pv.tune else None, width=80, margin=(2, 2),
                                   placeholder="min", disabled=pv.tune is None, css_classes=[f"gcs-tune-min-{cls}"])
        hi = pn.widgets.FloatInput(value=pv.tune[1] if pv.tune else None, width=80, margin=(2, 2),
                                   placeholder="max", disabled=pv.tune is None, css_classes=[f"gcs-tune-max-{cls}"])
        tune.param.watch(lambda e, pv=pv: view._set_tune(pv, self), "value")
        lo.param.watch(lambda e, pv=pv: view._set_tune(pv, self), "value")
        hi.param.watch(lambda e, pv=pv: view._set_tune(pv, self), "value")
        self.tunes[pv.key] = (tune, lo, hi)
        notes = []
        if pv.form == "tracked":
            notes.append(f"tracks mode {pv.mode} of the nominal database"
                         + (f", {pv.fallback_rad_s:g} rad/s where it has none" if pv.fallback_rad_s else ""))
        if pv.column:
            notes.append(f"overridden at every instant by the database column {md_code(pv.column)}")
        rows.append(pn.Row(tune, lo, hi, margin=(0, 0, 0, 10)))
        if notes:
            rows.append(markdown("; ".join(notes), margin=(0, 5, 0, 15), styles={"font-size": "11px", "color": "#555"},
                                 sizing_mode="stretch_width"))
        return rows

    def sync(self, views) -> None:
        """Show the values of ``views`` (same structure) without emitting."""
        view = self.view
        view._syncing = True
        try:
            for pv in views:
                sl = self.sliders.get(pv.key)
                if sl is not None and pv.value is not None and abs(sl.value - pv.value) > 1e-12 * abs(pv.value):
                    sl.sync(pv.value)
                if pv.key in self.tunes:
                    tune, lo, hi = self.tunes[pv.key]
                    tune.value = pv.tune is not None
                    lo.disabled = hi.disabled = pv.tune is None
                    if pv.tune is not None:
                        lo.value, hi.value = pv.tune
        finally:
            view._syncing = False

    def __panel__(self):
        return self._layout


class FiltersView(TabView):
    def __init__(self, **params):
        super().__init__(**params)
        s = self.state
        self._syncing = False
        self._structure = None
        self._editors: list[SectionEditor] = []
        #: (inputs, (chain, H, ω, bands)) of the Bode plot (``_bode_inputs``), and the instant it shows
        self._response = (None, None)
        self._bode_shown = None
        # --- editor
        self.add_type = pn.widgets.Select(options=list(SECTION_TYPES), value="notch", width=110,
                                          css_classes=["gcs-filter-add-type"])
        self.add = pn.widgets.Button(name="Add section", width=110, css_classes=["gcs-filter-add"])
        self.add.on_click(guarded(s, "filters")(lambda e: s.add_filter(self.add_type.value)))
        self.sections = pn.Column(sizing_mode="stretch_width", margin=0)
        self.empty_note = markdown("", margin=(0, 5))
        # --- tuner
        self.max_evals = pn.widgets.IntInput(name="max designs", value=200, start=1, width=100,
                                             css_classes=["gcs-tune-max-evals"])
        self.tune = pn.widgets.Button(name="Tune", button_type="primary", width=80, margin=(24, 5, 5, 5),
                                      css_classes=["gcs-tune-run"])
        self.tune.on_click(guarded(s, "tuner")(lambda e: s.tune(self.max_evals.value)))
        self.cancel = pn.widgets.Button(name="Cancel", button_type="warning", width=80, margin=(24, 5, 5, 5),
                                        disabled=True, css_classes=["gcs-tune-cancel"])
        self.cancel.on_click(guarded(s, "tuner")(lambda e: s.cancel_tune()))
        self.progress = pn.indicators.Progress(value=0, max=100, width=300, visible=False, bar_color="primary",
                                               margin=(4, 5), css_classes=["gcs-tune-progress"])
        self.progress_text = markdown("", margin=(0, 5), css_classes=["gcs-tune-progress-text"],
                                      sizing_mode="stretch_width")
        self.tune_result = markdown("", margin=(0, 5), sizing_mode="stretch_width", css_classes=["gcs-tune-result"])
        self.bounding = table(None, disabled=True, height=160, width=465, visible=False, name="tune-bounding",
                              widths={"requirement": 170, "value": 72, "required": 78, "slack": 68, "where": 75})
        self.pin_tuned = pn.widgets.Button(name="Pin the tuned design (Compare)", width=220, disabled=True,
                                           css_classes=["gcs-tune-pin"])
        self.pin_tuned.on_click(guarded(s, "tuner")(lambda e: s.pin_tuned()))
        self.adopt = pn.widgets.Button(name="Adopt the tuned design", width=180, disabled=True, button_type="success",
                                       css_classes=["gcs-tune-adopt"])
        self.adopt.on_click(guarded(s, "tuner")(lambda e: s.adopt_tuned()))
        # --- Bode
        self.instant = pn.widgets.FloatSlider(name="Bode at flight time t [s]", start=0, end=1, step=0.5, value=0,
                                              sizing_mode="stretch_width", css_classes=["gcs-bode-time"])
        self.instant.param.watch(lambda e: self._update_bode() if not self._syncing else None, "value")
        self.to_max_qalpha = pn.widgets.Button(name="max Qα", width=80, margin=(18, 5, 5, 5))
        self.to_max_qalpha.on_click(guarded(s, "instant")(lambda e: self._reset_instant()))
        self.src_bode = plots.source("flt_bode", w=[], mag_db=[], phase_deg=[])
        self.src_sections = plots.source("flt_bode_sections", xs=[], mag=[], phase=[], color=[], name=[])
        self.src_bands = plots.source("flt_mode_bands", x0=[], x1=[], n0=[], n1=[], color=[], label=[], xl=[])
        self.src_nyquist = plots.source("flt_nyquist", x=[], label=[])
        fm = plots.time_figure("Filter chain at t = –: magnitude", "magnitude [dB]", x_label="ω [rad/s]", height=250,
                               x_axis_type="log", x_range=Range1d(BODE_W_MIN, 300.0))
        fp = plots.time_figure("Phase", "phase [deg]", x_label="ω [rad/s]", height=210, x_axis_type="log",
                               x_range=fm.x_range)
        for f, col, ycol in ((fm, "mag", "mag_db"), (fp, "phase", "phase_deg")):
            f.vstrip(x0="x0", x1="x1", source=self.src_bands, fill_color="color", fill_alpha=0.12, line_alpha=0)
            f.vstrip(x0="n0", x1="n1", source=self.src_bands, fill_color="color", fill_alpha=0.22, line_alpha=0)
            f.vspan(x="x", source=self.src_nyquist, line_color=palette.FAIL, line_dash="dashed", line_width=1.5)
            f.multi_line("xs", col, source=self.src_sections, line_color="color", line_width=1.2, line_dash="dashed",
                         line_alpha=0.8)
            total = f.line("w", ycol, source=self.src_bode, line_color=palette.FILTER_CHAIN, line_width=2.2,
                           legend_label="chain")
            plots.finish_legend(f, "bottom_left")
            plots.hover(f, [total], [("ω [rad/s]", "@w{0.[000]}"), ("|H| [dB]", "@mag_db{0.[00]}"),
                                     ("phase [deg]", "@phase_deg{0.[0]}")])
        fm.add_layout(LabelSet(x="xl", y=4, y_units="screen", text="label", source=self.src_bands,
                               text_font_size="8pt", text_color="color", x_offset=2))
        fm.add_layout(LabelSet(x="x", y=4, y_units="screen", text="label", source=self.src_nyquist,
                               text_font_size="8pt", text_color=palette.FAIL, angle=math.pi / 2, x_offset=-3))
        self.fm, self.fp = fm, fp
        self.bode_note = markdown("", margin=(0, 5), styles={"font-size": "11px"}, sizing_mode="stretch_width")
        # --- margins against time (follow every edit)
        self.src_m = plots.source("flt_margins", t=[], gm_low=[], gm_high=[], pm=[])
        self.src_flex = plots.source("flt_flex", xs=[], ys=[], color=[], name=[])
        self.src_req = {k: plots.source(f"flt_requirement_{k}", y=[]) for k in ("gm", "pm", "flex")}
        self.src_t = plots.source("flt_bode_time", x=[])
        fg = plots.time_figure("Gain margins and bending-mode peaks against time", "margin, peak gain [dB]", height=220)
        plots.line(fg, self.src_m, "t", "gm_low", "gm_low", "gm_low")
        plots.line(fg, self.src_m, "t", "gm_high", "gm_high", "gm_high")
        fg.multi_line("xs", "ys", source=self.src_flex, line_color="color", line_width=1.5, legend_field="name")
        fg.hspan(y="y", source=self.src_req["gm"], line_color=palette.REQUIREMENT, line_dash="dashed", line_width=1)
        fg.hspan(y="y", source=self.src_req["flex"], line_color=palette.REQUIREMENT, line_dash="dotted", line_width=1)
        fpm = plots.time_figure("Phase margin |PM| against time", "|PM| [deg]", height=180, x_range=fg.x_range)
        plots.line(fpm, self.src_m, "t", "pm", "pm", "|pm|")
        fpm.hspan(y="y", source=self.src_req["pm"], line_color=palette.REQUIREMENT, line_dash="dashed", line_width=1)
        for f in (fg, fpm):
            f.vspan(x="x", source=self.src_t, line_color=palette.SELECTED, line_width=1, line_dash="dashed")
            plots.finish_legend(f, "top_right")
        self.fg = fg
        self.verdict = html("", sizing_mode="stretch_width", margin=(0, 5), name="flt-verdict")
        self.watch(self._update_editor, ["project", "design_restored", "loaded_version"])
        self.watch(self._update_bode, ["project", "design_result"])
        self.watch(self._update_margins, ["stability"])
        self.watch(self._update_tune, ["tune_running", "tune_progress", "tune_done"])
        self.watch(self._reset_instant, ["loaded_version"])
        self._reset_instant()
        self._update_editor()
        self._update_margins()
        self._update_tune()
        editor = pn.Column(
            markdown("**Filter chain** (after the PI + rate law, in this order)", margin=(0, 5)),
            pn.Row(self.add_type, self.add, margin=0), self.empty_note, self.sections,
            markdown("**Tuner**: Q, R, the design instant and the parameters marked *tune in*", margin=(10, 5, 0, 5)),
            pn.Row(self.max_evals, self.tune, self.cancel, margin=0),
            self.progress, self.progress_text, self.tune_result, self.bounding,
            pn.Row(self.pin_tuned, self.adopt, margin=0),
            width=470,
        )
        plots_col = pn.Column(pn.Row(self.instant, self.to_max_qalpha, sizing_mode="stretch_width"),
                              bokeh(fm), bokeh(fp), self.bode_note, self.verdict, bokeh(fg), bokeh(fpm),
                              sizing_mode="stretch_width")
        self._layout = pn.Row(editor, plots_col, sizing_mode="stretch_width")

    def on_show(self):
        self.state.ensure_stability()

    # ------------------------------------------------------------------------------ edits
    def _set_value(self, key: str, value: float) -> None:
        if self._syncing:
            return
        self._guarded("filters", self.state.set_filter_parameter, key, value)

    def _set_tune(self, pv, editor: SectionEditor) -> None:
        if self._syncing:
            return
        tune, lo, hi = editor.tunes[pv.key]
        if not tune.value:
            self._guarded("filters", self.state.set_filter_tune, pv.key, None)
            return
        v = editor.sliders[pv.key].value
        a = lo.value if lo.value is not None else v / 2
        b = hi.value if hi.value is not None else v * 2
        self._guarded("filters", self.state.set_filter_tune, pv.key, (a, b))

    def _set_coefficients(self, index: int, which: str, text: str) -> None:
        if self._syncing:
            return
        try:
            coef = json.loads(text)
        except json.JSONDecodeError as exc:
            self._failed("filters", ValueError(f"filters[{index}].{which}: not valid JSON ({exc.msg})"))
            return
        filters = self.state.filters_data
        filters[index][which] = coef
        self._guarded("filters", self.state.set_filters, filters, f"filters[{index}].{which}")

    def _guarded(self, what, fn, *args):
        """Run a state change; on bad input the notification says why and the widgets show the
        design kept."""
        before = self.state.project
        guarded(self.state, what)(fn)(*args)
        if self.state.project is before:
            self._update_editor(force_sync=True)

    def _failed(self, what, exc):
        self.state.notify("error", f"{what}: {self.state.describe_error(exc)}")
        self._update_editor(force_sync=True)

    # ------------------------------------------------------------------------------ updates
    def _update_editor(self, *_, force_sync: bool = False):
        s = self.state
        if s.project is None or s.design_result is None:
            return
        filters = s.project.data.get("filters") or []
        views = param_views(filters, s.design_result.coefficients)
        structure = tuple((f.get("type"), f.get("name"), json.dumps([f.get("num"), f.get("den")]),
                           tuple((pv.form, pv.key, pv.mode) for pv in v)) for f, v in zip(filters, views))
        if structure != self._structure:
            self._structure = structure
            self._syncing = True
            try:
                self._editors = [SectionEditor(self, i, f, v, len(filters)) for i, (f, v) in
                                 enumerate(zip(filters, views))]
            finally:
                self._syncing = False
            self.sections.objects = self._editors
        else:
            for ed, v in zip(self._editors, views):
                ed.sync(v)
        self.empty_note.object = ("" if filters else
                                  "The project has no filter section: the controller output drives the actuator "
                                  "directly. Add one above.")

    def _reset_instant(self, *_):
        s = self.state
        if s.design_result is None:
            return
        t = s.design_result.coefficients.t_s
        t_q = s.max_qalpha_time
        t0 = float(t[int(np.argmin(np.abs(t - t_q)))]) if t_q is not None else float(s.design_result.lq.t_design_s)
        self._syncing = True
        try:
            self.instant.param.update(start=float(t[0]), end=float(t[-1]),
                                      step=float(np.min(np.diff(t))) if t.size > 1 else 1.0, value=t0)
        finally:
            self._syncing = False
        self._update_bode()

    def _bode_inputs(self) -> tuple:
        """What the Bode plot depends on: the project without its ``lq`` (Q, R and the design
        instant do not change the chain), the database and the schedule grid's table.  A Q/R
        change leaves them equal, so the plot is neither recomputed nor re-sent."""
        s = self.state
        text = json.dumps({k: v for k, v in s.project.data.items() if k != "lq"}, sort_keys=True, default=repr)
        return text, s.database, s.design_result.coefficients.t_s

    @staticmethod
    def _same_inputs(a, b) -> bool:
        return (a is not None and b is not None and a[1] is b[1] and a[0] == b[0]
                and np.array_equal(a[2], b[2]))

    def _chain_response(self, inputs):
        """(chain, H (n, m), ω (m,)) of the current project on the schedule grid, cached per ``inputs``."""
        s = self.state
        if not self._same_inputs(self._response[0], inputs):
            project, coefficients = s.project, s.design_result.coefficients
            bands = mode_bands(coefficients, project.analysis.mode_dispersions)
            w_max = max([100.0] + [3.0 * b.hi for b in bands])
            spec = project.digital_controller
            if spec is not None:
                w_max = max(w_max, 1.2 * spec.nyquist_rad_s)
            w = np.logspace(math.log10(BODE_W_MIN), math.log10(w_max), BODE_POINTS)
            chain, H = chain_response(project, coefficients, w)
            self._response = (inputs, (chain, H, w, bands))
        return self._response[1]

    def _update_bode(self, *_):
        s = self.state
        if s.project is None or s.design_result is None:
            return
        inputs = self._bode_inputs()
        chain, H, w, bands = self._chain_response(inputs)
        t = s.design_result.coefficients.t_s
        i = int(np.argmin(np.abs(t - self.instant.value)))
        shown = (self._response[0], i)
        if self._bode_shown is not None and self._bode_shown[0] is shown[0] and self._bode_shown[1] == i:
            return  # the same inputs at the same instant: the plot already shows them
        self._bode_shown = shown
        ti = float(t[i])
        plots.set_data(self.src_t, {"x": [ti]})
        self.fm.title.text = f"Filter chain at t = {ti:g} s: magnitude"
        if chain is None or H is None:
            plots.set_data(self.src_bode, {"w": w, "mag_db": np.zeros_like(w), "phase_deg": np.zeros_like(w)})
            plots.set_data(self.src_sections, {"xs": [], "mag": [], "phase": [], "color": [], "name": []})
        else:
            h = H[i]
            plots.set_data(self.src_bode, {"w": w, "mag_db": 20 * np.log10(np.maximum(np.abs(h), 1e-300)),
                                           "phase_deg": np.rad2deg(np.unwrap(np.angle(h)))})
            one = chain.select([i])
            xs, mag, ph, color, name = [], [], [], [], []
            for k in range(chain.K) if chain.K > 1 else ():
                hk = one.section_response(k, 1j * w)[0]
                xs.append(w)
                mag.append(20 * np.log10(np.maximum(np.abs(hk), 1e-300)))
                ph.append(np.rad2deg(np.unwrap(np.angle(hk))))
                color.append(SECTION_COLORS[k % len(SECTION_COLORS)])
                name.append(chain.names[k])
            plots.set_data(self.src_sections, {"xs": xs, "mag": mag, "phase": ph, "color": color, "name": name})
        plots.set_data(self.src_bands, {"x0": [b.lo for b in bands], "x1": [b.hi for b in bands],
                                        "n0": [b.nominal[0] for b in bands], "n1": [b.nominal[1] for b in bands],
                                        "color": [palette.bend_color(b.mode) for b in bands],
                                        "label": [f"mode {b.mode}" for b in bands], "xl": [b.lo for b in bands]})
        spec = s.project.digital_controller
        plots.set_data(self.src_nyquist, {"x": [spec.nyquist_rad_s], "label": ["Nyquist π/T"]} if spec is not None
                                          else {"x": [], "label": []})
        self.fm.x_range.update(start=float(w[0]), end=float(w[-1]))
        band_txt = "; ".join(f"mode {b.mode}: {b.nominal[0]:.3g}–{b.nominal[1]:.3g} rad/s over the flight"
                             + (f", {b.lo:.3g}–{b.hi:.3g} rad/s with its dispersion box"
                                if b.dispersed else "") for b in bands)
        self.bode_note.object = (("Dashed: each section. " if chain is not None and chain.K > 1 else "")
                                 + "Bands: the bending modes (dark: nominal range over the flight; light: widened "
                                 "by analysis.mode_dispersions). " + md_text(band_txt))

    def _update_margins(self, *_):
        st = self.state.stability
        if st is None:
            self.verdict.object = ("<b>Stability analysis unavailable:</b> "
                                   + html_text(public_message(self.state.stability_error))
                                   if self.state.stability_error else "")
            return
        t = st.t_s
        plots.set_data(self.src_m, {"t": t, "gm_low": finite_or(st.gm_low_db, MARGIN_CEILING_DB),
                                    "gm_high": finite_or(st.gm_high_db, MARGIN_CEILING_DB),
                                    "pm": finite_or(np.abs(st.pm_deg), MARGIN_CEILING_DEG)})
        xs, ys, color, name = [], [], [], []
        for j in range(st.n_modes):
            xs.append(t)
            ys.append(np.where(np.isfinite(st.bend_peak_db[:, j]), st.bend_peak_db[:, j], np.nan))
            color.append(palette.bend_color(j + 1))
            name.append(f"mode {j + 1} peak")
        plots.set_data(self.src_flex, {"xs": xs, "ys": ys, "color": color, "name": name})
        req = st.requirements
        for k, v in (("gm", max(req.get("gm_low_db", 0.0), req.get("gm_high_db", 0.0)) or None),
                     ("pm", req.get("pm_deg")), ("flex", req.get("flex_gain_db"))):
            plots.set_data(self.src_req[k], {"y": [float(v)] if v is not None else []})
        parts = [f"min {k} {v:.3g} at {tw:g} s" for k, (v, tw) in st.minima().items() if k != "delay_margin_s"]
        self.verdict.object = f"{verdict_html(st)} — {html_text(', '.join(parts))}"

    def _update_tune(self, *_):
        s = self.state
        running = s.tune_running
        self.tune.disabled = running
        self.cancel.disabled = not running
        p = s.tune_progress
        done = s.tune_done
        if done is not None and not running and p is not None:  # the result's figures are final
            res = done.result
            p = replace(p, evaluations=res.evaluations, best_violation=res.violation, best_met=res.met)
        self.progress.visible = running or p is not None
        if p is not None:
            # the tuner may check its best fast design fully once more after the budget
            self.progress.max = max(1, int(p.max_evals), int(p.evaluations))
            self.progress.value = int(p.evaluations)
            best = f"{p.best_violation:.4g}" if np.isfinite(p.best_violation) else "none fully checked yet"
            self.progress_text.object = (f"{p.evaluations} designs evaluated (budget {p.max_evals}) · best violation "
                                         f"{best}" + (" (meets every requirement)" if p.best_met else "")
                                         + (" · running" if running else ""))
        elif running:
            self.progress.value = 0
            self.progress_text.object = "starting the tuner …"
        else:
            self.progress_text.object = ""
        have = done is not None and done.design_result is not None and not running
        self.pin_tuned.disabled = self.adopt.disabled = not have
        if done is None:
            self.tune_result.object = ""
            self.bounding.visible = False
            return
        res = done.result
        lines = res.summary().splitlines()
        line = lines[0] if lines else ""
        self.tune_result.object = ("**Result**" + (" (cancelled)" if res.cancelled and "cancelled" not in line else "")
                                   + ": " + md_text(line) + "  \nBounded by (smallest slack first):")
        rows = [{"requirement": b.name, "value": _g(b.value), "required": _g(b.required), "slack": _g(b.slack),
                 "where": b.where}
                for b in (res.bounding or ())]
        import pandas as pd

        self.bounding.value = pd.DataFrame(rows) if rows else None
        self.bounding.visible = bool(rows)


def _g(v) -> str:
    """A figure of the bounded-by table, 4 significant digits."""
    try:
        return f"{float(v):.4g}"
    except (TypeError, ValueError):
        return "" if v is None else str(v)
