"""Compare tab: pin the current design, keep tuning, and overlay the two (gains, margins,
responses) with diff tables of the design figures and of the performance indexes."""

from __future__ import annotations

import numpy as np
import pandas as pd
import panel as pn

from gcs_core.design.gains import GAIN_COLUMNS

from .. import palette
from .. import plots
from ..frames import INDEX_COLUMNS, indexes_frame
from ..usertext import md_text
from .base import TabView, bokeh, guarded, markdown, table
from .gains import UNITS
from .performance import multi
from .stability import MARGIN_CEILING_DB, MARGIN_CEILING_DEG, finite_or


def design_figures(design_result, stability) -> dict:
    """The figures of a design (and of its stability analysis) shown side by side."""
    lq = design_result.lq
    out = {"R": lq.R, "Q diagonal": str(np.round(np.diag(lq.Q), 5).tolist()), "t_design [s]": lq.t_design_s,
           "KP(t_d) [rad/rad]": lq.KP, "KI(t_d) [1/s]": lq.KI, "KD(t_d) [s]": lq.KD, "ζ": lq.zeta,
           "ωd [rad/s]": lq.omega_d, "p0 [1/s]": lq.p0}
    if stability is not None:
        for k, (v, t) in stability.minima().items():
            unit = {"gm_low_db": "dB", "gm_high_db": "dB", "pm_deg": "deg", "delay_margin_s": "s"}[k]
            out[f"min {k} [{unit}]"] = v
            out[f"  at t [s] ({k})"] = t
        out["requirements met"] = "yes" if stability.passed else "no"
    return out


