"""Gain tables tab: KP, KI, KD against time, integrator-off windows, fault flags and caps,
the editable table and its CSV download."""

from __future__ import annotations

import io

import numpy as np
import panel as pn

from gcs_core.design.gains import GAIN_COLUMNS, gain_hold_windows, integrator_windows

from .. import palette
from .. import plots
from .base import TabView, bokeh, guarded, markdown, table

UNITS = {"KP": "KP [rad/rad]", "KI": "KI [1/s]", "KD": "KD [s]"}


class GainsView(TabView):
    def __init__(self, **params):
        super().__init__(**params)
        s = self.state
        self.src = {k: plots.source(f"gains_{k}", t=[], y=[]) for k in GAIN_COLUMNS}
        self.src_unc = {k: plots.source(f"gains_{k}_uncapped", t=[], y=[]) for k in ("KP", "KD")}
        self.src_flag = {k: plots.source(f"gains_{k}_flags", t=[], y=[]) for k in ("KP", "KD")}
        self.src_cap = {k: plots.source(f"gains_{k}_cap", t=[], y=[]) for k in ("KP", "KD")}
        self.src_edit = {k: plots.source(f"gains_{k}_edits", t=[], y=[]) for k in GAIN_COLUMNS}
        self.src_off = plots.source("gains_integrator_off", x0=[], x1=[])
        self.src_hold = plots.source("gains_held", x0=[], x1=[])
        self.src_events = plots.source("gains_events", x=[], name=[], kind=[], label=[])
        self.src_qa = plots.source("gains_max_qalpha", x=[], name=[])
        figs = []
        xr = None
        for k in GAIN_COLUMNS:
            f = plots.time_figure(f"{k} against flight time", UNITS[k], x_range=xr, height=190)
            xr = xr or f.x_range
            plots.add_windows(f, self.src_off, label="integrator off" if k == "KP" else None)
            plots.add_windows(f, self.src_hold, color=palette.GAINS_HELD, alpha=palette.GAINS_HELD_ALPHA,
                              label="gains held" if k == "KP" else None)
            plots.add_events(f, self.src_events, self.src_qa, labels=k == "KP")
            if k in self.src_unc:
                plots.line(f, self.src_unc[k], "t", "y", k, None, width=1, dash="dashed")
                f.scatter("t", "y", source=self.src_flag[k], marker="triangle", size=7, color=palette.FAIL)
                f.line("t", "y", source=self.src_cap[k], line_color=palette.FAIL, line_dash="dashdot", line_width=1.5)
            r = plots.line(f, self.src[k], "t", "y", k, k)
            f.scatter("t", "y", source=self.src_edit[k], marker="circle", size=8, fill_color="white",
                      line_color=palette.COLORS[k])
            plots.hover(f, [r], [("t", "@t{0.00} s"), (k, "@y{0.0000}")])
            plots.finish_legend(f, "top_right")
            figs.append(f)
        self.figs = figs
        self.caption = markdown("", sizing_mode="stretch_width", margin=(0, 5))
        self.table = table(pd_empty(), editors={}, height=560, width=470, name="gain-table", pagination=None,
                           disabled=False, selectable=False)
        self.table.on_edit(guarded(s, "gain table")(self._edited))
        self.download = pn.widgets.FileDownload(callback=self._csv, filename="gain_table.csv",
                                                label="Download gain table (CSV)", button_type="primary",
                                                name="gain-csv", width=230)
        self.clear = pn.widgets.Button(name="Clear table edits", width=150)
        self.clear.on_click(guarded(s, "gain table")(lambda e: s.clear_gain_edits()))
        self.watch(self._update, ["design_result"])
        self.watch(self._update_table, ["pending"])
        self._static_key = None
        self._table_for = None
        self._update()
        self._layout = pn.Row(
            pn.Column(*[bokeh(f) for f in figs], self.caption, sizing_mode="stretch_width"),
            pn.Column(pn.Row(self.download, self.clear), self.table, width=480),
            sizing_mode="stretch_width",
        )

    def _csv(self):
        return io.StringIO(self.state.gain_table_csv())

    def _edited(self, event):
        t = float(self.table.value["t_s"].iloc[event.row])
        self.state.set_gain_edit(event.column, t, event.value)

    def _update(self, *_):
        design_result = self.state.design_result
        if design_result is None:
            return
        g = design_result.gains
        for k in GAIN_COLUMNS:  # on the same time grid only y is sent
            plots.set_data(self.src[k], {"t": g.t_s, "y": getattr(g, k)})
        fi = design_result.fault_inspection
        for k in ("KP", "KD"):
            unc = getattr(g, f"{k}_uncapped")
            show = bool(np.any(g.capped))
            plots.set_data(self.src_unc[k], {"t": g.t_s if show else [], "y": unc if show else []})
            if fi is not None:
                flag = fi.attitude_flag if k == "KP" else fi.gyro_flag
                plots.set_data(self.src_flag[k], {"t": g.t_s[flag], "y": unc[flag]})
                cap = fi.signed_cap(k)
                finite = np.isfinite(cap)
                plots.set_data(self.src_cap[k], {"t": g.t_s[finite], "y": cap[finite]})
            else:
                plots.set_data(self.src_flag[k], {"t": [], "y": []})
                plots.set_data(self.src_cap[k], {"t": [], "y": []})
        edits = self.state.gain_edits
        for k in GAIN_COLUMNS:
            ts = [t for c, t, _ in edits if c == k]
            plots.set_data(self.src_edit[k], {"t": ts,
                                              "y": list(np.interp(ts, g.t_s, getattr(g, k))) if ts else []})
        windows = integrator_windows(design_result)
        held = gain_hold_windows(design_result)
        tq = self.state.max_qalpha_time
        key = (id(design_result.database), str(windows), str(held), design_result.events, tq)
        if key != self._static_key:  # events, windows and max Qα only change with the project or database
            self._static_key = key
            plots.set_data(self.src_off, plots.windows_data(windows))
            plots.set_data(self.src_hold, plots.windows_data(held))
            plots.set_data(self.src_events, plots.events_data(design_result.events))
            plots.set_data(self.src_qa, {"x": [tq] if tq is not None else [],
                                         "name": ["max Qα"] if tq is not None else []})
        self._update_table()
        self._update_caption(g, fi, edits)

    def _update_table(self, *_):
        """The table follows the plots once the slider rests: while newer Q/R requests are pending it
        waits (a 296-row table is the most expensive model to re-send)."""
        design_result = self.state.design_result
        if design_result is None or self.state.pending or self._table_for is design_result:
            return
        self._table_for = design_result
        df = design_result.gain_table_frame()
        keep = [c for c in ("t_s", "KP", "KI", "KD", "integrator_on", "capped", "gyro_flag", "attitude_flag")
                if c in df.columns]
        df = df[keep]
        if self.table.editors == {}:
            self.table.editors = {c: (None if c not in GAIN_COLUMNS else {"type": "number", "step": 0.0001})
                                  for c in keep}
            self.table.formatters = {c: {"type": "money", "precision": 5, "symbol": ""} for c in GAIN_COLUMNS}
        self.table.value = df

    def _update_caption(self, g, fi, edits):
        cap_txt = ""
        if fi is not None:
            n_flag = int(np.count_nonzero(fi.gyro_flag | fi.attitude_flag))
            cap_txt = (f" Fault tolerance: limit {np.rad2deg(fi.limit_rad):.3g}° of nozzle per sensor error; "
                       f"KP ≤ {fi.KP_max:.4g}, KD ≤ {fi.KD_max:.4g} s (dash-dot red); {n_flag} flagged instant(s)"
                       f" ▲, {int(np.count_nonzero(g.capped))} capped.")
        held = "; blue: gains held (schedule.gain_hold)" if self.src_hold.data["x0"] else ""
        self.caption.object = (f"{g.t_s.size} instants, step {np.diff(g.t_s).min():.3g} s. Grey: integrator off "
                               f"(KI = 0){held}; dotted lines: flight events; pink: max Qα; red ▲: fault-tolerance "
                               f"flags; dashed: uncapped gains (when capped).{cap_txt}"
                               + (f" {len(edits)} table edit(s) ○." if edits else ""))


def pd_empty():
    import pandas as pd

    return pd.DataFrame({"t_s": [], "KP": [], "KI": [], "KD": []})
