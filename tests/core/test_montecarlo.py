"""Monte Carlo: sampling, statistics, Wilson interval, dispersed margins, reproducibility,
cancel/resume, replay, the simulator's per-run M_q/Z/bias fields, CLI (docs/montecarlo.md)."""

from __future__ import annotations

import json
import threading
from dataclasses import replace

import numpy as np
import pytest
from montecarlo_helpers import assert_same_columns, mc_project
from scipy.special import ndtri

from gcs_core.cli import main
from gcs_core.montecarlo import (DISPERSIONS, column_label, column_statistics, column_unit, dispersed_margins,
                                 display_unit, histogram_bins, histogram_data, load_results, montecarlo_settings,
                                 parse_spec, replay, run_montecarlo, runset_for, sample_runs, scatter_data,
                                 select_scenario, wilson_interval)
from gcs_core.pipeline import design
from gcs_core.project import load_project
from gcs_core.simulation import RunSet, parse_scenario, simulate_batch
from gcs_core.stability import analyze


@pytest.fixture(scope="module")
def mc(tmp_path_factory):
    """(project, design, in-process result with chunk_size 2) shared by the module."""
    folder = tmp_path_factory.mktemp("mc")
    project = load_project(mc_project(folder, runs=6, chunk_size=2))
    res = design(project)
    return project, res, run_montecarlo(project, design_result=res)


# ---- Wilson interval and statistics ------------------------------------------------------
Z95 = float(ndtri(0.975))


@pytest.mark.parametrize("k, n, low, high", [
    (10, 10, 10 / (10 + Z95**2), 1.0),               # all successes: low = n/(n + z²)
    (0, 10, 0.0, Z95**2 / (10 + Z95**2)),             # none: high = z²/(n + z²)
    (50, 100, 0.5 - Z95 * np.sqrt(0.25 / 100 + Z95**2 / 40000) / (1 + Z95**2 / 100),
     0.5 + Z95 * np.sqrt(0.25 / 100 + Z95**2 / 40000) / (1 + Z95**2 / 100)),  # symmetric around 1/2
])
def test_wilson_closed_form(k, n, low, high):
    lo, hi = wilson_interval(k, n, 0.95)
    assert lo == pytest.approx(low, abs=1e-14) and hi == pytest.approx(high, abs=1e-14)


def test_wilson_covers_at_the_nominal_rate():
    """Invariant: the score interval inverts the score test: at p = ci bound, |p̂ − p|/√(p(1−p)/n) = z."""
    k, n = 37, 120
    for p in wilson_interval(k, n, 0.9):
        assert abs(k / n - p) / np.sqrt(p * (1 - p) / n) == pytest.approx(float(ndtri(0.95)), rel=1e-12)


def test_column_statistics_against_numpy():
    v = np.random.default_rng(1).normal(3.0, 2.0, 501)
    v[[3, 7]] = [np.inf, np.nan]
    s = column_statistics(v)
    f = v[np.isfinite(v)]
    assert s["n"] == 501 and s["n_finite"] == 499
    assert s["mean"] == np.mean(f) and s["std"] == np.std(f, ddof=1)
    for p in (1, 5, 50, 95, 99):
        assert s[f"p{p}"] == np.percentile(f, p)
    h = histogram_data({"x": v}, "x", bins=12)
    assert h.counts.sum() == 499 and h.n_nonfinite == 2 and np.array_equal(h.counts, np.histogram(f, 12)[0])


@pytest.mark.parametrize("n, bins", [
    (0, 5), (1, 5), (8, 5),        # ⌈2·2⌉ = 4 → at least 5
    (30, 7),                       # ⌈2·3.107⌉
    (100, 10),                     # ⌈2·4.642⌉
    (1000, 20),                    # 2·10 exactly
    (5000, 35),                    # ⌈2·17.10⌉
    (10**5, 40),                   # ⌈92.8⌉ → at most 40
])
def test_histogram_bins_rice_rule(n, bins):
    assert histogram_bins(n) == bins


