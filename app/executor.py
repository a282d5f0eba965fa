"""The server's workers: one bounded thread pool per server process, shared by every session
under the operator's job limits (``gcs_core.limits``, ``docs/limits.md``).

* :func:`server_executor` — a ``ThreadPoolExecutor`` of ``max_jobs_per_server`` threads
  (read once, when the first job starts), never the asyncio default executor.
* :data:`SLOTS` — the :class:`~gcs_core.limits.JobSlots` of the process: a job takes a slot
  *before* it is handed to the pool and gives it back in the worker thread when it returns.  The
  slots never outnumber the threads, so the pool never queues: a job starts at once or is
  refused (``max_jobs_per_session`` / ``max_jobs_per_server``, an :class:`InputError` naming
  the limit, shown as a notification).
* :class:`SessionJobs` — the jobs of one browser session: it reserves slots under the session's
  id, runs jobs in the pool and, when the session is destroyed, is closed: the jobs still
  running see :attr:`SessionJobs.cancelled` set and stop at their next check point
  (:meth:`SessionJobs.check` raises :class:`JobCancelled`).

No Panel or Bokeh import: the jobs are plain functions of frozen requests (``app/jobs.py``).
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
import uuid
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable

from gcs_core.limits import JobSlots, current_limits

__all__ = ["SLOTS", "server_executor", "SessionJobs", "Slot", "JobCancelled"]

#: The job slots of this server process (limits read at each reservation).
SLOTS = JobSlots()

_lock = threading.Lock()
_executor: ThreadPoolExecutor | None = None


def server_executor() -> ThreadPoolExecutor:
    """The process's job pool: ``max_jobs_per_server`` worker threads named ``gcs-job-N``."""
    global _executor
    with _lock:
        if _executor is None:
            _executor = ThreadPoolExecutor(max_workers=current_limits().max_jobs_per_server,
                                           thread_name_prefix="gcs-job")
        return _executor


class JobCancelled(Exception):
    """A job stopped because its session was closed (never shown to anyone)."""


class Slot:
    """One reserved job slot; :meth:`release` gives it back (once, from any thread)."""

    def __init__(self, cm: contextlib.AbstractContextManager):
        self._cm = cm
        self._lock = threading.Lock()
        self._held = True

    def release(self) -> None:
        with self._lock:
            if not self._held:
                return
            self._held = False
        self._cm.__exit__(None, None, None)


class SessionJobs:
    """The jobs of one session on the server pool, under its quota.  Thread-safe."""

    def __init__(self, session_id: str | None = None, slots: JobSlots = SLOTS):
        self.session_id = session_id or uuid.uuid4().hex
        self._slots = slots
        #: Set when the session is closed: running jobs stop at their next check point.
        self.cancelled = threading.Event()
        self._cancel_hooks: list[Callable[[], None]] = []

    @property
    def closed(self) -> bool:
        return self.cancelled.is_set()

    @property
    def running(self) -> int:
        """Jobs of this session holding a slot (queued to or running in the pool)."""
        return self._slots.running_in(self.session_id)

    def reserve(self, what: str) -> Slot:
        """A slot for a job called ``what`` (e.g. "Monte Carlo"); raises the limit's
        :class:`InputError` at once when the session or the server is full, and
        :class:`JobCancelled` when the session is closed."""
        if self.closed:
            raise JobCancelled(what)
        cm = self._slots.job(self.session_id, what)
        cm.__enter__()
        return Slot(cm)

    async def run(self, slot: Slot, fn: Callable[[Any], Any], arg: Any) -> Any:
        """``fn(arg)`` in the server pool; ``slot`` is released in the worker when ``fn`` returns."""

        started = threading.Event()

        def work():
            started.set()
            try:
                if self.closed:
                    raise JobCancelled(getattr(fn, "__name__", "job"))
                return fn(arg)
            finally:
                slot.release()

        try:
            return await asyncio.get_running_loop().run_in_executor(server_executor(), work)
        except BaseException:
            if not started.is_set():  # never reached a worker (the pool refused it): give it back here
                slot.release()
            raise

    def check(self) -> None:
        """Raise :class:`JobCancelled` if the session is closed (a job's check point)."""
        if self.closed:
            raise JobCancelled()

    def on_close(self, hook: Callable[[], None]) -> None:
        """Call ``hook()`` when the session closes (e.g. to set a Monte Carlo cancel event)."""
        self._cancel_hooks.append(hook)

    def close(self) -> None:
        """The session is gone: refuse new jobs, tell the running ones to stop."""
        self.cancelled.set()
        for hook in self._cancel_hooks:
            with contextlib.suppress(Exception):
                hook()
