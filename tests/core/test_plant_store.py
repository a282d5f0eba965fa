"""The plant's point store (``gcs_core.stability.plant_store``): an analysis gives the same result,
to the bit, whether its plant's points come from the store or are computed, and the store matches
points only exactly."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from gcs_core import design, load_project
from gcs_core.model import loop_model_from_design
from gcs_core.samples import sample_path
from gcs_core.stability import plant_store
from gcs_core.stability.discrete import analyze_discrete

FIELDS = ("stable", "max_abs_pole", "gm_low_db", "gm_high_db", "pm_deg", "delay_margin_s")


@pytest.fixture(scope="module")
def sample():
    project = load_project(sample_path("vls_pitch"))
    return project, design(project)


def _analyse(project, design_result):
    return analyze_discrete(loop_model_from_design(design_result), project.digital_controller, project.requirements)


def _same(a, b):
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    np.testing.assert_array_equal(a.grid.omega, b.grid.omega)
    np.testing.assert_array_equal(a.grid.L, b.grid.L)
    np.testing.assert_array_equal(a.flex.peak_db, b.flex.peak_db)
    for kind in ("phase", "gain"):
        np.testing.assert_array_equal(getattr(a.crossings, kind).omega, getattr(b.crossings, kind).omega)


def test_a_warm_store_gives_the_cold_result_after_a_controller_change(sample):
    project, first = sample
    other = design(project.updated("lq.R", 0.2))
    assert not np.array_equal(other.gains.KP, first.gains.KP)
    plant_store.clear()
    cold = _analyse(project, other)
    assert cold.loop.plant_store().size >= cold.grid.idx.size
    plant_store.clear()
    _analyse(project, first)  # fills the plant's store with the first design's points
    store = plant_store.store_for(cold.loop.H, cold.loop.g_new, cold.loop.g_old, cold.loop.c, cold.loop.D,
                                  sample_s=cold.loop.sample_s, delay_samples=cold.loop.parts.d,
                                  fractional=cold.loop.parts.f > 0)
    before = store.size
    assert before >= cold.grid.idx.size // 2
    warm = _analyse(project, other)
    assert warm.loop.plant_store() is store
    assert store.size - before < 0.5 * cold.grid.idx.size  # most of the points came from the store
    _same(warm, cold)


def test_points_match_only_exactly():
    store = plant_store.PlantPointStore()
    calls = []

    def compute(idx, w):
        calls.append(idx.size)
        return np.column_stack([idx + 1j * w, -w + 0j])

    w = np.array([1.0, np.nextafter(1.0, 2.0), 2.0, 3.0])  # two points one ulp apart, both kept
    idx = np.array([0, 0, 0, 5])
    G = store.response(idx, w, compute)
    np.testing.assert_array_equal(G, compute(idx, w))
    store.merge()  # a small call leaves its points waiting; an analysis' big first call merges them
    calls.clear()
    q_idx, q_w = np.array([0, 0, 5, 0, 1]), np.array([np.nextafter(1.0, 2.0), 1.0, 3.0, 2.5, 1.0])
    G = store.response(q_idx, q_w, compute)
    np.testing.assert_array_equal(G, compute(q_idx, q_w)[:, :])
    assert calls[0] == 2  # only (0, 2.5) and (1, 1.0) were not held
    assert store.size == 6
    store.merge()
    assert store.response(q_idx, q_w, lambda i, w: pytest.fail("a held point was computed again")) == \
        pytest.approx(G, abs=0)
    # ω ≤ 0 has no key: computed, not kept
    G0 = store.response(np.array([0]), np.array([0.0]), compute)
    assert G0[0, 1] == 0 and store.size == 6


def test_threads_share_a_store():
    store = plant_store.PlantPointStore()
    rng = np.random.default_rng(4)
    sets = [(rng.integers(0, 50, 5000), rng.uniform(0.1, 300.0, 5000)) for _ in range(8)]

    def compute(idx, w):
        return np.column_stack([np.exp(1j * w) * idx, w + 0j])

    out = [None] * len(sets)

    def run(k):
        out[k] = store.response(*sets[k], compute)

    ts = [threading.Thread(target=run, args=(k,)) for k in range(len(sets))]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    for (idx, w), G in zip(sets, out):
        np.testing.assert_array_equal(G, compute(idx, w))
    again = store.response(*sets[3], lambda i, w: pytest.fail("a held point was computed again"))
    np.testing.assert_array_equal(again, out[3])


def test_an_empty_query_has_the_plant_shape():
    store = plant_store.PlantPointStore()
    G = store.response(np.zeros(0, np.int64), np.zeros(0), lambda i, w: np.zeros((0, 2), complex))
    assert G.shape == (0, 2) and G.dtype == complex


def test_sorted_and_shuffled_queries_find_the_same_points():
    """The lookup gallops on while the queries come sorted (a grid) and searches afresh otherwise."""
    store = plant_store.PlantPointStore()
    rng = np.random.default_rng(11)
    idx = np.repeat(np.arange(40), 50)
    w = np.sort(rng.uniform(0.01, 300.0, (40, 50)), axis=1).ravel()

    def compute(i, x):
        return np.column_stack([x + 1j * i, 2.0 * x + 0j])

    store.response(idx, w, compute)
    store.merge()
    q = rng.random(idx.size) < 0.6  # a sorted subset, with points that are not held in between
    q_idx = np.concatenate([idx[q], [3, 3, 39]])
    q_w = np.concatenate([w[q], [1e-3, 1e3, 500.0]])
    o = np.lexsort((q_w, q_idx))
    q_idx, q_w = q_idx[o], q_w[o]
    got = store.response(q_idx, q_w, compute)
    np.testing.assert_array_equal(got, compute(q_idx, q_w))
    perm = rng.permutation(q_idx.size)
    calls = []
    shuffled = store.response(q_idx[perm], q_w[perm], lambda i, x: calls.append(i.size) or compute(i, x))
    np.testing.assert_array_equal(shuffled, got[perm])
    assert calls == [3]  # the three new points wait unmerged (a small call), so they are computed again
