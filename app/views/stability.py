"""Stability tab: pole–zero map (all instants, coloured by time, the selected one highlighted),
root locus and Nichols chart at the selected instant, margins against flight time with the
requirement bands and the failing instants in red; a time slider and jumps to events."""

from __future__ import annotations

import functools

import numpy as np
import panel as pn
from bokeh.events import Tap
from bokeh.models import ColorBar, DataRange1d, HoverTool, LinearColorMapper, Range1d

from gcs_core.digital.spec import describe_controller
from gcs_core.stability import NicholsData, StabilityResult, root_locus

from .. import palette
from .. import plots
from ..usertext import html_text, public_message
from .base import TabView, bokeh, guarded, html, markdown

#: Margins above this are drawn at the ceiling (an infinite margin: no crossing bounds it).
MARGIN_CEILING_DB = 40.0
MARGIN_CEILING_DEG = 180.0
BIG = 1e6
_CIRCLE_RAD = np.linspace(0.0, 2.0 * np.pi, 361)
#: the unit circle of the z-plane map (read-only: shared by every session's view)
UNIT_CIRCLE = {"x": np.cos(_CIRCLE_RAD), "y": np.sin(_CIRCLE_RAD)}
for _a in UNIT_CIRCLE.values():
    _a.flags.writeable = False
JUMP_PROMPT = "— an event or a worst case —"


@functools.cache
def _nichols_grid() -> dict:
    """The Nichols grid's columns, computed once per process and shared by every session's view
    (read-only arrays; each source gets its own lists)."""
    grid = plots.nichols_grid()
    for col in ("xs", "ys"):
        for a in grid[col]:
            a.flags.writeable = False
    return grid


def verdict_html(st: StabilityResult) -> str:
    """PASS, or FAIL and the failing requirements with their number of instants (HTML)."""
    fails = st.failures()
    if not fails:
        return '<b style="color:#1a7f37">PASS</b> all requirements met'
    return '<b style="color:#D62728">FAIL</b> ' + "; ".join(
        f"<b>{html_text(k)}</b> fails at {v.size} instant(s)" for k, v in fails.items())


def finite_or(v, ceiling):
    v = np.asarray(v, float)
    return np.where(np.isfinite(v), np.minimum(v, ceiling), np.where(v > 0, ceiling, np.nan))


