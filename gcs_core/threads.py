"""The worker threads that run the numba kernels of the core in parallel (stability and simulation).

Every compiled kernel of the core is ``numba.njit(nogil=True)``: it releases the GIL while it
runs, so plain Python threads execute kernels at the same time.  :func:`split` cuts the
independent items of one kernel call (instants, crossing brackets, Monte Carlo runs) into
contiguous parts, at most one per CPU: the first part runs in the calling thread, the others on
:func:`pool`.  Each item writes only its own outputs, so the result is bit-identical to a single
call (``tests/core/test_threads.py``).  The stability analysis also hands one whole task to the
pool (the closed-loop poles) while the calling thread builds the frequency grid.

This is the only concurrency model of the core.  numba's ``parallel=True`` (``prange``) is not
used: it needs a threading layer (TBB, or OpenMP, whose idle threads spin between the many short
parallel launches of the simulator unless ``OMP_WAIT_POLICY`` is set before it starts), it
compiles a second, slower-to-build variant of each kernel, and it cannot overlap two different
tasks as the stability analysis does.  The simulator on this pool and on ``prange`` take the same
time (measurements in ``docs/simulation.md``).

Whole analyses that do not depend on each other (the robustness cases, the continuous and the
sampled-data analysis of one design) run at the same time through :func:`concurrently`, on
threads of their own: an analysis holds the GIL between its kernels (numpy, Python), so one keeps
two CPUs about 70 % busy, and two at once fill the gaps.

**BLAS threads.**  numpy's and scipy's OpenBLAS keep threads of their own, which spin for a while
after each call; on two CPUs they take one from the pool's kernels (an analysis run right after the
Riccati solves of a design took 20 ms more of its 65 ms on the sample).  The core's parallelism is
over instants, in this pool, so when the pool starts it limits every BLAS library loaded to
``GCS_BLAS_THREADS`` threads (default 1; ``threadpoolctl``), see :func:`limit_blas`.

``SPLIT = False`` keeps every kernel call in the calling thread (the tests and the benchmarks
compare both); the CPUs counted are those this process may run on (``os.sched_getaffinity``).
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor, wait

import numpy as np

__all__ = ["SPLIT", "MIN_PART", "BLAS_THREADS_ENV", "n_cpus", "pool", "limit_blas", "split", "map_rows",
           "concurrently"]

#: split kernel calls over the threads (False: every call in the calling thread)
SPLIT = True
#: default smallest part [items]: handing a part to a worker costs about 20–50 µs
MIN_PART = 32
_POOL: list[ThreadPoolExecutor] = []
#: the environment variable of the BLAS thread limit (a whole number ≥ 1, or "keep": no limit)
BLAS_THREADS_ENV = "GCS_BLAS_THREADS"


def n_cpus() -> int:
    """The number of CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def pool() -> ThreadPoolExecutor:
    """The worker threads (one per CPU, at least two; created on first use).  Their tasks never
    wait for other tasks of the pool, so concurrent callers cannot deadlock it."""
    if not _POOL:
        limit_blas()
        _POOL.append(ThreadPoolExecutor(max_workers=max(2, n_cpus()), thread_name_prefix="gcs-kernels"))
    return _POOL[0]


def limit_blas() -> int | None:
    """Limit the BLAS libraries loaded in this process (numpy's and scipy's OpenBLAS, MKL, …) to
    ``GCS_BLAS_THREADS`` threads, default 1 (module doc); returns the limit, None for "keep".
    A bad value is an ``InputError`` (a ``ValueError``) naming the variable: the CLI exits with 2."""
    raw = os.environ.get(BLAS_THREADS_ENV, "1").strip()
    if raw.lower() == "keep":
        return None
    try:
        limit = int(raw)
    except ValueError:
        limit = 0
    if limit < 1:
        from .errors import InputError

        raise InputError(f"{raw!r} is not a whole number ≥ 1 (BLAS threads) or 'keep'", source="environment",
                         key=BLAS_THREADS_ENV)
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=limit, user_api="blas")
    return limit


def split(n: int, call, min_part: int | None = None) -> list:
    """``[call(a₀, a₁), call(a₁, a₂), …]`` over the items 0 … n − 1 in contiguous parts, at most one
    per CPU and each of at least ``min_part`` items (default :data:`MIN_PART`); the first part
    runs in the calling thread, the others on :func:`pool`.  A single ``[call(0, n)]`` when
    :data:`SPLIT` is off, there is one CPU, or n < 2·min_part."""
    parts = min(n_cpus(), n // max(1, MIN_PART if min_part is None else min_part)) if SPLIT else 1
    if parts < 2:
        return [call(0, n)]
    edges = [n * p // parts for p in range(parts + 1)]
    jobs = [pool().submit(call, edges[p], edges[p + 1]) for p in range(1, parts)]
    try:
        first = call(edges[0], edges[1])
    finally:
        wait(jobs)  # the parts write into the caller's arrays: never return while one still runs
    return [first] + [j.result() for j in jobs]


def map_rows(fn, *arrays, min_part: int = 64):
    """``fn(*arrays)`` for a function of stacked rows (row i of the result from row i of each
    array: a batched ``numpy.linalg`` call, whose LAPACK loops release the GIL), the rows split
    over the threads by :func:`split`; the parts' results are joined along the first axis."""
    n = arrays[0].shape[0]
    parts = split(n, lambda lo, hi: fn(*(a[lo:hi] for a in arrays)), min_part=min_part)
    if len(parts) == 1:
        return parts[0]
    kind = np.result_type(*parts)  # a part may come back real where another is complex (eigvals)
    return np.concatenate([np.asarray(p, kind) for p in parts], axis=0)


_INSIDE = threading.local()


def concurrently(calls) -> list:
    """``[call() for call in calls]``, each call on a thread of its own (at most one per CPU), and
    in the calling thread when there is one call, one CPU, ``SPLIT`` is off, or the caller is
    itself a call of :func:`concurrently` (no nesting: the CPUs are already busy).  Every call
    finishes before this returns; then the exception of the first call that raised (in the order
    of ``calls``) is raised.  The kernels' parts are leaf tasks of :func:`pool`, so the calls cannot
    deadlock it, and each result is the one a lone call gives (:func:`split` is bit-identical)."""
    calls = list(calls)
    if len(calls) < 2 or n_cpus() < 2 or not SPLIT or getattr(_INSIDE, "on", False):
        return [c() for c in calls]

    def run(call):
        _INSIDE.on = True
        try:
            return call()
        finally:
            _INSIDE.on = False

    with ThreadPoolExecutor(max_workers=min(len(calls), n_cpus()), thread_name_prefix="gcs-concurrent") as ex:
        futures = [ex.submit(run, c) for c in calls]
    return [f.result() for f in futures]
