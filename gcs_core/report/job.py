"""The report as one job (the app's Report tab, ``docs/app.md``): a design's HTML and PDF files as
bytes, in the calling process (:func:`report_files`) or as one task of a Dask cluster
(:func:`report_on_cluster`).

A report is built from the design, its stability analysis and the performance runs; on a
cluster, none of these objects travels: the task receives the design's inputs in their plain
form (``gcs_core.transport``), which analysis the session holds (with or without the
mode-dispersion worst case) and the performance request (instants, reference, scenario names),
and recomputes them on the worker exactly as the server did, so the report is the server's,
timestamps apart.  The worker renders into memory and sends the bytes back: no path of the
worker is named by the request, and nothing is written there.
"""

from __future__ import annotations

from typing import Callable

__all__ = ["report_files", "report_on_cluster", "report_task", "performance_request"]


def report_files(design_result, stability=None, simulations=None, *, formats=None,
                 check: Callable[[], None] | None = None, progress: Callable[[float], None] | None = None,
                 date: str | None = None) -> dict:
    """Format → bytes of the report of ``design_result``.  ``stability`` None is computed
    (:func:`~gcs_core.stability.analyze`); an analysis without the mode-dispersion worst case
    (the app's live one) gets it added, as every report has it.  ``simulations``: the
    ``SimulationResult`` list of the performance section (None: not computed).  ``check()`` is
    called between the stages (it raises to stop), ``progress(fraction)`` after each."""
    from ..stability import analyze
    from ..stability.analysis import with_mode_worst_case
    from . import REPORT_FORMATS, render
    from .build import ResultBundle, build_report

    formats = tuple(REPORT_FORMATS if formats is None else formats)
    check = check or (lambda: None)
    progress = progress or (lambda f: None)
    stages = 2 + len(formats)
    if stability is None:
        stability = analyze(design_result)
    elif stability.mode_worst is None:
        stability = with_mode_worst_case(stability, design_result.project,
                                         frequency_range=design_result.project.analysis.frequency_range)
    progress(1 / stages)
    check()
    report = build_report(ResultBundle(design_result, stability, list(simulations) if simulations else None),
                          compute=False, date=date)
    progress(2 / stages)
    files = {}
    for k, fmt in enumerate(formats):
        check()
        files[fmt] = render(report, fmt)
        progress((3 + k) / stages)
    return files


def performance_request(instants=(), reference: str = "step", amplitude_deg: float = 1.0, duration_s: float = 5.0,
                        scenarios=()) -> dict:
    """The plain form of a performance request (``gcs_core.simulation.requests``)."""
    return {"instants": [float(t) for t in instants], "reference": str(reference),
            "amplitude_deg": float(amplitude_deg), "duration_s": float(duration_s),
            "scenarios": [str(s) for s in scenarios]}


def _simulations(design_result, request: dict) -> list:
    """The performance runs of ``request`` on ``design_result``, one per run name (a later run of
    the same name replaces an earlier one, as the app keeps them)."""
    from ..simulation import simulate_batch
    from ..simulation.requests import performance_scenarios

    runs = {}
    for _, scenario, _ in performance_scenarios(design_result.project, request.get("instants", ()),
                                                request.get("reference", "step"),
                                                request.get("amplitude_deg", 1.0), request.get("duration_s", 5.0),
                                                request.get("scenarios", ())):
        runs[scenario.name] = scenario
    return [simulate_batch(design_result, sc) for sc in runs.values()]


class _Stopped(Exception):
    """The caller of a report task stopped it (its session closed)."""


def report_task(job: dict, channel) -> dict:
    """The worker's side of :func:`report_on_cluster`: rebuild and validate the inputs, design,
    analyse, simulate, then :func:`report_files` into memory; reports progress to ``channel``."""
    from ..stability import analyze
    from ..transport import design_from_inputs

    def check():
        if channel.cancelled():
            raise _Stopped()

    design_result = design_from_inputs(job["design"])[2]
    mode_worst = job.get("mode_worst")
    stability = None if mode_worst is None else analyze(design_result, mode_dispersions=bool(mode_worst))
    check()
    sims = None
    perf = job.get("performance")
    if perf is not None:
        perf_design = design_result if perf.get("design") is None else design_from_inputs(perf["design"])[2]
        sims = _simulations(perf_design, perf["request"])
    return report_files(design_result, stability, sims, check=check,
                        progress=lambda f: channel.report({"fraction": float(f)}))


def report_on_cluster(scheduler, design_inputs: dict, *, mode_worst: bool | None, performance: dict | None = None,
                      progress: Callable[[float], None] | None = None, check: Callable[[], None] | None = None) -> dict:
    """:func:`report_files` as one task of the Dask cluster ``scheduler``.

    ``design_inputs``: ``gcs_core.transport.design_inputs`` of the design to report;
    ``mode_worst``: None when the caller holds no stability analysis of it (the worker computes
    the full one), else whether the caller's analysis has the mode-dispersion worst case (the
    worker repeats that analysis); ``performance``: None, or ``{"request":
    performance_request(...), "design": None (the same design) or the design_inputs of the
    design the runs were simulated with}``.  ``progress(fraction)`` in the calling thread;
    ``check()`` raising abandons the task."""
    from ..cluster import run_task

    job = {"design": design_inputs, "mode_worst": None if mode_worst is None else bool(mode_worst),
           "performance": performance}
    relay = None if progress is None else (lambda message: progress(float(message["fraction"])))
    return run_task(scheduler, report_task, job, what="report", progress=relay, check=check)
