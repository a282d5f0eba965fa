"""Operator limits: the largest request GCS Studio accepts, checked before any allocation.

A served app is shared by a team, so one request must not take the machine: a schedule step
of 1e-9 s, a 10⁶-run Monte Carlo or a 10⁶ s simulation are refused with a one-line
:class:`~gcs_core.errors.InputError` that names the key, the value, the limit and the
setting that raises it, e.g.::

    vls_pitch.json: key 'schedule.step_s': 1e-09 s gives 1.5e+11 instants; the limit is 20000 (GCS_MAX_INSTANTS)

Settings (``docs/limits.md`` has the table and why each default was chosen), lowest priority
first:

1. the defaults of :class:`Limits`;
2. a JSON or TOML file named by ``GCS_LIMITS_FILE`` (keys are the field names, e.g.
   ``max_instants = 50000``; unknown keys are refused with a "did you mean" hint);
3. one environment variable per field, ``GCS_`` + the field name in capitals
   (``GCS_MAX_INSTANTS=50000``).  Byte sizes accept a unit: ``GCS_MAX_UPLOAD_BYTES=16MiB``.

:func:`current_limits` reads them (cached until the variables or the file change); every
``check_*`` function takes ``limits=None`` for the current ones.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import threading
from contextlib import contextmanager
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Iterator, Mapping

from .errors import InputError
from .tables import did_you_mean

__all__ = ["Limits", "current_limits", "limits_from", "env_var", "JobSlots", "ENV_FILE",
           "check_schedule", "check_database_bytes", "check_database_file", "check_database_rows",
           "check_upload_bytes", "check_montecarlo_runs", "check_simulation", "check_json_size",
           "check_json_depth"]

#: The environment variable naming a limits file (JSON, or TOML when it ends in ``.toml``).
ENV_FILE = "GCS_LIMITS_FILE"
_KiB, _MiB, _GiB = 2**10, 2**20, 2**30


@dataclass(frozen=True)
class Limits:
    """Operator limits (all > 0).  Units are in the names; ``*_bytes`` are bytes.

    Attributes
    ----------
    max_instants : most schedule instants (gain-table rows, analysis instants).
    min_schedule_step_s : smallest schedule step [s].
    max_database_rows : most rows of one database table (CSV or ``.mat`` time series).
    max_database_bytes : most bytes of one database (a CSV, a physical folder's files together,
        or the uncompressed data of a ``.mat`` file).
    max_upload_bytes : largest uploaded file (the app).
    max_montecarlo_runs : most Monte Carlo runs in one request of the served app (and of the
        Python API by default).
    max_montecarlo_runs_batch : most Monte Carlo runs of one ``gcs montecarlo`` (the command
        line, in-process, local processes or Dask): tasks are built lazily and chunks written
        as they finish, so only the per-run result columns stay in memory.
    max_montecarlo_batch_bytes : most memory one simulation batch of a Monte Carlo may take for
        its per-run × per-step arrays (wind, sensor faults, recorded histories): a chunk of runs
        is simulated in batches of as many runs as fit (at least one), so a worker's memory does
        not grow with the chunk size (``docs/montecarlo.md``, "Memory").
    max_sim_duration_s : longest simulated time of one scenario [s].
    max_sim_steps : most integration steps of one scenario (duration / dt).
    max_jobs_per_session : computations one app session may run at once.
    max_jobs_per_server : computations the whole server may run at once.
    max_json_depth : deepest nesting of a JSON document (objects and arrays).
    max_json_bytes : largest JSON document (UTF-8 bytes).
    """

    max_instants: int = 10_000
    min_schedule_step_s: float = 1e-3
    max_database_rows: int = 100_000
    max_database_bytes: int = 8 * _MiB
    max_upload_bytes: int = 8 * _MiB
    max_montecarlo_runs: int = 10_000
    max_montecarlo_runs_batch: int = 100_000
    max_montecarlo_batch_bytes: int = 32 * _MiB
    max_sim_duration_s: float = 3_600.0
    max_sim_steps: int = 2_000_000
    max_jobs_per_session: int = 2
    max_jobs_per_server: int = 4
    max_json_depth: int = 64
    max_json_bytes: int = 2 * _MiB

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            ok = (isinstance(v, int) and not isinstance(v, bool) and v >= 1) if f.type in ("int", int) \
                else (isinstance(v, float) and math.isfinite(v) and v > 0)
            if not ok:
                raise InputError(f"must be a {'whole number ≥ 1' if f.type in ('int', int) else 'finite number > 0'}"
                                 f" (got {v!r})", key=env_var(f.name))

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def env_var(key: str) -> str:
    """The environment variable of a limit: ``max_instants`` → ``GCS_MAX_INSTANTS``."""
    return "GCS_" + key.upper()


_FIELDS = {f.name: f.type for f in fields(Limits)}
_ENV_NAMES = {env_var(k): k for k in _FIELDS}
_SIZE_RE = re.compile(r"\s*([0-9][0-9_]*(?:\.[0-9]+)?(?:[eE][+-]?[0-9]+)?)\s*"
                      r"(B|kB|KB|MB|GB|KiB|MiB|GiB)?\s*\Z")
_UNITS = {None: 1, "B": 1, "kB": 10**3, "KB": 10**3, "MB": 10**6, "GB": 10**9,
          "KiB": _KiB, "MiB": _MiB, "GiB": _GiB}


def _parse_value(key: str, raw, source: str, where: str):
    """A limit value from a file (number or string) or an environment variable (string)."""
    is_int = _FIELDS[key] in ("int", int)
    if isinstance(raw, bool) or not isinstance(raw, (int, float, str)):
        raise InputError(f"must be a number (got {raw!r})", source=source, key=where)
    if isinstance(raw, str):
        m = _SIZE_RE.match(raw)
        if not m or (m.group(2) and not key.endswith("_bytes")):
            unit = " with an optional unit B, kB, MB, GB, KiB, MiB or GiB" if key.endswith("_bytes") else ""
            raise InputError(f"'{raw}' is not a number{unit}", source=source, key=where)
        value = float(m.group(1).replace("_", "")) * _UNITS[m.group(2)]
    else:
        value = float(raw)
    if not math.isfinite(value) or value <= 0:
        raise InputError(f"must be a finite number > 0 (got {raw!r})", source=source, key=where)
    if is_int:
        if value != math.floor(value):
            raise InputError(f"must be a whole number (got {raw!r})", source=source, key=where)
        return int(value)
    return value


def _read_file(path: Path) -> dict:
    source = path.name
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read the limits file named by {ENV_FILE}: {exc.strerror}",
                         source=str(path)) from None
    if path.suffix.lower() == ".toml":
        import tomllib

        try:
            data = tomllib.loads(raw.decode("utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise InputError(f"invalid TOML: {exc}", source=source) from None
    else:
        from .io_utils import loads_json_strict

        data = loads_json_strict(raw, source, max_bytes=64 * _KiB, max_depth=4)
    if not isinstance(data, dict):
        raise InputError("a limits file must hold one table (object) of limits", source=source)
    out = {}
    for k, v in data.items():
        if k not in _FIELDS:
            raise InputError(f"unknown limit{did_you_mean(k, _FIELDS)}; the limits are {', '.join(_FIELDS)}",
                             source=source, key=f"key '{k}'")
        out[k] = _parse_value(k, v, source, f"key '{k}'")
    return out


def limits_from(environ: Mapping[str, str]) -> Limits:
    """The limits given by ``environ`` (and the file its ``GCS_LIMITS_FILE`` names)."""
    values: dict = {}
    if environ.get(ENV_FILE):
        values.update(_read_file(Path(environ[ENV_FILE])))
    for name, raw in environ.items():
        if not (name.startswith("GCS_MAX_") or name.startswith("GCS_MIN_")):
            continue
        if name not in _ENV_NAMES:
            raise InputError(f"unknown limit variable{did_you_mean(name, _ENV_NAMES)}; the limit variables "
                             f"are {', '.join(_ENV_NAMES)}", source="environment", key=name)
        key = _ENV_NAMES[name]
        values[key] = _parse_value(key, raw, "environment", name)
    return Limits(**values)


_cache_lock = threading.Lock()
_cache: dict = {}


def current_limits() -> Limits:
    """The limits in force: defaults, then ``GCS_LIMITS_FILE``, then ``GCS_MAX_*``/``GCS_MIN_*``.

    Cached until one of those variables or the file (its size and modification time) changes.
    """
    env = {k: v for k, v in os.environ.items()
           if k == ENV_FILE or k.startswith("GCS_MAX_") or k.startswith("GCS_MIN_")}
    stamp = None
    if env.get(ENV_FILE):
        try:
            st = os.stat(env[ENV_FILE])
            stamp = (st.st_size, st.st_mtime_ns)
        except OSError:
            stamp = "missing"
    key = (tuple(sorted(env.items())), stamp)
    with _cache_lock:
        if key not in _cache:
            _cache.clear()
            _cache[key] = limits_from(env)
        return _cache[key]


# --------------------------------------------------------------------------------------------
def _refuse(what: str, limit, key: str, *, source=None, where=None):
    lim = f"{limit:g}" if isinstance(limit, float) else f"{limit}"
    raise InputError(f"{what}; the limit is {lim} ({env_var(key)})", source=source, key=where)


def _mib(n: float) -> str:
    return f"{n / _MiB:.3g} MiB"


def check_schedule(t_start_s, t_end_s, step_s, *, source="project", key="key 'schedule.step_s'",
                   limits: Limits | None = None) -> int:
    """Refuse a schedule grid with more than ``max_instants`` points or a step below
    ``min_schedule_step_s``; return the number of instants (as :func:`gcs_core.tables.time_grid`
    counts them).  Pure arithmetic: nothing is allocated."""
    lim = limits or current_limits()
    step = float(step_s)
    span = float(t_end_s) - float(t_start_s)
    if not (math.isfinite(step) and step > 0 and math.isfinite(span)):
        raise InputError(f"the step {step:g} s over [{float(t_start_s):g}, {float(t_end_s):g}] s does not "
                         "give a grid", source=source, key=key)
    n = math.floor(span / step + 1e-9) + 1 if span >= 0 else 0
    if n > lim.max_instants:
        _refuse(f"{step:g} s gives {float(n):.2g} instants", lim.max_instants, "max_instants",
                source=source, where=key)
    if step < lim.min_schedule_step_s:
        _refuse(f"{step:g} s is below the smallest schedule step", lim.min_schedule_step_s,
                "min_schedule_step_s", source=source, where=key)
    return int(n)


def check_database_bytes(n_bytes: int, *, source, limits: Limits | None = None) -> None:
    """Refuse a database larger than ``max_database_bytes``."""
    lim = limits or current_limits()
    if n_bytes > lim.max_database_bytes:
        _refuse(f"the database is {_mib(n_bytes)}", _mib(lim.max_database_bytes), "max_database_bytes",
                source=source)


def check_database_file(path, *, source=None, limits: Limits | None = None) -> int:
    """Refuse, from its size on disk (before reading it), a database file — or a folder's
    regular files together — larger than ``max_database_bytes``; return the size."""
    p = Path(path)
    try:
        n = sum(f.stat().st_size for f in p.iterdir() if f.is_file()) if p.is_dir() else p.stat().st_size
    except FileNotFoundError:
        raise InputError("file not found", source=str(p)) from None
    check_database_bytes(n, source=source or p.name, limits=limits)
    return n


def check_database_rows(n_rows: int, *, source, key=None, limits: Limits | None = None) -> None:
    """Refuse a database table with more than ``max_database_rows`` rows."""
    lim = limits or current_limits()
    if n_rows > lim.max_database_rows:
        _refuse(f"the table has {n_rows} rows", lim.max_database_rows, "max_database_rows",
                source=source, where=key)


def check_upload_bytes(n_bytes: int, *, source, limits: Limits | None = None) -> None:
    """Refuse an upload larger than ``max_upload_bytes``."""
    lim = limits or current_limits()
    if n_bytes > lim.max_upload_bytes:
        _refuse(f"the upload is {_mib(n_bytes)}", _mib(lim.max_upload_bytes), "max_upload_bytes",
                source=source)


def check_montecarlo_runs(runs: int, *, source="project", key="key 'montecarlo.runs'",
                          limits: Limits | None = None, batch: bool = False) -> None:
    """Refuse more than ``max_montecarlo_runs`` Monte Carlo runs in one request
    (``max_montecarlo_runs_batch`` with ``batch``: ``gcs montecarlo``)."""
    lim = limits or current_limits()
    name = "max_montecarlo_runs_batch" if batch else "max_montecarlo_runs"
    if runs > getattr(lim, name):
        _refuse(f"{runs} runs", getattr(lim, name), name, source=source, where=key)


def check_simulation(duration_s, dt_s, *, source="project", key="key 'scenarios'",
                     limits: Limits | None = None) -> int:
    """Refuse a scenario longer than ``max_sim_duration_s`` or with more than ``max_sim_steps``
    steps of ``dt_s``; return the number of steps.  Pure arithmetic: nothing is allocated."""
    lim = limits or current_limits()
    duration, dt = float(duration_s), float(dt_s)
    if not (math.isfinite(duration) and duration > 0 and math.isfinite(dt) and dt > 0):
        raise InputError(f"a duration of {duration:g} s with a step of {dt:g} s is not a simulation",
                         source=source, key=key)
    if duration > lim.max_sim_duration_s:
        _refuse(f"{duration:g} s of simulated time", lim.max_sim_duration_s, "max_sim_duration_s",
                source=source, where=key)
    steps = math.ceil(duration / dt - 1e-9)
    if steps > lim.max_sim_steps:
        _refuse(f"{duration:g} s at dt = {dt:g} s is {float(steps):.2g} steps", lim.max_sim_steps,
                "max_sim_steps", source=source, where=key)
    return int(steps)


def check_json_size(n_bytes: int, *, source, limit: int | None = None) -> None:
    """Refuse a JSON document larger than ``limit`` bytes (default ``max_json_bytes``)."""
    lim = current_limits().max_json_bytes if limit is None else limit
    if n_bytes > lim:
        _refuse(f"the JSON document is {_mib(n_bytes)}", _mib(lim), "max_json_bytes", source=source)


def check_json_depth(depth: int, *, source, limit: int | None = None) -> None:
    """Refuse JSON nested deeper than ``limit`` (default ``max_json_depth``)."""
    lim = current_limits().max_json_depth if limit is None else limit
    if depth > lim:
        _refuse(f"the JSON nesting is {depth} levels deep", lim, "max_json_depth", source=source)


# --------------------------------------------------------------------------------------------
class JobSlots:
    """Counts the computations in flight, per session and for the server, without waiting.

    >>> slots = JobSlots()
    >>> with slots.job("session-id", "analysis"):
    ...     run_analysis()

    ``job`` raises an :class:`InputError` at once when the session already runs
    ``max_jobs_per_session`` jobs or the server ``max_jobs_per_server`` (the app shows it and
    the user retries); the slot is freed when the block ends, also on an exception.
    Thread-safe.  ``limits=None`` reads :func:`current_limits` at each call.
    """

    def __init__(self, limits: Limits | None = None):
        self._limits = limits
        self._lock = threading.Lock()
        self._per_session: dict[str, int] = {}
        self._total = 0

    @property
    def running(self) -> int:
        return self._total

    def running_in(self, session: str) -> int:
        return self._per_session.get(session, 0)

    @contextmanager
    def job(self, session: str, what: str = "computation") -> Iterator[None]:
        lim = self._limits or current_limits()
        with self._lock:
            mine = self._per_session.get(session, 0)
            if mine >= lim.max_jobs_per_session:
                _refuse(f"this session already runs {mine} job(s); wait for one to finish before "
                        f"starting the {what}", lim.max_jobs_per_session, "max_jobs_per_session")
            if self._total >= lim.max_jobs_per_server:
                _refuse(f"the server already runs {self._total} job(s); try the {what} again shortly",
                        lim.max_jobs_per_server, "max_jobs_per_server")
            self._per_session[session] = mine + 1
            self._total += 1
        try:
            yield
        finally:
            with self._lock:
                self._total -= 1
                left = self._per_session[session] - 1
                if left:
                    self._per_session[session] = left
                else:
                    del self._per_session[session]
