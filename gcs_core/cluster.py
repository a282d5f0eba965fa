"""Work on a Dask distributed cluster (``docs/app.md`` § Dask, ``docs/montecarlo.md`` § Execution).

* :func:`dask_client` — the ``distributed.Client`` of a scheduler address (opened, then closed
  here) or the caller's own client; the Monte Carlo's chunks and the tasks below use it.
* :func:`run_task` — one long task (the app's tuner, a report build) run on the cluster from a
  thread of the caller: its progress messages reach the caller's ``progress`` while it runs, the
  caller's ``cancel`` reaches the task within a poll interval, a closed session (``check``
  raising) cancels it, and a lost worker or an unreachable scheduler is one
  :class:`ClusterError` line.
* :class:`TaskChannel` — what such a task receives to talk back: :meth:`~TaskChannel.report`
  sends a plain message (a ``distributed.Queue`` on the scheduler), :meth:`~TaskChannel.cancelled`
  reads the caller's stop flag (a ``distributed.Event``).

Tasks carry plain data only (``gcs_core.transport``), and their functions live in ``gcs_core``:
a worker needs GCS Studio installed, never the app.
"""

from __future__ import annotations

import contextlib
import uuid
from typing import Any, Callable

__all__ = ["ENV_SCHEDULER", "ClusterError", "TaskChannel", "dask_client", "run_task", "is_cancelled", "result_of"]

#: Environment variable giving the Dask scheduler address (``gcs montecarlo``, the served app).
ENV_SCHEDULER = "GCS_DASK_SCHEDULER"

#: How long [s] a client waits for the scheduler to answer before the work is refused.
CONNECT_TIMEOUT_S = 30.0
#: How often [s] the caller of :func:`run_task` collects progress and passes a cancel on.
POLL_S = 0.1


class ClusterError(ConnectionError):
    """The cluster failed the work (no scheduler at the address, a worker lost too often), not
    the inputs: one line naming the scheduler and the job."""


def is_cancelled(cancel) -> bool:
    """``cancel``: None, a ``threading.Event`` or a callable returning True to stop."""
    if cancel is None:
        return False
    if hasattr(cancel, "is_set"):
        return bool(cancel.is_set())
    return bool(cancel())


@contextlib.contextmanager
def dask_client(scheduler, timeout: float | None = None):
    """A ``distributed.Client``: ``scheduler`` an address (``"tcp://host:8786"``; the client is
    closed on exit) or a ``Client`` (used as is).  An address nobody answers at within
    ``timeout`` [s] (default :data:`CONNECT_TIMEOUT_S`) is a :class:`ClusterError`."""
    from distributed import Client

    if not isinstance(scheduler, str):
        yield scheduler
        return
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S if timeout is None else timeout)
    except (OSError, TimeoutError) as exc:
        raise ClusterError(f"no Dask scheduler answers at {scheduler}: {' '.join(str(exc).split())}") from None
    try:
        yield client
    finally:
        client.close()


def result_of(future, client, what: str):
    """``future.result()``; a task whose workers died until the scheduler gave up on it
    (``KilledWorker``) is a :class:`ClusterError` naming the scheduler and ``what``."""
    from distributed.scheduler import KilledWorker

    try:
        return future.result()
    except KilledWorker as exc:
        address = getattr(getattr(client, "scheduler", None), "address", None) or "?"
        raise ClusterError(f"the Dask cluster at {address} lost the worker running the {what} (the "
                           f"scheduler gave up on the task: {type(exc).__name__}); your work is kept") from None


class TaskChannel:
    """The two names a task of :func:`run_task` uses to talk to its caller: the queue of its
    progress messages and the event that stops it.  Plain strings, so it travels with the task."""

    def __init__(self, queue: str, event: str):
        self.queue = queue
        self.event = event

    def __reduce__(self):
        return (TaskChannel, (self.queue, self.event))

    def _get(self, attr: str, make):
        obj = self.__dict__.get("_" + attr)
        if obj is None:
            obj = make(getattr(self, attr))
            self.__dict__["_" + attr] = obj
        return obj

    def report(self, message) -> None:
        """Send ``message`` (plain data: a dict of numbers and strings) to the caller's progress.
        A caller gone meanwhile is not an error of the task."""
        from distributed import Queue

        with contextlib.suppress(Exception):
            self._get("queue", Queue).put(message)

    def cancelled(self) -> bool:
        """The caller asked the task to stop (Cancel, or its session closed)."""
        from distributed import Event

        try:
            return bool(self._get("event", Event).is_set())
        except Exception:  # the scheduler is unreachable: nobody waits for the result any more
            return True


def run_task(scheduler, fn: Callable, *args, what: str, progress: Callable[[Any], None] | None = None,
             cancel=None, check: Callable[[], None] | None = None) -> Any:
    """``fn(*args, channel)`` as one task on the cluster of ``scheduler`` (an address or a
    ``Client``), waited for in the calling thread; returns its result.

    Every message the task sends (``channel.report``) is handed to ``progress`` in the calling
    thread, in order, all of them before this returns.  Once ``cancel`` (a ``threading.Event``
    or a callable) is set, ``channel.cancelled()`` turns True in the task, which stops at its next
    check point and returns what it has (the tuner: its best design so far); this still waits for
    that result.  ``check()`` raising (a closed session) cancels the task and re-raises at once.
    The task's own errors (an ``InputError`` of the inputs the worker re-validated) are raised as
    they are; a lost worker or an unreachable scheduler is a :class:`ClusterError` naming
    ``what``."""
    from distributed import Event, Queue, wait

    tag = uuid.uuid4().hex[:12]
    slug = what.replace(" ", "-")
    channel = TaskChannel(f"gcs-{slug}-progress-{tag}", f"gcs-{slug}-cancel-{tag}")
    with dask_client(scheduler) as client:
        queue = Queue(channel.queue, client=client)
        event = Event(channel.event, client=client)
        future = client.submit(fn, *args, channel, key=f"gcs-{slug}-{tag}", pure=False)

        def drain():
            if progress is None:
                return
            for message in queue.get(batch=True):
                progress(message)

        stopping = finished = False
        try:
            while True:
                with contextlib.suppress(TimeoutError):
                    wait([future], timeout=POLL_S)
                drain()
                if future.done():
                    break
                if check is not None:
                    check()
                if not stopping and is_cancelled(cancel):
                    event.set()
                    stopping = True
            drain()  # a task's puts are acknowledged before it returns: nothing is left in flight
            finished = True
            return result_of(future, client, what)
        except BaseException:
            with contextlib.suppress(Exception):
                event.set()
                client.cancel([future])
            raise
        finally:
            with contextlib.suppress(Exception):
                queue.close()
                if finished:  # a task told to stop keeps its set event until it has seen it
                    event.clear()
