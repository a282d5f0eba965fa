"""The computations of a session, run in the server's worker pool (``app/executor.py``,
``docs/app.md``): opening a project or a database (file reads, CSV parsing, zip extraction and the
first design), the recompute chain (design, then the stability analysis), the stability analysis of
a pinned design, performance simulations, Monte Carlo runs, the report and the tuner.

Each job is a pure function of a frozen request (it never touches the session state) that returns a
frozen result.  :class:`Job` runs one kind of job for a session on its own
:class:`~app.throttle.LatestWins` scheduler: it sets the state's running flag, applies the result in
one ``param.update`` or reports the error, and leaves the flag telling whether a newer request waits.
Long jobs have check points (``check``, called between simulation segments and report stages) that
raise :class:`~app.executor.JobCancelled` once the session is closed.
"""

from __future__ import annotations

import logging
import shlex
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

from gcs_core.database import CoefficientTable
from gcs_core.design.gains import apply_gain_edits
from gcs_core.errors import InputError
from gcs_core.limits import check_simulation
from gcs_core.montecarlo import MonteCarloResult, run_montecarlo
from gcs_core.pipeline import DesignResult, design
from gcs_core.project import Project
from gcs_core.report.job import performance_request, report_files, report_on_cluster
from gcs_core.simulation import SimulationResult, performance, simulate_batch
from gcs_core.simulation.requests import performance_scenarios
from gcs_core.stability import StabilityResult, analyze
from gcs_core.transport import design_inputs

from .throttle import LatestWins

__all__ = ["Job", "LoadRequest", "Loaded", "run_load", "DesignRequest", "DesignComputed", "compute_design",
           "PinRequest", "PinComputed", "compute_pin", "PerfRequest", "PerfRun", "PerfRuns", "performance_specs",
           "check_performance", "run_performance", "ReportRequest", "ReportFiles", "build_report_files", "MCRequest",
           "MCRun", "run_montecarlo_request", "REPORT_FORMATS", "TuneRequest", "TuneDone", "run_tune"]

log = logging.getLogger(__name__)

#: The report files the Report tab builds.
REPORT_FORMATS = ("html", "pdf")


class Job:
    """One kind of job of a session, on its own latest-wins scheduler.

    ``submit(request)`` sets the state's boolean parameter ``flag`` and submits the request.  When
    the job returns, ``updates(result)`` gives the parameter updates (a dict, possibly empty: a
    result for a replaced project) and the state receives them together with ``flag`` = "a newer
    request waits", in one ``param.update``.  A failed job sets ``flag`` the same way and hands
    the exception to ``on_error`` (a notification: the session and its results stay).

    ``jobs`` (the session's :class:`~app.executor.SessionJobs`), ``what``, ``wait_for_slot`` and
    ``on_wait`` go to the scheduler: past the job limits a request is refused (``submit`` raises
    the limit's :class:`InputError` and nothing changes) or, with ``wait_for_slot``, waits in
    the scheduler's one pending slot until a slot frees.
    """

    def __init__(self, state, compute: Callable[[Any], Any], updates: Callable[[Any], dict], flag: str,
                 on_error: Callable[[BaseException], None], doc=None, *, jobs=None, what: str = "computation",
                 wait_for_slot: bool = False, on_wait: Callable[[BaseException], None] | None = None):
        self._state = state
        self._updates = updates
        self._on_error = on_error
        self.flag = flag
        self.scheduler = LatestWins(compute, self.finish, self._failed, doc=doc, jobs=jobs, what=what,
                                    wait_for_slot=wait_for_slot, on_wait=on_wait)

    @property
    def pending(self) -> bool:
        """A newer request waits."""
        return self.scheduler.has_pending

    def submit(self, request, prepare: Callable[[], None] | None = None) -> None:
        """Submit ``request``; ``prepare()`` runs once it is accepted (a slot is free), before it
        computes (e.g. resetting a progress bar)."""

        def accepted():
            setattr(self._state, self.flag, True)
            if prepare is not None:
                prepare()

        self.scheduler.submit(request, on_accept=accepted)

    def finish(self, result) -> None:
        """Apply ``result`` to the state (the scheduler calls it; so does a synchronous load)."""
        self._state.param.update(**self._updates(result), **{self.flag: self.pending})

    def _failed(self, exc: BaseException) -> None:
        setattr(self._state, self.flag, self.pending)
        self._on_error(exc)

    def close(self) -> None:
        """The session is gone: drop the pending request, apply nothing more."""
        self.scheduler.close()