def test_histogram_default_bins_follow_the_finite_count():
    v = np.r_[np.random.default_rng(2).normal(size=100), [np.inf] * 900]
    h = histogram_data({"x": v}, "x")
    assert h.counts.size == 10 and h.counts.sum() == 100 and h.n_nonfinite == 900


@pytest.mark.parametrize("column, unit, shown, label", [
    ("max_nozzle_deg", "deg", ("deg", 1.0), "max |nozzle deflection| [deg]"),
    ("max_nozzle_rate_deg_s", "deg/s", ("deg/s", 1.0), "max |nozzle rate| [deg/s]"),
    ("min_gm_low_db", "dB", ("dB", 1.0), "min gm_low [dB]"),
    ("overshoot_pct", "%", ("%", 1.0), "overshoot [%]"),
    ("min_delay_margin_s", "s", ("ms", 1e3), "min delay margin [ms]"),
    ("max_q_alpha", "Pa·rad", ("Pa·rad", 1.0), "max |q·α| [Pa·rad]"),
    ("M_alpha_factor", "factor", ("factor", 1.0), "M_alpha_factor [factor]"),
    ("gyro_bias_deg_s", "deg/s", ("deg/s", 1.0), "gyro_bias_deg_s [deg/s]"),
    ("run_seed", "", ("", 1.0), "run_seed [–]"),
])
def test_column_units_from_the_names(column, unit, shown, label):
    assert column_unit(column) == unit and display_unit(column) == shown and column_label(column) == label


OFFSET_UNITS = {"time_shift_s": "s", "gust_time_s": "s", "gyro_bias_deg_s": "deg/s", "attitude_bias_deg": "deg"}


def test_every_input_column_has_a_unit():
    """Each dispersion's CSV column carries its unit in its name: factors, and the offsets' units."""
    for key, (_, kind, _, col) in DISPERSIONS.items():
        assert column_unit(col) == ("factor" if kind == "factor" else OFFSET_UNITS[key]), col


# ---- dispersion sampling -----------------------------------------------------------------
def test_sampling_moments(tmp_path):
    disp = {"M_alpha": {"dist": "normal", "sigma": 0.1},
            "M_beta": {"dist": "uniform", "low": 0.8, "high": 1.1},
            "gust_speed": {"dist": "normal", "mean": 1.2, "sigma": 0.3, "truncate_sigma": 2.0},
            "gyro_bias_deg_s": {"dist": "normal", "sigma": 0.05}}
    spec = parse_spec(load_project(mc_project(tmp_path, runs=4000, dispersions=disp)))
    n = 4000
    draws = sample_runs(spec, np.arange(n))
    for d in spec.dispersions:
        v = draws[d.key]
        m, s = d.dist.expected_mean, d.dist.expected_std
        assert abs(np.mean(v) - m) < 4 * s / np.sqrt(n), d.key
        assert abs(np.std(v, ddof=1) / s - 1) < 4 * np.sqrt(0.5 / n) * 2, d.key
    assert draws["M_beta"].min() >= 0.8 and draws["M_beta"].max() <= 1.1
    g = draws["gust_speed"]
    assert g.min() >= 1.2 - 0.6 and g.max() <= 1.2 + 0.6   # truncated at ±2σ
    # a run's values depend on (seed, run) only, and not on the other dispersions
    one = sample_runs(spec, [1234])
    assert one["M_alpha"][0] == draws["M_alpha"][1234]
    spec2 = parse_spec(load_project(mc_project(tmp_path / "b", dispersions={"M_alpha": disp["M_alpha"]})))
    spec2 = replace(spec2, seed=spec.seed)
    assert sample_runs(spec2, [1234])["M_alpha"][0] == draws["M_alpha"][1234]


def test_gust_factor_is_the_gusts_own(tmp_path):
    disp = {"wind_profile": {"dist": "uniform", "low": 0.5, "high": 1.5},
            "gust_speed": {"dist": "uniform", "low": 0.5, "high": 1.5}}
    spec = parse_spec(load_project(mc_project(tmp_path, dispersions=disp)))
    rs, inputs = runset_for(spec, np.arange(20))
    np.testing.assert_allclose(rs.wind_scale * rs.gust_scale, inputs["gust_speed_factor"], rtol=1e-15)
    np.testing.assert_array_equal(rs.wind_scale, inputs["wind_profile_factor"])


