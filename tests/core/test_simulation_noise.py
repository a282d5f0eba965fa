"""Sensor noise given as a one-sided noise density or as σ per sensor sample, independent of dt.

Oracles (closed forms): white noise of one-sided PSD S₁ = N² held over sensor samples of period
T_s has σ² = S₁/(2·T_s) per sample, the one-sided PSD S₁·sinc²(f·T_s) (≈ S₁ far below the
sensor's Nyquist frequency, ``scipy.signal.welch``'s one-sided convention), and its integral is
a random walk of variance S₁·t/2; σ per sample held over T_s integrates to σ²·T_s·t.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import welch

from gcs_core.errors import InputError
from gcs_core.project.model import validate_project_data
from gcs_core.simulation import parse_scenario, simulate_batch
from gcs_core.simulation.faults import fault_plan

from sim_helpers import design_of, sample_data, scenario_error, simulate_cli

N_RUNS = 600
T_END = 4.0


def _noise(fault, dt, n_runs=N_RUNS, t_end=T_END, sample_s=None):
    sc = parse_scenario({"name": "n", "reference": {"type": "none"}, "frozen_time_s": 10.0, "duration_s": t_end,
                         "sensor_faults": [fault]})
    t = np.arange(int(round(t_end / dt)) + 1) * dt
    plan = fault_plan(sc.faults, t, np.ones(n_runs), np.arange(n_runs), sample_s=sample_s)
    return t, plan.additive[sc.faults[0].sensor]


N_DEG = 0.02  # deg/s/√Hz
DENSITY = {"sensor": "rate_gyro", "kind": "noise", "noise_density_deg_s_rthz": N_DEG}


@pytest.mark.parametrize("dt", [0.001, 0.002, 0.005])
def test_noise_density_psd_and_random_walk_do_not_depend_on_dt(dt):
    N = np.deg2rad(N_DEG)
    t, n = _noise(DENSITY, dt)
    # per-sample variance of the band-limited white noise: S₁/(2·dt) (it must grow as dt shrinks)
    assert np.var(n) == pytest.approx(N**2 / (2 * dt), rel=0.03)
    # one-sided PSD at low frequency: S₁ = N², whatever dt
    f, p = welch(n, fs=1.0 / dt, nperseg=256, axis=-1)
    low = (f > f[1]) & (f < 10.0)  # the first bins carry the window's leakage of the mean removal
    assert np.mean(p[:, low]) == pytest.approx(N**2, rel=0.05)
    # the integral is a random walk of variance S₁·t/2
    walk = np.cumsum(n, axis=1) * dt
    for tt in (1.0, T_END):
        k = int(round(tt / dt))
        assert np.var(walk[:, k - 1]) == pytest.approx(N**2 * tt / 2, rel=0.17)


@pytest.mark.parametrize("dt", [0.001, 0.002, 0.004])
def test_sigma_per_sensor_sample_gives_the_same_signal_at_every_dt(dt):
    """σ per sample at 50 Hz: the same realisation on every step grid, variance σ², integral
    variance σ²·T_s·t."""
    fault = {"sensor": "attitude", "kind": "noise", "value": 0.01, "sample_hz": 50.0, "seed": 3}
    sigma, Ts = np.deg2rad(0.01), 0.02
    t, n = _noise(fault, dt)
    t_ref, n_ref = _noise(fault, 0.001)
    common = np.rint(t / 0.001).astype(int)
    np.testing.assert_array_equal(n, n_ref[:, common])
    assert np.var(n) == pytest.approx(sigma**2, rel=0.03)
    walk = np.cumsum(n, axis=1) * dt
    k = int(round(T_END / dt))
    assert np.var(walk[:, k - 1]) == pytest.approx(sigma**2 * Ts * T_END, rel=0.17)


def test_density_held_at_the_sensor_rate_keeps_the_density():
    """A density with sample_hz = 100: σ² = S₁·f_s/2 per sample and the low-frequency PSD S₁ on
    any step grid (the held sequence's PSD is S₁·sinc²(f/f_s))."""
    N = np.deg2rad(N_DEG)
    for dt in (0.001, 0.005):
        t, n = _noise({**DENSITY, "sample_hz": 100.0}, dt)
        assert np.var(n) == pytest.approx(N**2 * 100.0 / 2, rel=0.03)
        f, p = welch(n, fs=1.0 / dt, nperseg=256, axis=-1)
        sel = (f > f[1]) & (f < 30.0)
        model = N**2 * np.sinc(f[sel] / 100.0) ** 2
        assert np.mean(p[:, sel], axis=0) == pytest.approx(model, rel=0.12)


def test_density_defaults_to_the_controller_rate(synthetic_project):
    """With a sampled controller and no sample_hz, the noise is held over the controller period."""
    dr = design_of(synthetic_project({"controller": {"sample_s": 0.01}}))
    sc = parse_scenario({"name": "n", "reference": {"type": "none"}, "frozen_time_s": 50.0, "duration_s": 2.0,
                         "sensor_faults": [DENSITY]})
    sim = simulate_batch(dr, sc)
    t, n = _noise(DENSITY, sim.dt, n_runs=1, t_end=2.0, sample_s=0.01)
    held = n[0].reshape(-1)[:-1].reshape(-1, int(round(0.01 / sim.dt)))
    assert np.all(held == held[:, :1])  # constant over each controller period
    assert np.var(n) == pytest.approx(np.deg2rad(N_DEG) ** 2 / (2 * 0.01), rel=0.3)


# ---- bad input: one line, naming the key --------------------------------------------------
def _sample_with_fault(fault):
    d = sample_data()
    d["scenarios"][4]["sensor_faults"] = [fault]
    return d


@pytest.mark.parametrize("fault, key", [
    ({"sensor": "rate_gyro", "kind": "noise", "noise_density_deg_s_rthz": -0.01},
     "scenarios[4].sensor_faults[0].noise_density_deg_s_rthz"),
    ({"sensor": "attitude", "kind": "noise", "noise_density_deg_rthz": -1.0},
     "scenarios[4].sensor_faults[0].noise_density_deg_rthz"),
    ({"sensor": "rate_gyro", "kind": "noise", "value": 0.01, "sample_hz": 0.0},
     "scenarios[4].sensor_faults[0].sample_hz"),
])
def test_negative_density_or_rate_is_a_one_line_error_at_load(fault, key):
    with pytest.raises(InputError) as err:
        validate_project_data(_sample_with_fault(fault), "vls_pitch.json")
    msg = str(err.value)
    assert "\n" not in msg and key in msg and msg.startswith("vls_pitch.json")


@pytest.mark.parametrize("fault, key, why", [
    ({"sensor": "rate_gyro", "kind": "noise", "noise_density_deg_s_rthz": -0.01},
     "sensor_faults[0].noise_density_deg_s_rthz", "must be ≥ 0"),
    ({"sensor": "rate_gyro", "kind": "noise", "noise_density_deg_rthz": 0.01},
     "sensor_faults[0].noise_density_deg_rthz", "noise_density_deg_s_rthz"),
    ({"sensor": "rate_gyro", "kind": "noise", "value": 0.01}, "sensor_faults[0].sample_hz", "σ per sensor sample"),
    ({"sensor": "rate_gyro", "kind": "noise", "value": 0.01, "noise_density_deg_s_rthz": 0.01},
     "sensor_faults[0]", "exactly one"),
    ({"sensor": "rate_gyro", "kind": "bias", "value": 0.01, "sample_hz": 10.0}, "sensor_faults[0].sample_hz",
     "only a 'noise' fault"),
])
def test_bad_noise_entries_are_one_line_errors(fault, key, why):
    msg = scenario_error({"sensor_faults": [fault]})
    assert f"key 'scenarios[0].{key}'" in msg and why in msg


def test_sensor_rate_above_the_integration_rate_is_an_error(synthetic_project):
    dr = design_of(synthetic_project())
    sc = parse_scenario({"name": "n", "reference": {"type": "none"}, "frozen_time_s": 50.0, "duration_s": 1.0,
                         "sensor_faults": [{"sensor": "rate_gyro", "kind": "noise", "value": 0.01,
                                            "sample_hz": 2000.0}]})
    with pytest.raises(InputError, match=r"sensor_faults\[0\]\.sample_hz.*2000 Hz, above the integration rate"):
        simulate_batch(dr, sc)


def test_cli_exits_2_on_a_negative_density(tmp_path, capsys):
    data = sample_data()
    data["scenarios"][4]["sensor_faults"] = [{"sensor": "rate_gyro", "kind": "noise",
                                              "noise_density_deg_s_rthz": -0.01}]
    code, err = simulate_cli(data, tmp_path, capsys)
    assert code == 2 and "noise_density_deg_s_rthz" in err and len(err.strip().splitlines()) == 1