# ------------------------------------------------------------------------------ opening
@dataclass(frozen=True)
class LoadRequest:
    """A project and its database to open.  ``candidates`` are functions returning
    ``(Project, CoefficientTable)`` (they read and parse files or uploaded bytes in the worker);
    the first whose project designs is opened.  With ``broken_installation`` (the default sample)
    a failure of every candidate is a ``RuntimeError`` saying so; otherwise the first candidate's
    error is raised.  ``saved``: the project is as on disk (not modified).  ``message``: the
    success notification once it is open.  ``uploaded``: the name under which the database was
    uploaded in this session (a later project upload may refer to it)."""

    candidates: tuple
    with_stability: bool
    saved: bool = True
    message: str | None = None
    uploaded: str | None = None
    broken_installation: str | None = None


@dataclass(frozen=True)
class Loaded:
    """An opened project: its database and its first design (``computed``, epoch 0: the state
    gives it the epoch of the install)."""

    request: LoadRequest
    project: Project
    table: CoefficientTable
    computed: "DesignComputed"


def run_load(req: LoadRequest) -> Loaded:
    """Parse, then design (the design's errors refuse the project: the state keeps the old one)."""
    errors = []
    for parse in req.candidates:
        try:
            project, table = parse()
            computed = compute_design(DesignRequest(0, project, table, (), req.with_stability, time.perf_counter()))
            return Loaded(req, project, table, computed)
        except InputError as exc:
            if req.broken_installation is None:
                raise
            log.warning("sample does not open: %s", exc)
            errors.append(str(exc))
    if req.broken_installation is None:
        raise InputError("nothing to open")
    raise RuntimeError(f"broken installation: no sample project could be opened from {req.broken_installation} "
                       + (f"({'; '.join(errors)})" if errors else "(none is installed)")
                       + "; reinstall GCS Studio (pip install .)")


# ------------------------------------------------------------------------------ recompute chain
@dataclass(frozen=True)
class DesignRequest:
    """Inputs of the recompute chain; ``t_submit`` is ``time.perf_counter()`` when the change arrived."""

    epoch: int
    project: Project
    database: CoefficientTable
    gain_edits: tuple
    with_stability: bool
    t_submit: float = 0.0
    #: add the worst case over ``analysis.mode_dispersions`` (about one analysis per box sample
    #: and mode: seconds on the samples, so off on the live path unless the user asks)
    with_mode_worst: bool = False


@dataclass(frozen=True)
class DesignComputed:
    """One result of the recompute chain and its compute times [ms]."""

    epoch: int
    design_result: DesignResult
    stability: StabilityResult | None
    stability_error: str | None
    design_ms: float
    stability_ms: float
    t_submit: float = 0.0
    gain_edits: tuple = ()  # the edits applied to design_result.gains


def compute_design(request: DesignRequest) -> DesignComputed:
    """The design with the gain edits, then (when asked) its stability analysis."""
    t0 = time.perf_counter()
    design_result = design(request.project, request.database)
    design_result = replace(design_result, gains=apply_gain_edits(design_result.gains, request.gain_edits))
    t1 = time.perf_counter()
    stability, error = None, None
    if request.with_stability:
        try:
            stability = analyze(design_result, mode_dispersions=request.with_mode_worst)
        except InputError as exc:
            error = str(exc)
        except Exception as exc:  # a bug in the analysis must not kill the design views
            log.exception("stability analysis failed")
            error = f"the stability analysis failed: {type(exc).__name__}: {exc}"
    t2 = time.perf_counter()
    return DesignComputed(request.epoch, design_result, stability, error, (t1 - t0) * 1e3, (t2 - t1) * 1e3,
                          request.t_submit, tuple(request.gain_edits))


# ------------------------------------------------------------------------------ pin (Compare)
@dataclass(frozen=True)
class PinRequest:
    """A design to pin, with its stability analysis when the chain computed it (else None)."""

    epoch: int
    label: str
    design_result: DesignResult
    stability: StabilityResult | None
    indexes: Any
    scenario_results: dict


@dataclass(frozen=True)
class PinComputed:
    request: PinRequest
    stability: StabilityResult


def compute_pin(req: PinRequest) -> PinComputed:
    """The stability analysis of the design to pin (the chain's when it has one)."""
    return PinComputed(req, req.stability if req.stability is not None else analyze(req.design_result))