# ---- the simulator fields added for Monte Carlo -----------------------------------------
def test_runset_M_q_Z_scales_equal_a_scaled_database(mc):
    _, res, _ = mc
    sc = select_scenario(res.project, None)
    f = {"M_q": 1.3, "Z_alpha": 0.8, "Z_beta": 1.2}
    a = simulate_batch(res, sc, RunSet.from_arrays(1, **{f"{k}_scale": v for k, v in f.items()}))
    b = simulate_batch(replace(res, database=res.database.scaled(**f)), sc)
    n = simulate_batch(res, sc)
    np.testing.assert_allclose(a["theta"], b["theta"], rtol=0, atol=1e-12)
    assert np.max(np.abs(a["theta"] - n["theta"])) > 1e-6  # the factors do act


def test_runset_gyro_bias_equals_a_bias_fault_from_the_start(mc):
    _, res, _ = mc
    base = {"name": "b", "reference": {"type": "none"}, "t_start_s": 50.0, "t_end_s": 51.0}
    a = simulate_batch(res, parse_scenario(base), RunSet.from_arrays(1, gyro_bias=np.deg2rad(0.2)))
    b = simulate_batch(res, parse_scenario({**base, "sensor_faults": [
        {"sensor": "rate_gyro", "kind": "bias", "value": 0.2, "from_s": 50.0}]}))
    np.testing.assert_allclose(a["theta"], b["theta"], rtol=0, atol=1e-14)
    assert np.max(np.abs(a["theta"])) > 1e-5


# ---- dispersed margins against the stability analysis -----------------------------------
@pytest.mark.parametrize("fields, kw", [
    ({"M_alpha_scale": 1.2}, {"scale": {"M_alpha": 1.2}}),
    ({"M_beta_scale": 0.9, "M_q_scale": 1.5}, {"scale": {"M_beta": 0.9, "M_q": 1.5}}),
    ({"time_shift_s": 2.0}, {"time_shift_s": 2.0}),
])
def test_dispersed_margins_equal_analyze(mc, fields, kw):
    _, res, _ = mc
    runs = RunSet.from_arrays(2, **{k: [1.0 if k.endswith("scale") else 0.0, v] for k, v in fields.items()})
    mg = dispersed_margins(res, runs)
    for i, st in enumerate((analyze(res, zeros=False), analyze(res, zeros=False, **kw))):
        mins = st.minima()
        for col, name in (("min_gm_low_db", "gm_low_db"), ("min_gm_high_db", "gm_high_db"),
                          ("min_pm_deg", "pm_deg"), ("min_delay_margin_s", "delay_margin_s")):
            assert mg[col][i] == pytest.approx(mins[name][0], rel=1e-7), (col, i)
        assert mg["stable_all"][i] == bool(np.all(st.stable))
        assert mg["passes"]["all"][i] == st.passed


def test_dispersed_margins_keep_the_filter_chain_nominal(tmp_path):
    """With bending and a chain (a notch tracking mode 1, a low-pass), a run whose bending
    frequencies are dispersed or whose plant is time-shifted keeps the flight software's nominal
    chain: its margins are those of ``analyze`` with the same vehicle change (which keeps the
    chain on the nominal database at nominal time), not those of a notch that follows the
    dispersed mode."""
    from synthetic import write_project

    chain = [{"type": "notch", "omega_rad_s": {"track_mode": 1, "ratio": 1.0}, "zeta_zero": 0.05, "zeta_pole": 0.5},
             {"type": "lowpass", "omega_rad_s": 60.0, "zeta": 0.7}]
    res = design(load_project(write_project(tmp_path, overrides={"filters": chain})))
    runs = RunSet.from_arrays(3, bend_omega_scale=[1.0, 1.15, 1.0], time_shift_s=[0.0, 0.0, 1.5])
    mg = dispersed_margins(res, runs)
    refs = (analyze(res, zeros=False), analyze(res, zeros=False, scale={"bend1_omega": 1.15}),
            analyze(res, zeros=False, time_shift_s=1.5))
    for i, st in enumerate(refs):
        mins = st.minima()
        for col, name in (("min_gm_low_db", "gm_low_db"), ("min_gm_high_db", "gm_high_db"), ("min_pm_deg", "pm_deg")):
            assert mg[col][i] == pytest.approx(mins[name][0], rel=1e-7), (col, i)
    assert mg["min_gm_high_db"][1] != pytest.approx(mg["min_gm_high_db"][0], rel=1e-3)  # the dispersion matters


