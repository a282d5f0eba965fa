"""Running the chunks: in-process, over local processes, or on a Dask distributed cluster; writing
each chunk as it finishes; cancelling; resuming; the summary.

Output folder layout (``out``)::

    montecarlo.csv            every finished run (appended + fsync'd per chunk, sorted at the end)
    montecarlo_summary.json   statistics, probabilities with their intervals, worst cases, and the
                              fingerprint, row count and SHA-256 of the montecarlo.csv it summarises
    chunks/manifest.json      fingerprint: the project's canonical JSON, the montecarlo settings,
                              the SHA-256 of every input file (database, gain table), the version
    chunks/chunk_000123.csv   one file per finished chunk, written atomically (what --resume reads)

A run first removes the previous summary (and Monte Carlo report), so an interrupted run never
leaves an old summary beside new rows; the report's loader checks the pair
(:func:`gcs_core.report.statistical.montecarlo_from_folder`).  Tasks are made one chunk at a
time as workers free up, so the memory does not grow with the number of runs beyond the result
columns.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from itertools import islice
from pathlib import Path

import numpy as np

from ..cluster import ENV_SCHEDULER, dask_client, result_of
from ..cluster import is_cancelled as _is_cancelled
from ..errors import InputError
from ..io_utils import atomic_write_chunks, atomic_write_text, dump_json, loads_json_strict, write_error
from ..limits import check_montecarlo_runs
from .runs import ChunkTask, data_inputs, run_chunk, select_scenario, simulate_runs
from .spec import MonteCarloSpec, parse_spec
from .stats import column_statistics, histogram_data, scatter_data, wilson_interval

__all__ = ["MonteCarloResult", "ReplayResult", "run_montecarlo", "replay", "summarize", "load_results",
           "ENV_SCHEDULER", "WORST_DIRECTION", "SUMMARY_FILE", "RESULTS_FILE", "REPORT_FILE", "MANIFEST_FILE",
           "read_fingerprint"]

#: File names of a ``gcs montecarlo --out`` folder.
RESULTS_FILE = "montecarlo.csv"
SUMMARY_FILE = "montecarlo_summary.json"
REPORT_FILE = "montecarlo_report.html"
MANIFEST_FILE = "chunks/manifest.json"

#: Index → "max" (larger is worse) or "min" (smaller is worse), for the worst cases.
WORST_DIRECTION = {"max_nozzle_deg": "max", "time_saturated_s": "max", "max_attitude_error_deg": "max",
                   "max_q_alpha": "max", "overshoot_pct": "max", "settling_time_s": "max",
                   "min_gm_low_db": "min", "min_gm_high_db": "min", "min_pm_deg": "min",
                   "min_delay_margin_s": "min"}


@dataclass(frozen=True)
class MonteCarloResult:
    """``columns`` (name → (n_done,) array, sorted by run), ``summary`` (the
    ``montecarlo_summary.json`` dict), ``cancelled``, ``chunks_done`` (sorted), ``out`` folder
    (None when nothing was written), the simulation ``warnings`` and the ``design_result`` the
    runs disperse."""

    spec: MonteCarloSpec
    columns: dict
    summary: dict
    cancelled: bool
    chunks_done: tuple
    out: Path | None = None
    warnings: tuple = field(default=())
    design_result: object = None

    @property
    def n_done(self) -> int:
        return int(len(self.columns.get("run", ())))

    @property
    def complete(self) -> bool:
        return self.n_done == self.spec.runs

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame(self.columns)

    def histogram(self, column: str, bins: int | None = None):
        """HistogramData of ``column`` (default bins: ``histogram_bins`` of its finite count)."""
        return histogram_data(self.columns, column, bins)

    def scatter(self, x: str, y: str):
        return scatter_data(self.columns, x, y)


@dataclass(frozen=True)
class ReplayResult:
    """One run replayed: ``run``, ``run_seed``, ``row`` (its CSV values) and ``sim`` (the
    :class:`~gcs_core.simulation.SimulationResult` with its time histories)."""

    run: int
    run_seed: int
    row: dict
    sim: object

    def to_pandas(self):
        return self.sim.to_pandas(0)


# ------------------------------------------------------------------------------------------
def _fingerprint(project_text: str, spec: MonteCarloSpec, inputs) -> str:
    """SHA-256 of what the runs depend on: the project's canonical JSON, the montecarlo settings,
    the (role, name, SHA-256) of every data file read (database, gain table) and the version."""
    from .. import __version__

    blob = json.dumps({"project": project_text, "settings": spec.to_dict(), "inputs": [list(r) for r in inputs],
                       "gcs_version": __version__}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def read_fingerprint(out) -> str | None:
    """The fingerprint in ``out/chunks/manifest.json`` (``None`` when there is none)."""
    man = Path(out) / MANIFEST_FILE
    if not man.is_file():
        return None
    data = loads_json_strict(man.read_bytes(), str(man))
    return data.get("fingerprint") if isinstance(data, dict) else None


def _frame_text(cols: dict) -> str:
    import pandas as pd

    df = pd.DataFrame({k: (v.astype(int) if np.asarray(v).dtype == bool else v) for k, v in cols.items()})
    return df.to_csv(index=False)  # shortest repr: floats read back exactly


def _read_chunk(path) -> dict:
    import pandas as pd

    df = pd.read_csv(path)
    out = {}
    for c in df.columns:
        v = df[c].to_numpy()
        out[c] = v.astype(bool) if (c.startswith("pass") or c in ("diverged", "stable_all")) else v
    return out


def _concat(chunks: dict) -> dict:
    if not chunks:
        return {}
    parts = [chunks[k] for k in sorted(chunks)]
    cols = {c: np.concatenate([p[c] for p in parts]) for c in parts[0]}
    order = np.argsort(cols["run"], kind="stable")
    return {c: v[order] for c, v in cols.items()}


class _Writer:
    """Chunk files (atomic) + montecarlo.csv appended with fsync per chunk."""

    def __init__(self, out: Path, fingerprint: str, resume: bool):
        self.out = Path(out)
        self.dir = self.out / "chunks"
        self.dir.mkdir(parents=True, exist_ok=True)
        self.csv = self.out / RESULTS_FILE
        self.fingerprint = fingerprint
        man = self.out / MANIFEST_FILE
        self.done: dict = {}
        for stale in (SUMMARY_FILE, REPORT_FILE):  # never beside rows of another run
            (self.out / stale).unlink(missing_ok=True)
        if resume and man.exists():
            old = read_fingerprint(self.out)
            if old != fingerprint:
                raise InputError("--resume: the chunks in this folder come from another project, other "
                                 "montecarlo settings, other input files (the database or the gain table "
                                 "changed since) or another GCS Studio version; use another --out, or drop "
                                 "--resume to start again", source=str(man))
            for p in sorted(self.dir.glob("chunk_*.csv")):
                self.done[int(p.stem.split("_")[1])] = _read_chunk(p)
        else:
            for p in self.dir.glob("chunk_*.csv"):
                p.unlink()
        atomic_write_text(man, dump_json({"fingerprint": fingerprint}))
        # montecarlo.csv restarts from what the chunk files hold
        if self.done:
            self._rewrite_csv()
        elif self.csv.exists():
            self.csv.unlink()

    def _rewrite_csv(self) -> tuple[int, str]:
        """montecarlo.csv from the chunks in chunk order (= run order), streamed; (rows, SHA-256)."""
        h, rows = hashlib.sha256(), 0

        def parts():
            nonlocal rows
            for i, k in enumerate(sorted(self.done)):
                text = _frame_text(self.done[k])
                data = (text if i == 0 else text.split("\n", 1)[1]).encode()
                rows += len(self.done[k]["run"])
                h.update(data)
                yield data

        atomic_write_chunks(self.csv, parts())
        return rows, h.hexdigest()

    def add(self, chunk: int, cols: dict) -> None:
        text = _frame_text(cols)
        atomic_write_text(self.dir / f"chunk_{chunk:06d}.csv", text)
        new = not self.csv.exists()
        try:
            with open(self.csv, "a", encoding="utf-8") as fh:
                fh.write(text if new else text.split("\n", 1)[1])
                fh.flush()
                os.fsync(fh.fileno())
        except OSError as exc:  # a failing write names no file: say which
            raise write_error(exc, self.csv) from None
        self.done[chunk] = cols

    def finish(self, summary: dict) -> dict:
        """Sort montecarlo.csv, then write the summary that certifies it: the fingerprint of the
        runs, the row count and the SHA-256 of the file."""
        rows, sha = self._rewrite_csv() if self.done else (0, None)
        summary = dict(summary, fingerprint=self.fingerprint,
                       results={"file": RESULTS_FILE, "rows": rows, "sha256": sha})
        atomic_write_text(self.out / SUMMARY_FILE, dump_json(summary))
        return summary


# ------------------------------------------------------------------------------------------
def _iter_inprocess(tasks, cancel, design_result=None):
    for t in tasks:
        if _is_cancelled(cancel):
            return
        yield run_chunk(t, design_result)


def _iter_processes(tasks, workers, cancel):
    """Chunks over ``workers`` local processes, at most 2 × workers tasks submitted at once."""
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ex = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"))
    tasks = iter(tasks)
    pending = set()
    try:
        pending = {ex.submit(run_chunk, t) for t in islice(tasks, 2 * workers)}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in finished:
                yield f.result()
                if _is_cancelled(cancel):
                    return
            pending |= {ex.submit(run_chunk, t) for t in islice(tasks, len(finished))}
    finally:
        for f in pending:
            f.cancel()
        ex.shutdown(wait=True, cancel_futures=True)


def _iter_dask(tasks, scheduler, cancel, retries, fingerprint, design=None):
    """Chunks as Dask tasks, at most twice the cluster's threads (at least 8) submitted at once.
    With ``design`` (the caller's own design, or its plain inputs: an app session's, with its
    uploaded database or gain edits) that is sent to the cluster once and every chunk runs on
    it; without, each worker rebuilds the design from the project text and checks the input
    files."""
    from distributed import as_completed

    import uuid

    tag = f"{fingerprint[:12]}-{uuid.uuid4().hex[:8]}"
    live: set = set()
    tasks = iter(tasks)
    with dask_client(scheduler) as client:
        shared = None if design is None else client.scatter(design, hash=False)

        def submit(batch):
            futs = [client.submit(run_chunk, t, shared, key=f"gcs-montecarlo-{tag}-{t.chunk}", retries=retries,
                                  pure=False) for t in batch]
            live.update(futs)
            return futs

        try:
            window = max(8, 2 * sum(client.nthreads().values()))
            queue = as_completed(submit(islice(tasks, window)))
            for f in queue:
                live.discard(f)
                yield result_of(f, client, "Monte Carlo")
                if _is_cancelled(cancel):
                    return
                for g in submit(islice(tasks, 1)):
                    queue.add(g)
        finally:
            pending = [f for f in live if not f.done()]
            if pending:
                client.cancel(pending)


def run_montecarlo(project, *, runs=None, seed=None, chunk_size=None, scenario=None, out=None,
                   scheduler=None, workers=None, resume=False, progress=None, cancel=None, retries=3,
                   design_result=None, batch=False, design_inputs=None) -> MonteCarloResult:
    """Statistical simulation of the design of ``project`` (a :class:`~gcs_core.project.Project`).

    ``runs``, ``seed``, ``chunk_size``, ``scenario`` override the project's ``montecarlo``
    section.  Execution: in-process by default; ``workers`` > 1 local processes
    (``concurrent.futures``); ``scheduler`` a Dask address (``"tcp://host:8786"``) or a
    ``distributed.Client`` (each chunk is one task, ``retries`` on failure; a lost worker's task
    is rescheduled by Dask).  ``out`` writes each chunk as it finishes and the summary at the end;
    ``resume`` skips the chunks already in ``out`` when they come from the same project,
    settings, input files and version (else an :class:`InputError`).  ``progress(done_runs,
    total_runs)`` is called after each chunk; ``cancel`` (a ``threading.Event`` or a callable
    returning True) stops after the current chunk(s), as does KeyboardInterrupt: the finished runs
    are kept and summarised.  ``design_result`` reuses an existing design (else the project is
    designed here, once); on a Dask cluster it is sent to the workers, so that the runs use that very
    design (a session's uploaded database or gain edits included).  ``design_inputs`` (the plain
    form of that design's inputs, ``gcs_core.transport.design_inputs``) is sent instead when
    given: the workers rebuild and re-validate the design from it (the served app's way: no
    object built from what a user typed reaches a worker).  The run count obeys ``Limits.max_montecarlo_runs`` (a request of the
    served app, the default) or, with ``batch``, ``max_montecarlo_runs_batch`` (``gcs montecarlo``).
    """
    from ..pipeline import design

    callers_design = design_result
    spec = parse_spec(project, runs=runs, seed=seed, chunk_size=chunk_size, scenario=scenario)
    check_montecarlo_runs(spec.runs, source=project.source, batch=batch,
                          key="--runs" if runs is not None else "key 'montecarlo.runs'")
    sc = select_scenario(project, spec.scenario)  # fail early on a bad scenario name
    if design_result is None:
        design_result = design(project)
    text = project.to_json()
    base = str(project.base_dir)
    inputs = data_inputs(design_result)
    fp = _fingerprint(text, spec, inputs)
    writer = _Writer(out, fp, resume) if out is not None else None
    done: dict = dict(writer.done) if writer else {}
    settings = spec.to_dict()
    tasks = (ChunkTask(text, base, project.source, settings, c, *spec.chunk_bounds(c), inputs)
             for c in range(spec.n_chunks) if c not in done)
    if scheduler is not None:
        it = _iter_dask(tasks, scheduler, cancel, retries, fp,
                        design_inputs if design_inputs is not None else callers_design)
    elif workers and workers > 1:
        it = _iter_processes(tasks, workers, cancel)
    else:
        it = _iter_inprocess(tasks, cancel, design_result)
    warnings: list = []
    cancelled = False
    n_done = sum(len(c["run"]) for c in done.values())
    if progress is not None:
        progress(n_done, spec.runs)
    t0 = time.perf_counter()
    try:
        for res in it:
            done[res["chunk"]] = res["columns"]
            if writer is not None:
                writer.add(res["chunk"], res["columns"])
            warnings.extend(w for w in res["warnings"] if w not in warnings)
            n_done += len(res["columns"]["run"])
            if progress is not None:
                progress(n_done, spec.runs)
    except KeyboardInterrupt:
        cancelled = True
    finally:
        close = getattr(it, "close", None)
        if close is not None:
            close()
    cancelled = cancelled or len(done) < spec.n_chunks
    cols = _concat(done)
    summary = summarize(cols, spec, project, scenario_name=sc.name, cancelled=cancelled,
                        elapsed_s=time.perf_counter() - t0)
    if writer is not None:
        summary = writer.finish(summary)
    return MonteCarloResult(spec, cols, summary, cancelled, tuple(sorted(done)),
                            Path(out) if out is not None else None, tuple(warnings), design_result)


def load_results(out, data: bytes | None = None) -> dict:
    """The columns of a written ``montecarlo.csv`` (run order); ``data``: its bytes, already read."""
    import io

    return _concat({0: _read_chunk(Path(out) / RESULTS_FILE if data is None else io.BytesIO(data))})


def replay(project, run: int, *, seed=None, scenario=None, design_result=None) -> ReplayResult:
    """Rerun one run (same inputs as in the Monte Carlo with this seed) and return its histories."""
    from ..pipeline import design

    spec = parse_spec(project, seed=seed, scenario=scenario)
    if int(run) < 0:
        raise InputError(f"run {run}: run numbers start at 0", source=project.source, key="--replay")
    if design_result is None:
        design_result = design(project)
    sc = select_scenario(project, spec.scenario)
    sim, cols = simulate_runs(design_result, spec, sc, [int(run)])
    row = {k: (v[0].item() if hasattr(v[0], "item") else v[0]) for k, v in cols.items()}
    return ReplayResult(int(run), int(row["run_seed"]), row, sim)


# ------------------------------------------------------------------------------------------
def _jnum(x):
    x = float(x)
    return x if np.isfinite(x) else None


def summarize(cols: dict, spec: MonteCarloSpec, project=None, *, scenario_name=None, cancelled=False,
              elapsed_s=None, n_worst: int = 5) -> dict:
    """The ``montecarlo_summary.json`` content for a column dict."""
    n = int(len(cols.get("run", ())))
    inputs = [d.column for d in spec.dispersions]
    stats = {}
    for c, v in cols.items():
        if c in ("run", "run_seed") or c.startswith("pass") or c in ("diverged", "stable_all"):
            continue
        stats[c] = column_statistics(v)
    probs = {}
    for c, v in cols.items():
        if c.startswith("pass"):
            k = int(np.sum(v))
            lo, hi = wilson_interval(k, n, spec.confidence)
            name = "all" if c == "pass" else c[len("pass_"):]
            probs[name] = {"passed": k, "runs": n, "probability": k / n if n else None, "ci_low": lo, "ci_high": hi}
    for c in ("diverged",):
        if c in cols:
            k = int(np.sum(cols[c]))
            lo, hi = wilson_interval(k, n, spec.confidence)
            probs["diverged"] = {"passed": k, "runs": n, "probability": k / n if n else None, "ci_low": lo,
                                 "ci_high": hi}
    worst = {}
    for c, way in WORST_DIRECTION.items():
        if c not in cols or n == 0:
            continue
        v = np.asarray(cols[c], dtype=float)
        key = np.where(np.isnan(v), -np.inf if way == "max" else np.inf, v)
        order = np.argsort(-key if way == "max" else key, kind="stable")[:n_worst]
        worst[c] = [{"run": int(cols["run"][i]), "run_seed": int(cols["run_seed"][i]), "value": _jnum(v[i])}
                    for i in order]
    src = project.path.name if project is not None and project.path else "PROJECT"
    return {
        "project": project.name if project is not None else None,
        "scenario": scenario_name,
        "runs_requested": spec.runs,
        "runs_done": n,
        "complete": n == spec.runs,
        "cancelled": bool(cancelled),
        "seed": spec.seed,
        "chunk_size": spec.chunk_size,
        "elapsed_s": elapsed_s,
        "settings": spec.to_dict(),
        "inputs": inputs,
        "confidence": spec.confidence,
        "interval": "Wilson score",
        "statistics": stats,
        "probabilities": probs,
        "worst_cases": worst,
        "replay": f"gcs montecarlo {src} --seed {spec.seed} --replay RUN --out DIR",
    }