class StabilityView(TabView):
    def __init__(self, **params):
        super().__init__(**params)
        s = self.state
        self.time = pn.widgets.FloatSlider(name="instant t [s]", start=0, end=1, step=0.5, value=0,
                                           sizing_mode="stretch_width", css_classes=["gcs-stab-time"])
        self.jump = pn.widgets.Select(name="jump to", options=[JUMP_PROMPT], value=JUMP_PROMPT, width=260,
                                      css_classes=["gcs-stab-jump"])
        self.verdict = html("", sizing_mode="stretch_width", name="stab-verdict", margin=(0, 5))
        self.time.param.watch(guarded(s, "instant")(lambda e: self._set_time(e.new)), "value")
        self.jump.param.watch(guarded(s, "instant")(self._jumped), "value")

        # --- pole–zero map
        self.src_poles = plots.source("stab_poles", re=[], im=[], t=[])
        self.src_zeros = plots.source("stab_zeros", re=[], im=[], t=[])
        self.src_sel_poles = plots.source("stab_selected_poles", re=[], im=[])
        self.src_sel_zeros = plots.source("stab_selected_zeros", re=[], im=[])
        self.mapper = LinearColorMapper(palette=palette.TIME_PALETTE, low=0, high=1)
        pz = plots.time_figure("Pole–zero map, all instants (colour = time)", "imaginary part [rad/s]",
                               x_label="real part [1/s]", height=360)
        cmap = {"field": "t", "transform": self.mapper}
        pz.scatter("re", "im", source=self.src_poles, marker="x", size=6, line_color=cmap, legend_label="poles")
        pz.scatter("re", "im", source=self.src_zeros, marker="circle", size=5, fill_alpha=0, line_color=cmap,
                   legend_label="zeros")
        pz.scatter("re", "im", source=self.src_sel_poles, marker="x", size=12, line_width=3, color=palette.SELECTED,
                   legend_label="selected instant")
        pz.scatter("re", "im", source=self.src_sel_zeros, marker="circle", size=10, line_width=2, fill_alpha=0,
                   line_color=palette.SELECTED)
        pz.add_layout(plots.Span(location=0, dimension="height", line_color=palette.FAIL, line_width=1, line_alpha=0.6))
        pz.add_layout(ColorBar(color_mapper=self.mapper, title="t [s]", width=8, title_text_font_size="8pt",
                               major_label_text_font_size="7pt"), "right")
        plots.finish_legend(pz, "top_left")
        self.pz = pz

        # --- z-plane (a sampled controller, controller.sample_s): closed-loop poles and the unit circle.
        # Its sources are filled with the others; the figure is built when first chosen (_show_plane).
        self.src_zpoles = plots.source("stab_z_poles", re=[], im=[], t=[])
        self.src_sel_zpoles = plots.source("stab_selected_z_poles", re=[], im=[])
        self.zp = None
        self.zp_slot = pn.Column(sizing_mode="stretch_width", margin=0)
        self.plane = pn.widgets.RadioButtonGroup(options=["s-plane", "z-plane"], value="s-plane", visible=False,
                                                 css_classes=["gcs-stab-plane"], margin=(0, 5))
        self.plane.param.watch(guarded(s, "pole map")(lambda e: self._show_plane(e.new)), "value")
        self.digital_note = markdown("", sizing_mode="stretch_width", margin=(0, 5), styles={"font-size": "11px"},
                                     visible=False)

        # --- root locus
        self.src_rl = plots.source("stab_root_locus", re=[], im=[], logk=[])
        self.src_rl_nom = plots.source("stab_root_locus_nominal", re=[], im=[])
        self.src_rl_ol = plots.source("stab_root_locus_open", re=[], im=[])
        self.src_rl_z = plots.source("stab_root_locus_zeros", re=[], im=[])
        self.rl_mapper = LinearColorMapper(palette="Turbo256", low=-2, high=2)
        rl = plots.time_figure("Root locus at the selected instant (loop-gain multiplier k)",
                               "imaginary part [rad/s]", x_label="real part [1/s]", height=330)
        rl.scatter("re", "im", source=self.src_rl, size=3, color={"field": "logk", "transform": self.rl_mapper})
        rl.scatter("re", "im", source=self.src_rl_ol, marker="x", size=10, line_width=2, color=palette.SELECTED,
                   legend_label="open loop (k = 0)")
        rl.scatter("re", "im", source=self.src_rl_z, marker="circle", size=9, fill_alpha=0, line_width=2,
                   line_color=palette.SELECTED, legend_label="zeros (k → ∞)")
        rl.scatter("re", "im", source=self.src_rl_nom, marker="square", size=8, color=palette.COLORS["KD"],
                   legend_label="nominal (k = 1)")
        rl.add_layout(plots.Span(location=0, dimension="height", line_color=palette.FAIL, line_width=1, line_alpha=0.6))
        rl.add_layout(ColorBar(color_mapper=self.rl_mapper, title="log10 k", width=8, title_text_font_size="8pt",
                               major_label_text_font_size="7pt"), "right")
        plots.finish_legend(rl, "top_left")

        # --- Nichols
        self.src_nic = plots.source("stab_nichols", phase=[], gain=[], omega=[])
        self.src_nic_design = plots.source("stab_nichols_design", phase=[], gain=[], omega=[])
        self.src_grid = plots.source("stab_nichols_grid", xs=[], ys=[], kind=[], label=[])
        self.src_zone = plots.source("stab_nichols_zones", left=[], right=[], bottom=[], top=[])
        nic = plots.time_figure("Nichols chart at the selected instant", "open-loop gain [dB]",
                                x_label="open-loop phase [deg]", height=420)
        nic.quad(left="left", right="right", bottom="bottom", top="top", source=self.src_zone,
                 fill_color=palette.REQUIREMENT, fill_alpha=0.18, line_color=palette.REQUIREMENT, line_alpha=0.5,
                 legend_label="exclusion zone (gm, pm)")
        nic.multi_line("xs", "ys", source=self.src_grid, line_color=palette.GRID, line_width=0.6, line_alpha=0.8)
        rd = plots.line(nic, self.src_nic_design, "phase", "gain", "KI", "design instant", width=1.2, dash="dashed")
        r = plots.line(nic, self.src_nic, "phase", "gain", "KP", "selected instant", width=2)
        nic.scatter([-180], [0], marker="cross", size=12, color=palette.FAIL)
        plots.hover(nic, [r, rd], [("ω", "@omega{0.000} rad/s"), ("gain", "@gain{0.00} dB"),
                                   ("phase", "@phase{0.0}°")])
        nic.x_range = Range1d(-540, 0)
        nic.y_range = Range1d(-40, 40)
        plots.finish_legend(nic, "bottom_left")
        self.nic = nic

        # --- margins against time
        self.src_m = plots.source("stab_margins", t=[], gm_low=[], gm_high=[], pm=[], dm=[])
        self.src_flex = plots.source("stab_flex", t=[])
        #: the worst case over each mode's box (analysis.mode_dispersions), one source per mode (made on
        #: first use): lo nominal peak, hi worst peak [dB], k worst class, c its sample, pc the peak's sample
        self.src_flex_worst: list = []
        self.src_fail = {k: plots.source(f"stab_fail_{k}", t=[], y=[])
                         for k in ("gm_low", "gm_high", "pm", "flex", "flex_worst")}
        self.src_band = {k: plots.source(f"stab_band_{k}", y0=[], y1=[]) for k in ("gm", "pm", "flex")}
        self.src_events = plots.source("stab_events", x=[], name=[], kind=[], label=[])
        self.src_sel_t = plots.source("stab_selected_time", x=[], name=[])
        fg = plots.time_figure("Gain margins (stability interval)", "margin [dB]", height=200,
                               tools="tap,pan,wheel_zoom,box_zoom,reset,save")
        xr = fg.x_range
        fp = plots.time_figure("Phase margin |PM|", "margin [deg]", x_range=xr, height=200,
                               tools="tap,pan,wheel_zoom,box_zoom,reset,save")
        ff = plots.time_figure("Flex modes: peak open-loop gain", "peak gain [dB]", x_range=xr, height=200,
                               tools="tap,pan,wheel_zoom,box_zoom,reset,save")
        plots.add_hbands(fg, self.src_band["gm"])
        plots.add_hbands(fp, self.src_band["pm"])
        plots.add_hbands(ff, self.src_band["flex"], label="phase-stabilised zone")
        plots.line(fg, self.src_m, "t", "gm_low", "gm_low", "gm_low")
        plots.line(fg, self.src_m, "t", "gm_high", "gm_high", "gm_high")
        plots.line(fp, self.src_m, "t", "pm", "pm", "|pm|")
        #: the sampled-data margins (controller.sample_s), hidden for a continuous controller
        self.src_md = plots.source("stab_margins_sampled", t=[], gm_low=[], gm_high=[], pm=[])
        self._sampled_lines = [plots.line(fg, self.src_md, "t", "gm_low", "gm_low", "gm_low sampled", width=1.5,
                                          dash="dashed"),
                               plots.line(fg, self.src_md, "t", "gm_high", "gm_high", "gm_high sampled", width=1.5,
                                          dash="dashed"),
                               plots.line(fp, self.src_md, "t", "pm", "pm", "|pm| sampled", width=1.5, dash="dashed")]
        for f, k in ((fg, "gm_low"), (fg, "gm_high"), (fp, "pm"), (ff, "flex")):
            kw = {"legend_label": "failing instant"} if k in ("gm_low", "pm", "flex") else {}
            f.scatter("t", "y", source=self.src_fail[k], color=palette.FAIL, size=4, **kw)
        # made with the figure: a tool added to a figure already in the browser breaks its toolbar and legend
        self._flex_hover = HoverTool(renderers=[], tooltips=[("t", "@t{0.0} s"), ("worst peak", "@hi{0.0} dB"),
                                                             ("at", "@pc"), ("worst class", "@k"), ("given by", "@c")])
        ff.add_tools(self._flex_hover)
        self.ff = ff
        self._flex_renderers = []
        self._flex_worst_renderers = []
        # one line per bending mode of the project, made with the figure: a renderer added once the
        # figure is in a document makes Bokeh walk the whole document again (≈ 0.1 s a renderer)
        self._add_flex_lines(self._project_modes())
        for f in (fg, fp):
            f.y_range = DataRange1d(renderers=[r for r in f.renderers if r.glyph.__class__.__name__ == "Line"],
                                    range_padding=0.1)
        ff.y_range = Range1d(-60, 20)
        pz.x_range = Range1d(-10, 3)
        pz.y_range = Range1d(-10, 10)
        for f in (fg, fp, ff):
            plots.add_events(f, self.src_events, labels=f is fg)
            f.vspan(x="x", source=self.src_sel_t, line_color=palette.SELECTED, line_width=2, line_dash="dashed")
            f.on_event(Tap, guarded(s, "instant")(lambda e: self._set_time(float(e.x))))
            plots.finish_legend(f, "top_right")
        self.margin_note = markdown("", sizing_mode="stretch_width", margin=(0, 5),
                                            styles={"font-size": "11px"})
        self.mode_worst = pn.widgets.Checkbox(
            label="worst case over the mode boxes (analysis.mode_dispersions; about one analysis per box "
                 "sample and mode: slower; reports always include it)",
            value=s.want_mode_worst, css_classes=["gcs-mode-worst"], margin=(0, 5))
        self.mode_worst.param.watch(guarded(s, "mode boxes")(lambda e: s.set_mode_worst(e.new)), "value")

        self.src_grid.data = {k: list(v) for k, v in _nichols_grid().items()}
        self._rl_cache = (None, None)
        self._static_key = None
        self._nichols_cache: tuple[StabilityResult | None, NicholsData | None] = (None, None)
        self.watch(self._update, ["stability"])
        self.watch(self._update_selected, ["selected_time"])
        self._update()
        self._layout = pn.Column(
            pn.Row(self.time, self.jump, sizing_mode="stretch_width"),
            self.verdict,
            self.digital_note,
            pn.Row(bokeh(nic), pn.Column(self.plane, bokeh(pz), self.zp_slot, sizing_mode="stretch_width"),
                   sizing_mode="stretch_width"),
            pn.Row(pn.Column(bokeh(fg), bokeh(fp), bokeh(ff), self.mode_worst, self.margin_note,
                             sizing_mode="stretch_width"),
                   bokeh(rl), sizing_mode="stretch_width"),
            sizing_mode="stretch_width",
        )

    # ------------------------------------------------------------------------------ events
    def on_show(self):
        self.state.ensure_stability()

    def _set_time(self, t):
        st = self.state.stability
        if st is None:
            return
        i = int(np.argmin(np.abs(st.t_s - t)))
        t = float(st.t_s[i])
        if self.state.selected_time != t:
            self.state.selected_time = t

    def _jumped(self, event):
        t = getattr(self, "_jumps", {}).get(event.new)
        if t is not None:
            self._set_time(float(t))

    # ------------------------------------------------------------------------------ updates
    def _update(self, *_):
        st = self.state.stability
        design_result = self.state.design_result
        if st is None or design_result is None:
            self.verdict.object = ("<b>Stability analysis unavailable for this design:</b> "
                                   + html_text(public_message(self.state.stability_error))
                                   if self.state.stability_error else "")
            return
        t = st.t_s
        self.time.param.update(start=float(t[0]), end=float(t[-1]),
                               step=float(np.min(np.diff(t))) if t.size > 1 else 1.0)
        # pole–zero map
        keep = ~st.poles_hidden
        tt = np.broadcast_to(t[:, None], st.poles.shape)
        plots.set_data(self.src_poles, {"re": st.poles.real[keep], "im": st.poles.imag[keep], "t": tt[keep]})
        if st.zeros is not None:
            zv = st.zeros_valid & np.isfinite(st.zeros)
            tz = np.broadcast_to(t[:, None], st.zeros.shape)
            plots.set_data(self.src_zeros, {"re": st.zeros.real[zv], "im": st.zeros.imag[zv], "t": tz[zv]})
        self.mapper.update(low=float(t[0]), high=float(t[-1]))
        # margins
        plots.set_data(self.src_m, {"t": t, "gm_low": finite_or(st.gm_low_db, MARGIN_CEILING_DB),
                                    "gm_high": finite_or(st.gm_high_db, MARGIN_CEILING_DB),
                                    "pm": finite_or(np.abs(st.pm_deg), MARGIN_CEILING_DEG),
                                    "dm": finite_or(st.delay_margin_s * 1e3, 1e4)})
        req = st.requirements
        p = st.passes
        for k, col, y in (("gm_low", "gm_low_db", st.gm_low_db), ("gm_high", "gm_high_db", st.gm_high_db),
                          ("pm", "pm_deg", np.abs(st.pm_deg))):
            fail = ~p[col] if col in p else ~p["stable"]
            ceiling = MARGIN_CEILING_DEG if k == "pm" else MARGIN_CEILING_DB
            plots.set_data(self.src_fail[k], {"t": t[fail], "y": finite_or(y, ceiling)[fail]})
        gm_req = max(req.get("gm_low_db", 0.0), req.get("gm_high_db", 0.0))
        pm_req = req.get("pm_deg")
        fl = req.get("flex_gain_db")
        # the requirement bands, the events and the exclusion zones change with the project's
        # requirements and events only, not with Q, R or a filter: set (and sent) when they do
        static = (repr(req), repr(self.state.project.requirements), tuple(design_result.events))
        new_static = static != self._static_key
        self._static_key = static
        if new_static:
            plots.set_data(self.src_band["gm"], {"y0": [-BIG] if gm_req else [], "y1": [gm_req] if gm_req else []})
            plots.set_data(self.src_band["pm"], {"y0": [-BIG] if pm_req else [], "y1": [pm_req] if pm_req else []})
            plots.set_data(self.src_band["flex"], {"y0": [fl] if fl is not None else [],
                                                   "y1": [BIG] if fl is not None else []})
        n = st.n_modes
        data = {"t": t}
        fails_t, fails_y = [], []
        for j in range(n):
            y = np.where(np.isfinite(st.bend_peak_db[:, j]), st.bend_peak_db[:, j], np.nan)
            data[f"m{j + 1}"] = y
            bad = ~p.get(f"bend{j + 1}", np.ones(t.size, bool))
            fails_t += list(t[bad])
            fails_y += list(y[bad])
        self._add_flex_lines(n)
        for j in range(n + 1, len(self._flex_renderers) + 1):
            data[f"m{j}"] = np.full(t.size, np.nan)
        plots.set_data(self.src_flex, data)
        worst = self._update_flex_worst(st)
        peaks = np.concatenate([st.bend_peak_db.ravel(), worst])
        peaks = peaks[np.isfinite(peaks)]
        if peaks.size:
            # on 5 dB steps: the frame holds while a Q/R change moves the peaks a little
            lo = np.floor((min(float(peaks.min()), fl if fl is not None else 0.0) - 5) / 5) * 5
            hi = np.ceil((max(float(peaks.max()), fl if fl is not None else 0.0) + 5) / 5) * 5
            self.ff.y_range.update(start=max(float(lo), -100.0), end=min(float(hi), 60.0))
        plots.set_data(self.src_fail["flex"], {"t": fails_t, "y": fails_y})
        self._update_digital(st)
        if new_static:
            plots.set_data(self.src_events, plots.events_data(design_result.events))
        # verdict and jumps
        self.verdict.object = f"{verdict_html(st)} — {html_text(st.summary().split(';')[0])}"
        boxes = bool(self.state.project.analysis.mode_dispersions)
        self.mode_worst.visible = boxes
        box = ("; shaded band from each mode's nominal peak to its worst case over analysis.mode_dispersions, "
               "red triangles where that worst case fails" if st.mode_worst is not None else
               "; the worst case over the mode boxes is off (tick it above)" if boxes else "")
        self.margin_note.object = (f"Requirement bands shaded red (gm ≥ {gm_req:g} dB, |pm| ≥ {pm_req or 0:g}°, "
                                   f"flex peak ≤ {fl:g} dB for gain stabilisation); red dots: failing instants{box}; "
                                   f"infinite margins drawn at {MARGIN_CEILING_DB:g} dB / {MARGIN_CEILING_DEG:g}°. "
                                   "Tap a plot to select an instant.")
        t_design = float(design_result.lq.t_design_s)
        opts = {f"design instant (t = {t_design:g} s)": t_design}
        for e in design_result.events:
            if t[0] - 1e-9 <= e.t_s <= t[-1] + 1e-9:
                opts[f"{e.name} (t = {e.t_s:g} s)"] = float(e.t_s)
        for k, (v, tw) in st.minima().items():
            opts[f"worst {k} ({v:.3g} at {tw:g} s)"] = float(tw)
        self._jumps = opts
        self.jump.options = [JUMP_PROMPT, *opts]
        self.jump.value = JUMP_PROMPT
        # design-instant Nichols curve
        w, g, ph = self._nichols(st).at(t_design)
        plots.set_data(self.src_nic_design, {"phase": ph, "gain": g, "omega": w})
        if new_static:
            plots.set_data(self.src_zone, plots.nichols_exclusion_zones(self.state.project.requirements))
        self._update_selected()

    def _project_modes(self) -> int:
        """The number of bending modes the analysis of the current project has (the loop model's
        rule: the database's modes when ``analysis.bending_modes`` is on)."""
        s = self.state
        if s.project is None or s.database is None or not s.project.analysis.bending_modes:
            return 0
        return int(s.database.n_bending)

    def _add_flex_lines(self, n: int) -> None:
        """The lines of modes up to ``n`` of the flex view that it does not have yet."""
        for j in range(len(self._flex_renderers) + 1, n + 1):
            self.src_flex.data = {"t": [], **{f"m{k}": [] for k in range(1, j + 1)}}
            self._flex_renderers.append(plots.line(self.ff, self.src_flex, "t", f"m{j}", f"bend{j}",
                                                   f"mode {j}", color=palette.bend_color(j)))
            plots.finish_legend(self.ff, "top_right")

    def _update_flex_worst(self, st: StabilityResult) -> np.ndarray:
        """The worst-case bands of the flex view (one per mode with a box); returns the worst peaks."""
        t, n, mw = st.t_s, st.n_modes, st.mode_worst
        fails_t, fails_y, datas = [], [], []
        for j in range(n):
            if mw is None or j >= mw.n_modes or not mw.dispersed[j]:
                datas.append(None)
                continue
            hi = np.where(np.isfinite(mw.peak_db[:, j]), mw.peak_db[:, j], np.nan)
            lo = np.where(np.isfinite(st.bend_peak_db[:, j]), st.bend_peak_db[:, j], np.nan)
            datas.append({"t": t, "lo": lo, "hi": hi, "k": list(mw.cls[:, j]), "c": list(mw.corner[:, j]),
                          "pc": list(mw.peak_corner[:, j])})
            bad = ~st.passes.get(f"bend{j + 1}_worst", np.ones(t.size, bool))
            fails_t += list(t[bad])
            fails_y += list(hi[bad])
        if any(d is not None for d in datas) and not self._flex_worst_renderers:
            self.ff.scatter("t", "y", source=self.src_fail["flex_worst"], marker="triangle", size=6, fill_alpha=0,
                            line_color=palette.FAIL, legend_label="worst case fails")
        for j in range(len(self._flex_worst_renderers) + 1, (n if any(d is not None for d in datas) else 0) + 1):
            src = plots.source(f"stab_flex_worst_{j}", t=[], lo=[], hi=[], k=[], c=[], pc=[])
            color = palette.bend_color(j)
            band = self.ff.varea("t", "lo", "hi", source=src, fill_color=color, fill_alpha=0.18)
            edge = plots.line(self.ff, src, "t", "hi", f"bend{j}", width=1.0, dash="dashed", color=color)
            # one legend entry per mode: its line, band and worst-case edge hide together
            for item in self.ff.legend[0].items:
                if getattr(item.label, "value", None) == f"mode {j}":
                    item.renderers = [*item.renderers, band, edge]
            self._flex_hover.renderers = [*self._flex_hover.renderers, edge]
            self.src_flex_worst.append(src)
            self._flex_worst_renderers.append((band, edge))
        empty = {"t": [], "lo": [], "hi": [], "k": [], "c": [], "pc": []}
        for j, src in enumerate(self.src_flex_worst):
            d = datas[j] if j < n else None
            plots.set_data(src, d if d is not None else empty)
        plots.set_data(self.src_fail["flex_worst"], {"t": fails_t, "y": fails_y})
        return np.array([], float) if mw is None else mw.peak_db[:, mw.dispersed].ravel()

    def _fit_nichols(self, ph, g):
        ok = np.isfinite(ph) & np.isfinite(g) & (g > -60) & (g < 60)
        if not np.any(ok):
            return
        lo = np.floor(min(ph[ok].min(), -180.0) / 90.0) * 90.0
        hi = np.ceil(max(ph[ok].max(), -180.0) / 90.0) * 90.0
        self.nic.x_range.update(start=max(lo, -1080.0) - 10, end=min(hi, 360.0) + 10)
        self.nic.y_range.update(start=max(-50.0, float(np.floor(g[ok].min() / 10) * 10)),
                                end=min(50.0, float(np.ceil(g[ok].max() / 10) * 10)))

    def _fit_pz(self, poles):
        """Frame the poles that matter: the 80 % smallest in modulus (Padé and actuator poles are far
        out), on a nice radius (the frame holds while a Q/R change moves the poles a little)."""
        if poles.size == 0:
            return
        r = plots.nice_ceil(float(np.quantile(np.abs(poles), 0.8)) * 1.3 + 1e-3)
        self.pz.x_range.update(start=-r, end=0.3 * r)
        self.pz.y_range.update(start=-r, end=r)

    def _z_plane_figure(self):
        """The z-plane pole map (built on first show: most sessions never open it)."""
        zp = plots.time_figure("Closed-loop poles in the z-plane, all instants (colour = time)", "imaginary part",
                               x_label="real part", height=360, match_aspect=True)
        cmap = {"field": "t", "transform": self.mapper}
        zp.line(UNIT_CIRCLE["x"], UNIT_CIRCLE["y"], line_color=palette.FAIL, line_width=1, line_alpha=0.7,
                legend_label="unit circle |z| = 1")
        zp.scatter("re", "im", source=self.src_zpoles, marker="x", size=6, line_color=cmap, legend_label="poles")
        zp.scatter("re", "im", source=self.src_sel_zpoles, marker="x", size=12, line_width=3, color=palette.SELECTED,
                   legend_label="selected instant")
        # data ranges (the circle is always in them) so that match_aspect keeps the circle round
        zp.x_range = DataRange1d(range_padding=0.08)
        zp.y_range = DataRange1d(range_padding=0.08)
        plots.finish_legend(zp, "top_left")
        return zp

    def _show_plane(self, plane: str) -> None:
        z = plane == "z-plane"
        if z and self.zp is None:
            self.zp = self._z_plane_figure()
            self.zp_slot.objects = [bokeh(self.zp)]
        self.pz.visible = not z
        if self.zp is not None:
            self.zp.visible = z

    def _update_digital(self, st: StabilityResult) -> None:
        """The sampled-data views (controller.sample_s): sampled margins over the continuous ones,
        the z-plane pole map, the rate, the verdict and the folded bending modes."""
        d = st.discrete
        sampled = d is not None
        for r in self._sampled_lines:
            r.visible = sampled
        self.plane.visible = self.digital_note.visible = sampled
        if not sampled:
            plots.set_data(self.src_md, {"t": [], "gm_low": [], "gm_high": [], "pm": []})
            plots.set_data(self.src_zpoles, {"re": [], "im": [], "t": []})
            self.plane.value = "s-plane"
            self._show_plane("s-plane")
            return
        plots.set_data(self.src_md, {"t": d.t_s, "gm_low": finite_or(d.gm_low_db, MARGIN_CEILING_DB),
                                     "gm_high": finite_or(d.gm_high_db, MARGIN_CEILING_DB),
                                     "pm": finite_or(np.abs(d.pm_deg), MARGIN_CEILING_DEG)})
        keep = ~d.poles_hidden
        tt = np.broadcast_to(d.t_s[:, None], d.poles.shape)
        plots.set_data(self.src_zpoles, {"re": d.poles.real[keep], "im": d.poles.imag[keep], "t": tt[keep]})
        spec = self.state.project.digital_controller
        rows = [f"| mode {m.mode} | {m.t_first_s:g} – {m.t_last_s:g} s ({m.n_instants} instants) | "
                f"{m.folded_min_rad_s:.4g} – {m.folded_max_rad_s:.4g} rad/s | {m.max_gain_db:.3g} dB |"
                for m in d.aliased_modes()]
        aliasing = ("\n\n**Aliasing** (bending modes above the Nyquist frequency, folded into (0, π/T]):\n\n"
                    "| mode | when | folded frequency | largest loop gain there |\n|---|---|---|---|\n"
                    + "\n".join(rows)) if rows else " No bending mode is above the Nyquist frequency."
        self.digital_note.object = (f"**Digital controller**: {describe_controller(spec)}.  "
                                    f"**Sampled-data loop**: {d.summary()}.  Dashed lines on the margin plots: "
                                    "the sampled margins." + aliasing)

    def _nichols(self, st: StabilityResult) -> NicholsData:
        """The Nichols data of ``st``, computed once per stability result."""
        if self._nichols_cache[0] is not st:
            self._nichols_cache = (st, st.nichols())
        return self._nichols_cache[1]

    def _update_selected(self, *_):
        st = self.state.stability
        if st is None or self.state.selected_time is None:
            return
        t_sel = self.state.selected_time
        i = int(np.argmin(np.abs(st.t_s - t_sel)))
        t = float(st.t_s[i])
        if self.time.value != t:
            self.time.value = t
        keep = ~st.poles_hidden[i]
        plots.set_data(self.src_sel_poles, {"re": st.poles[i, keep].real, "im": st.poles[i, keep].imag})
        if st.discrete is not None:
            dk = ~st.discrete.poles_hidden[i]
            zp = st.discrete.poles[i, dk]
            plots.set_data(self.src_sel_zpoles, {"re": zp.real, "im": zp.imag})
        if st.zeros is not None:
            zv = st.zeros_valid[i] & np.isfinite(st.zeros[i])
            plots.set_data(self.src_sel_zeros, {"re": st.zeros[i, zv].real, "im": st.zeros[i, zv].imag})
        w, g, ph = self._nichols(st).at(t)
        plots.set_data(self.src_nic, {"phase": ph, "gain": g, "omega": w})
        plots.set_data(self.src_sel_t, {"x": [t], "name": [f"t = {t:g} s"]})
        self.nic.title.text = (f"Nichols at t = {t:g} s: gm {st.gm_low_db[i]:.1f}/{st.gm_high_db[i]:.1f} dB, "
                               f"pm {st.pm_deg[i]:.1f}°")
        self._fit_nichols(ph, g)
        self._fit_pz(st.poles[i, ~st.poles_hidden[i]])
        key = (id(st), t)
        if self._rl_cache[0] != key:
            self._rl_cache = (key, root_locus(st.model, t, k=np.logspace(-2, 2, 120)))
        rl = self._rl_cache[1]
        keep = ~rl.hidden
        logk = np.broadcast_to(np.log10(rl.k)[:, None], rl.poles.shape)
        plots.set_data(self.src_rl, {"re": rl.poles.real[keep], "im": rl.poles.imag[keep], "logk": logk[keep]})
        plots.set_data(self.src_rl_ol, {"re": rl.ol_poles.real, "im": rl.ol_poles.imag})
        plots.set_data(self.src_rl_z, {"re": rl.zeros.real, "im": rl.zeros.imag})
        nom = ~st.poles_hidden[i]
        plots.set_data(self.src_rl_nom, {"re": st.poles[i, nom].real, "im": st.poles[i, nom].imag})
