"""Disturbance moments (thrust misalignment, c.g. offset, booster imbalance), the trim nozzle
angle and the nozzle budget.

Oracles: the moments from the sample's physical files read here with numpy (thrust, stations,
inertia: the moment of a tilted or offset thrust line about the c.g.), the steady state of the
frozen closed loop derived by hand in ``simulation/disturbance.py`` checked against a long
simulation that reaches it, and the budget recomputed from the recorded nozzle.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs_core import design, load_project
from gcs_core.errors import InputError
from gcs_core.project.model import validate_project_data
from gcs_core.simulation import parse_scenario, performance, simulate_batch
from gcs_core.simulation.disturbance import disturbance_moment

from sim_helpers import design_of, sample_data, scenario_error, simulate_cli

DATA = Path("sample_projects/data/vls_pitch")
G = 9.80665


@pytest.fixture(scope="module")
def sample():
    return design(load_project("sample_projects/vls_pitch.json"))


def _physical(t):
    """T [N] (vectored), T_ax [N] (all the thrust along the body axis: ``thrust_total_n``),
    l = x_cg − x_nozzle [m], I [kg·m²] at the row time t, read from the files."""
    prop = np.genfromtxt(DATA / "propulsion.csv", delimiter=",", names=True)
    mass = np.genfromtxt(DATA / "mass.csv", delimiter=",", names=True)
    i, j = int(np.argmin(np.abs(prop["t_s"] - t))), int(np.argmin(np.abs(mass["t_s"] - t)))
    assert prop["t_s"][i] == t and mass["t_s"][j] == t
    return (prop["thrust_n"][i], prop["thrust_total_n"][i], mass["x_cg_m"][j] - prop["x_nozzle_m"][i],
            mass["inertia_kgm2"][j])


@pytest.mark.parametrize("dist, moment", [
    # the thrust tilted by ε like a nozzle deflection: side force −T·sin ε at the nozzle, arm −l
    ({"kind": "thrust_misalignment", "angle_deg": 0.3}, lambda T, Tax, l, I: T * np.sin(np.deg2rad(0.3)) * l / I),
    # thrust line 1 cm toward +n: the axial force above the c.g. pitches the nose down
    ({"kind": "thrust_misalignment", "offset_m": 0.01}, lambda T, Tax, l, I: -T * 0.01 / I),
    # c.g. 2 cm toward +n: all the axial thrust (vectored and fixed engines) passes below it and
    # pitches the nose up
    ({"kind": "cg_offset", "offset_m": 0.02}, lambda T, Tax, l, I: Tax * 0.02 / I),
    ({"kind": "booster_imbalance", "fraction": 0.03, "arm_m": 0.9, "t0_s": 20.0, "t1_s": 40.0},
     lambda T, Tax, l, I: -0.03 * T * 0.9 / I),
])
@pytest.mark.parametrize("t", [30.0, 90.0])
def test_moments_from_the_physical_inputs(sample, dist, moment, t):
    sc = parse_scenario({"name": "d", "reference": {"type": "none"}, "t_start_s": 0.0, "t_end_s": 147.0,
                         "disturbances": [dist]})
    d = disturbance_moment(sc, sample.database.at([t]), np.array([t]))[0]
    expected = moment(*_physical(t))
    if dist["kind"] == "booster_imbalance" and not (20.0 <= t <= 40.0):
        expected = 0.0
    assert d == pytest.approx(expected, rel=1e-5, abs=1e-15)


@pytest.mark.parametrize("t", [59.5, 61.0])
def test_booster_tail_off_lag_from_the_thrust_table(sample, t):
    """One booster (half of the stage-1 thrust column) burning out 0.3 s late, 0.885 m toward +n:
    ΔT = ½·(T(t − 0.3) − T(t)) > 0 during the tail-off, a nose-down moment −ΔT·r/I."""
    sc = parse_scenario({"name": "d", "reference": {"type": "none"}, "t_start_s": 0.0, "t_end_s": 147.0,
                         "disturbances": [{"kind": "booster_imbalance", "lag_s": 0.3, "share": 0.5, "arm_m": 0.885,
                                           "t0_s": 56.0, "t1_s": 62.0}]})
    db = sample.database
    d = disturbance_moment(sc, db.at([t]), np.array([t]), at=lambda lag: db.at([t - lag]))[0]
    prop = np.genfromtxt(DATA / "propulsion.csv", delimiter=",", names=True)
    T = lambda s: np.interp(s, prop["t_s"], prop["thrust_n"])  # noqa: E731
    *_, I = _physical(t)
    dT = 0.5 * (T(t - 0.3) - T(t))
    assert dT > 1e3 and d == pytest.approx(-dT * 0.885 / I, rel=1e-4)


def _trim_by_hand(c, d, plant, bending=True):
    """β_trim of the module docstring from database values (the frozen loop's steady state)."""
    Ma, Mb, Za, Zb = (float(c[k][0]) for k in ("M_alpha", "M_beta", "Z_alpha", "Z_beta"))
    kappa = sum(float(c[f"bend{i}_slope_att"][0] * c[f"bend{i}_gain"][0] / c[f"bend{i}_omega"][0] ** 2)
                for i in (1, 2)) if bending else 0.0
    if plant == "detailed":
        return d / (Mb - Ma * (Zb + G * kappa) / Za)
    return d / (Mb + Ma * kappa)


@pytest.mark.parametrize("plant, bending, dist", [
    ("detailed", True, {"kind": "thrust_misalignment", "angle_deg": 0.2}),
    ("detailed", True, {"kind": "cg_offset", "offset_m": 0.03}),
    ("simplified", True, {"kind": "thrust_misalignment", "angle_deg": 0.2}),
    ("simplified", False, {"kind": "thrust_misalignment", "angle_deg": 0.2}),
])
def test_trim_equals_the_simulated_steady_nozzle(sample, plant, bending, dist):
    """Frozen at 38.5 s (integrator on) for 300 s: the nozzle settles on β_trim, the attitude on
    the reference; rigid simplified plant: β_trim = −ε (the nozzle cancels the misalignment)."""
    t_f = 38.5
    sc = parse_scenario({"name": "trim", "reference": {"type": "none"}, "frozen_time_s": t_f, "duration_s": 300.0,
                         "disturbances": [dist]})
    sim = simulate_batch(sample, sc, plant=plant, bending=bending, record_step_s=0.1)
    c = sample.database.at([t_f])
    d = disturbance_moment(sc, c, np.array([0.0]))[0]
    trim = _trim_by_hand(c, d, plant, bending)
    assert sim["nozzle"][0][-1] == pytest.approx(trim, rel=2e-3)
    assert sim.trim_nozzle[-1] == pytest.approx(trim, rel=1e-12)
    assert abs(sim["theta_meas"][0][-1]) < 1e-3 * abs(trim)
    if plant == "simplified" and not bending:
        assert trim == pytest.approx(-np.deg2rad(0.2), rel=1e-12)
    if plant == "detailed":  # the α balance matters: not the moment balance d/Mβ
        assert abs(trim / (d / float(c["M_beta"][0])) - 1) > 0.05


def test_nozzle_budget_index(sample):
    """Misalignment + a gust at max Qα: trim, largest excursion around it and the budget
    β_max − max|β_trim| − max|β − β_trim|, recomputed from the recorded nozzle."""
    sc = parse_scenario({"name": "b", "reference": {"type": "none"}, "t_start_s": 30.0, "t_end_s": 45.0,
                         "wind": {"gust": {"speed_mps": 9.0, "half_length_m": 100.0, "at_s": 38.0}},
                         "disturbances": [{"kind": "thrust_misalignment", "angle_deg": 0.25},
                                          {"kind": "cg_offset", "offset_m": 0.01}]})
    sim = simulate_batch(sample, sc)
    idx = performance(sim, 0, sample.project.requirements)
    beta, trim = sim["nozzle"][0], sim.trim_nozzle
    i = int(np.argmax(np.abs(trim)))
    dyn = np.max(np.abs(beta - trim))
    lim = sample.project.max_deflection_rad
    assert idx["trim_nozzle_deg"] == pytest.approx(np.rad2deg(trim[i]))
    assert idx["trim_nozzle_at_s"] == pytest.approx(sim.t_s[i])
    assert idx["max_dynamic_nozzle_deg"] == pytest.approx(np.rad2deg(dyn))
    assert idx["nozzle_budget_deg"] == pytest.approx(np.rad2deg(lim - abs(trim[i]) - dyn))
    assert idx["nozzle_budget_deg"] <= np.rad2deg(lim - np.max(np.abs(beta))) + 1e-12
    assert abs(idx["trim_nozzle_deg"]) > 0.1  # not vacuous
    # decimated recording: the kernel's online maximum gives the same excursion
    dec = simulate_batch(sample, sc, record_step_s=0.05)
    assert dec.max_dynamic_nozzle[0] == pytest.approx(dyn, rel=1e-9)


def test_without_disturbances_the_budget_is_the_margin_to_the_limit(sample):
    sc = parse_scenario({"name": "s", "reference": {"type": "step", "amplitude_deg": 0.5, "start_s": 0.5},
                         "frozen_time_s": 38.5, "duration_s": 5.0})
    sim = simulate_batch(sample, sc)
    idx = performance(sim, 0, sample.project.requirements)
    assert idx["trim_nozzle_deg"] == 0.0 and idx["trim_nozzle_at_s"] is None
    assert idx["nozzle_budget_deg"] == pytest.approx(3.0 - idx["max_nozzle_deg"])


# ---- bad input ---------------------------------------------------------------------------
def test_unknown_kind_is_a_one_line_error_listing_the_kinds_at_load():
    d = sample_data()
    d["scenarios"][3]["disturbances"] = [{"kind": "thrust_missalignment", "angle_deg": 0.1}]
    with pytest.raises(InputError) as err:
        validate_project_data(d, "vls_pitch.json")
    msg = str(err.value)
    assert "\n" not in msg and "scenarios[3].disturbances[0].kind" in msg
    for kind in ("thrust_misalignment", "cg_offset", "booster_imbalance"):
        assert kind in msg


@pytest.mark.parametrize("dist, key, why", [
    ({"kind": "thrust_missalignment"}, "disturbances[0].kind",
     "did you mean 'thrust_misalignment'?); valid kinds are thrust_misalignment, cg_offset, booster_imbalance"),
    ({"kind": "cg_offset"}, "disturbances[0].offset_m", "needs 'offset_m'"),
    ({"kind": "cg_offset", "offset_m": 0.1, "angle_deg": 1.0}, "disturbances[0].angle_deg", "takes offset_m"),
    ({"kind": "booster_imbalance", "fraction": 0.1, "arm_m": 1.0, "t0_s": 60.0}, "disturbances[0].t1_s",
     "needs 't1_s'"),
    ({"kind": "booster_imbalance", "fraction": 0.1, "arm_m": 1.0, "t0_s": 60.0, "t1_s": 50.0},
     "disturbances[0].t1_s", "before it starts"),
    ({"kind": "booster_imbalance", "fraction": 0.1, "lag_s": 0.2, "arm_m": 1.0, "t0_s": 6.0, "t1_s": 9.0},
     "disturbances[0]", "exactly one of 'fraction'"),
    ({"kind": "booster_imbalance", "fraction": 0.1, "share": 0.5, "arm_m": 1.0, "t0_s": 6.0, "t1_s": 9.0},
     "disturbances[0].share", "goes with 'lag_s'"),
    ({"kind": "booster_imbalance", "lag_s": 0.2, "share": 1.5, "arm_m": 1.0, "t0_s": 6.0, "t1_s": 9.0},
     "disturbances[0].share", "(0, 1]"),
])
def test_bad_disturbances_are_one_line_errors(dist, key, why):
    msg = scenario_error({"disturbances": [dist]}, "scenarios[2]")
    assert f"key 'scenarios[2].{key}'" in msg and why in msg


def test_missing_columns_name_them(synthetic_project):
    dr = design_of(synthetic_project())  # a coefficient CSV without thrust_n / inertia_kgm2
    sc = parse_scenario({"name": "cg", "reference": {"type": "none"}, "frozen_time_s": 50.0, "duration_s": 1.0,
                         "disturbances": [{"kind": "cg_offset", "offset_m": 0.01}]})
    with pytest.raises(InputError, match=r"disturbances\[0\].*needs the database column\(s\) 'thrust_n', 'inertia_kgm2'"):
        simulate_batch(dr, sc)
    # the angle alone needs only M_beta
    sc = parse_scenario({"name": "m", "reference": {"type": "none"}, "frozen_time_s": 50.0, "duration_s": 1.0,
                         "disturbances": [{"kind": "thrust_misalignment", "angle_deg": 0.1}]})
    assert np.all(np.isfinite(simulate_batch(dr, sc)["nozzle"]))


def test_cli_exits_2_on_an_unknown_kind(tmp_path, capsys):
    data = sample_data()
    data["scenarios"][3]["disturbances"] = [{"kind": "gravity_gradient"}]
    code, err = simulate_cli(data, tmp_path, capsys)
    assert code == 2 and "disturbances[0].kind" in err and len(err.strip().splitlines()) == 1
