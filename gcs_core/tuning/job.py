"""The tuner as one job (the app's Tune button, ``docs/app.md``): :func:`~.search.tune`, then the
best design designed and analysed on the same database, ready to pin and compare.

:func:`tune_job` runs it in the calling process; :func:`tune_on_cluster` runs the same function
as one task of a Dask cluster (:func:`gcs_core.cluster.run_task`).  The whole search is the task,
not its single designs: the Nelder–Mead steps are sequential (each point depends on the last
ones), the search keeps state between designs (the cache of evaluated points, the instants the
fast evaluations check), and one task sends the project and its database once instead of once
per design; so the results are those of :func:`tune_job` in the server, design for design.
Progress (one :class:`~.search.TuneProgress` per design) streams back as plain dicts, and Cancel
stops the search at its next design with the best design so far returned.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from .search import TuneProgress, TuneResult, tune

__all__ = ["TunedDesign", "tune_job", "tune_on_cluster", "tune_task"]


@dataclass(frozen=True)
class TunedDesign:
    """The tuner's ``result`` and its best design (``design_result``, designed on the session's
    database) with its full stability analysis (``stability``); both None when no design was
    evaluated."""

    result: TuneResult
    design_result: object
    stability: object


def tune_job(project, database, max_evals: int, *, progress=None, cancel=None) -> TunedDesign:
    """:func:`~.search.tune` with ``progress(TuneProgress)`` and ``cancel() -> bool``, then the
    best project's design and :func:`~gcs_core.stability.analyze` (the Compare tab's figures)."""
    from ..pipeline import design
    from ..stability import analyze

    res = tune(project, max_evals=max_evals, progress=progress, cancel=cancel, database=database)
    if res.project is None:
        return TunedDesign(res, None, None)
    design_result = design(res.project, database)
    return TunedDesign(res, design_result, analyze(design_result))


def tune_task(inputs: dict, max_evals: int, channel) -> TunedDesign:
    """The worker's side of :func:`tune_on_cluster`: the project and its database rebuilt and
    validated from their plain form (``gcs_core.transport``), then :func:`tune_job`, reporting to
    ``channel`` (a :class:`gcs_core.cluster.TaskChannel`)."""
    from ..errors import InputError
    from ..transport import project_from_inputs, table_from_inputs

    if isinstance(max_evals, bool) or not isinstance(max_evals, int):
        raise InputError("must be a whole number", key="max_evals")
    return tune_job(project_from_inputs(inputs), table_from_inputs(inputs), max_evals,
                    progress=lambda p: channel.report(asdict(p)), cancel=channel.cancelled)


def tune_on_cluster(scheduler, project, database, max_evals: int, *, progress=None, cancel=None,
                    check=None) -> TunedDesign:
    """:func:`tune_job` as one task of the Dask cluster ``scheduler`` (an address or a
    ``Client``); ``progress`` receives :class:`~.search.TuneProgress` in the calling thread,
    ``cancel`` (an Event or a callable) stops the search at its next design, ``check()`` raising
    abandons it (a closed session)."""
    from ..cluster import run_task
    from ..transport import design_inputs

    relay = None if progress is None else (lambda message: progress(TuneProgress(**message)))
    return run_task(scheduler, tune_task, design_inputs(project, database), int(max_evals), what="tuner",
                    progress=relay, cancel=cancel, check=check)
