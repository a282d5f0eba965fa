"""Database tab: upload a coefficient CSV or a zip of physical files; plots against flight time."""

from __future__ import annotations

import numpy as np
import panel as pn

from .. import palette
from .. import plots
from gcs_core.limits import current_limits

from ..usertext import md_text, public_message
from .base import TabView, bokeh, guarded, markdown


class DatabaseView(TabView):
    def __init__(self, **params):
        super().__init__(**params)
        s = self.state
        self.upload = pn.widgets.FileInput(accept=".csv,.zip",
                                           css_classes=["gcs-db-upload"], margin=(5, 5))
        self.upload.param.watch(guarded(s, "database upload")(self._upload), "value")
        self.info = markdown("", name="db-info", sizing_mode="stretch_width", margin=(0, 5))
        self.src = plots.source("db_coefficients", t=[], M_alpha=[], M_beta=[], q_dyn=[], q_alpha=[], U=[])
        self.src_bend = plots.source("db_bending", t=[])
        self.src_events = plots.source("db_events", x=[], name=[], kind=[], label=[])
        self.src_qa = plots.source("db_max_qalpha", x=[], name=[])
        shared = None
        figs = []

        def fig(title, ylabel):
            nonlocal shared
            f = plots.time_figure(title, ylabel, x_range=shared, height=215)
            shared = shared or f.x_range
            figs.append(f)
            return f

        f1 = fig("Mα and Mβ", "[1/s²]")
        plots.line(f1, self.src, "t", "M_alpha", "M_alpha", "Mα")
        plots.line(f1, self.src, "t", "M_beta", "M_beta", "Mβ")
        f2 = fig("Dynamic pressure q", "q [kPa]")
        plots.line(f2, self.src, "t", "q_dyn", "q_dyn", "q")
        f3 = fig("Aerodynamic load Qα = q·α", "Qα [kPa·rad]")
        plots.line(f3, self.src, "t", "q_alpha", "q_alpha", "Qα")
        f4 = fig("Velocity U", "U [m/s]")
        plots.line(f4, self.src, "t", "U", "U", "U")
        self.f_bend = fig("Bending-mode frequencies", "frequency [Hz]")
        for f in figs:
            plots.add_events(f, self.src_events, self.src_qa, labels=f is f1)
        for f in figs[:4]:
            plots.finish_legend(f, "top_right")
        self._bend_renderers = []
        self.figs = figs
        self.watch(self._update, ["database", "loaded_version"])
        self._update()
        self._layout = pn.Column(
            pn.Row(markdown(f"**Upload a database**: a coefficient CSV, or a zip of physical files "
                                    f"(vehicle.json, aerodynamics.csv, trajectory.csv, mass.csv, propulsion.csv, "
                                    f"structure.csv, events.csv); at most "
                                    f"{current_limits().max_upload_bytes / 2**20:.3g} MiB.",
                                    sizing_mode="stretch_width"), self.upload, sizing_mode="stretch_width"),
            self.info,
            pn.GridBox(*[bokeh(f) for f in figs], ncols=2, sizing_mode="stretch_width"),
            sizing_mode="stretch_width",
        )

    def _upload(self, event):
        if not self.upload.value:
            return
        self.state.upload_database(self.upload.value, self.upload.filename or "upload.csv")

    def _update(self, *_):
        db = self.state.database
        if db is None:
            return
        qa = db.q_alpha
        nan = np.full(db.t_s.shape, np.nan)
        plots.set_data(self.src, {
            "t": db.t_s, "M_alpha": db["M_alpha"], "M_beta": db["M_beta"],
            "q_dyn": db.get("q_dyn") / 1e3 if "q_dyn" in db else nan,
            "q_alpha": qa / 1e3 if qa is not None else nan,
            "U": db.get("U") if "U" in db else nan,
        })
        design_result = self.state.design_result
        plots.set_data(self.src_events, plots.events_data(db.events + tuple(
            e for e in (design_result.events if design_result else ()) if e not in db.events)))
        tq = self.state.max_qalpha_time
        plots.set_data(self.src_qa, {"x": [tq] if tq is not None else [],
                                     "name": [f"max Qα {tq:.4g} s"] if tq is not None else []})
        data = {"t": db.t_s}
        for i in range(1, db.n_bending + 1):
            data[f"f{i}"] = db.bending(i)["omega"] / (2 * np.pi)
        # add renderers for modes not drawn yet (a new database may have more modes)
        for i in range(len(self._bend_renderers) + 1, db.n_bending + 1):
            plots.set_data(self.src_bend, {**{k: [] for k in data}, "t": []})
            self._bend_renderers.append(plots.line(self.f_bend, self.src_bend, "t", f"f{i}", f"bend{i}",
                                                   f"mode {i}", color=palette.bend_color(i)))
            plots.finish_legend(self.f_bend, "top_left")
        for i in range(db.n_bending + 1, len(self._bend_renderers) + 1):
            data[f"f{i}"] = np.full(db.t_s.shape, np.nan)
        plots.set_data(self.src_bend, data)
        warn = "".join(f"\n- ⚠ {md_text(public_message(w))}" for w in db.warnings)
        self.info.object = (f"**{md_text(public_message(db.source))}**: {db.n_instants} instants, t = {db.t_s[0]:g} … {db.t_s[-1]:g} s, "
                            f"{db.n_bending} bending mode(s), {len(db.events)} event(s)"
                            + (f"; max Qα inside the schedule at t = {tq:.4g} s" if tq is not None else "") + warn)
