"""Latest-wins scheduling of the jobs of a session (``docs/app.md``, "Throttling").

A slider sends a value on every mouse move.  Computing on each one would queue stale work, so:

* at most **one computation is in flight** per scheduler, in the server's worker pool
  (``app/executor.py``), off the event loop (the loop stays free to read the next messages);
* there is **one pending slot**: a new request replaces the pending one (the replaced request
  is counted in ``dropped`` and never computed);
* a computation starts only with a **job slot** of the session (``max_jobs_per_session``) and
  of the server (``max_jobs_per_server``).  When none is free, a request is refused at once
  (``submit`` raises the limit's ``InputError``; a pending request that finds no slot is
  reported to ``on_error``) or, with ``wait_for_slot`` (the recompute chain, the session start),
  it waits in the pending slot, still replaced by newer requests, until one frees; ``on_wait``
  is told once per wait;
* when a computation finishes, its result is applied on the session's event loop under the
  Bokeh document lock (``doc.add_next_tick_callback``), so every view updates while the slider
  moves, at the rate the server can sustain; then the pending request, if any, starts;
* ``close`` (the session was destroyed) drops the pending request and every later result.

Without a Bokeh document (tests, scripts) ``submit`` computes and applies synchronously.
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any, Callable

from gcs_core.errors import InputError

from .executor import JobCancelled, SessionJobs

__all__ = ["LatestWins"]

log = logging.getLogger(__name__)


class LatestWins:
    """Coalesce requests: one in flight, newest pending wins.

    ``compute(request) -> result`` runs in a worker thread; ``apply(result)`` runs on the event
    loop with the document lock; ``on_error(exc)`` reports a failed computation or a refused
    request (the session lives on).  ``jobs`` is the session's :class:`SessionJobs` (a new one
    when not given) and ``what`` names the job in the limit's message.
    """

    #: How often a request waiting for a job slot looks again [s].
    POLL_S = 0.05

    def __init__(self, compute: Callable[[Any], Any], apply: Callable[[Any], None],
                 on_error: Callable[[BaseException], None], doc=None, *, jobs: SessionJobs | None = None,
                 what: str = "computation", wait_for_slot: bool = False,
                 on_wait: Callable[[BaseException], None] | None = None):
        self._compute = compute
        self._apply = apply
        self._on_error = on_error
        self._on_wait = on_wait
        self.doc = doc
        self.jobs = jobs if jobs is not None else SessionJobs()
        self.what = what
        self.wait_for_slot = wait_for_slot
        self._pending: Any = None
        self._has_pending = False
        self._busy = False
        self._slot = None  # reserved by submit for the drain it starts
        self._futures: set = set()
        self.closed = False
        self.waiting = False  # a request waits for a job slot
        self.submitted = 0
        self.computed = 0
        self.dropped = 0

    @property
    def busy(self) -> bool:
        """A computation is in flight or waiting."""
        return self._busy or self._has_pending

    @property
    def has_pending(self) -> bool:
        """A newer request waits (true inside ``apply`` when the result being applied is not the last)."""
        return self._has_pending

    def submit(self, request: Any, on_accept: Callable[[], None] | None = None) -> None:
        """Queue ``request`` (latest wins).  When it would start now and no job slot is free, raise
        the limit's :class:`InputError` before anything changes (unless ``wait_for_slot``);
        ``on_accept()`` runs once the request is accepted."""
        if self.closed:
            return
        if self.doc is None:
            self.submitted += 1
            if on_accept is not None:
                on_accept()
            self._run_sync(request)
            return
        if not self._busy and not self.wait_for_slot and self._slot is None:
            self._slot = self.jobs.reserve(self.what)  # the limit's InputError: nothing submitted
        try:
            if on_accept is not None:
                on_accept()
        except BaseException:
            self._release_reserved()
            raise
        self.submitted += 1
        if self._has_pending:
            self.dropped += 1
        self._pending, self._has_pending = request, True
        if not self._busy:
            self._busy = True
            from bokeh.document import without_document_lock

            try:
                self.doc.add_next_tick_callback(without_document_lock(self._drain))
            except Exception:  # the session was destroyed meanwhile
                self._busy = False
                self._release_reserved()

    def close(self) -> None:
        """The session is gone: drop the pending request; nothing more is computed or applied."""
        self.closed = True
        if self._has_pending:
            self.dropped += 1
        self._pending, self._has_pending = None, False
        self._release_reserved()
        for fut in list(self._futures):
            if not fut.done():
                fut.set_result(None)

    def _release_reserved(self) -> None:
        slot, self._slot = self._slot, None
        if slot is not None:
            slot.release()

    def _run_sync(self, request: Any) -> None:
        try:
            result = self._compute(request)
            self.computed += 1
        except Exception as exc:  # reported, never raised into a widget callback
            self._on_error(exc)
            return
        self._apply(result)

    async def _acquire(self):
        """A job slot for the next request: at once, after waiting (``wait_for_slot``), or None when
        the scheduler closed meanwhile; without ``wait_for_slot`` a full session or server raises."""
        told = False
        try:
            while not self.closed and self._has_pending:
                try:
                    return self.jobs.reserve(self.what)
                except JobCancelled:
                    return None
                except InputError as exc:
                    if not self.wait_for_slot:
                        raise
                    self.waiting = True
                    if not told and self._on_wait is not None:
                        told = True
                        await self._on_loop(lambda exc=exc: self._on_wait(exc))
                    await asyncio.sleep(self.POLL_S)
            return None
        finally:
            self.waiting = False

    async def _drain(self) -> None:
        try:
            while self._has_pending and not self.closed:
                slot, self._slot = self._slot, None
                if slot is None:
                    try:
                        slot = await self._acquire()
                    except InputError as exc:  # refused: the pending request is dropped and reported
                        self._pending, self._has_pending = None, False
                        await self._on_loop(lambda exc=exc: self._on_error(exc))
                        continue
                    if slot is None:
                        break
                request, self._pending, self._has_pending = self._pending, None, False
                try:
                    result = await self.jobs.run(slot, self._compute, request)
                    self.computed += 1
                except JobCancelled:
                    break
                except Exception as exc:
                    await self._on_loop(lambda exc=exc: self._on_error(exc))
                    continue
                await self._on_loop(lambda result=result: self._apply(result))
        finally:
            self._busy = False
            self._release_reserved()

    async def _on_loop(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` as a next-tick callback (document lock held) and wait for it; nothing once
        the scheduler is closed."""
        if self.closed:
            return
        fut = asyncio.get_running_loop().create_future()
        self._futures.add(fut)

        def cb():
            try:
                if not self.closed:
                    fn()
            except Exception as exc:  # a view failed: report, keep the session
                log.exception("applying a result failed")
                try:
                    self._on_error(exc)
                except Exception:
                    pass
            finally:
                if not fut.done():
                    fut.set_result(None)

        try:
            self.doc.add_next_tick_callback(cb)
        except Exception:  # the session was destroyed meanwhile
            self._futures.discard(fut)
            return
        try:
            await asyncio.wait_for(fut, timeout=60.0)
        except asyncio.TimeoutError:  # the session closed before the callback ran
            log.warning("a result was never applied (session closed?)")
        finally:
            self._futures.discard(fut)
