"""Small synthetic Monte Carlo projects shared by the Monte Carlo tests."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from synthetic import write_project  # noqa: E402

#: A short time-varying window with a gust: 1.5 s at 2 ms = 750 steps per run.
SCENARIO = {"name": "window", "reference": {"type": "step", "amplitude_deg": 0.5, "start_s": 50.1},
            "t_start_s": 50.0, "t_end_s": 51.5,
            "wind": {"profile": {"peak_mps": 20.0, "peak_altitude_m": 3000.0},
                     "gust": {"speed_mps": 9.0, "half_length_m": 60.0, "at_s": 50.3}}}

DISPERSIONS = {
    "M_alpha": {"dist": "normal", "sigma": 0.1},
    "M_beta": {"dist": "uniform", "low": 0.9, "high": 1.1},
    "M_q": {"dist": "uniform", "low": 0.8, "high": 1.2},
    "Z_alpha": {"dist": "normal", "sigma": 0.05},
    "Z_beta": {"dist": "normal", "sigma": 0.05},
    "actuator_omega": {"dist": "uniform", "low": 0.9, "high": 1.1},
    "actuator_delay": {"dist": "uniform", "low": 0.8, "high": 1.2},
    "time_shift_s": {"dist": "normal", "sigma": 1.0},
    "wind_profile": {"dist": "uniform", "low": 0.5, "high": 1.5},
    "gust_speed": {"dist": "normal", "sigma": 0.2, "truncate_sigma": 3.0},
    "gust_time_s": {"dist": "uniform", "low": -0.1, "high": 0.1},
    "gyro_bias_deg_s": {"dist": "normal", "sigma": 0.05},
}


def mc_project(folder, runs=6, chunk_size=2, seed=11, dispersions=None, scenario=None, **extra):
    """Path of a stable synthetic project (no bending) with a ``montecarlo`` section; ``scenario``
    replaces keys of :data:`SCENARIO`."""
    mc = {"runs": runs, "seed": seed, "chunk_size": chunk_size,
          "dispersions": DISPERSIONS if dispersions is None else dispersions}
    mc.update(extra)
    return write_project(folder, overrides={"analysis.bending_modes": False,
                                            "scenarios": [dict(SCENARIO, **(scenario or {}))], "montecarlo": mc})


def assert_same_columns(a: dict, b: dict, rtol=0.0):
    """Every column equal (NaN = NaN); floats within ``rtol`` (0: bitwise)."""
    import numpy as np

    assert list(a) == list(b)
    for k in a:
        x, y = np.asarray(a[k]), np.asarray(b[k])
        assert x.shape == y.shape, k
        if x.dtype.kind == "f" or y.dtype.kind == "f":
            np.testing.assert_allclose(x.astype(float), y.astype(float), rtol=rtol, atol=0, equal_nan=True,
                                       err_msg=k)
        else:
            np.testing.assert_array_equal(x, y, err_msg=k)
