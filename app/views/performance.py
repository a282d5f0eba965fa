"""Performance tab: step/ramp responses at chosen instants, the project's full-flight scenarios
(wind, sensor faults), nozzle deflection against its ±limit band, the indexes with pass/fail.

Runs go to a worker thread (``ProjectState.run_performance``): a progress bar follows and the
UI stays responsive.  Results computed for an older design are flagged stale.
"""

from __future__ import annotations

import numpy as np
import panel as pn

from bokeh.models import DataRange1d

from .. import palette
from .. import plots
from .base import TabView, alert, bokeh, choice_options, guarded, markdown, table

BIG = 1e3


def multi(runs, signal, scale=np.rad2deg(1.0), x_offset=None):
    xs, ys, colors, names = [], [], [], []
    for k, run in enumerate(runs):
        sim = run.sim
        xs.append(sim.t_s)
        ys.append(sim[signal][0] * scale)
        colors.append(palette.SERIES[k % len(palette.SERIES)])
        names.append(run.name)
    return {"xs": xs, "ys": ys, "color": colors, "name": names}


class PerformanceView(TabView):
    def __init__(self, **params):
        super().__init__(**params)
        s = self.state
        self.instants = pn.widgets.MultiChoice(name="frozen instants t [s]", options=[], value=[], width=300,
                                               css_classes=["gcs-perf-instants"])
        self.add_time = pn.widgets.FloatInput(name="add instant t [s]", value=None, width=110)
        self.add_time.param.watch(guarded(s, "instant")(self._add_instant), "value")
        self.reference = pn.widgets.RadioButtonGroup(options=["step", "ramp"], value="step", margin=(24, 5, 5, 5))
        self.amplitude = pn.widgets.FloatInput(name="step [deg] / ramp rate [deg/s]", value=1.0, width=170)
        self.duration = pn.widgets.FloatInput(name="duration [s]", value=5.0, start=0.1, width=90)
        self.scenarios = pn.widgets.MultiChoice(name="project scenarios (full flights with wind, sensor faults)",
                                                options=[], value=[], width=300, css_classes=["gcs-perf-scenarios"])
        self.run = pn.widgets.Button(name="Run simulations", button_type="primary", width=150, margin=(24, 5, 5, 5),
                                     css_classes=["gcs-perf-run"])
        self.run.on_click(guarded(s, "performance")(self._run))
        self.progress = pn.indicators.Progress(value=0, max=100, width=200, visible=False, bar_color="primary",
                                               margin=(30, 5, 5, 5), css_classes=["gcs-perf-progress"])
        self.stale = alert("", alert_type="warning", visible=False, margin=(0, 5))
        self.note = markdown("", margin=(0, 5), sizing_mode="stretch_width")
        self.src_th = plots.source("perf_theta", xs=[], ys=[], color=[], name=[])
        self.src_ref = plots.source("perf_theta_ref", xs=[], ys=[], color=[], name=[])
        self.src_noz = plots.source("perf_nozzle", xs=[], ys=[], color=[], name=[])
        self.src_fth = plots.source("perf_flight_error", xs=[], ys=[], color=[], name=[])
        self.src_fnoz = plots.source("perf_flight_nozzle", xs=[], ys=[], color=[], name=[])
        self.src_band = plots.source("perf_nozzle_band", y0=[], y1=[])
        tips = [("run", "@name")]

        def mfig(title, ylabel, src, xlabel, dash_src=None):
            f = plots.time_figure(title, ylabel, x_label=xlabel, height=210)
            if dash_src is not None:
                f.multi_line("xs", "ys", source=dash_src, line_color="color", line_dash="dashed", line_width=1)
            r = f.multi_line("xs", "ys", source=src, line_color="color", line_width=1.8)
            plots.hover(f, [r], tips)
            return f

        xl_i = "time since the reference change [s]"
        self.f_th = mfig("Attitude θ at frozen instants (dashed: θref)", "θ [deg]", self.src_th, xl_i, self.src_ref)
        self.f_noz = mfig("Nozzle deflection β at frozen instants", "β [deg]", self.src_noz, xl_i)
        self.f_fth = mfig("Full flight: attitude error θref − θ", "error [deg]", self.src_fth, plots.T_LABEL)
        self.f_fnoz = mfig("Full flight: nozzle deflection β", "β [deg]", self.src_fnoz, plots.T_LABEL)
        for f in (self.f_noz, self.f_fnoz):
            plots.add_hbands(f, self.src_band, label="beyond the nozzle limit")
            f.y_range = DataRange1d(renderers=[r for r in f.renderers if r.glyph.__class__.__name__ == "MultiLine"],
                                    range_padding=0.2)
            plots.finish_legend(f, "bottom_right")
        self.plots_inst = pn.Row(bokeh(self.f_th), bokeh(self.f_noz), sizing_mode="stretch_width", visible=False)
        self.plots_flight = pn.Row(bokeh(self.f_fth), bokeh(self.f_fnoz), sizing_mode="stretch_width", visible=False)
        self.table = table(None, height=180, sizing_mode="stretch_width",
                                          disabled=True, name="perf-indexes",
                                          formatters={"pass": {"type": "tickCross"}})
        self.watch(self._update_options, ["design_result", "loaded_version"])
        self.watch(self._update, ["scenario_results"])
        self.watch(self._progress, ["perf_progress", "perf_running"])
        self.watch(self._stale, ["design_result", "scenario_results"])
        self._update_options()
        self._update()
        self._layout = pn.Column(
            pn.Row(self.instants, self.add_time, self.reference, self.amplitude, self.duration,
                   sizing_mode="stretch_width"),
            pn.Row(self.scenarios, self.run, self.progress, sizing_mode="stretch_width"),
            self.stale, self.note,
            self.plots_inst, self.plots_flight,
            markdown("**Indexes** (pass/fail against the project requirements)", margin=(0, 5)),
            self.table,
            sizing_mode="stretch_width",
        )

    def _add_instant(self, event):
        if event.new is None:
            return
        t = float(event.new)
        opts = dict(self.instants.options) if isinstance(self.instants.options, dict) else \
            choice_options({f"{x:g} s": x for x in self.instants.options})
        opts.update(choice_options({f"{t:g} s (added)": t}))
        self.instants.options = opts
        self.instants.value = sorted(set(self.instants.value) | {t})

    def _update_options(self, *_):
        design_result = self.state.design_result
        if design_result is None:
            return
        t = design_result.t_s
        t_d = float(design_result.lq.t_design_s)
        opts = {f"design instant {t_d:g} s": t_d}
        for e in design_result.events:
            if t[0] <= e.t_s <= t[-1]:
                opts.setdefault(f"{e.name} {e.t_s:g} s", float(e.t_s))
        for frac in (0.1, 0.5, 0.9):
            ti = float(t[int(frac * (t.size - 1))])
            opts.setdefault(f"{ti:g} s", ti)
        keep = [v for v in self.instants.value if v in opts.values()]
        self.instants.options = choice_options(opts)
        self.instants.value = keep or [t_d]
        project = design_result.project
        names = [sc["name"] for sc in project.scenarios]
        self.scenarios.options = choice_options({n: n for n in names})
        self.scenarios.value = [n for n in self.scenarios.value if n in names]
        lim = float(np.rad2deg(project.max_deflection_rad))
        req = project.requirements.nozzle_max_deg
        lim = req if req is not None else lim
        plots.set_data(self.src_band, {"y0": [lim, -BIG], "y1": [BIG, -lim]})
        self.note.object = (f"Choose instants and/or project scenarios, then **Run simulations** (a worker thread; "
                            f"the app stays responsive). Nozzle band ±{lim:g}° (shaded beyond). "
                            + ("The project has no scenarios: add them to the project file to run full flights."
                               if not names else f"{len(names)} project scenario(s)."))

    def _run(self, event):
        self.state.run_performance(instants=list(self.instants.value), reference=self.reference.value,
                                   amplitude_deg=float(self.amplitude.value or 0.0),
                                   duration_s=float(self.duration.value or 0.0),
                                   scenarios=list(self.scenarios.value))

    def _progress(self, *_):
        s = self.state
        self.progress.value = int(round(100 * s.perf_progress))
        self.progress.visible = bool(s.perf_running)
        self.run.disabled = bool(s.perf_running)
        self.run.name = "Running…" if s.perf_running else "Run simulations"

    def _stale(self, *_):
        s = self.state
        self.stale.object = ("These results were computed for an earlier design (Q, R or the database changed "
                             "since): press **Run simulations** to update them.")
        self.stale.visible = s.perf_stale

    def _update(self, *_):
        res = self.state.scenario_results
        inst = [r for r in res.values() if r.kind == "instant"]
        fl = [r for r in res.values() if r.kind == "flight"]
        plots.set_data(self.src_th, multi(inst, "theta"))
        ref = multi(inst, "theta_ref")
        plots.set_data(self.src_ref, ref)
        plots.set_data(self.src_noz, multi(inst, "nozzle"))
        err = multi(fl, "theta")
        refs = multi(fl, "theta_ref")
        err["ys"] = [a - b for a, b in zip(refs["ys"], err["ys"])]
        plots.set_data(self.src_fth, err)
        plots.set_data(self.src_fnoz, multi(fl, "nozzle"))
        self.plots_inst.visible = bool(inst)
        self.plots_flight.visible = bool(fl)
        df = self.state.indexes_frame()
        self.table.value = df.round(4) if df is not None else None