# ---- reproducibility, outputs ------------------------------------------------------------
def test_same_results_whatever_chunk_size_or_workers(mc):
    project, res, a = mc
    b = run_montecarlo(project, chunk_size=4, design_result=res)
    assert_same_columns(a.columns, b.columns, rtol=1e-12)
    c = run_montecarlo(project, chunk_size=3, workers=2)  # two local processes
    assert_same_columns(a.columns, c.columns, rtol=1e-12)
    assert a.complete and not a.cancelled and a.n_done == 6
    assert list(a.columns["run"]) == list(range(6))
    # the drawn inputs are written, and they are what sample_runs gives
    draws = sample_runs(a.spec, np.arange(6))
    np.testing.assert_array_equal(a.columns["M_alpha_factor"], draws["M_alpha"])


def test_summary_statistics_and_probabilities(mc):
    _, _, a = mc
    s = a.summary
    v = a.columns["max_nozzle_deg"]
    assert s["statistics"]["max_nozzle_deg"]["mean"] == np.mean(v)
    assert s["statistics"]["max_nozzle_deg"]["p95"] == np.percentile(v, 95)
    k = int(np.sum(a.columns["pass"]))
    assert s["probabilities"]["all"]["passed"] == k
    assert (s["probabilities"]["all"]["ci_low"], s["probabilities"]["all"]["ci_high"]) == wilson_interval(k, 6)
    w = s["worst_cases"]["max_nozzle_deg"][0]
    assert w["value"] == np.max(v) and w["run"] == int(np.argmax(v))
    w = s["worst_cases"]["min_gm_low_db"][0]
    assert w["value"] == np.min(a.columns["min_gm_low_db"])
    sd = scatter_data(a.columns, "M_alpha_factor", "min_gm_low_db")
    assert sd.x.size == 6 and np.array_equal(sd.passed, a.columns["pass"])


def test_replay_reproduces_the_worst_run(mc):
    project, res, a = mc
    run = a.summary["worst_cases"]["max_attitude_error_deg"][0]["run"]
    rp = replay(project, run, design_result=res)
    for k, v in rp.row.items():
        ref = a.columns[k][run]
        if isinstance(v, float):
            assert v == pytest.approx(float(ref), rel=1e-12, nan_ok=True), k
        else:
            assert v == ref, k
    df = rp.to_pandas()
    t, th = df["t_s"].to_numpy(), df["theta_deg"].to_numpy()
    i = int(np.nonzero(th >= 0.9 * 0.5)[0][0])  # first 90 % crossing of the 0.5 deg step
    t90 = t[i - 1] + (0.45 - th[i - 1]) / (th[i] - th[i - 1]) * (t[i] - t[i - 1])
    err = np.max(np.abs(df["theta_ref_deg"] - th)[t >= t90])
    assert err == pytest.approx(rp.row["max_attitude_error_deg"], rel=1e-9)


