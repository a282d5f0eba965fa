"""Monte Carlo tab: N dispersed runs of one project scenario (``gcs_core.montecarlo``), in a
worker thread with a progress bar and Cancel (the finished runs are kept and shown).

Results: the statistics of every column, the probability of meeting each requirement with its
Wilson interval, the worst runs with their seed and the replay command, histograms of the max
nozzle deflection (with the limit), the max attitude error and the min margins (with the
requirements), and a scatter of a dispersed input against an index.

The dispersions are the project's (``montecarlo.dispersions``), as in ``gcs montecarlo``; a project
without any can receive ``SUGGESTED_DISPERSIONS`` with one button (the project is then modified).
"""

from __future__ import annotations

import numpy as np
import panel as pn

from gcs_core.montecarlo import SUGGESTED_DISPERSIONS, column_unit, select_scenario

from .. import palette
from .. import plots
from ..frames import mc_probabilities_frame, mc_statistics_frame, mc_worst_frame
from ..usertext import md_code, md_text, public_message
from .base import TabView, alert, bokeh, guarded, markdown, table

#: Histograms: (source name, title, x label, [(column, palette key, legend)], requirement key or None).
HISTOGRAMS = (
    ("nozzle", "Max nozzle deflection |β| (dashed: limit)", "max |β| [deg]",
     [("max_nozzle_deg", "nozzle", None)]),
    ("attitude", "Max attitude error |θref − θ|", "max |error| [deg]",
     [("max_attitude_error_deg", "theta", None)]),
    ("gm", "Min gain margins over the schedule (dashed: requirements)", "gain margin [dB]",
     [("min_gm_low_db", "gm_low", "gm_low"), ("min_gm_high_db", "gm_high", "gm_high")]),
    ("pm", "Min phase margin |PM| over the schedule (dashed: requirement)", "|PM| [deg]",
     [("min_pm_deg", "pm", None)]),
)
NOT_INDEXES = ("run", "run_seed", "diverged", "stable_all")


def axis_label(column: str) -> str:
    u = column_unit(column)
    return f"{column} [{u}]" if u else column


def describe_dispersions(disp: dict) -> str:
    parts = []
    for key, d in disp.items():
        if d.get("dist") == "uniform":
            parts.append(f"`{key}` uniform [{d['low']:g}, {d['high']:g}]")
        else:
            mean = d.get("mean")
            trunc = d.get("truncate_sigma")
            parts.append(f"`{key}` normal σ {d['sigma']:g}" + (f", mean {mean:g}" if mean is not None else "")
                         + (f", truncated at ±{trunc:g}σ" if trunc else ""))
    return "; ".join(parts)


