"""The one session state of the app: a :class:`ProjectState` per browser session.

It owns the core objects (project, database, design result, stability result, performance and
Monte Carlo results, the pinned design of the Compare tab) and starts the jobs of ``app/jobs.py``.
Views only read its parameters and call its methods; no module-level mutable state exists, so two
sessions never share a design.  The sample projects' files are read once per process and shared
read-only (``_shared_sample``): a new session only copies the project's JSON dict.

Recompute chain (``docs/app.md``): a change of Q, R, the design instant or a gain edit
creates a new immutable :class:`~gcs_core.project.Project` at once (so the widgets and the
"modified" flag follow immediately) and submits a request to a :class:`~app.throttle.LatestWins`
scheduler; the design (and the stability analysis, when wanted) is computed in a worker
thread and applied in one ``param.update`` that every view watches.  Each update records its
server time in ``timing`` (design, stability and views [ms]).

With a Bokeh document nothing heavy runs on the event loop: opening a project or a database
(file reads, CSV parsing, zip extraction, the first design), the chain, pinning, performance
runs, Monte Carlo and the report are jobs in the server's bounded pool (``app/executor.py``)
under the session's quota; the methods check their inputs and the limits first and raise
``InputError`` at once, and a job's own error becomes a notification.  :meth:`close` (the
session was destroyed) cancels them.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import functools
import json
import logging
import threading
import time
from dataclasses import dataclass, replace
from pathlib import PurePosixPath

import numpy as np
import pandas as pd
import param

from gcs_core.database import CoefficientTable, load_coefficient_table, load_physical_database
from gcs_core.design.gains import gain_edit
from gcs_core.design.weights import parse_q
from gcs_core.design.weights import MAX_QALPHA, check_lq_weights
from gcs_core.errors import InputError
from gcs_core.io_utils import loads_json_strict
from gcs_core.limits import check_montecarlo_runs
from gcs_core.model.filters import with_parameters
from gcs_core.montecarlo import SUGGESTED_DISPERSIONS, montecarlo_settings, parse_spec, select_scenario
from gcs_core.pipeline import DesignResult, load_database, schedule_window
from gcs_core.project import Project
from gcs_core.project.model import loads_project, load_project, parse_project, validate_project_data
from gcs_core.samples import list_samples, sample_path, samples_dir
from gcs_core.stability import StabilityResult

from .executor import JobCancelled, SessionJobs
from .filters import check_chain, default_section, set_tune_range
from .frames import indexes_frame
from .history import Design, DesignHistory
from .jobs import (DesignComputed, DesignRequest, Job, Loaded, LoadRequest, MCRequest, MCRun, PerfRequest, PerfRuns,
                   PinComputed, PinRequest, ReportFiles, ReportRequest, TuneDone, TuneRequest, build_report_files,
                   check_performance, compute_design, compute_pin, run_load, run_montecarlo_request, run_performance,
                   run_tune)
from .throttle import LatestWins
from .uploads import check_upload, decode_text, extract_physical_zip
from .usertext import public_message

__all__ = ["ProjectState", "Pinned", "DEFAULT_SAMPLE"]

log = logging.getLogger(__name__)

#: The sample project the app opens with.
DEFAULT_SAMPLE = "vls_pitch"
#: How many update timings the state keeps.
TIMING_HISTORY = 200
#: The most designs one Tune run of the app may evaluate.
MAX_TUNE_EVALS = 2000


@dataclass(frozen=True)
class Pinned:
    """A design pinned on the Compare tab."""

    label: str
    design_result: DesignResult
    stability: StabilityResult | None
    indexes: pd.DataFrame | None  # performance indexes at pin time
    scenario_results: dict | None = None  # the performance runs at pin time (PerfRun by name)


class ProjectState(param.Parameterized):
    """Everything one browser session works on.  See the module docstring."""

    project = param.ClassSelector(class_=Project, default=None, allow_None=True, doc="the current project")
    database = param.ClassSelector(class_=CoefficientTable, default=None, allow_None=True,
                                   doc="the full-resolution coefficient table of the project")
    design_result = param.ClassSelector(class_=DesignResult, default=None, allow_None=True,
                                        doc="the last computed design (steps 1–2)")
    stability = param.ClassSelector(class_=StabilityResult, default=None, allow_None=True,
                                    doc="the stability analysis of the design, or None (not wanted or failed)")
    stability_error = param.String(default="", doc="why the stability analysis failed, if it did")
    selected_time = param.Number(default=None, allow_None=True, doc="the instant the Stability views show [s]")
    scenario_results = param.Dict(default={}, doc="performance results (PerfRun) by run name")
    perf_design_result = param.ClassSelector(class_=DesignResult, default=None, allow_None=True,
                                             doc="the design the performance results were computed for")
    perf_progress = param.Number(default=0.0, bounds=(0, 1), doc="progress of the running simulation")
    perf_running = param.Boolean(default=False)
    mc_run = param.ClassSelector(class_=MCRun, default=None, allow_None=True,
                                 doc="the last Monte Carlo (MCRun; a cancelled one holds the finished runs)")
    mc_progress = param.Number(default=0.0, bounds=(0, 1), doc="progress of the running Monte Carlo")
    mc_running = param.Boolean(default=False)
    report_files = param.Dict(default={}, doc="the last built report: format → bytes")
    report_design_result = param.ClassSelector(class_=DesignResult, default=None, allow_None=True,
                                               doc="the design the report files were built for")
    report_running = param.Boolean(default=False)
    report_progress = param.Number(default=0.0, bounds=(0, 1), doc="progress of the report being built")
    pinned = param.ClassSelector(class_=Pinned, default=None, allow_None=True, doc="the pinned design (Compare)")
    gain_edits = param.Parameter(default=(), doc="user edits of the gain table: ((column, t_s, value), …)")
    saved_text = param.String(default="", doc="the project JSON as last saved or loaded")
    modified = param.Boolean(default=False, doc="unsaved changes")
    want_stability = param.Boolean(default=True, doc="compute the stability analysis in the chain")
    want_mode_worst = param.Boolean(default=False, doc=(
        "add the worst case over analysis.mode_dispersions to the chain's analysis (about one analysis "
        "per box sample and mode; reports always include it)"))
    timing = param.Dict(default={}, doc="server time of the last update [ms]")
    version = param.Integer(default=0, doc="incremented by every applied update")
    pending = param.Boolean(default=False, doc="a newer Q/R request waits or computes")
    loaded_version = param.Integer(default=0, doc="incremented when a project or database is loaded")
    loading = param.Boolean(default=False, doc="a project or database is being opened")
    pin_running = param.Boolean(default=False, doc="the design to pin is being analysed")
    can_undo = param.Boolean(default=False, doc="a design change can be undone")
    can_redo = param.Boolean(default=False, doc="an undone design change can be redone")
    design_restored = param.Integer(default=0, doc=(
        "incremented when undo, redo or an adopted tuned design replaces the design (the widgets show it)"))
    tune_running = param.Boolean(default=False, doc="the tuner runs")
    tune_progress = param.Parameter(default=None, doc="the tuner's last TuneProgress (evaluations, best violation)")
    tune_done = param.ClassSelector(class_=TuneDone, default=None, allow_None=True,
                                    doc="the last tuner run: its result and the analysed best design")

    def __init__(self, doc=None, strict_paths: bool = True, notifier=None, jobs: SessionJobs | None = None,
                 **params):
        super().__init__(**params)
        self.strict_paths = strict_paths
        self.messages: list[tuple[str, str]] = []
        self.timings: list[dict] = []
        self._notifier = notifier
        self._epoch = 0
        #: whether the last request submitted to the recompute chain computes the stability analysis
        self._stability_requested = False
        #: the gain edits applied to ``design_result`` (a job sent to a cluster redoes them)
        self._design_edits: tuple = ()
        self._uploaded: dict[str, CoefficientTable] = {}
        self._doc = doc
        #: The session's jobs on the server pool (its quota; cancelled by ``close``).
        self.jobs = jobs if jobs is not None else SessionJobs()
        kw = dict(doc=doc, jobs=self.jobs)
        self._load_job = Job(self, run_load, self._install, "loading", self._on_error, what="opening", **kw)
        self._design_job = Job(self, _compute_design_shared, self._design_updates, "pending", self._on_error,
                               what="LQ design", wait_for_slot=True, on_wait=self._on_design_wait, **kw)
        self._pin_job = Job(self, compute_pin, self._pin_updates, "pin_running", self._on_error, what="pin", **kw)
        self._perf_job = Job(self, run_performance, self._perf_updates, "perf_running", self._on_error,
                             what="performance run", **kw)
        self._report_job = Job(self, build_report_files, self._report_updates, "report_running", self._on_error,
                               what="report", **kw)
        self._mc_job = Job(self, run_montecarlo_request, self._mc_updates, "mc_running", self._on_error,
                           what="Monte Carlo", **kw)
        self._tune_job = Job(self, run_tune, self._tune_updates, "tune_running", self._on_error, what="tuner", **kw)
        self._mc_cancels: list[threading.Event] = []
        self._tune_cancels: list[threading.Event] = []
        self.jobs.on_close(self.cancel_montecarlo)
        self.jobs.on_close(self.cancel_tune)
        #: Undo and redo of the design changes (``app/history.py``).
        self.history = DesignHistory()

    def close(self) -> None:
        """The session was destroyed (``pn.state.on_session_destroyed``): pending requests are
        dropped, the Monte Carlo in flight is cancelled (its event is set), performance runs and the
        report stop at their next check point, the tuner at its next design, and no result is applied
        any more."""
        self.jobs.close()
        for job in self._jobs:
            job.close()

    @property
    def _jobs(self) -> tuple:
        return (self._load_job, self._design_job, self._pin_job, self._perf_job, self._report_job, self._mc_job,
                self._tune_job)

    @property
    def closed(self) -> bool:
        return self.jobs.closed

    @property
    def working(self) -> bool:
        """A job of the session is in flight or waits (opening, design, pin, performance, Monte
        Carlo, report or tuner)."""
        return any(job.scheduler.busy for job in self._jobs)

    # ---------------------------------------------------------------------------- messages
    def notify(self, level: str, message: str) -> None:
        """Report to the user (a notification in the app; kept in ``messages`` for tests).  The one
        place every message passes: it is folded onto one line and the server's absolute paths
        are replaced by file names (``usertext.public_message``); the notifier escapes it as HTML."""
        message = public_message(message)
        self.messages.append((level, message))
        del self.messages[:-50]
        if self._notifier is not None:
            try:
                self._notifier(level, message)
            except Exception:  # never let a notification kill the session
                log.exception("notification failed")

    @staticmethod
    def describe_error(exc: BaseException) -> str:
        """One line for a bad input: the ``InputError`` text, or for a file-system error the file's
        name and what happened (``data: Is a directory``)."""
        if isinstance(exc, OSError) and not isinstance(exc, InputError) and exc.strerror:
            name = PurePosixPath(str(exc.filename)).name if exc.filename else ""
            return f"{name}: {exc.strerror}" if name else exc.strerror
        return str(exc)

    def _on_error(self, exc: BaseException) -> None:
        if isinstance(exc, JobCancelled) or self.closed:
            return
        if isinstance(exc, (InputError, ValueError, OSError)):
            self.notify("error", self.describe_error(exc))
        else:
            log.exception("recompute failed", exc_info=exc)
            self.notify("error", f"internal error: {type(exc).__name__}: {exc}")

    # ---------------------------------------------------------------------------- identity
    @property
    def title(self) -> str:
        name = self.project.name if self.project is not None else "no project"
        return f"GCS Studio — {name}" + (" • modified" if self.modified else "")

    @property
    def busy(self) -> bool:
        return self._design_job.scheduler.busy

    @property
    def scheduler(self) -> LatestWins:
        """The scheduler of the recompute chain."""
        return self._design_job.scheduler

    # ---------------------------------------------------------------------------- loading
    @staticmethod
    def samples() -> list[str]:
        return list_samples()

    def load_default(self, now: bool = False) -> None:
        """Open the sample VLS project, else the first sample that loads.  The samples are package
        data (``gcs_core.samples``): without one the installation is broken, and this says so
        (``RuntimeError``).  ``now``: synchronously even with a document (the session start, in a
        worker thread before any view exists)."""
        names = list_samples()
        order = [n for n in dict.fromkeys([DEFAULT_SAMPLE] + names) if n in names]
        self._load(LoadRequest(tuple(functools.partial(_open_sample, n) for n in order), self.want_stability,
                               broken_installation=str(samples_dir())), now=now)

    def load_sample(self, name: str) -> None:
        self._load(LoadRequest((functools.partial(_open_sample, name),), self.want_stability,
                               message=f"sample project '{name}' opened"))

    def load_project_file(self, path) -> None:
        """Open a project file of the server (its own folder is the root of its paths)."""
        self._load(LoadRequest((functools.partial(_open_project_file, path, self.strict_paths),),
                               self.want_stability))

    def load_project_text(self, text, filename: str = "project.json") -> None:
        """Open an uploaded project (text or UTF-8 bytes).  The JSON is read strictly
        (``loads_json_strict``: no NaN or Infinity, bounded depth and size).  Its paths resolve
        against the sample projects folder (strict: no ``..``, no absolute path), or name a
        database uploaded in this session."""
        self._load(LoadRequest((functools.partial(_open_project_text, text, filename, self.strict_paths,
                                                  dict(self._uploaded)),), self.want_stability,
                               message=f"project {filename} opened"))

    def load_project_bytes(self, data: bytes, filename: str) -> None:
        """Open an uploaded project file: refused before parsing past ``max_upload_bytes``."""
        check_upload(data, filename)
        self.load_project_text(data, filename)

    def new_project(self) -> None:
        """A new project on the current database, with default weights (unsaved)."""
        if self.project is None or self.database is None:
            raise InputError("no project is open: open a sample or a project file first")
        db = self.database
        data = copy.deepcopy(self.project.data)
        t0, t1 = float(db.t_s[0]), float(db.t_s[-1])
        data.update(name="untitled", description="New project")
        data["lq"] = {"Q": [1.0, 1.0, 1.0], "R": 1.0, "design_time": "max_qalpha"}
        data["schedule"] = {"step_s": float(self.project.data["schedule"]["step_s"]), "t_start_s": t0,
                            "t_end_s": t1, "integrator_off": []}
        data.pop("scenarios", None)
        project = parse_project(data, base_dir=self.project.base_dir, strict_paths=self.strict_paths)
        self._load(LoadRequest(((lambda: (project, db)),), self.want_stability, saved=False))

    def _load(self, request: LoadRequest, now: bool = False) -> None:
        """Open a project: in the worker pool with a document (errors become notifications), else
        (or ``now``) at once (errors raise).  Either way a failure keeps the previous project."""
        if self._doc is None or now:
            self._install(run_load(request))
        else:
            self._load_job.submit(request)

    def _install(self, loaded: Loaded) -> dict:
        """Install an opened project and its database with their first design (on the event loop,
        or synchronously); returns no further updates for the load job."""
        self._epoch += 1
        self.cancel_montecarlo()  # a run for the previous project is dropped when it ends
        self.cancel_tune()
        self.history.clear()
        req = loaded.request
        computed = replace(loaded.computed, epoch=self._epoch)
        project, table = loaded.project, loaded.table
        with param.parameterized.batch_call_watchers(self):
            self.gain_edits = ()
            self.scenario_results = {}
            self.mc_run = None
            self.tune_done = None
            self.tune_progress = None
            self.can_undo = self.can_redo = False
            self.saved_text = project.to_json() if req.saved else ""
            self.selected_time = float(computed.design_result.lq.t_design_s)
            self.project = project
            self.database = table
            self.loaded_version += 1
        self._design_job.finish(computed)
        if req.uploaded is not None:
            self._uploaded[req.uploaded] = table
            self._update_modified()
        if req.message is not None:
            extra = f": {table.n_instants} instants" if req.uploaded is not None else ""
            self.notify("success", req.message + extra)
        for warning in table.warnings:
            self.notify("warning", warning)
        return {}

    # ---------------------------------------------------------------------------- saving
    def project_json(self) -> str:
        """The project file text (the download); marks the project saved."""
        text = self.project.to_json()
        validate_project_data(self.project.data, source=self.project.source)
        self.saved_text = text
        self._update_modified()
        return text

    def database_csv(self) -> str:
        """The current database as a coefficient CSV (for a project whose database was uploaded)."""
        return self.database.to_pandas().to_csv(index=False, float_format="%.10g")

    def gain_table_csv(self) -> str:
        return self.design_result.gain_table_frame().to_csv(index=False, float_format="%.10g")

    def _update_modified(self) -> None:
        self.modified = bool(self.project is not None and
                             (self.project.to_json() != self.saved_text or bool(self.gain_edits)))

    # ---------------------------------------------------------------------------- database
    def upload_database(self, data: bytes, filename: str) -> None:
        """Replace the database by an uploaded coefficient CSV or zip of physical files.

        Refused at once past ``max_upload_bytes`` (before parsing) or with another extension.  The
        new table is parsed, validated and designed (in the worker pool) before it is installed:
        on any error the previous database stays and the error (naming file, row and column) is
        raised, or notified.
        """
        check_upload(data, filename)
        stem = PurePosixPath(str(filename).replace("\\", "/")).name or "upload"
        lower = stem.lower()
        if lower.endswith(".zip"):
            key = {"physical": stem[:-4] or "physical"}
        elif lower.endswith(".csv"):
            key = {"coefficients": stem}
        else:
            raise InputError("upload a coefficient CSV (.csv) or a zip of physical files (.zip)", source=stem)
        previous = self.database.events if self.database is not None else ()
        self._load(LoadRequest((functools.partial(_open_database_upload, self.project, key, data, stem, previous),),
                               self.want_stability, saved=False, message=f"database {stem} loaded",
                               uploaded=next(iter(key.values()))))

    # ---------------------------------------------------------------------------- design
    def _lq(self) -> dict:
        return copy.deepcopy(self.project.data["lq"])

    def set_lq(self, **changes) -> None:
        """Change ``Q``, ``R`` and/or ``design_time`` (validated at once; design recomputed)."""
        lq = self._lq()
        for k, v in changes.items():
            if k not in ("Q", "R", "design_time"):
                raise KeyError(k)
            if k == "Q":
                v = np.asarray(v, dtype=float).tolist()
            elif k == "R":
                v = float(v)
            elif v != MAX_QALPHA:
                v = float(v)
            lq[k] = v
        if lq == self.project.data["lq"]:
            return
        project = self._with_lq(lq)
        self._record("lq." + ",".join(sorted(changes)))
        self.project = project
        self._update_modified()
        self.request_update()

    def _with_lq(self, lq: dict) -> Project:
        """The project with a new ``lq`` block, checked with the core's rules for Q, R and the
        design time (``check_lq_weights``; the rest of the document is unchanged and was
        validated on load; the whole document is validated again on save).  A slider sends tens
        of values a second: this skips the full JSON-Schema pass (≈ 4 ms)."""
        check_lq_weights(lq, source=self.project.source)
        return replace(self.project, data={**self.project.data, "lq": lq})

    def set_Q(self, Q) -> None:
        self.set_lq(Q=Q)

    def set_R(self, R: float) -> None:
        self.set_lq(R=R)

    def set_design_time(self, value) -> None:
        """``"max_qalpha"`` or a time [s] inside the database."""
        self.set_lq(design_time=value)

    @property
    def Q_matrix(self) -> np.ndarray:
        return parse_q(self.project.data["lq"]["Q"])

    def set_gain_edit(self, column: str, t_s: float, value: float) -> None:
        """Overwrite one gain of the table (``column`` KP, KI or KD at the schedule instant ``t_s``)."""
        edit = gain_edit(column, t_s, value)
        edits = [e for e in self.gain_edits if not (e[0] == column and abs(e[1] - t_s) < 1e-9)]
        edits.append(edit)
        self._record(f"gain_edit.{column}.{t_s:.9g}")
        self.gain_edits = tuple(edits)
        self._update_modified()
        self.request_update()

    def clear_gain_edits(self) -> None:
        if self.gain_edits:
            self._record("gain_edits.clear")
            self.gain_edits = ()
            self._update_modified()
            self.request_update()

    # ---------------------------------------------------------------------------- filters
    @property
    def filters_data(self) -> list:
        """A copy of the project's ``filters`` list (JSON dicts; empty without filters)."""
        return copy.deepcopy(self.project.data.get("filters") or [])

    def set_filters(self, filters: list, kind: str = "filters") -> None:
        """Replace the filter chain (a list of section dicts, ``docs/project-format.md``).

        The new project is validated at once, the whole document by the core's loader rules
        (types, ζ > 0, ratio > 0, tune ranges, names) and the chain against the database and the
        controller (tracked modes, the Nyquist rule of a sampled controller): on an error it
        raises the core's one-line ``InputError`` and the design stays as it was."""
        if list(filters) == (self.project.data.get("filters") or []) and "filters" in self.project.data:
            return
        project = self.project.updated("filters", copy.deepcopy(list(filters)))
        check_chain(project, self.design_result.coefficients)
        self._record(kind)
        self.project = project
        self._update_modified()
        self.request_update()

    def set_filter_parameter(self, key: str, value: float) -> None:
        """Set one scalar filter parameter by its dotted key (``filters[0].zeta_pole``,
        ``filters[0].omega_rad_s.ratio``), keeping its ``tune`` range (``with_parameters``)."""
        data = with_parameters(self.project.data, {key: float(value)})
        self.set_filters(data.get("filters") or [], kind=key)

    def set_filter_tune(self, key: str, bounds: tuple[float, float] | None) -> None:
        """Mark the parameter ``key`` tunable in ``bounds`` = (min, max), or constant (None)."""
        self.set_filters(set_tune_range(self.filters_data, key, bounds), kind=f"{key}.tune")

    def add_filter(self, section_type: str) -> None:
        """Append a section of ``section_type`` with default parameters (a notch on the first
        bending mode's mean frequency when the database has one)."""
        filters = self.filters_data
        filters.append(default_section(section_type, filters, self.design_result.coefficients))
        self.set_filters(filters, kind="filters.add")

    def remove_filter(self, index: int) -> None:
        filters = self.filters_data
        if not 0 <= index < len(filters):
            raise InputError(f"no section {index + 1} (the chain has {len(filters)})", key="filters")
        del filters[index]
        self.set_filters(filters, kind="filters.remove")

    def move_filter(self, index: int, delta: int) -> None:
        """Move section ``index`` by ``delta`` places in the chain (the order sections run in)."""
        filters = self.filters_data
        j = index + delta
        if not (0 <= index < len(filters) and 0 <= j < len(filters)):
            return
        filters.insert(j, filters.pop(index))
        self.set_filters(filters, kind="filters.move")

    # ---------------------------------------------------------------------------- undo / redo
    def _design(self) -> Design:
        return Design.of(self.project.data, self.gain_edits)

    def _record(self, kind: str) -> None:
        """Before a design change of ``kind``: the current design becomes an undo step."""
        self.history.record(self._design(), kind)
        self._sync_history()

    def _sync_history(self) -> None:
        self.param.update(can_undo=self.history.can_undo, can_redo=self.history.can_redo)

    def undo(self) -> None:
        """Return to the design before the last design change (Q, R, design instant, filters,
        gain edits, an adopted tuned design)."""
        self._restore(self.history.undo(self._design()))

    def redo(self) -> None:
        self._restore(self.history.redo(self._design()))

    def _restore(self, d: Design | None) -> None:
        self._sync_history()
        if d is None:
            return
        with param.parameterized.batch_call_watchers(self):
            self.project = replace(self.project, data=d.data_with(self.project.data))
            self.gain_edits = d.gain_edits
            self.design_restored += 1
        self._update_modified()
        self.request_update()

    # ---------------------------------------------------------------------------- tuner
    def tune(self, max_evals: int = 200) -> None:
        """Run the tuner (``gcs_core.tuning.tune``: Q, R, the design instant and the tunable filter
        parameters) on the current project in a worker; ``tune_progress`` follows each design,
        ``tune_done`` receives the result, analysed.  :meth:`cancel_tune` stops it between
        designs (the best so far is kept)."""
        if self.design_result is None:
            raise InputError("no design to tune")
        try:
            n = int(max_evals)
        except (TypeError, ValueError):
            raise InputError(f"'{max_evals}' is not a whole number", key="max evaluations") from None
        if not 1 <= n <= MAX_TUNE_EVALS or n != max_evals:
            raise InputError(f"must be a whole number in [1, {MAX_TUNE_EVALS}]", key="max evaluations")
        event = threading.Event()
        progress = self._tune_progress_callback()

        def prepare():
            for old in self._tune_cancels:  # latest wins: a new run replaces the one in flight
                old.set()
            self._tune_cancels = [event]
            self.tune_progress = None

        self._tune_job.submit(TuneRequest(self._epoch, self.project, self.database, n, event, progress,
                                          self.jobs.check), prepare=prepare)

    def _tune_progress_callback(self):
        """progress(TuneProgress) for the worker: sets ``tune_progress`` (on the event loop)."""
        doc = self._doc
        if doc is None:
            return lambda p: setattr(self, "tune_progress", p)

        def progress(p):
            try:
                doc.add_next_tick_callback(lambda: setattr(self, "tune_progress", p))
            except Exception:
                pass

        return progress

    def cancel_tune(self) -> None:
        """Stop the tuner between two designs; its best design so far is the result."""
        for ev in self._tune_cancels:
            ev.set()

    def _tune_updates(self, done: TuneDone) -> dict:
        if done.request.epoch != self._epoch:
            return {}
        res = done.result
        if res.project is None:
            self.notify("warning", "the tuner evaluated no design" + (" (cancelled)" if res.cancelled else ""))
        else:
            line = res.summary().splitlines()[0]
            self.notify("success" if res.met else "warning",
                        line + (" (cancelled)" if res.cancelled and "cancelled" not in line else ""))
        return {"tune_done": done}

    def _tuned(self) -> TuneDone:
        done = self.tune_done
        if done is None or done.design_result is None:
            raise InputError("no tuned design yet: press Tune first")
        return done

    def pin_tuned(self) -> None:
        """Pin the tuned design on the Compare tab (current = the session's design)."""
        done = self._tuned()
        verdict = "meets every requirement" if done.result.met else f"violation {done.result.violation:.3g}"
        self.pinned = Pinned(f"tuned ({verdict})", done.design_result, done.stability, None, None)

    def adopt_tuned(self) -> None:
        """Make the tuned design (its ``lq`` and ``filters``) the session's design; undoable.  The
        gain-table edits are dropped: the tuner designed without them."""
        done = self._tuned()
        d = Design.of(done.result.project.data, ())
        if d == self._design():
            return
        self._record("tune.adopt")
        self._restore(d)

    def _on_design_wait(self, exc: BaseException) -> None:
        self.notify("warning", f"the LQ design waits for a free job slot ({exc})")

    def request_update(self) -> None:
        """Submit the current inputs to the recompute chain (latest wins)."""
        self._design_job.submit(DesignRequest(self._epoch, self.project, self.database, self.gain_edits,
                                              self.want_stability, time.perf_counter(),
                                              with_mode_worst=self.want_mode_worst))
        self._stability_requested = self.want_stability

    def _design_updates(self, computed: DesignComputed) -> dict:
        """Apply a result of the chain (the design views update here); the timing comes back as
        the last update."""
        if computed.epoch != self._epoch:  # computed for a project that was replaced meanwhile
            return {}
        t0 = time.perf_counter()
        design_result = computed.design_result
        self._design_edits = computed.gain_edits
        sel = self.selected_time
        t = design_result.t_s
        if sel is None or not (t[0] - 1e-9 <= sel <= t[-1] + 1e-9):
            sel = float(design_result.lq.t_design_s)
        self.param.update(design_result=design_result, stability=computed.stability,
                          stability_error=computed.stability_error or "", selected_time=sel)
        self._update_modified()
        t_end = time.perf_counter()
        views_ms = (t_end - t0) * 1e3
        timing = {"design_ms": computed.design_ms, "stability_ms": computed.stability_ms, "views_ms": views_ms,
                  "total_ms": computed.design_ms + computed.stability_ms + views_ms,
                  "latency_ms": (t_end - computed.t_submit) * 1e3 if computed.t_submit else float("nan"),
                  "R": float(design_result.lq.R), "KP_design": float(design_result.lq.KP),
                  "version": self.version + 1}
        self.timings.append(timing)
        del self.timings[:-TIMING_HISTORY]
        return {"timing": timing, "version": self.version + 1}

    @property
    def max_qalpha_time(self) -> float | None:
        """The max-|Qα| instant [s] of the database inside the schedule window (the design instant
        of ``design_time: "max_qalpha"``), or None without Qα."""
        if self.database is None or self.project is None:
            return None
        return self.database.max_qalpha_time(window=schedule_window(self.project))

    def set_mode_worst(self, on: bool) -> None:
        """Add (or drop) the worst case over the project's ``analysis.mode_dispersions`` in the
        chain's analysis, and recompute."""
        if bool(on) != self.want_mode_worst:
            self.want_mode_worst = bool(on)
            if self.want_stability and self.design_result is not None:
                self.request_update()

    def ensure_stability(self) -> None:
        """Turn the stability analysis on in the chain and compute it now if the current design has
        none and the request in flight does not compute it (the app turns it off while no visible
        tab needs it, see ``docs/app.md``)."""
        self.want_stability = True
        if self.stability is None and self.design_result is not None and not (
                self.pending and self._stability_requested):  # the request in flight computes it
            self.request_update()

    # ---------------------------------------------------------------------------- performance
    def run_performance(self, instants=(), reference: str = "step", amplitude_deg: float = 1.0,
                        duration_s: float = 5.0, scenarios=()) -> None:
        """Simulate responses at frozen ``instants`` [s] and the project ``scenarios`` (by name),
        in a worker thread; ``perf_progress`` follows, ``scenario_results`` receives the runs."""
        if reference not in ("step", "ramp"):
            raise InputError("the reference is 'step' or 'ramp'", key="reference")
        if not instants and not scenarios:
            raise InputError("choose at least one instant or scenario to simulate")
        if not duration_s > 0:
            raise InputError("must be > 0", key="duration [s]")
        t = self.design_result.t_s
        for x in instants:
            if not (t[0] - 1e-9 <= x <= t[-1] + 1e-9):
                raise InputError(f"instant {x:g} s is outside the schedule [{t[0]:g}, {t[-1]:g}] s")
        request = PerfRequest(self.design_result, tuple(float(x) for x in instants), reference, float(amplitude_deg),
                              float(duration_s), tuple(scenarios), self._progress_callback(), self.jobs.check,
                              self._design_edits)
        check_performance(request)  # the scenarios and the simulation limits, before any work
        self._perf_job.submit(request, prepare=lambda: setattr(self, "perf_progress", 0.0))

    def _progress_callback(self, name: str = "perf_progress"):
        """A progress(fraction) callable for a worker thread that sets the parameter ``name``."""
        doc = self._doc
        if doc is None:
            return lambda f: setattr(self, name, float(min(max(f, 0.0), 1.0)))
        last = [0.0]

        def progress(f):  # from the worker thread: hand the value to the event loop
            f = float(min(max(f, 0.0), 1.0))
            if f - last[0] < 0.02 and f < 1.0:
                return
            last[0] = f
            try:
                doc.add_next_tick_callback(lambda: setattr(self, name, f))
            except Exception:
                pass

        return progress

    def _perf_updates(self, done: PerfRuns) -> dict:
        return {"scenario_results": done.runs, "perf_design_result": done.design_result, "perf_progress": 1.0}

    @property
    def perf_stale(self) -> bool:
        return bool(self.scenario_results) and self.perf_design_result is not self.design_result

    # ---------------------------------------------------------------------------- Monte Carlo
    def mc_settings(self) -> dict:
        """The project's ``montecarlo`` settings with the package defaults filled in
        (``gcs_core.montecarlo.montecarlo_settings``, the rule of ``gcs montecarlo``):
        ``dispersions`` is ``{}`` when the project has none (every run the nominal plant)."""
        return montecarlo_settings(self.project)

    def add_suggested_dispersions(self) -> None:
        """Put ``SUGGESTED_DISPERSIONS`` (Mα, Mβ) into the project's ``montecarlo.dispersions``
        (the project is then modified: the saved file, hence ``gcs montecarlo`` and the replay
        command, draw the same inputs as the app)."""
        if (self.project.data.get("montecarlo") or {}).get("dispersions"):
            raise InputError("the project has dispersions already", key="key 'montecarlo.dispersions'")
        section = copy.deepcopy(self.project.data.get("montecarlo") or {})
        section["dispersions"] = copy.deepcopy(SUGGESTED_DISPERSIONS)
        self.project = self.project.updated("montecarlo", section)
        self._update_modified()

    def _mc_project(self) -> Project:
        """The design's project with the session's ``montecarlo`` section (a change of that section
        does not redesign)."""
        project = self.design_result.project
        section = self.project.data.get("montecarlo")
        if section is None or section == project.data.get("montecarlo"):
            return project
        return project.updated("montecarlo", copy.deepcopy(section))

    def run_montecarlo(self, runs=None, seed=None, chunk_size=None, scenario=None) -> None:
        """Run the Monte Carlo of the current design in a worker thread (``None`` = the project's
        value, else the package default; ``scenario`` None lets the package choose).
        ``mc_progress`` follows, ``mc_run`` receives the result; ``cancel_montecarlo`` stops
        after the chunk in flight and keeps the finished runs."""
        design_result = self.design_result
        project = self._mc_project()
        spec = parse_spec(project, runs=runs, seed=seed, chunk_size=chunk_size, scenario=scenario)  # names the key
        check_montecarlo_runs(spec.runs, source=None, key="runs")
        select_scenario(project, spec.scenario)
        event = threading.Event()
        prog = self._progress_callback("mc_progress")

        def prepare():
            for old in self._mc_cancels:  # latest wins: a new run replaces the one in flight
                old.set()
            self._mc_cancels = [event]
            self.mc_progress = 0.0

        self._mc_job.submit(MCRequest(self._epoch, design_result, project, spec.runs, spec.seed, spec.chunk_size,
                                      scenario, event, lambda done, total: prog(done / total if total else 1.0),
                                      self._design_edits),
                            prepare=prepare)

    def cancel_montecarlo(self) -> None:
        """Stop the running Monte Carlo after its chunk in flight (the finished runs are kept)."""
        for ev in self._mc_cancels:
            ev.set()

    def _mc_updates(self, run: MCRun) -> dict:
        if run.request.epoch != self._epoch:  # for a project that was replaced meanwhile
            return {}
        if run.result.cancelled and not self._mc_job.pending:
            self.notify("warning", f"Monte Carlo cancelled: {run.result.n_done} of {run.request.runs} runs "
                                   "finished (shown)")
        return {"mc_run": run, "mc_progress": run.result.n_done / max(1, run.request.runs)}

    @property
    def mc_stale(self) -> bool:
        return self.mc_run is not None and self.mc_run.request.design_result is not self.design_result

    # ---------------------------------------------------------------------------- report
    def build_report(self) -> None:
        """Build the HTML and PDF report of the current design in a worker thread (the stability
        analysis, when the chain skipped it, is computed there)."""
        if self.design_result is None:
            raise InputError("no design to report")
        runs = tuple(self.scenario_results.values())
        self._report_job.submit(ReportRequest(self.design_result, self.stability, runs, self.jobs.check,
                                              self._design_edits, self._progress_callback("report_progress")),
                                prepare=lambda: setattr(self, "report_progress", 0.0))

    def _report_updates(self, built: ReportFiles) -> dict:
        return {"report_files": built.files, "report_design_result": built.design_result}

    # ---------------------------------------------------------------------------- compare
    def pin(self, label: str | None = None) -> None:
        """Pin the current design (its stability analysis is computed in the worker pool when the
        chain skipped it)."""
        if self.design_result is None:
            raise InputError("nothing to pin: no design yet")
        lq = self.design_result.lq
        label = label or f"pinned: R = {lq.R:.3g}, Q = {np.round(np.diag(lq.Q), 4).tolist()}"
        self._pin_job.submit(PinRequest(self._epoch, label, self.design_result, self.stability, self.indexes_frame(),
                                        dict(self.scenario_results)))

    def _pin_updates(self, done: PinComputed) -> dict:
        req = done.request
        if req.epoch != self._epoch:  # for a project that was replaced meanwhile
            return {}
        return {"pinned": Pinned(req.label, req.design_result, done.stability, req.indexes, req.scenario_results)}

    def unpin(self) -> None:
        self.pinned = None

    def indexes_frame(self) -> pd.DataFrame | None:
        """Performance indexes of the current results as one DataFrame (or None)."""
        return indexes_frame(self.scenario_results) if self.scenario_results else None