class CompareView(TabView):
    def __init__(self, **params):
        super().__init__(**params)
        s = self.state
        self.pin = pn.widgets.Button(name="Pin the current design", button_type="primary", width=200,
                                     css_classes=["gcs-pin"])
        self.pin.on_click(guarded(s, "pin")(lambda e: s.pin()))
        self.unpin = pn.widgets.Button(name="Unpin", width=90)
        self.unpin.on_click(lambda e: s.unpin())
        self.label = markdown("", sizing_mode="stretch_width", margin=(8, 5))
        self.src_cur = {k: plots.source(f"cmp_{k}_current", t=[], y=[]) for k in GAIN_COLUMNS}
        self.src_pin = {k: plots.source(f"cmp_{k}_pinned", t=[], y=[]) for k in GAIN_COLUMNS}
        figs = []
        xr = None
        for k in GAIN_COLUMNS:
            f = plots.time_figure(f"{k}: current (solid) vs pinned (dashed)", UNITS[k], x_range=xr, height=180)
            xr = xr or f.x_range
            plots.line(f, self.src_cur[k], "t", "y", k, "current")
            plots.line(f, self.src_pin[k], "t", "y", k, "pinned", dash=palette.PINNED_DASH, width=1.5)
            plots.finish_legend(f, "top_right")
            figs.append(f)
        self.src_m_cur = plots.source("cmp_margins_current", t=[], gm_low=[], gm_high=[], pm=[])
        self.src_m_pin = plots.source("cmp_margins_pinned", t=[], gm_low=[], gm_high=[], pm=[])
        fm = plots.time_figure("Gain margins: current vs pinned (dashed)", "margin [dB]", x_range=xr, height=180)
        fp = plots.time_figure("Phase margin |PM|: current vs pinned (dashed)", "margin [deg]", x_range=xr,
                               height=180)
        for src, dash, tag in ((self.src_m_cur, "solid", ""), (self.src_m_pin, palette.PINNED_DASH, " pinned")):
            plots.line(fm, src, "t", "gm_low", "gm_low", "gm_low" + tag, dash=dash)
            plots.line(fm, src, "t", "gm_high", "gm_high", "gm_high" + tag, dash=dash)
            plots.line(fp, src, "t", "pm", "pm", "|pm|" + tag, dash=dash)
        for f in (fm, fp):
            plots.finish_legend(f, "top_right")
        figs += [fm, fp]
        self.src_r_cur = plots.source("cmp_responses_current", xs=[], ys=[], color=[], name=[])
        self.src_r_pin = plots.source("cmp_responses_pinned", xs=[], ys=[], color=[], name=[])
        fr = plots.time_figure("Responses θ at frozen instants: current vs pinned (dashed)", "θ [deg]",
                               x_label="time since the reference change [s]", height=180)
        fr.multi_line("xs", "ys", source=self.src_r_cur, line_color="color", line_width=1.8)
        fr.multi_line("xs", "ys", source=self.src_r_pin, line_color="color", line_width=1.3, line_dash="dashed")
        self.fr = fr
        self.design_table = table(None, disabled=True, height=330, width=430,
                                                 name="cmp-design")
        self.index_table = table(None, disabled=True, height=200,
                                                sizing_mode="stretch_width",
                                                name="cmp-indexes")
        self.resp_note = markdown("", margin=(0, 5), styles={"font-size": "11px"})
        self.watch(self._update_current, ["design_result", "stability"])
        self.watch(self._update_pinned, ["pinned"])
        self.watch(self._update_runs, ["scenario_results", "pinned"])
        self._pin_cache = (None, None)
        self._update()
        self._layout = pn.Column(
            pn.Row(self.pin, self.unpin, self.label, sizing_mode="stretch_width"),
            pn.Row(pn.Column(*[bokeh(f) for f in figs], sizing_mode="stretch_width"),
                   pn.Column(markdown("**Design figures**", margin=(0, 5)), self.design_table,
                             bokeh(fr), self.resp_note, width=440),
                   sizing_mode="stretch_width"),
            markdown("**Performance indexes: current, pinned and difference** (run the same simulations "
                             "before and after pinning)", margin=(0, 5)),
            self.index_table,
            sizing_mode="stretch_width",
        )

    def on_show(self):
        self.state.ensure_stability()

    def _update(self, *_):
        self._update_pinned()
        self._update_current()
        self._update_runs()

    @staticmethod
    def _margins(st):
        if st is None:
            return {"t": [], "gm_low": [], "gm_high": [], "pm": []}
        return {"t": st.t_s, "gm_low": finite_or(st.gm_low_db, MARGIN_CEILING_DB),
                "gm_high": finite_or(st.gm_high_db, MARGIN_CEILING_DB),
                "pm": finite_or(np.abs(st.pm_deg), MARGIN_CEILING_DEG)}

    def _update_pinned(self, *_):
        """Pinned curves: only when the pin changes (Q/R changes leave them alone)."""
        pin = self.state.pinned
        for k in GAIN_COLUMNS:
            gains = pin.design_result.gains if pin else None
            plots.set_data(self.src_pin[k], {"t": gains.t_s, "y": getattr(gains, k)} if pin else {"t": [], "y": []})
        plots.set_data(self.src_m_pin, self._margins(pin.stability if pin else None))
        self._pin_cache = (pin, design_figures(pin.design_result, pin.stability) if pin else None)
        self.label.object = (f"**{md_text(pin.label)}** (dashed)" if pin else
                             "Nothing pinned: pin the current design, then keep tuning to compare.")
        self._update_design_table()

    def _update_current(self, *_):
        design_result = self.state.design_result
        if design_result is None:
            return
        gains = design_result.gains
        for k in GAIN_COLUMNS:
            plots.set_data(self.src_cur[k], {"t": gains.t_s, "y": getattr(gains, k)})
        plots.set_data(self.src_m_cur, self._margins(self.state.stability))
        self._update_design_table()

    def _update_design_table(self):
        s = self.state
        if s.design_result is None:
            return
        cur = design_figures(s.design_result, s.stability)
        pin, pf = self._pin_cache
        if pin is not None and pin is s.pinned:
            rows = []
            for k in cur:
                a, b = cur[k], pf.get(k)
                diff = (a - b) if isinstance(a, (int, float)) and isinstance(b, (int, float)) else ""
                rows.append({"quantity": k, "current": _fmt(a), "pinned": _fmt(b), "Δ (current − pinned)": _fmt(diff)})
            self.design_table.value = pd.DataFrame(rows)
        else:
            self.design_table.value = pd.DataFrame({"quantity": list(cur), "current": [_fmt(v) for v in cur.values()]})

    def _update_runs(self, *_):
        s = self.state
        pin = s.pinned
        cur_runs = [r for r in s.scenario_results.values() if r.kind == "instant"]
        pin_runs = [r for r in (pin.scenario_results or {}).values() if r.kind == "instant"] if pin else []
        plots.set_data(self.src_r_cur, multi(cur_runs, "theta"))
        plots.set_data(self.src_r_pin, multi(pin_runs, "theta"))
        self.resp_note.object = (f"{len(cur_runs)} current and {len(pin_runs)} pinned response(s)." if cur_runs or pin_runs
                                 else "No responses yet: run simulations on the Performance tab (before and after "
                                 "pinning) to overlay them.")
        ci = indexes_frame(s.scenario_results) if s.scenario_results else None
        pi = indexes_frame(pin.scenario_results) if pin and pin.scenario_results else None
        self.index_table.value = diff_indexes(ci, pi)


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.5g}"
    return "" if v is None else str(v)


def diff_indexes(cur, pin):
    """Rows per run: each index current / pinned / Δ, and pass of both."""
    if cur is None and pin is None:
        return pd.DataFrame({"run": []})
    cols = list(INDEX_COLUMNS)
    cur = cur if cur is not None else pd.DataFrame(columns=["run", *cols, "pass"])
    pin = pin if pin is not None else pd.DataFrame(columns=["run", *cols, "pass"])
    m = pd.merge(cur, pin, on="run", how="outer", suffixes=(" current", " pinned"))
    out = pd.DataFrame({"run": m["run"]})
    for c in cols:
        a = pd.to_numeric(m[f"{c} current"], errors="coerce")
        b = pd.to_numeric(m[f"{c} pinned"], errors="coerce")
        out[f"{c} current"] = a.round(4)
        out[f"{c} pinned"] = b.round(4)
        out[f"Δ {c}"] = (a - b).round(4)
    out["pass current"] = m["pass current"]
    out["pass pinned"] = m["pass pinned"]
    return out