# ------------------------------------------------------------------------------ performance
@dataclass(frozen=True)
class PerfRequest:
    """A performance run: frozen-instant responses and/or project scenarios."""

    design_result: DesignResult
    instants: tuple  # flight times [s] of the frozen-instant responses
    reference: str  # "step" or "ramp"
    amplitude_deg: float  # step amplitude [deg] or ramp rate [deg/s]
    duration_s: float
    scenarios: tuple  # names of project scenarios to run
    progress: Callable[[float], None] | None = None
    check: Callable[[], None] | None = None  # a check point: raises JobCancelled once the session is closed
    gain_edits: tuple = ()  # the gain-table edits of design_result (a report built on a cluster redoes them)

    def plain(self) -> dict:
        """The request as plain data (``gcs_core.report.job.performance_request``)."""
        return performance_request(self.instants, self.reference, self.amplitude_deg, self.duration_s, self.scenarios)


@dataclass(frozen=True)
class PerfRun:
    """One simulated run: ``kind`` "instant" or "flight", its simulation and its
    ``performance.json`` entry (``indexes``)."""

    name: str
    kind: str
    sim: SimulationResult
    indexes: dict
    request: "PerfRequest | None" = field(default=None, repr=False, compare=False)  # the run's request


@dataclass(frozen=True)
class PerfRuns:
    """The runs of a :class:`PerfRequest` (by name) and the design they were simulated with."""

    design_result: DesignResult
    runs: dict


def performance_specs(req: PerfRequest) -> list:
    """``(kind, scenario, key)`` of every run of ``req``: the frozen-instant responses, then the
    project scenarios by name (``gcs_core.simulation.requests.performance_scenarios``)."""
    return performance_scenarios(req.design_result.project, req.instants, req.reference, req.amplitude_deg,
                                 req.duration_s, req.scenarios)


def check_performance(req: PerfRequest) -> list:
    """:func:`performance_specs`, each run checked against the simulation limits
    (``max_sim_duration_s``, ``max_sim_steps``) before anything is allocated."""
    specs = performance_specs(req)
    for _, scenario, key in specs:
        check_simulation(scenario.duration, scenario.dt, source=None, key=key)
    return specs


def run_performance(req: PerfRequest) -> PerfRuns:
    """Simulate every requested run."""
    specs = check_performance(req)
    project = req.design_result.project
    runs = {}
    n = max(1, len(specs))
    for k, (kind, scenario, _) in enumerate(specs):
        if req.check is not None:
            req.check()
        def prog(f, k=k):  # once per simulated segment: the check point and the progress bar
            if req.check is not None:
                req.check()
            if req.progress is not None:
                req.progress((k + min(max(f, 0.0), 1.0)) / n)

        sim = simulate_batch(req.design_result, scenario,
                             progress=prog if req.progress is not None or req.check is not None else None)
        runs[scenario.name] = PerfRun(scenario.name, kind, sim, performance(sim, 0, project.requirements), req)
        if req.progress is not None:
            req.progress((k + 1) / n)
    return PerfRuns(req.design_result, runs)


# ------------------------------------------------------------------------------ report
@dataclass(frozen=True)
class ReportRequest:
    """The design to report (with its ``gain_edits``), its stability analysis (None: computed
    by the job) and the performance runs to include."""

    design_result: DesignResult
    stability: StabilityResult | None
    runs: tuple  # PerfRun
    check: Callable[[], None] | None = None  # a check point: raises JobCancelled once the session is closed
    gain_edits: tuple = ()
    progress: Callable[[float], None] | None = None


@dataclass(frozen=True)
class ReportFiles:
    """The built report: format → bytes, and the design it reports."""

    design_result: DesignResult
    files: dict


def build_report_files(req: ReportRequest) -> ReportFiles:
    """The HTML and PDF design report: in process, or as one task of the Dask cluster of
    ``app/cluster.py`` when one is named (the design's inputs, which analysis the session holds
    and the performance request travel as plain data; the worker recomputes them)."""
    from .cluster import dask_scheduler

    scheduler = dask_scheduler()
    if scheduler is None:
        sims = [r.sim for r in req.runs]
        files = report_files(req.design_result, req.stability, sims, check=req.check, progress=req.progress)
        return ReportFiles(req.design_result, files)
    requests = {id(r.request): r.request for r in req.runs}
    if len(requests) > 1 or None in requests.values():
        raise InputError("these performance runs come from several requests: run them again on the Performance tab "
                         "to include them in a report built on the cluster")
    performance = None
    if requests:
        perf = next(iter(requests.values()))
        same = perf.design_result is req.design_result
        performance = {"request": perf.plain(), "design": None if same else
                       design_inputs(perf.design_result.project, perf.design_result.database, perf.gain_edits)}
    inputs = design_inputs(req.design_result.project, req.design_result.database, req.gain_edits)
    files = report_on_cluster(scheduler, inputs, mode_worst=None if req.stability is None
                              else req.stability.mode_worst is not None, performance=performance,
                              progress=req.progress, check=req.check)
    return ReportFiles(req.design_result, files)