# ------------------------------------------------------------------------------ openers (worker threads)
def _open_sample(name: str):
    """A sample project and its database.  Both are read once per server process and shared by
    every session (:func:`_shared_sample`); each session gets its own copy of the project's small
    JSON dict, so nothing a session does can reach another."""
    project, table = _shared_sample(name)
    return replace(project, data=copy.deepcopy(project.data)), table


_samples_lock = threading.Lock()
_samples: dict = {}


def _shared_sample(name: str):
    """The parsed sample ``name`` and its coefficient table, loaded on the first call and kept for
    the life of the process (re-read when a file of the sample changes).  The table's arrays are
    made read-only: sessions share it, and a write to it would be a bug that reaches them all.
    With the analysed designs of these tables (:func:`_compute_design_shared`), the only
    module-level state of the app, and it is read-only."""
    path = sample_path(name)
    folder = path.parent
    stamp = tuple(sorted((f.name, f.stat().st_mtime_ns, f.stat().st_size) for f in folder.rglob("*") if f.is_file()))
    with _samples_lock:
        hit = _samples.get(name)
        if hit is not None and hit[0] == stamp:
            return hit[1], hit[2]
        project = load_project(path, strict_paths=True)
        table = _read_only(load_database(project))
        _samples[name] = (stamp, project, table)
        return project, table


