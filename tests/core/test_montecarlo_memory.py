"""Monte Carlo memory: a chunk is simulated in batches bounded by ``max_montecarlo_batch_bytes``,
the columns are the same bit for bit whatever the batch, stack and chunk sizes, the batch
estimate bounds what a batch allocates, and the memory of a run does not grow with its chunk
size (docs/montecarlo.md, "Memory").  Memory is measured with tracemalloc; nothing is timed."""

from __future__ import annotations

import tracemalloc
from dataclasses import replace

import numpy as np
import pytest
from montecarlo_helpers import DISPERSIONS, assert_same_columns, mc_project

from gcs_core.limits import Limits
from gcs_core.montecarlo import (batch_runs, dispersed_margins, parse_spec, run_bytes, run_montecarlo, runset_for,
                                 select_scenario, simulate_chunk, simulate_runs)
from gcs_core.pipeline import design
from gcs_core.project import load_project
from gcs_core.simulation.simulator import SIGNALS

#: The dispersions without the actuator ones, so that the margins of several runs are stacked.
SHARED_ACTUATOR = {k: v for k, v in DISPERSIONS.items() if not k.startswith("actuator")}


def _setup(folder, **kw):
    project = load_project(mc_project(folder, **kw))
    res = design(project)
    spec = parse_spec(project)
    return project, res, spec, select_scenario(project, spec.scenario)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    return _setup(tmp_path_factory.mktemp("mcmem"), runs=6, chunk_size=6, dispersions=SHARED_ACTUATOR)


@pytest.mark.parametrize("batch", [1, 2, 4, 6])
def test_batches_give_the_same_columns_bit_for_bit(setup, batch):
    project, res, spec, sc = setup
    _, whole = simulate_runs(res, spec, sc, np.arange(6))  # one simulate_batch call for all
    cols, _ = simulate_chunk(res, spec, sc, np.arange(6), batch=batch)
    assert_same_columns(whole, cols, rtol=0.0)


@pytest.mark.parametrize("stack", [2, 6])
def test_stacked_margins_equal_one_run_per_analysis_bit_for_bit(setup, stack):
    project, res, spec, sc = setup
    rs, _ = runset_for(spec, np.arange(6))
    one = dispersed_margins(res, rs)
    stacked = dispersed_margins(res, rs, stack_runs=stack)
    for k in ("min_gm_low_db", "min_gm_high_db", "min_pm_deg", "min_delay_margin_s", "stable_all"):
        np.testing.assert_array_equal(one[k], stacked[k], err_msg=k)
    assert one["passes"].keys() == stacked["passes"].keys()
    for k in one["passes"]:
        np.testing.assert_array_equal(one["passes"][k], stacked["passes"][k], err_msg=k)


def test_chunk_size_and_batch_limit_do_not_change_a_bit(setup, monkeypatch):
    project, res, spec, sc = setup
    a = run_montecarlo(project, chunk_size=6, design_result=res)
    monkeypatch.setenv("GCS_MAX_MONTECARLO_BATCH_BYTES", str(run_bytes(res, sc, spec)))  # one run per batch
    b = run_montecarlo(project, chunk_size=4, design_result=res)
    assert_same_columns(a.columns, b.columns, rtol=0.0)
    assert a.n_done == b.n_done == 6