# ------------------------------------------------------------------------------ Monte Carlo
@dataclass(frozen=True)
class MCRequest:
    """A Monte Carlo run of ``design_result`` on ``project`` (the design's project with the
    session's ``montecarlo`` section); ``scenario`` None lets the package choose."""

    epoch: int
    design_result: DesignResult
    project: Project
    runs: int
    seed: int
    chunk_size: int
    scenario: str | None
    cancel: threading.Event
    progress: Callable[[int, int], None] | None = None
    gain_edits: tuple = ()  # the gain-table edits of design_result (a cluster's workers redo them)


@dataclass(frozen=True)
class MCRun:
    """A finished (or cancelled) Monte Carlo and how it was asked."""

    request: MCRequest
    result: MonteCarloResult

    @property
    def replay_command(self) -> str:
        """The CLI replay command (``RUN`` stands for the run number)."""
        cmd = self.result.summary["replay"].replace("--out DIR", "--out replay")
        if self.request.scenario is not None:
            cmd += f" --scenario {shlex.quote(self.request.scenario)}"
        return cmd


def run_montecarlo_request(req: MCRequest) -> MCRun:
    """The Monte Carlo of a request on the session's own design (sessions run at once: no design
    shared through the core's per-process cache): in process, or on the Dask cluster of
    ``app/cluster.py`` when one is named (the design's inputs travel as plain data, once; the
    workers rebuild and re-validate the design)."""
    from .cluster import dask_scheduler

    scheduler = dask_scheduler()
    inputs = None if scheduler is None else design_inputs(req.project, req.design_result.database, req.gain_edits)
    result = run_montecarlo(req.project, runs=req.runs, seed=req.seed, chunk_size=req.chunk_size,
                            scenario=req.scenario, progress=req.progress, cancel=req.cancel,
                            design_result=req.design_result, scheduler=scheduler, design_inputs=inputs)
    return MCRun(req, result)


# ------------------------------------------------------------------------------ tuner
@dataclass(frozen=True)
class TuneRequest:
    """A tuner run on ``project`` (Q, R, the design instant and its tunable filter parameters),
    at most ``max_evals`` designs; ``cancel`` set stops it between designs."""

    epoch: int
    project: Project
    database: CoefficientTable
    max_evals: int
    cancel: threading.Event
    progress: Callable[[Any], None] | None = None  # TuneProgress after each design
    check: Callable[[], None] | None = None  # raises JobCancelled once the session is closed


@dataclass(frozen=True)
class TuneDone:
    """A finished (or cancelled) tuner run: the core's ``TuneResult`` and its best design,
    designed and analysed on the session's database (``None`` when no design was evaluated),
    ready to pin and compare."""

    request: TuneRequest
    result: Any  # gcs_core.tuning.TuneResult
    design_result: DesignResult | None
    stability: StabilityResult | None


def run_tune(req: TuneRequest) -> TuneDone:
    """``gcs_core.tuning.job.tune_job`` with the request's progress and cancel (the search, then
    the best design's design and stability analysis for the Compare tab): in process, or as one
    task of the Dask cluster of ``app/cluster.py`` when one is named (the project and its
    database travel as plain data; Cancel reaches the task within its poll interval)."""
    from gcs_core.tuning.job import tune_job, tune_on_cluster

    from .cluster import dask_scheduler

    scheduler = dask_scheduler()
    if scheduler is not None:
        done = tune_on_cluster(scheduler, req.project, req.database, req.max_evals, progress=req.progress,
                               cancel=req.cancel, check=req.check)
        return TuneDone(req, done.result, done.design_result, done.stability)

    def cancelled() -> bool:
        if req.check is not None:
            req.check()  # a closed session: JobCancelled ends the job
        return req.cancel.is_set()

    done = tune_job(req.project, req.database, req.max_evals, progress=req.progress, cancel=cancelled)
    return TuneDone(req, done.result, done.design_result, done.stability)
