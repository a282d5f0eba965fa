"""The thread split of the numba kernels (``gcs_core.threads.split``) against one call in one
thread: every stability figure and every simulated history bit-identical, in two and in three
parts; the poles identical to ``closed_loop_poles_poly`` and equal (as sets) to the eigenvalues of
the state-space closed loop."""

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from gcs_core import threads
from gcs_core.model import loop_model_from_design
from gcs_core.pipeline import design
from gcs_core.project import load_project
from gcs_core.simulation import RunSet, parse_scenario, simulate_batch
from gcs_core.simulation import kernel
from gcs_core.stability import analyze_model, loop_kernels
from gcs_core.stability.charpoly import closed_loop_poles_poly
from gcs_core.stability.poles import closed_loop_poles

from stability_helpers import make_model

FIELDS = ("stable", "max_real_pole", "gm_low_db", "gm_high_db", "k_low", "k_high", "omega_gm_low",
          "omega_gm_high", "pm_deg", "omega_pm", "delay_margin_s", "omega_dm", "bend_peak_db",
          "bend_peak_omega", "bend_pm_deg", "bend_class", "poles", "poles_hidden", "omega")


def _varied(n=60):
    """n instants whose coefficients vary (every split boundary falls between different rows)."""
    s = np.linspace(0.0, 1.0, n)
    return make_model(2.5 + s, -4.5 + s, 2.0 + 0.5 * s, np.where(s < 0.3, 0.0, 0.7), 1.1 + 0.2 * s,
                      actuator=(40, 0.7, 0.02), gyro=(100, 0.5),
                      modes=[(25, 0.002, 3.0, -0.05, 0.01), (60, 0.01, 1.0, 0.02, -0.01)],
                      notch=(30, 0.05, 0.5))


def _synthetic(synthetic_project):
    return loop_model_from_design(design(load_project(synthetic_project(n_modes=2))))


def _split_as(monkeypatch, split, cpus=2):
    monkeypatch.setattr(threads, "SPLIT", split)
    monkeypatch.setattr(threads, "MIN_PART", 1)  # split even the small kernel calls
    monkeypatch.setattr(threads, "n_cpus", lambda: cpus)  # also on a one-CPU machine


def _run(model, monkeypatch, split, cpus=2):
    _split_as(monkeypatch, split, cpus)
    return analyze_model(model)


def _assert_same(a, b):
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    for f in ("omega", "rational", "phase_deg", "lnmag", "arg_rational"):
        np.testing.assert_array_equal(getattr(a.grid, f), getattr(b.grid, f), err_msg=f"grid.{f}")
    for kind in ("phase", "gain"):
        x, y = getattr(a.crossings, kind), getattr(b.crossings, kind)
        for f in ("instant", "omega", "gain_db", "phase_deg"):
            np.testing.assert_array_equal(getattr(x, f), getattr(y, f), err_msg=f"{kind}.{f}")


@pytest.mark.parametrize("make, cpus", [(lambda sp: _varied(), 2), (lambda sp: _varied(), 3),
                                        (lambda sp: _varied(3), 2), (_synthetic, 2)],
                         ids=["varied-60", "varied-60-three-parts", "varied-3", "synthetic-2-modes"])
