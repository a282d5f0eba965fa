"""Project tab: new / open (sample or upload) / save (download), with a confirm step before
discarding unsaved changes.  The project's name, description and paths are user text: they are
escaped into the Markdown (``app.usertext.md_text``)."""

from __future__ import annotations

import io
import json

import panel as pn

from gcs_core.design.gains import format_integrator_off
from gcs_core.digital.spec import describe_controller

from ..usertext import download_name, md_text
from .base import TabView, guarded, json_pane, markdown


class ProjectView(TabView):
    def __init__(self, **params):
        super().__init__(**params)
        s = self.state
        g = lambda what: guarded(s, what)  # noqa: E731
        self.sample = pn.widgets.Select(name="Sample projects", options=s.samples(), width=220,
                                        value=s.project.name if s.project.name in s.samples() else None)
        self.open_sample = pn.widgets.Button(name="Open sample", button_type="primary", width=120,
                                             margin=(23, 5, 5, 5))
        self.open_sample.on_click(g("open")(lambda e: self._confirm(f"open the sample '{self.sample.value}'",
                                                                   lambda: self._load_sample(self.sample.value))))
        self.new = pn.widgets.Button(name="New project", width=120, margin=(23, 5, 5, 5))
        self.new.on_click(g("new")(lambda e: self._confirm("start a new project", s.new_project)))
        self.upload = pn.widgets.FileInput(accept=".json", css_classes=["gcs-project-upload"], margin=(23, 5, 5, 5))
        self.upload.param.watch(g("project upload")(self._uploaded), "value")
        self.save = pn.widgets.FileDownload(callback=g("save")(self._save), filename="project.json",
                                            label="Save project (download JSON)", button_type="success",
                                            width=240, css_classes=["gcs-project-save"], margin=(23, 5, 5, 5))
        self.save_db = pn.widgets.FileDownload(callback=g("save")(lambda: io.StringIO(s.database_csv())),
                                               filename="coefficients.csv", label="Download database (CSV)",
                                               width=220, margin=(23, 5, 5, 5))
        self.confirm_text = markdown("", margin=(5, 10))
        self.confirm_yes = pn.widgets.Button(name="Discard changes", button_type="danger", width=140)
        self.confirm_no = pn.widgets.Button(name="Cancel", width=100)
        self.confirm_yes.on_click(g("open")(self._confirmed))
        self.confirm_no.on_click(lambda e: self._cancel())
        self.confirm_box = pn.Row(self.confirm_text, self.confirm_yes, self.confirm_no, visible=False,
                                  css_classes=["gcs-confirm"],
                                  styles={"background": "#fff4e5", "border": "1px solid #f0b45a",
                                          "border-radius": "4px"})
        self._pending = None
        self.summary = markdown("", sizing_mode="stretch_width")
        self.json = json_pane({}, depth=2, theme="light", sizing_mode="stretch_width", height=420)
        self.watch(self._update, ["project", "modified", "loaded_version"])
        self._update()
        self._layout = pn.Column(
            pn.Row(self.sample, self.open_sample, self.new, sizing_mode="stretch_width"),
            pn.Row(pn.Column(markdown("**Open a project file** (JSON upload)", margin=(0, 5)), self.upload,
                             margin=0), self.save, self.save_db, sizing_mode="stretch_width"),
            self.confirm_box,
            pn.Row(pn.Column(self.summary, width=420), self.json, sizing_mode="stretch_width"),
            sizing_mode="stretch_width",
        )

    # -- confirm before discarding ---------------------------------------------------------
    def _confirm(self, what: str, action):
        if not self.state.modified:
            action()
            return
        self._pending = action
        self.confirm_text.object = f"**Unsaved changes.** Discard them and {md_text(what)}?"
        self.confirm_box.visible = True

    def _confirmed(self, event):
        action, self._pending = self._pending, None
        self.confirm_box.visible = False
        if action is not None:
            action()

    def _cancel(self):
        self._pending = None
        self.confirm_box.visible = False

    # -- actions ------------------------------------------------------------------------------
    def _load_sample(self, name):
        if not name:
            raise ValueError("choose a sample project first")
        self.state.load_sample(name)

    def _uploaded(self, event):
        data, name = self.upload.value, self.upload.filename or "project.json"
        if not data:
            return

        self._confirm(f"open {name}", lambda: self.state.load_project_bytes(data, name))

    def _save(self):
        text = self.state.project_json()
        self.save.filename = download_name(self.state.project.name, ".json")
        return io.StringIO(text)

    def _update(self, *_):
        p = self.state.project
        if p is None:
            return
        d = p.data
        db = d["database"]
        sch = d["schedule"]
        lq = d["lq"]
        self.summary.object = (
            f"**{md_text(p.name)}**" + (" • modified" if self.state.modified else " (saved)") + "\n\n"
            + (f"{md_text(d['description'], multiline=True)}\n\n" if d.get("description") else "")
            + f"| | |\n|---|---|\n| plane | {md_text(d['plane'])} |\n"
            f"| database | {', '.join(f'{md_text(k)}: {md_text(v)}' for k, v in db.items())} |\n"
            f"| schedule | {sch['t_start_s']:g} … {sch['t_end_s']:g} s, step {sch['step_s']:g} s |\n"
            f"| integrator off | {md_text(format_integrator_off(sch.get('integrator_off', [])))} |\n"
            f"| Q | {md_text(json.dumps(lq['Q']))} |\n| R | {lq['R']:.4g} |\n"
            f"| design time | {md_text(lq.get('design_time', 'max_qalpha'))} |\n"
            f"| controller | {md_text(describe_controller(p.digital_controller))} |\n"
            f"| scenarios | {len(d.get('scenarios', []))} |\n"
        )
        self.json.object = d
        self.save.filename = download_name(p.name, ".json")
