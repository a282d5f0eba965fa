"""The tuner (``gcs_core.tuning``, ``gcs tune``): requirement slacks against the verdict, the
search, its API (progress, cancel, the "bounded by" table) and the CLI outputs."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from gcs_core.cli import EXIT_INPUT, EXIT_REQUIREMENT, main
from gcs_core.design.lq import lq_design
from gcs_core.pipeline import design, load_database
from gcs_core.project import load_project
from gcs_core.tuning import TuneProgress, evaluate, search_space, tune
from gcs_core.tuning.objective import performance_slacks, stability_slacks, violation

from sim_helpers import RIGID_IDEAL

STEP = {"name": "step", "reference": {"type": "step", "amplitude_deg": 0.5, "start_s": 0.2},
        "frozen_time_s": 55.0, "duration_s": 6.0}


def _project(synthetic_project, **over):
    return synthetic_project({**RIGID_IDEAL, "scenarios": [STEP], **over})


@pytest.mark.parametrize("scale", [1e-3, 0.5, 7.0, 1e4])
def test_lq_gains_depend_only_on_q_over_r(scale):
    """The reason the tuner keeps R and searches Q/R: scaling Q and R together leaves the gains."""
    a = lq_design(3.0, 5.0, [0.1, 1.0, 0.2], 0.4, t_design_s=0.0)
    b = lq_design(3.0, 5.0, [0.1 * scale, 1.0 * scale, 0.2 * scale], 0.4 * scale, t_design_s=0.0)
    np.testing.assert_allclose([b.KP, b.KI, b.KD], [a.KP, a.KI, a.KD], rtol=1e-9)


def test_slacks_agree_with_the_verdict_of_the_sample():
    """Every requirement's worst normalised slack is ≥ 0 exactly where the verdict (the
    analysis' ``passes``, the scenarios' ``pass``) says it is met, on the shipped pitch sample,
    which fails some and meets others."""
    from gcs_core.samples import sample_path

    p = load_project(sample_path("vls_pitch"))
    ev = evaluate(p, load_database(p))
    assert ev.full and not ev.met and ev.violation() > 0
    st = ev.stability
    by_key = {r.key: r for r in ev.slacks}
    checked = 0
    for k, ok in st.passes.items():
        if k == "all":
            continue
        s = by_key[k].normalized
        assert s.shape == ok.shape
        np.testing.assert_array_equal(s >= 0, ok, err_msg=k)
        checked += 1
    assert checked >= 6
    assert {k for k, v in st.passes.items() if k != "all" and not v.all()} >= {"gm_high_db", "bend1_worst"}
    for e in ev.performance["scenarios"]:
        for name, ver in e["verdict"].items():
            r = by_key[f"{e['scenario']}: {name}"]
            assert (r.normalized[0] >= 0) == ver["pass"], (e["scenario"], name)
    # the "bounded by" rows: most limiting first, each failing one has a negative slack in its unit
    rows = ev.bounding
    assert [b.normalized for b in rows] == sorted(b.normalized for b in rows)
    gm = next(b for b in rows if b.name == "gm_high_db")
    assert gm.value == pytest.approx(float(np.min(st.gm_high_db))) and gm.slack == pytest.approx(gm.value - 6.0)


def test_violation_is_zero_only_when_everything_is_met_with_the_margin():
    class R:
        def __init__(self, s):
            self.normalized = np.asarray(s, float)

    assert violation([R([0.5, 0.1]), R([np.inf])]) == 0.0
    assert violation([R([0.5, 0.01])], margin=0.02) == pytest.approx(0.01 + 0.005)
    assert violation([R([-0.2, 0.3, -0.1])]) == pytest.approx(0.2 + 0.1)
    assert violation([R([-np.inf])]) == pytest.approx(20.0)  # capped: a missing figure still ranks


def test_rise_time_slack_is_the_distance_to_the_nearer_bound():
    perf = {"scenarios": [{"scenario": "s", "verdict": {
        "rise_time_s": {"value": 0.4, "required": [0.5, 3.0], "pass": False},
        "overshoot_pct": {"value": 20.0, "required": 30.0, "pass": True},
        "stable": {"value": True, "required": True, "pass": True}}}]}
    rows = {r.key: r.worst() for r in performance_slacks(perf)}
    assert rows["s: rise_time_s"].slack == pytest.approx(-0.1) and rows["s: rise_time_s"].sense == ">="
    assert rows["s: rise_time_s"].normalized == pytest.approx(-0.2)
    assert rows["s: overshoot_pct"].slack == pytest.approx(10.0) and rows["s: overshoot_pct"].sense == "<="
    assert np.isinf(rows["s: stable"].normalized)


def test_tune_finds_a_design_meeting_the_overshoot_requirement(synthetic_project):
    """The project's Q gives ~37 % overshoot; with ≤ 25 % required the search finds a design that
    meets it, confirmed by the full verdict; progress is reported after every design."""
    p = load_project(_project(synthetic_project, **{"requirements": {"overshoot_pct": 25.0}}))
    seen = []
    res = tune(p, max_evals=40, progress=seen.append)
    assert res.met and res.history[-1]["met"] and res.history[-1]["full"] and not res.history[0]["met"]
    assert res.performance["scenarios"][0]["overshoot_pct"] <= 25.0
    assert res.evaluations == len(res.history) <= 40 and res.designs_per_s > 0
    assert [s.evaluations for s in seen] == list(range(1, len(seen) + 1)) and seen[-1].best_met
    assert all(isinstance(s, TuneProgress) and s.max_evals == 40 for s in seen)
    assert res.project.data["lq"]["R"] == p.data["lq"]["R"]  # R kept: the search is over Q/R
    again = design(res.project)
    assert again.lq.KP == pytest.approx(res.design_result.lq.KP)
    assert res.bounding[0].normalized >= 0


def test_cancel_returns_the_best_so_far(synthetic_project):
    p = load_project(_project(synthetic_project, **{"requirements": {"overshoot_pct": 5.0, "rise_time_s": [0.001, 0.002]}}))
    calls = []

    def cancel():
        calls.append(1)
        return len(calls) > 3

    res = tune(p, max_evals=50, cancel=cancel)
    assert res.cancelled and not res.met and res.project is not None
    assert res.evaluations <= 4  # three designs, then the full check of the best fast one at most


def test_design_time_window_and_its_bad_input(synthetic_project):
    p = load_project(_project(synthetic_project))
    db = load_database(p)
    space = search_space(p, db)
    assert space.keys[:3] == ("lq.Q[0]", "lq.Q[1]", "lq.Q[2]")
    dt = space.parameters[3]
    assert dt.key == "lq.design_time" and dt.min < dt.value < dt.max and not dt.log
    assert search_space(p, db, design_time=False).keys == ("lq.Q[0]", "lq.Q[1]", "lq.Q[2]")
    from gcs_core.errors import InputError

    with pytest.raises(InputError, match="--design-time.*min must be < max"):
        search_space(p, db, design_time=(50.0, 40.0))


def test_cli_design_time_min_not_below_max_is_one_line_exit_2(synthetic_project, tmp_path, capsys):
    p = _project(synthetic_project)
    assert main(["tune", str(p), "--out", str(tmp_path / "o"), "--design-time", "50:40"]) == EXIT_INPUT
    err = capsys.readouterr().err.strip()
    assert "--design-time" in err and "min" in err and "\n" not in err and "Traceback" not in err


def test_cli_says_plainly_when_nothing_meets_the_requirements(synthetic_project, tmp_path, capsys):
    p = _project(synthetic_project, **{"requirements": {"rise_time_s": [0.001, 0.002]}})
    out = tmp_path / "tune"
    assert main(["tune", str(p), "--out", str(out), "--max-evals", "3", "--strict"]) == EXIT_REQUIREMENT
    err = capsys.readouterr().err
    assert "NO design meets every requirement" in err and "bounded by" in err and "rise_time_s" in err
    hist = pd.read_csv(out / "tune_history.csv")
    assert 3 <= len(hist) <= 4 and not hist["met"].any()
    bounds = pd.read_csv(out / "tune_bounds.csv")
    assert bounds["name"].iloc[0] == "step: rise_time_s" and bounds["slack"].iloc[0] < 0
    tuned = load_project(out / "project_tuned.json")
    assert tuned.data["lq"]["R"] == pytest.approx(0.4)
    assert json.loads((out / "performance.json").read_text())["scenarios"][0]["scenario"] == "step"
    design(tuned)  # its database path still resolves from the output folder