def test_split_is_bit_identical_to_one_thread(make, cpus, synthetic_project, monkeypatch):
    model = make(synthetic_project)
    split, one = _run(model, monkeypatch, True, cpus), _run(model, monkeypatch, False)
    _assert_same(split, one)
    assert split.crossings.phase.omega.size > 0 and split.crossings.gain.omega.size > 0
    poles, hidden = closed_loop_poles_poly(model)
    np.testing.assert_array_equal(split.poles, poles)
    np.testing.assert_array_equal(split.poles_hidden, hidden)
    eig, eig_hidden = closed_loop_poles(model, split.loop)
    for i in range(model.n):
        np.testing.assert_allclose(np.sort_complex(poles[i]), np.sort_complex(eig[i]), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(np.sort_complex(poles[i][hidden[i]]), np.sort_complex(eig[i][eig_hidden[i]]),
                                   rtol=1e-9, atol=1e-9)


def test_split_runs_the_second_half_on_a_worker_thread(monkeypatch):
    """The split path really hands work to another thread (the test above is not vacuous)."""
    seen = set()
    real = loop_kernels.grid_rows

    def spy(*args):
        seen.add(threading.get_ident())
        return real(*args)

    monkeypatch.setattr(loop_kernels, "grid_rows", spy)
    _run(_varied(), monkeypatch, True)
    assert len(seen) == 2 and threading.get_ident() in seen


def test_concurrent_analyses_agree(monkeypatch):
    """Analyses from several threads at once (as the app's worker does) share the pool safely."""
    model = _varied()
    ref = _run(model, monkeypatch, False)
    monkeypatch.setattr(threads, "SPLIT", True)
    out = [None] * 4

    def work(j):
        out[j] = analyze_model(model)

    ts = [threading.Thread(target=work, args=(j,)) for j in range(4)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    for r in out:
        _assert_same(r, ref)


def _batch(synthetic_project, n_runs=12):
    """A dispersed-plant batch (per-run matrices) with a gust, faults and a saturating nozzle."""
    design_result = design(load_project(synthetic_project({"controller": {"sample_s": 0.01}})))
    sc = parse_scenario({"name": "b", "reference": {"type": "step", "amplitude_deg": 1.0, "start_s": 0.05},
                         "frozen_time_s": 55.0, "duration_s": 1.0,
                         "wind": {"gust": {"speed_mps": 100.0, "half_length_m": 100.0, "at_s": 0.1}},
                         "sensor_faults": [{"sensor": "rate_gyro", "kind": "noise", "value": 0.01, "sample_hz": 500.0, "seed": 2}]})
    runs = RunSet.from_arrays(M_alpha_scale=np.linspace(0.8, 1.2, n_runs), gust_scale=np.linspace(0.2, 1.0, n_runs),
                              actuator_delay_scale=np.linspace(0.5, 1.5, n_runs), seed=np.arange(n_runs))
    return design_result, sc, runs


@pytest.mark.parametrize("cpus", [2, 3])
def test_simulation_split_is_bit_identical_to_one_thread(synthetic_project, monkeypatch, cpus):
    design_result, sc, runs = _batch(synthetic_project)
    _split_as(monkeypatch, False)
    one = simulate_batch(design_result, sc, runs)
    seen = set()
    real = kernel.advance

    def spy(r0, r1, *args):
        seen.add((threading.get_ident(), r0, r1))
        return real(r0, r1, *args)

    monkeypatch.setattr(kernel, "advance", spy)
    _split_as(monkeypatch, True, cpus)  # parts of ≥ kernel.MIN_RUNS_PER_THREAD = 4 of the 12 runs
    split = simulate_batch(design_result, sc, runs)
    parts = {(r0, r1) for _, r0, r1 in seen}  # per segment: the same parts, one on another thread
    assert len(parts) == cpus and len({t for t, _, _ in seen}) >= 2 and threading.get_ident() in {t for t, _, _ in seen}
    assert one.time_saturated.max() > 0
    for name, arr in one.signals.items():
        np.testing.assert_array_equal(split[name], arr, err_msg=name)
    for f in ("max_nozzle", "max_nozzle_rate", "time_saturated", "diverged", "diverged_at"):
        np.testing.assert_array_equal(getattr(split, f), getattr(one, f), err_msg=f)


def test_split_parts_cover_every_item_once(monkeypatch):
    """Contiguous parts, at most one per CPU, each of at least ``min_part`` items, in order."""
    monkeypatch.setattr(threads, "SPLIT", True)
    for cpus, n, min_part, parts in ((2, 63, 32, 1), (2, 64, 32, 2), (4, 100, 32, 3), (4, 1000, 32, 4),
                                     (3, 8, 4, 2), (1, 1000, 1, 1)):
        monkeypatch.setattr(threads, "n_cpus", lambda c=cpus: c)
        out = threads.split(n, lambda a, b: (a, b), min_part)
        assert len(out) == parts and out[0][0] == 0 and out[-1][1] == n
        assert all(x[1] == y[0] for x, y in zip(out, out[1:]))
        assert parts == 1 or min(b - a for a, b in out) >= min_part


def test_no_numba_threading_layer_is_loaded():
    """Neither the analysis nor a batched simulation starts a numba threading layer (OpenMP,
    TBB): nothing like OMP_WAIT_POLICY has to be set at the process entry points."""
    code = ("import numba, numpy as np\n"
            "from dataclasses import replace\n"
            "from gcs_core import design, load_project\n"
            "from gcs_core.samples import sample_path\n"
            "from gcs_core.simulation import RunSet, parse_scenarios, simulate_batch\n"
            "from gcs_core.stability import analyze\n"
            "design_result = design(load_project(sample_path('vls_pitch')))\n"
            "analyze(design_result)\n"
            "sc = parse_scenarios(design_result.project)[0]\n"
            "runs = RunSet.from_arrays(gust_scale=np.linspace(0.5, 1, 16))\n"
            "simulate_batch(design_result, replace(sc, t1=sc.t0 + 0.2), runs)\n"
            "try:\n"
            "    print('layer', numba.threading_layer())\n"
            "except ValueError:\n"
            "    print('no threading layer')\n")
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[-2] == "no threading layer"


@pytest.mark.parametrize("cpus", [1, 2, 3])
def test_map_rows_of_a_batched_linalg_call_is_the_whole_call(monkeypatch, cpus):
    """Rows split over the threads give the batched call's result, bit for bit, real and complex
    parts joined as complex (eigvals returns real for a part whose eigenvalues are all real)."""
    monkeypatch.setattr(threads, "n_cpus", lambda: cpus)
    rng = np.random.default_rng(7)
    A = rng.normal(size=(300, 6, 6))
    A[:150] = A[:150] + np.swapaxes(A[:150], 1, 2)  # symmetric: real eigenvalues in the first part
    whole = np.linalg.eigvals(A)
    split = threads.map_rows(np.linalg.eigvals, A, min_part=64)
    assert split.dtype == complex and split.shape == whole.shape
    np.testing.assert_array_equal(split, whole.astype(complex))
    b = rng.normal(size=(300, 6))
    np.testing.assert_array_equal(threads.map_rows(np.linalg.solve, A, b[:, :, None]),
                                  np.linalg.solve(A, b[:, :, None]))


def _blas_threads_after_pool(env_value):
    """The thread counts of the BLAS libraries (threadpoolctl) in a fresh process, before and after
    the core's pool starts, with ``GCS_BLAS_THREADS`` set to ``env_value`` (None: unset), printed as
    the JSON pair [before, after]."""
    code = ("import json\n"
            "from threadpoolctl import threadpool_info\n"
            "import numpy, scipy.linalg\n"
            "from gcs_core import threads\n"
            "def counts():\n"
            "    return sorted(i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas')\n"
            "before = counts()\n"
            "threads.pool()\n"
            "print(json.dumps([before, counts()]))\n")
    env = {k: v for k, v in os.environ.items()
           if k not in ("GCS_BLAS_THREADS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    if env_value is not None:
        env["GCS_BLAS_THREADS"] = env_value
    root = Path(__file__).resolve().parents[2]
    return subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=120,
                          env=env)


@pytest.mark.parametrize("env_value, expected", [(None, 1), ("1", 1), ("2", 2), (" 3 ", 3), ("keep", None)])
def test_the_pool_limits_the_blas_threads(env_value, expected):
    """numpy's and scipy's OpenBLAS start with a thread per CPU; when the core's pool starts they are
    limited to GCS_BLAS_THREADS (default 1), and "keep" leaves them as they were."""
    out = _blas_threads_after_pool(env_value)
    assert out.returncode == 0, out.stderr
    before, after = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(before) >= 1 and len(before) == len(after)
    if expected is None:
        assert after == before
    else:
        assert after == [expected] * len(after)


@pytest.mark.parametrize("env_value", ["0", "-1", "two", ""])
def test_a_bad_blas_thread_limit_is_a_one_line_error(env_value):
    out = _blas_threads_after_pool(env_value)
    assert out.returncode != 0
    last = out.stderr.strip().splitlines()[-1]
    assert last == (f"gcs_core.errors.InputError: environment: GCS_BLAS_THREADS: {env_value!r} is not a whole "
                    "number ≥ 1 (BLAS threads) or 'keep'")


def test_the_cli_refuses_a_bad_blas_thread_limit_with_exit_2(tmp_path):
    env = {**os.environ, "GCS_BLAS_THREADS": "two"}
    out = subprocess.run([sys.executable, "-m", "gcs_core.cli", "analyze", "vls_pitch", "--out", str(tmp_path / "o")],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "gcs: error: environment: GCS_BLAS_THREADS: 'two' is not a whole number ≥ 1 (BLAS threads) or 'keep'"]
    assert not (tmp_path / "o").exists()