#: How many analysed designs of the shared samples the process keeps (least recently used out;
#: about 10 MB each on vls_pitch).
SHARED_DESIGNS = 4
_designs_lock = threading.Lock()
_designs: dict = {}


def _compute_design_shared(request: DesignRequest) -> DesignComputed:
    """``compute_design(request)``, shared between sessions for a design of a shared sample
    table without gain edits: the design and its stability analysis depend on the project's
    document and that table only, so a session that shows the sample's design someone already
    analysed (every visitor's first Stability tab) gets that result, read-only, instead of ≈ 0.2 s
    of analysis.  The compute times of a shared result are those of its first computation; its
    ``design_ms`` and ``stability_ms`` are 0 (nothing was computed)."""
    table = request.database
    with _samples_lock:
        shared = any(sample[2] is table for sample in _samples.values())
    if request.gain_edits or not shared:
        return compute_design(request)
    key = (json.dumps(request.project.data, sort_keys=True, default=repr), request.project.source, id(table),
           request.with_stability, request.with_mode_worst)
    with _designs_lock:
        hit = _designs.pop(key, None)
        if hit is not None:
            _designs[key] = hit  # most recently used last
    if hit is None or hit[0] is not table:
        computed = compute_design(request)
        if computed.stability_error:
            return computed
        hit = (table, _frozen(computed.design_result), _frozen(computed.stability))
        with _designs_lock:
            _designs[key] = hit
            while len(_designs) > SHARED_DESIGNS:
                del _designs[next(iter(_designs))]
        return replace(computed, design_result=hit[1], stability=hit[2])
    return DesignComputed(request.epoch, hit[1], hit[2], None, 0.0, 0.0, request.t_submit)


