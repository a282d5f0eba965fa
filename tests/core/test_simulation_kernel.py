"""The compiled step loop (numba kernel) against the numpy reference loop.

Oracle: ``simulate_batch(..., engine="numpy")`` (``simulation/reference.py``), the loop
vectorised over runs (same discrete matrices, same arithmetic).  Every feature of the step is
exercised on a few hundred steps: delay line (whole and fractional steps, per-run), nozzle
rate/position limits with the stop, dead zone + backlash, ideal actuator, sampled controller,
biases and every sensor fault, per-run plant matrices, divergence, decimated recording, and runs
split over two threads (≥ 8 runs).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs_core.simulation import RunSet, parse_scenario, simulate_batch
from gcs_core.simulation import kernel

from sim_helpers import RIGID_IDEAL, design_of

GUST = {"gust": {"speed_mps": 100.0, "half_length_m": 100.0, "at_s": 0.1}}
FAULTS = [{"sensor": "attitude", "kind": "scale", "value": 0.1, "from_s": 0.2},
          {"sensor": "attitude", "kind": "noise", "value": 0.01, "sample_hz": 500.0, "from_s": 0.0, "seed": 5},
          {"sensor": "rate_gyro", "kind": "bias", "value": 0.3, "from_s": 0.1},
          {"sensor": "rate_gyro", "kind": "drift", "value": 0.5, "from_s": 0.15},
          {"sensor": "rate_gyro", "kind": "stuck", "from_s": 0.5}]


CHAIN = [{"type": "notch", "omega_rad_s": 24.0, "zeta_zero": 0.02, "zeta_pole": 0.5},
         {"type": "lead_lag", "omega_zero_rad_s": 4.0, "omega_pole_rad_s": 12.0},
         {"type": "lowpass", "omega_rad_s": 40.0, "zeta": 0.6}]


def _scenario(ref_deg=0.5, wind=None, faults=None, duration=0.8, dt=0.002, t_frozen=55.0):
    sc = {"name": "k", "reference": {"type": "step", "amplitude_deg": ref_deg, "start_s": 0.05},
          "frozen_time_s": t_frozen, "duration_s": duration, "dt_s": dt}
    if wind:
        sc["wind"] = wind
    if faults:
        sc["sensor_faults"] = faults
    return parse_scenario(sc)


CASES = [
    # name, project overrides, scenario kwargs, RunSet fields, simulate_batch kwargs
    ("gust saturates, rate limit", {}, dict(wind=GUST), dict(gust_scale=[1.0, 0.3]), {}),
    ("dead zone + backlash", {"actuator.dead_zone_deg": 0.05, "actuator.backlash_deg": 0.1},
     dict(wind=GUST), dict(gust_scale=[0.5, 0.2]), {}),
    ("fractional per-run delays", {}, dict(ref_deg=2.0), dict(actuator_delay_scale=[1.0, 1.37, 0.5]), {}),
    ("sampled controller, per-run delay", {"controller": {"sample_s": 0.01}}, dict(wind=GUST),
     dict(actuator_delay_scale=[1.0, 1.5]), {}),
    ("sampled controller: notch, compute delay, anti-alias, 8 runs",
     {"filters": [{"type": "notch", "omega_rad_s": 24.0, "zeta_zero": 0.01, "zeta_pole": 0.5}],
      "controller": {"sample_s": 0.02, "compute_delay_s": 0.005,
                     "anti_alias": {"rate_gyro": {"omega_rad_s": 90.0, "zeta": 0.7},
                                    "attitude": {"omega_rad_s": 60.0}}}},
     dict(wind=GUST, faults=FAULTS), dict(gust_scale=np.linspace(0.2, 1.0, 8), gyro_bias=np.linspace(0, 1e-3, 8)), {}),
    ("continuous chain: notch, lead-lag, low-pass", {"filters": CHAIN}, dict(wind=GUST, faults=FAULTS),
     dict(gust_scale=[1.0, 0.4]), {}),
    ("sampled chain: notch, lead-lag (first order), low-pass", {"filters": CHAIN, "controller": {"sample_s": 0.01}},
     dict(wind=GUST), dict(gust_scale=[1.0, 0.4]), {}),
    ("sensor faults and biases", {}, dict(faults=FAULTS),
     dict(fault_scale=[1.0, 2.0], seed=[3, 4], gyro_bias=[0.0, 1e-3], attitude_bias=[2e-4, 0.0]), {}),
    ("ideal actuator, rigid", RIGID_IDEAL, dict(ref_deg=5.0, wind=GUST), dict(gust_scale=[1.0, 0.1]), {}),
    ("dispersed plant, 8 runs (two threads)", {}, dict(wind=GUST),
     dict(M_alpha_scale=np.linspace(0.8, 1.2, 8), bend_omega_scale=np.linspace(0.9, 1.1, 8),
          actuator_omega_scale=np.linspace(0.9, 1.1, 8), gust_scale=np.linspace(0.2, 1.0, 8)), {}),
    ("divergence", {}, dict(duration=1.5), dict(M_alpha_scale=[1.0, 40.0, 60.0]), {}),
    ("decimated recording", {}, dict(wind=GUST), dict(gust_scale=[1.0, 0.5]), dict(record_step_s=0.01)),
]


@pytest.mark.parametrize("name, overrides, scen_kw, runs_kw, kw", CASES, ids=[c[0] for c in CASES])
def test_kernel_equals_the_numpy_reference_loop(synthetic_project, name, overrides, scen_kw, runs_kw, kw):
    design_result = design_of(synthetic_project(overrides))
    sc = _scenario(**scen_kw)
    runs = RunSet.from_arrays(**runs_kw)
    fast = simulate_batch(design_result, sc, runs, engine="numba", **kw)
    ref = simulate_batch(design_result, sc, runs, engine="numpy", **kw)
    assert fast.t_s.shape == ref.t_s.shape and fast.warnings == ref.warnings
    for sig, arr in ref.signals.items():
        scale = max(1.0, float(np.max(np.abs(arr))))
        np.testing.assert_allclose(fast[sig], arr, rtol=0, atol=1e-12 * scale, err_msg=sig)
    np.testing.assert_allclose(fast.max_nozzle, ref.max_nozzle, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(fast.max_nozzle_rate, ref.max_nozzle_rate, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(fast.time_saturated, ref.time_saturated)
    np.testing.assert_array_equal(fast.diverged, ref.diverged)
    np.testing.assert_array_equal(fast.diverged_at, ref.diverged_at)  # NaN where not diverged
    # the case is not vacuous: the feature it names is active
    if "saturates" in name or "ideal" in name:
        assert ref.time_saturated[0] > 0
    if name == "divergence":
        assert ref.diverged[1:].all() and not ref.diverged[0]
    if "threads" in name:
        assert runs.n >= 2 * kernel.MIN_RUNS_PER_THREAD and runs.plant_dispersed


def test_unknown_engine_is_an_input_error(synthetic_project):
    from gcs_core.errors import InputError

    design_result = design_of(synthetic_project())
    with pytest.raises(InputError, match="engine"):
        simulate_batch(design_result, _scenario(duration=0.01), engine="fortran")


@pytest.mark.parametrize("i, L, expected", [(-1, 5, 4), (-5, 5, 0), (0, 5, 0), (4, 5, 4), (5, 5, 0), (9, 5, 4)])
def test_ring_buffer_wrap(i, L, expected):
    assert kernel._wrap(i, L) == expected == i % L


def test_numba_cache_goes_to_numba_cache_dir(tmp_path):
    """A read-only install writes its cache to NUMBA_CACHE_DIR (or numba's user cache dir): a
    fresh process compiles a kernel function into that folder, a second one loads it from there."""
    code = ("import sys; from gcs_core.simulation import kernel as K; assert K._wrap(-1, 3) == 2; "
            "print(sum(K._wrap.stats.cache_hits.values()))")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    root = Path(__file__).resolve().parents[2]
    hits = []
    for _ in range(2):
        out = subprocess.run([sys.executable, "-c", code], cwd=root, env=env, capture_output=True, text=True,
                             timeout=120)
        assert out.returncode == 0, out.stderr
        hits.append(int(out.stdout.split()[-1]))
    assert hits == [0, 1]
    assert any(p.name.startswith("kernel._wrap") and p.suffix == ".nbi" for p in tmp_path.rglob("*"))