@pytest.mark.parametrize("limit_runs", [1, 3, 10])
def test_batch_runs_from_the_limit(setup, limit_runs):
    project, res, spec, sc = setup
    per_run = run_bytes(res, sc, spec)
    lim = Limits(max_montecarlo_batch_bytes=limit_runs * per_run + per_run // 2)
    assert batch_runs(res, sc, spec, limits=lim) == limit_runs
    assert batch_runs(res, sc, spec, limits=Limits(max_montecarlo_batch_bytes=1)) == 1  # at least one


def _must_bytes(sc, spec) -> int:
    """What every run of a simulate_batch call must hold [B]: its histories and the kernel's 6
    record buffers at every record, its wind angle of attack at every step (the default 2 ms)."""
    n_steps = round((sc.t1 - sc.t0) / 0.002)
    n_rec = n_steps // round(spec.record_step_s / 0.002) + 1
    return 8 * ((len(SIGNALS) + 6) * n_rec + (n_steps + 1))


def _peak_bytes(fn) -> int:
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_run_bytes_bounds_what_a_batch_allocates(setup):
    """The per-run slope of a simulate_batch call's peak (8 runs against 2) is at most the
    estimate, and at least the arrays every run must hold: its histories and the kernel's
    record buffers at every record, and its wind angle of attack at every step."""
    project, res, spec, sc = setup
    nostab = replace(spec, stability=False)
    simulate_runs(res, nostab, sc, [0])  # warm caches
    p2 = _peak_bytes(lambda: simulate_runs(res, nostab, sc, np.arange(2)))
    p8 = _peak_bytes(lambda: simulate_runs(res, nostab, sc, np.arange(8)))
    slope = (p8 - p2) / 6
    must = _must_bytes(sc, spec)
    assert must <= slope <= run_bytes(res, sc, spec), (must, slope, run_bytes(res, sc, spec))


def test_peak_does_not_grow_with_the_chunk_size(tmp_path, monkeypatch):
    """One chunk of 8 and one of 32 runs: within the batch limit the peak stays put (only the
    result columns grow); with the limit lifted (every run's signals at once) it grows by the
    runs' signals.  The second half shows the first can fail."""
    project, res, spec, sc = _setup(tmp_path, runs=8, chunk_size=8, stability=False,
                                    scenario={"t_end_s": 54.0})  # 4 s: 2 000 steps, 401 records
    per_run, must = run_bytes(res, sc, spec), _must_bytes(sc, spec)
    run_montecarlo(project, runs=2, design_result=res)  # warm caches

    def peak(runs, limit):
        monkeypatch.setenv("GCS_MAX_MONTECARLO_BATCH_BYTES", str(limit))
        out = tmp_path / f"out_{runs}_{limit}"
        return _peak_bytes(lambda: run_montecarlo(project, runs=runs, chunk_size=runs, out=out, design_result=res))

    bounded = peak(32, 4 * per_run) - peak(8, 4 * per_run)
    naive = peak(32, 2**40) - peak(8, 2**40)
    assert naive >= 24 * must, (naive, must)
    assert bounded <= 0.25 * 24 * must, (bounded, must)


def test_warnings_name_the_run_number(tmp_path):
    """A diverging run's warning names its run number, not its place in the batch."""
    project, res, spec, sc = _setup(tmp_path, runs=6, chunk_size=6,
                                    dispersions={"M_alpha": {"dist": "uniform", "low": 40.0, "high": 41.0}})
    cols, warnings = simulate_chunk(res, spec, sc, np.array([4, 5]), batch=1)
    assert cols["diverged"].all()
    assert [w.split(":")[0] for w in warnings if "diverged" in w] == ["run 4", "run 5"]


def test_time_shifted_runs_do_not_depend_on_the_batch():
    """The sample's flight from 95 to 110 s (its integrator-off window 100–104 s inside) with the
    plant time shift dispersed, which moves the plant's data under each run differently: each
    run's columns are the same bit for bit alone or in a batch (so whatever the chunk size)."""
    import json

    from gcs_core.project import loads_project
    from gcs_core.samples import sample_path

    path = sample_path("vls_pitch")
    data = json.loads(path.read_text())
    sc = next(s for s in data["scenarios"] if "t_start_s" in s and "wind" in s)
    data["scenarios"] = [dict(sc, t_start_s=95.0, t_end_s=110.0)]
    data["montecarlo"] = {"runs": 3, "seed": 1, "stability": False,
                          "dispersions": {"time_shift_s": {"dist": "normal", "sigma": 1.0},
                                          "M_alpha": {"dist": "normal", "sigma": 0.1}}}
    project = loads_project(json.dumps(data), base_dir=path.parent)
    res = design(project)
    spec = parse_spec(project)
    sc = select_scenario(project, None)
    together, _ = simulate_chunk(res, spec, sc, np.arange(3), batch=3)
    alone, _ = simulate_chunk(res, spec, sc, np.arange(3), batch=1)
    assert_same_columns(together, alone, rtol=0.0)


@pytest.mark.parametrize("dist, expected", [
    ({"dist": "uniform", "low": -1.5, "high": 0.5}, (-1.5, 0.5)),
    ({"dist": "normal", "mean": 0.2, "sigma": 1.0, "truncate_sigma": 3.0}, (-2.8, 3.2)),
])
def test_time_shift_range_is_the_support_of_the_dispersion(dist, expected):
    """The range the simulator cuts its segments for: the dispersion's support written out
    (uniform: its bounds; truncated normal: mean ± k·σ)."""
    from gcs_core.montecarlo.runs import time_shift_range
    from gcs_core.samples import sample_path
    from gcs_core.project import load_project

    project = load_project(sample_path("vls_pitch")).updated(
        "montecarlo", {"runs": 2, "dispersions": {"time_shift_s": dist}})
    lo, hi = time_shift_range(parse_spec(project))
    assert (lo, hi) == pytest.approx(expected, rel=1e-9, abs=1e-9)
    assert time_shift_range(parse_spec(load_project(sample_path("vls_pitch")).updated(
        "montecarlo", {"runs": 2}))) == (0.0, 0.0)