def _frozen(obj, _seen=None):
    """``obj`` with every numpy array reachable through its dataclass fields, tuples, lists and
    dicts made read-only (a shared result: a write to it would reach every session)."""
    _seen = set() if _seen is None else _seen
    if obj is None or id(obj) in _seen:
        return obj
    _seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        obj.setflags(write=False)
    elif dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            _frozen(getattr(obj, f.name), _seen)
    elif isinstance(obj, (tuple, list)):
        for v in obj:
            _frozen(v, _seen)
    elif isinstance(obj, dict):
        for v in obj.values():
            _frozen(v, _seen)
    return obj


def _read_only(table: CoefficientTable) -> CoefficientTable:
    for a in (table.t_s, *table.columns.values()):
        if isinstance(a, np.ndarray):
            a.setflags(write=False)
    return table


def _open_project_file(path, strict_paths: bool):
    project = load_project(path, strict_paths=strict_paths)
    return project, load_database(project)


def _open_project_text(text, filename: str, strict_paths: bool, uploaded: dict):
    """An uploaded project; its database is a file under the samples folder or a database uploaded
    in the session (``uploaded``: name → table)."""
    loads_json_strict(text, filename)  # NaN, Infinity, duplicate keys, depth and size: one clear line
    if isinstance(text, (bytes, bytearray)):
        text = decode_text(bytes(text), filename)
    project = loads_project(text, base_dir=samples_dir(), strict_paths=strict_paths, source=filename)
    project = replace(project, path=None)
    db_key = project.data["database"]
    name = db_key.get("coefficients") or db_key.get("physical")
    try:
        table = load_database(project)
    except InputError:
        if name in uploaded and not (PurePosixPath(name).is_absolute() or ".." in PurePosixPath(name).parts):
            table = uploaded[name]
        else:
            raise
    return project, table


def _open_database_upload(project: Project, key: dict, data: bytes, stem: str, previous_events=()):
    """The project with an uploaded database (``key``: its ``database`` entry).

    A table without flight events (a coefficient CSV usually has none) keeps the events of the
    database it replaces, ``previous_events``, so that event-relative integrator windows still
    resolve; the table then carries a warning that says so, shown to the user."""
    try:
        if "physical" in key:
            table = load_physical_database(files=extract_physical_zip(data, stem), source=stem)
        else:
            table = load_coefficient_table((decode_text(data, stem), stem))
    except csv.Error as exc:  # the csv module's own refusals (e.g. a field past its size limit)
        raise InputError(f"not a readable CSV file: {exc}", source=stem) from None
    if not table.events and previous_events:
        kept = ", ".join(f"{e.name} {e.t_s:g} s" for e in previous_events)
        table = replace(table, events=tuple(previous_events),
                        warnings=table.warnings + (f"{stem} has no flight events: the events of the previous "
                                                   f"database are kept ({kept})",))
    return project.updated("database", key), table
