"""Compile, or load from numba's on-disk cache, the numba kernels of the stability analysis and
of the simulator before the first real call needs them.

The kernels are compiled on the first call after a fresh install (some seconds each) and then
loaded from the cache in well under a second (where the cache lives: :mod:`gcs_core.numba_cache`).
``gcs warmup`` (run by ``make`` and, after ``pip install``, by hand) compiles them once;
``panel serve app --setup app/serve_setup.py`` (``make serve``) runs :func:`warm_up` in the server
process before it accepts connections.  A server started without that setup calls
:func:`warm_up_in_background` from the first session instead; a first call that arrives while the
warm-up runs waits for the same compilation (numba's compiler lock), it is never done twice in a
process.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, replace

__all__ = ["KernelWarmUp", "WarmUpReport", "kernel_dispatchers", "warm_up", "warm_up_in_background"]

log = logging.getLogger(__name__)
_LOCK = threading.Lock()
_THREAD: list[threading.Thread] = []
_READY = threading.Event()  # a warm-up finished in this process


@dataclass(frozen=True)
class KernelWarmUp:
    """One numba kernel during a warm-up: ``compiled`` specialisations compiled (numba cache
    misses) and ``loaded`` from the on-disk cache (hits) by that warm-up; ``cache_dir`` is where
    numba reads and writes this kernel's cache."""

    name: str
    compiled: int
    loaded: int
    cache_dir: str


@dataclass(frozen=True)
class WarmUpReport:
    """What :func:`warm_up` did: the time taken [s] and each kernel it compiled or loaded."""

    seconds: float
    kernels: tuple[KernelWarmUp, ...]

    @property
    def compiled(self) -> int:
        return sum(k.compiled for k in self.kernels)

    @property
    def loaded(self) -> int:
        return sum(k.loaded for k in self.kernels)

    def summary(self) -> str:
        """One line: counts, time and the cache folders."""
        dirs = sorted({k.cache_dir for k in self.kernels if k.compiled or k.loaded})
        return (f"numba kernels ready in {self.seconds:.1f} s: {self.compiled} compiled, {self.loaded} "
                f"loaded from the cache" + (f" ({', '.join(dirs)})" if dirs else " (already in memory)"))


def kernel_dispatchers() -> dict:
    """``{"module.function": dispatcher}`` of every ``cache=True`` numba kernel of the core (each under
    the module that defines it)."""
    from .simulation import kernel
    from .stability import discrete_kernels, loop_kernels, polyroots

    return {f"{mod.__name__}.{name}": f for mod in (loop_kernels, polyroots, discrete_kernels, kernel)
            for name, f in vars(mod).items()
            if hasattr(f, "stats") and getattr(f, "py_func", None) is not None
            and f.py_func.__module__ == mod.__name__}


def _cache_counts(dispatchers) -> dict:
    return {name: (sum(f.stats.cache_misses.values()), sum(f.stats.cache_hits.values()))
            for name, f in dispatchers.items()}


def warm_up() -> WarmUpReport:
    """Run the stability analysis on four instants (continuous, and sampled at 20 ms twice: the
    second finds the plant's points kept by the first), and a 0.2 s
    simulation of the sample project (the same kernel signatures as every real call).  The time
    includes importing numba and the kernel modules."""
    t0 = time.perf_counter()
    from .model import loop_model_from_design
    from .pipeline import design
    from .project import load_project
    from .samples import sample_path
    from .simulation import parse_scenarios, simulate_batch
    from .digital.spec import parse_digital_controller
    from .stability import analyze_model
    from .stability.discrete import analyze_discrete

    dispatchers = kernel_dispatchers()
    before = _cache_counts(dispatchers)
    design_result = design(load_project(sample_path("vls_pitch")))
    model = loop_model_from_design(design_result).select(slice(0, 4))
    analyze_model(model)
    spec = parse_digital_controller({"sample_s": 0.02})
    analyze_discrete(model, spec).loop.plant_store().merge()
    analyze_discrete(model, spec)  # again: the plant's points are found in its store this time
    scenario = parse_scenarios(design_result.project)[0]
    simulate_batch(design_result, replace(scenario, t1=scenario.t0 + 0.2))
    seconds = time.perf_counter() - t0
    after = _cache_counts(dispatchers)
    kernels = tuple(KernelWarmUp(name, after[name][0] - before[name][0], after[name][1] - before[name][1],
                                 str(f.stats.cache_path)) for name, f in dispatchers.items())
    _READY.set()
    return WarmUpReport(seconds=seconds, kernels=kernels)


def _run() -> None:
    try:
        log.info(warm_up().summary())
    except Exception:  # pragma: no cover - a warm-up failure must not stop a server
        log.exception("the numba warm-up failed (the first analysis will compile the kernels)")


def warm_up_in_background() -> threading.Thread | None:
    """Start :func:`warm_up` in a daemon thread, once per process; returns that thread, or None
    when a warm-up already finished in this process (``app/serve_setup.py``)."""
    with _LOCK:
        if not _THREAD:
            if _READY.is_set():
                return None
            t = threading.Thread(target=_run, name="gcs-warm-up", daemon=True)
            t.start()
            _THREAD.append(t)
        return _THREAD[0]