class MonteCarloView(TabView):
    def __init__(self, **params):
        super().__init__(**params)
        s = self.state
        self.runs = pn.widgets.IntInput(name="runs", value=100, start=1, width=90, css_classes=["gcs-mc-runs"])
        self.seed = pn.widgets.IntInput(name="seed", value=0, start=0, width=90, css_classes=["gcs-mc-seed"])
        self.chunk = pn.widgets.IntInput(name="chunk size [runs]", value=25, start=1, width=110,
                                         css_classes=["gcs-mc-chunk"])
        self.scenario = pn.widgets.Select(name="scenario", options={}, width=280, css_classes=["gcs-mc-scenario"])
        self.run = pn.widgets.Button(name="Run Monte Carlo", button_type="primary", width=140, margin=(24, 5, 5, 5),
                                     css_classes=["gcs-mc-run"])
        self.run.on_click(guarded(s, "Monte Carlo")(self._run))
        self.cancel = pn.widgets.Button(name="Cancel", button_type="warning", width=80, margin=(24, 5, 5, 5),
                                        disabled=True, css_classes=["gcs-mc-cancel"])
        self.cancel.on_click(guarded(s, "Monte Carlo")(lambda e: s.cancel_montecarlo()))
        self.progress = pn.indicators.Progress(value=0, max=100, width=160, visible=False, bar_color="primary",
                                               margin=(12, 5, 5, 5), css_classes=["gcs-mc-progress"])
        self.progress_text = markdown("", margin=(0, 5), width=160)
        self.note = markdown("", margin=(0, 5), sizing_mode="stretch_width")
        self.add_dispersions = pn.widgets.Button(
            name=f"Add the suggested dispersions ({describe_dispersions(SUGGESTED_DISPERSIONS)})".replace("`", ""),
            button_type="light", visible=False, margin=(0, 5), css_classes=["gcs-mc-add-dispersions"])
        self.add_dispersions.on_click(guarded(s, "Monte Carlo")(lambda e: s.add_suggested_dispersions()))
        self.status = alert("", alert_type="warning", visible=False, margin=(0, 5))
        self.stats = table(None, height=230, sizing_mode="stretch_width", disabled=True, name="mc-statistics")
        self.probs = table(None, height=230, sizing_mode="stretch_width", disabled=True, name="mc-probabilities")
        self.worst = table(None, height=200, sizing_mode="stretch_width", disabled=True, name="mc-worst")
        self.replay = markdown("", margin=(0, 5), sizing_mode="stretch_width")
        # histograms
        self.hist_src, self.limit_src, hist_figs = {}, {}, []
        for name, title, xlabel, series in HISTOGRAMS:
            f = plots.histogram_figure(title, xlabel)
            for col, key, legend in series:
                src = plots.source(f"mc_hist_{col}", left=[], right=[], count=[])
                self.hist_src[col] = src
                plots.add_histogram(f, src, key, legend, alpha=0.5 if len(series) > 1 else 0.7)
            self.limit_src[name] = plots.source(f"mc_limit_{name}", x=[])
            plots.add_limits(f, self.limit_src[name], label=None)
            plots.finish_legend(f, "top_center")
            f._gcs_hist = name
            hist_figs.append(f)
        self.hist_figs = hist_figs
        # scatter
        self.sx = pn.widgets.Select(name="x: dispersed input", options=[], width=220, css_classes=["gcs-mc-x"])
        self.sy = pn.widgets.Select(name="y: index", options=[], width=220, css_classes=["gcs-mc-y"])
        self.src_scatter = plots.source("mc_scatter", x=[], y=[], run=[], color=[], verdict=[])
        self.f_scatter = plots.time_figure("Dispersed input against an index (red: run fails a requirement)", "y",
                                           x_label="x", height=300)
        r = self.f_scatter.scatter("x", "y", source=self.src_scatter, color="color", size=7, alpha=0.8)
        plots.hover(self.f_scatter, [r], [("run", "@run"), ("x", "@x{0.[0000]}"), ("y", "@y{0.[0000]}"),
                                          ("verdict", "@verdict")])
        for w in (self.sx, self.sy):
            w.param.watch(guarded(s, "scatter")(lambda e: self._scatter()), "value")
        self.results = pn.Column(
            markdown("**Probability of meeting each requirement** (Wilson score interval)", margin=(0, 5)),
            self.probs,
            pn.GridBox(*[bokeh(f) for f in hist_figs], ncols=2, sizing_mode="stretch_width"),
            pn.Row(self.sx, self.sy, sizing_mode="stretch_width"),
            bokeh(self.f_scatter),
            markdown("**Statistics** of every column (finite values; σ with ddof = 1)", margin=(0, 5)),
            self.stats,
            markdown("**Worst runs** (5 per index) and how to replay one", margin=(0, 5)),
            self.worst, self.replay,
            sizing_mode="stretch_width", visible=False,
        )
        self.watch(self._update_options, ["design_result", "project", "loaded_version"])
        self.watch(self._update, ["mc_run"])
        self.watch(self._progress, ["mc_progress", "mc_running"])
        self.watch(self._status, ["design_result", "mc_run", "mc_running"])
        self._update_options(reset=True)
        self._update()
        self._status()
        self._progress()
        self._layout = pn.Column(
            pn.Row(self.runs, self.seed, self.chunk, self.scenario, self.run, self.cancel,
                   sizing_mode="stretch_width"),
            pn.Row(self.progress, self.progress_text, sizing_mode="stretch_width"),
            self.note, self.add_dispersions, self.status, self.results,
            sizing_mode="stretch_width",
        )

    # ------------------------------------------------------------------------ inputs
    def _update_options(self, *_, reset=False):
        s = self.state
        if s.design_result is None:
            return
        section = s.mc_settings()
        project = s.design_result.project
        names = [sc["name"] for sc in project.scenarios]
        pkg = select_scenario(project, None).name if names else None  # the core's default rule
        # the default scenario is shown as chosen (a Select cannot show a None value)
        opts = {(f"{n} (default)" if n == pkg else n): n for n in names}
        current = self.scenario.value
        self.scenario.options = opts
        if reset or self.state.loaded_version != getattr(self, "_loaded", None):
            self._loaded = self.state.loaded_version
            self.runs.value = int(section["runs"])
            self.seed.value = int(section["seed"])
            self.chunk.value = int(section["chunk_size"])
            current = section.get("scenario")
        self.scenario.value = current if current in names else pkg
        disp = section["dispersions"]
        dispersions = (f"Dispersions: {describe_dispersions(disp)} — the project's `montecarlo.dispersions`."
                       if disp else
                       "**No dispersions**: the project has no `montecarlo.dispersions`, so every run is the nominal "
                       "plant and only the turbulence and sensor-noise seeds differ (as with `gcs montecarlo`).")
        self.note.object = (f"{dispersions} Runs go to a worker thread in chunks; **Cancel** stops after the chunk "
                            "in flight and keeps the finished runs."
                            + ("" if names else " **The project has no scenarios**: add one to run a Monte Carlo."))
        self.add_dispersions.visible = not disp
        req = project.requirements
        lim = req.nozzle_max_deg if req.nozzle_max_deg is not None else float(np.rad2deg(project.max_deflection_rad))
        plots.set_data(self.limit_src["nozzle"], {"x": [lim]})
        plots.set_data(self.limit_src["gm"], {"x": [v for v in (req.gm_low_db, req.gm_high_db) if v is not None]})
        plots.set_data(self.limit_src["pm"], {"x": [req.pm_deg] if req.pm_deg is not None else []})

    def _run(self, event):
        self.state.run_montecarlo(runs=self.runs.value, seed=self.seed.value, chunk_size=self.chunk.value,
                                  scenario=self.scenario.value)
        self._requested = int(self.runs.value or 0)

    def _progress(self, *_):
        s = self.state
        self.progress.value = int(round(100 * s.mc_progress))
        self.progress.visible = bool(s.mc_running)
        n = getattr(self, "_requested", 0)
        self.progress_text.object = f"{int(round(s.mc_progress * n))} / {n} runs" if s.mc_running else ""
        self.run.disabled = bool(s.mc_running)
        self.cancel.disabled = not s.mc_running
        self.run.name = "Running…" if s.mc_running else "Run Monte Carlo"

    def _status(self, *_):
        s = self.state
        msgs = []
        run = s.mc_run
        if run is not None and run.result.cancelled:
            msgs.append(f"Cancelled: {run.result.n_done} of {run.request.runs} runs finished; they are shown below.")
        if s.mc_stale:
            msgs.append("These results were computed for an earlier design (Q, R, a gain edit or the database "
                        "changed since): press **Run Monte Carlo** to update them.")
        self.status.object = " ".join(msgs)
        self.status.visible = bool(msgs)

    # ------------------------------------------------------------------------ results
    def _update(self, *_):
        run = self.state.mc_run
        self.results.visible = run is not None
        if run is None:
            for src in self.hist_src.values():
                plots.set_data(src, {"left": [], "right": [], "count": []})
            plots.set_data(self.src_scatter, {"x": [], "y": [], "run": [], "color": [], "verdict": []})
            return
        res, summ = run.result, run.result.summary
        self.stats.value = mc_statistics_frame(run)
        self.probs.value = mc_probabilities_frame(run)
        self.worst.value = mc_worst_frame(run)
        hint = " Save the project first: it has unsaved changes." if self.state.modified else ""
        self.replay.object = (f"Replay a run from the command line (the saved project file, same design): "
                              f"{md_code(public_message(run.replay_command))}.{hint} Scenario: "
                              f"{md_text(summ['scenario'])}; seed {summ['seed']}; {res.n_done} of {run.request.runs} runs.")
        for f in self.hist_figs:
            name = f._gcs_hist
            cols = [c for n, _, _, series in HISTOGRAMS if n == name for c, _, _ in series]
            left_out = 0
            for c in cols:
                if c in res.columns:
                    h = res.histogram(c)
                    plots.set_data(self.hist_src[c], plots.histogram_columns(h.edges, h.counts))
                    left_out = max(left_out, h.n_nonfinite)
                else:
                    plots.set_data(self.hist_src[c], {"left": [], "right": [], "count": []})
            title = next(t for n, t, _, _ in HISTOGRAMS if n == name)
            f.title.text = title + (f" — {left_out} run(s) without a crossing left out" if left_out else "")
        inputs = list(summ["inputs"]) or ["run"]
        indexes = [c for c in res.columns if c not in NOT_INDEXES and not c.startswith("pass")
                   and c not in inputs and np.asarray(res.columns[c]).dtype.kind == "f"]
        self.sx.options = inputs
        self.sy.options = indexes
        if self.sx.value not in inputs:
            self.sx.value = inputs[0]
        if self.sy.value not in indexes and indexes:
            self.sy.value = "max_nozzle_deg" if "max_nozzle_deg" in indexes else indexes[0]
        self._scatter()

    def _scatter(self):
        run = self.state.mc_run
        if run is None or self.sx.value is None or self.sy.value is None:
            return
        sc = run.result.scatter(self.sx.value, self.sy.value)
        plots.set_data(self.src_scatter, {"x": sc.x, "y": sc.y, "run": sc.run,
                                          "color": [palette.SERIES[0] if p else palette.FAIL for p in sc.passed],
                                          "verdict": ["pass" if p else "fail" for p in sc.passed]})
        self.f_scatter.xaxis.axis_label = axis_label(self.sx.value)
        self.f_scatter.yaxis.axis_label = axis_label(self.sy.value)
