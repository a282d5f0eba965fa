"""The sampled plant's response at frequency points, kept per plant from one analysis to the next.

The sampled-data analysis evaluates the loop L = k_θ·G_θ + k_ω·G_ω at about 90 000 points for the
sample vehicle (``discrete.discrete_grid``), and the plant part G, one Hessenberg solve per point
(``discrete_kernels.plant_points``), is nine tenths of that work.  The plant does not change when
only the controller does (a Q/R or filter edit in the app, the tuner's designs), and the grid's
points are then mostly the same: its base and clusters come from the plant's modes and the
filter sections, and the bisection halves the same intervals where the bending modes move L.  So
each plant keeps a :class:`PlantPointStore` of the points it was evaluated at, and a later
analysis computes only the points it does not hold.

A point is (instant, ω) and matches only exactly (same instant, same float ω; the points are kept
sorted by (instant, ω) and found by ``discrete_kernels.store_lookup``, split over the threads), so a result is the same whether its points came from the store or were computed (``tests/core/test_plant_store.py``).
The stores are keyed by the bytes of the plant's Hessenberg data, the sample time and the delay
(:func:`store_for`); the last :data:`STORES` plants are kept, each up to :data:`MAX_POINTS`
points (beyond, it starts again from the points of the call), about 5 MB for the sample's plant.
Safe to share between threads (the app's sessions): a lookup reads an immutable snapshot, a
merge replaces it under a lock.  The points an analysis computes wait and are merged at a later
analysis' first lookup once they are a sixteenth of the store (:data:`MERGE_FRACTION`): the O(size)
merge happens every few analyses, not once per call.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .. import threads

__all__ = ["PlantPointStore", "store_for", "clear", "STORES", "MAX_POINTS"]

#: Plants kept (least recently used dropped first).
STORES = 4
#: Points kept per plant.
MAX_POINTS = 400_000
#: The computed points wait in a list and are merged into the sorted points: at
#: the first lookup of at least MERGE_QUERY points (an analysis' first grid call) once the
#: waiting points are 1/MERGE_FRACTION of the store (a few hundred new points after a Q/R change
#: cost less to compute again than the O(size) merge), or when MERGE_PENDING points are waiting.
MERGE_QUERY = 4096
MERGE_FRACTION = 16
MERGE_PENDING = 100_000
#: Smallest part of a lookup handed to a worker thread (``threads.split``; each part searches
#: afresh from its first point, so the parts find what one call finds).
LOOKUP_PART = 4096


@dataclass(frozen=True)
class _Points:
    """The merged points, sorted by (instant, ω), read-only."""

    idx: np.ndarray
    omega: np.ndarray
    G: np.ndarray


_EMPTY = _Points(np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 2), complex))


class PlantPointStore:
    """G (m, ny) of one plant at the points it was asked for, sorted by (instant, ω)."""

    def __init__(self):
        self._points = _EMPTY
        self._pending: list[tuple] = []  # computed, not merged yet
        self._n_pending = 0
        self._lock = threading.Lock()

    @property
    def size(self) -> int:
        """Points held (merged or waiting; a waiting point computed again counts twice)."""
        return int(self._points.idx.size) + self._n_pending

    def response(self, idx: np.ndarray, omega: np.ndarray, compute) -> np.ndarray:
        """G at the points (``idx[m]``, ``omega[m]`` [rad/s]): those held, and
        ``compute(idx, omega)`` → (k, ny) for the others, which are then kept (a call with a point
        at ω ≤ 0 or not finite is computed whole and not kept)."""
        idx = np.asarray(idx, np.int64)
        omega = np.asarray(omega, float)
        if idx.size == 0 or not np.all((omega > 0.0) & np.isfinite(omega)):  # not a frequency point: computed, not kept
            return np.asarray(compute(idx, omega))
        if self._pending and ((idx.size >= MERGE_QUERY and self._n_pending * MERGE_FRACTION >= self._points.idx.size)
                              or self._n_pending >= MERGE_PENDING):
            self.merge()
        snap = self._points
        hit = np.zeros(idx.size, bool)
        G = None
        if snap.idx.size:
            from . import discrete_kernels  # numba: imported where the analysis runs

            G = np.empty((idx.size, snap.G.shape[1]), complex)
            q_idx, q_omega = (np.require(a, requirements=("C", "W")) for a in (idx, omega))  # one kernel signature
            threads.split(idx.size, lambda lo, hi: discrete_kernels.store_lookup(
                snap.idx, snap.omega, snap.G, q_idx[lo:hi], q_omega[lo:hi], G[lo:hi], hit[lo:hi]),
                min_part=LOOKUP_PART)
        miss = np.flatnonzero(~hit)
        if miss.size:
            new = np.asarray(compute(idx[miss], omega[miss]))
            if G is None:
                G = np.empty((idx.size, new.shape[1]), complex)
            G[miss] = new
            self._add(idx[miss], omega[miss], new)
        return G

    def _add(self, idx, omega, G) -> None:
        with self._lock:
            self._pending.append((idx, omega, G))
            self._n_pending += idx.size

    def merge(self) -> None:
        """Merge the pending points into the sorted snapshot (one O(size) copy for all of them)."""
        with self._lock:
            if not self._pending:
                return
            from . import discrete_kernels

            idx, omega, G = (np.concatenate(x) for x in zip(*self._pending))
            self._pending, self._n_pending = [], 0
            o = np.lexsort((omega, idx))
            idx, omega, G = idx[o], omega[o], G[o]
            # a point computed again while it waited is there twice, side by side: keep one
            keep = np.ones(idx.size, bool)
            keep[1:] = (idx[1:] != idx[:-1]) | (omega[1:] != omega[:-1])
            idx, omega, G = idx[keep], omega[keep], G[keep]
            old = self._points
            if old.idx.size + idx.size > MAX_POINTS or old.G.shape[1] != G.shape[1]:
                old = _Points(old.idx[:0], old.omega[:0], np.zeros((0, G.shape[1]), complex))
            at = np.empty(idx.size, np.int64)
            discrete_kernels.sorted_positions(old.idx, old.omega, idx, omega, at)
            pts = _Points(np.insert(old.idx, at, idx), np.insert(old.omega, at, omega),
                          np.insert(old.G, at, G, axis=0))
            for a in (pts.idx, pts.omega, pts.G):
                a.flags.writeable = False
            self._points = pts


_STORES: OrderedDict = OrderedDict()
_LOCK = threading.Lock()


def store_for(*arrays, sample_s: float, delay_samples: int, fractional: bool) -> PlantPointStore:
    """The store of the plant given by ``arrays`` (its Hessenberg data, in a fixed order), the
    sample time [s] and the delay (whole samples, fractional part or not)."""
    h = hashlib.blake2b(digest_size=16)
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(f"{a.dtype}{a.shape}".encode())
        h.update(a.tobytes())
    key = (h.hexdigest(), float(sample_s), int(delay_samples), bool(fractional))
    with _LOCK:
        store = _STORES.get(key)
        if store is None:
            store = _STORES[key] = PlantPointStore()
            while len(_STORES) > STORES:
                _STORES.popitem(last=False)
        else:
            _STORES.move_to_end(key)
        return store


def clear() -> None:
    """Forget every plant (the tests compare a cold and a warm analysis)."""
    with _LOCK:
        _STORES.clear()