def test_cancel_keeps_runs_and_resume_completes(mc, tmp_path):
    project, res, a = mc
    ev = threading.Event()
    seen = []

    def prog(done, total):
        seen.append(done)
        if done >= 2:
            ev.set()

    out = tmp_path / "out"
    part = run_montecarlo(project, out=out, progress=prog, cancel=ev, design_result=res)
    assert part.cancelled and part.n_done == 2 and seen == [0, 2]
    on_disk = load_results(out)
    assert_same_columns(on_disk, {k: v[:2] for k, v in a.columns.items()})
    summ = json.loads((out / "montecarlo_summary.json").read_text())
    assert summ["runs_done"] == 2 and summ["cancelled"] and not summ["complete"]
    # a crash in the middle of an append: a half-written line in montecarlo.csv; the chunk files rule
    with open(out / "montecarlo.csv", "a") as fh:
        fh.write("4,123,0.9")
    (out / "montecarlo_summary.json").unlink()
    done_chunks = []
    full = run_montecarlo(project, out=out, resume=True, design_result=res,
                          progress=lambda d, n: done_chunks.append(d))
    assert done_chunks == [2, 4, 6]  # only the two missing chunks ran
    assert full.complete and not full.cancelled
    assert_same_columns(full.columns, a.columns, rtol=0)  # CSV round trip is exact
    assert_same_columns(load_results(out), a.columns, rtol=0)
    # resuming with other settings is refused
    from gcs_core.errors import InputError

    with pytest.raises(InputError, match="resume"):
        run_montecarlo(project, out=out, resume=True, seed=99, design_result=res)


def test_no_dispersions_means_the_nominal_plant(tmp_path, capsys):
    """Without montecarlo.dispersions nothing is dispersed (no default set), in the API and the CLI:
    the runs differ only in their turbulence/noise seeds and every margin is the nominal one."""
    path = mc_project(tmp_path, runs=3, chunk_size=3, dispersions={})
    project = load_project(path)
    assert montecarlo_settings(project)["dispersions"] == {} and parse_spec(project).dispersions == ()
    assert montecarlo_settings(project, runs=7, seed=None)["runs"] == 7  # None keeps the project's value
    out = tmp_path / "out"
    assert main(["montecarlo", str(path), "--out", str(out), "--no-report"]) == 0
    summ = json.loads((out / "montecarlo_summary.json").read_text())
    assert summ["inputs"] == [] and summ["settings"]["dispersions"] == {}
    df = load_results(out)
    nominal = analyze(design(project), zeros=False).minima()["gm_low_db"][0]
    np.testing.assert_allclose(df["min_gm_low_db"], nominal, rtol=1e-7)
    assert np.unique(df["run_seed"]).size == 3


def test_bad_settings(tmp_path):
    from gcs_core.errors import InputError

    path = mc_project(tmp_path, dispersions={"M_beta": {"dist": "uniform", "low": 1.2, "high": 0.9}})
    with pytest.raises(InputError, match="low ≤ high"):
        parse_spec(load_project(path))
    path = mc_project(tmp_path / "b", dispersions={"M_beta": {"dist": "uniform", "sigma": 0.1}})
    with pytest.raises(InputError, match="montecarlo.dispersions.M_beta"):
        load_project(path)
    path = mc_project(tmp_path / "c", dispersions={"M_gamma": {"dist": "normal", "sigma": 0.1}})
    with pytest.raises(InputError, match="unknown key"):
        load_project(path)
    with pytest.raises(InputError, match="no scenario named"):
        run_montecarlo(load_project(mc_project(tmp_path / "d")), scenario="nope")


def test_cli_writes_outputs_and_replays(tmp_path, capsys):
    path = mc_project(tmp_path, runs=3, chunk_size=2, dispersions={"M_alpha": {"dist": "normal", "sigma": 0.1}},
                      stability=False)
    out = tmp_path / "out"
    assert main(["montecarlo", str(path), "--runs", "3", "--seed", "5", "--out", str(out)]) == 0
    df = load_results(out)
    assert list(df["run"]) == [0, 1, 2] and "min_gm_low_db" not in df
    summ = json.loads((out / "montecarlo_summary.json").read_text())
    assert summ["seed"] == 5 and summ["runs_done"] == 3 and summ["interval"] == "Wilson score"
    err = capsys.readouterr().err
    assert "3/3 runs done" in err
    assert main(["montecarlo", str(path), "--seed", "5", "--out", str(out), "--replay", "1"]) == 0
    row = json.loads((out / "replay_run_1.json").read_text())
    assert row["max_nozzle_deg"] == pytest.approx(df["max_nozzle_deg"][1], rel=1e-12)
    assert (out / "replay_run_1.csv").exists()
    assert main(["montecarlo", str(path), "--out", str(out), "--scenario", "nope"]) == 2
