"""The app's session state without a browser: recompute chain, load/save, uploads, isolation, paths."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gcs_core.errors import InputError
from gcs_core.samples import samples_dir

from app.state import ProjectState
from synthetic import zip_bytes


def closed_loop_poly(M_alpha, M_beta, KP, KI, KD):
    """Coefficients of s³ − KD·Mβ·s² − (Mα + KP·Mβ)·s − KI·Mβ (the simplified loop, Eq. 7)."""
    return np.array([1.0, -KD * M_beta, -(M_alpha + KP * M_beta), -KI * M_beta])


# ------------------------------------------------------------------------------- recompute chain
@pytest.mark.parametrize("change", [
    {"R": 0.05}, {"R": 4.0}, {"Q": [0.1, 10.0, 0.2]}, {"Q": [1.0, 1.0, 2.0]},
    # full matrix; a θ̇·θ or θ·∫e cross term is a boundary term of the cost and would not change K
    {"Q": [[0.1, 0.0, 0.05], [0.0, 1.0, 0.0], [0.05, 0.0, 0.2]]},
])
def test_weight_change_changes_gains_and_margins(state, change):
    before_g = state.design_result.gains
    before_st = state.stability
    assert before_st is not None, "the stability analysis runs in the chain"
    state.set_lq(**change)
    g, st, lq = state.design_result.gains, state.stability, state.design_result.lq
    assert not np.allclose(g.KP, before_g.KP)
    assert not np.allclose(st.gm_low_db[np.isfinite(st.gm_low_db)],
                           before_st.gm_low_db[np.isfinite(before_st.gm_low_db)]) or \
        not np.allclose(st.pm_deg, before_st.pm_deg)
    # oracle: at every instant with the integrator on, Eq. 7 places the LQ poles
    c = state.design_result.coefficients
    want = np.poly(lq.closed_loop_poles).real
    for i in np.nonzero(g.integrator_on)[0][::25]:
        got = closed_loop_poly(c["M_alpha"][i], c["M_beta"][i], g.KP[i], g.KI[i], g.KD[i])
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
    assert state.modified and state.title.endswith("• modified")
    assert state.timing["design_ms"] > 0 and state.timing["version"] == state.version


def test_same_value_does_not_recompute(state):
    v = state.version
    state.set_R(state.project.data["lq"]["R"])
    assert state.version == v and not state.modified


def test_design_time_pick_and_back(state):
    state.set_design_time(20.0)
    assert state.design_result.lq.t_design_s == 20.0
    assert state.project.data["lq"]["design_time"] == 20.0
    state.set_design_time("max_qalpha")
    db = state.database
    assert state.design_result.lq.t_design_s == pytest.approx(db.t_s[np.argmax(np.abs(db.q_alpha[db.t_s <= 100]))])


def test_bad_weights_are_rejected_and_state_kept(state):
    KP = state.design_result.gains.KP.copy()
    for bad in ({"R": -1.0}, {"Q": [[1, 2, 0], [0, 1, 0], [0, 0, 1]]}, {"Q": [1, -5, 1]}):
        with pytest.raises(InputError):
            state.set_lq(**bad)
    np.testing.assert_array_equal(state.design_result.gains.KP, KP)


def test_gain_edit_applies_to_one_instant_and_to_the_csv(state):
    g = state.design_result.gains
    t = float(g.t_s[40])
    state.set_gain_edit("KD", t, 9.5)
    g2 = state.design_result.gains
    assert g2.KD[40] == 9.5
    np.testing.assert_array_equal(np.delete(g2.KD, 40), np.delete(g.KD, 40))
    assert state.modified
    assert "9.5" in state.gain_table_csv().splitlines()[41]
    state.clear_gain_edits()
    np.testing.assert_array_equal(state.design_result.gains.KD, g.KD)
    with pytest.raises(InputError):
        state.set_gain_edit("integrator_on", t, 0.0)


# ------------------------------------------------------------------------------- load / save
def test_save_and_reload_round_trip(state, project_file):
    state.set_R(0.123)
    state.set_Q([0.2, 3.0, 0.4])
    assert state.modified
    text = state.project_json()
    assert not state.modified and "modified" not in state.title
    other = ProjectState(strict_paths=True)
    # the saved file references coefficients.csv: open it where that file lives
    path = project_file(folder="again")
    path.write_text(text)
    other.load_project_file(path)
    assert other.project.data == state.project.data
    assert json.loads(other.project_json()) == json.loads(text)
    np.testing.assert_array_equal(other.design_result.gains.KP, state.design_result.gains.KP)
    assert not other.modified


def test_uploaded_project_can_use_the_database_uploaded_in_the_session(state, project_file):
    csv = (project_file(folder="src").parent / "coefficients.csv").read_bytes()
    state.upload_database(csv, "mine.csv")
    assert state.project.data["database"] == {"coefficients": "mine.csv"}
    text = state.project_json()
    state.set_R(2.0)
    state.load_project_text(text, "saved.json")
    assert state.project.data["database"] == {"coefficients": "mine.csv"}
    assert state.project.data["lq"]["R"] != 2.0 and not state.modified


def test_new_project_is_unsaved(state):
    state.new_project()
    assert state.project.name == "untitled" and state.modified
    assert state.design_result is not None


# ------------------------------------------------------------------------------- uploads
BAD_CSVS = [
    ("t_s,M_alpha,M_beta\n0,1,-3\n1,abc,-3\n", "row 2"),
    ("t_s,M_alpha,M_beta\n0,1,-3\n1,1,-3\n0.5,1,-3\n", "t_s"),
    ("t_s,M_alfa,M_beta\n0,1,-3\n", "M_alfa"),
    ("", "empty"),
]


@pytest.mark.parametrize("text,needle", BAD_CSVS)
def test_bad_csv_upload_is_rejected_and_previous_database_kept(state, text, needle):
    db, design_result = state.database, state.design_result
    with pytest.raises(InputError) as exc:
        state.upload_database(text.encode(), "bad.csv")
    assert needle in str(exc.value) and "bad.csv" in str(exc.value)
    assert state.database is db and state.design_result is design_result
    assert state.project.data["database"] == {"coefficients": "coefficients.csv"}


def test_csv_that_does_not_cover_the_schedule_is_rejected(state):
    db = state.database
    with pytest.raises(InputError, match="schedule"):
        state.upload_database(b"t_s,M_alpha,M_beta\n0,1,-3\n10,1,-3\n", "short.csv")
    assert state.database is db




def _physical_files():
    folder = samples_dir() / "data" / "vls_pitch"
    return {p.name: p.read_text() for p in folder.iterdir() if p.is_file()}


def test_physical_zip_upload(project_file):
    state = ProjectState(strict_paths=True)
    state.load_project_file(project_file({"schedule.t_end_s": 60.0}))
    files = _physical_files()
    state.upload_database(zip_bytes({f"vls/{k}": v for k, v in files.items()}), "vls.zip")
    assert state.project.data["database"] == {"physical": "vls"}
    assert state.database.n_bending == 2 and state.database.source == "vls.zip"
    assert state.modified


def test_physical_zip_whose_design_fails_is_rejected(state):
    """No thrust from 50 s on gives Mβ = 0 inside the schedule: the design error names the column
    and the time, and the previous database stays."""
    files = _physical_files()
    lines = files["propulsion.csv"].splitlines()
    out = [lines[0]]
    for ln in lines[1:]:
        t, thrust, *rest = ln.split(",")
        out.append(",".join((t, "0" if float(t) >= 50.0 else thrust, *rest)))
    files["propulsion.csv"] = "\n".join(out) + "\n"
    db = state.database
    with pytest.raises(InputError, match=r"M_beta.*t = 50 s"):
        state.upload_database(zip_bytes(files), "vls.zip")
    assert state.database is db


@pytest.mark.parametrize("members,needle", [
    ({"../vehicle.json": "{}"}, "'..'"),
    ({"/etc/vehicle.json": "{}"}, "absolute"),
    ({"a/b/vehicle.json": "{}"}, "one folder"),
    ({"evil.sh": "rm -rf /"}, "unexpected file"),
    ({"vehicle.json": "{}"}, "missing"),
])
def test_bad_zip_is_rejected(state, members, needle):
    db = state.database
    with pytest.raises(InputError, match=needle if needle != "'..'" else r"'\.\.'"):
        state.upload_database(zip_bytes(members), "x.zip")
    assert state.database is db


def test_zip_bomb_and_oversize_upload_are_rejected(state, monkeypatch):
    from gcs_core.limits import current_limits

    lim = current_limits()
    db = state.database
    bomb = zip_bytes({"trajectory.csv": "0" * (lim.max_database_bytes + 10)})
    with pytest.raises(InputError, match="expands.*GCS_MAX_DATABASE_BYTES"):
        state.upload_database(bomb, "bomb.zip")
    with pytest.raises(InputError, match="limit.*GCS_MAX_UPLOAD_BYTES"):
        state.upload_database(b"x" * (lim.max_upload_bytes + 1), "big.csv")
    with pytest.raises(InputError, match="UTF-8"):
        state.upload_database(b"t_s,M_alpha\xff\n", "latin.csv")
    with pytest.raises(InputError, match=r"\.csv"):
        state.upload_database(b"abc", "db.xlsx")
    assert state.database is db


# ------------------------------------------------------------------------------- paths
@pytest.mark.parametrize("ref", ["../x.csv", "/etc/passwd", "data/../../x.csv"])
def test_project_paths_are_restricted(state, project_file, ref):
    data = json.loads(project_file().read_text())
    data["database"] = {"coefficients": ref}
    with pytest.raises(InputError, match="not allowed|leaves"):
        state.load_project_text(json.dumps(data), "evil.json")
    path = project_file(folder="evil")
    path.write_text(json.dumps(data))
    with pytest.raises(InputError, match="not allowed|leaves"):
        state.load_project_file(path)
    assert state.project.data["database"] == {"coefficients": "coefficients.csv"}


def test_bad_project_upload_is_rejected(state):
    p = state.project
    for text in ("{", "[]", '{"schema_version": 1}'):
        with pytest.raises(InputError):
            state.load_project_text(text, "bad.json")
    assert state.project is p


# ------------------------------------------------------------------------------- isolation
def test_sessions_are_isolated(project_file):
    a, b = ProjectState(strict_paths=True), ProjectState(strict_paths=True)
    path = project_file()
    a.load_project_file(path)
    b.load_project_file(path)
    a.set_R(0.05)
    b.set_R(3.0)
    a.set_gain_edit("KP", float(a.design_result.t_s[3]), 7.0)
    assert a.design_result.lq.R == 0.05 and b.design_result.lq.R == 3.0
    assert b.gain_edits == () and b.design_result.gains.KP[3] != 7.0
    assert a.project.data is not b.project.data and a.project.data["lq"] is not b.project.data["lq"]
    assert a.messages is not b.messages and a.timings is not b.timings
    assert a.scheduler is not b.scheduler


# ------------------------------------------------------------------------------- default project
def test_default_project_opens():
    """The app opens the installed sample vls_pitch, unmodified, and its design places the LQ poles
    at every instant with the integrator on (Eq. 7 invariant, checked without gcs_core)."""
    from gcs_core.samples import sample_path

    s = ProjectState()
    s.load_default()
    assert s.project.path == sample_path("vls_pitch")
    assert not s.modified and s.database.n_instants > 0
    g, c, lq = s.design_result.gains, s.design_result.coefficients, s.design_result.lq
    want = np.poly(lq.closed_loop_poles).real
    for i in np.nonzero(g.integrator_on)[0][::20]:
        np.testing.assert_allclose(closed_loop_poly(c["M_alpha"][i], c["M_beta"][i], g.KP[i], g.KI[i], g.KD[i]),
                                   want, rtol=1e-9, atol=1e-9)


def test_no_sample_installed_is_an_installation_error(monkeypatch, tmp_path):
    import app.state as state_module

    monkeypatch.setattr(state_module, "list_samples", lambda: [])
    monkeypatch.setattr(state_module, "samples_dir", lambda: tmp_path)
    s = ProjectState()
    with pytest.raises(RuntimeError, match=r"broken installation: no sample project could be opened .*reinstall"):
        s.load_default()
    assert s.project is None


# ------------------------------------------------------------------------------- max-Qα instant
def test_max_qalpha_marker_is_the_design_instant_inside_the_schedule(project_file):
    """The whole database peaks at 57 s, the schedule ends at 40 s: the max-Qα instant shown is the
    design instant, the largest |q·α| of the rows inside the schedule (numpy oracle)."""
    from synthetic import coefficient_columns

    cols = coefficient_columns()
    qa = np.abs(cols["q_dyn"] * np.deg2rad(cols["alpha_deg"]))
    inside = cols["t_s"] <= 40.0
    want = float(cols["t_s"][inside][np.argmax(qa[inside])])
    assert cols["t_s"][np.argmax(qa)] > 40.0  # the whole-database maximum is outside
    s = ProjectState(strict_paths=True, want_stability=False)
    s.load_project_file(project_file({"schedule.t_end_s": 40.0}))
    assert s.design_result.lq.t_design_s == want == s.max_qalpha_time
    s.set_design_time(20.0)  # a user design time does not move the max-Qα instant
    assert s.design_result.lq.t_design_s == 20.0 and s.max_qalpha_time == want


def test_max_qalpha_marker_of_the_database_and_gains_tabs(project_file):
    """The marker the Database and Gain tables tabs draw is the design instant (views built in a
    subprocess: importing Panel here would change the Bokeh HTML of later report tests)."""
    import subprocess
    import sys
    from pathlib import Path

    path = project_file({"schedule.t_end_s": 40.0})
    code = f"""
import json, sys
sys.path.insert(0, {str(Path(__file__).resolve().parents[2])!r})
import panel as pn
from app.state import ProjectState
from app.views import DatabaseView, GainsView
s = ProjectState(strict_paths=True, want_stability=False)
s.load_project_file({str(path)!r})
views = [DatabaseView(state=s), GainsView(state=s)]
for v in views:
    v.show()
print(json.dumps({{"design": s.design_result.lq.t_design_s, "db": list(views[0].src_qa.data["x"]),
                  "gains": list(views[1].src_qa.data["x"])}}))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["db"] == [got["design"]] and got["gains"] == [got["design"]] and got["design"] <= 40.0


def test_stability_is_computed_only_when_wanted(project_file):
    """The app turns the analysis off while no visible tab shows it; showing one computes it."""
    s = ProjectState(strict_paths=True, want_stability=False)
    s.load_project_file(project_file())
    assert s.stability is None
    s.set_R(0.9)
    assert s.stability is None and s.timing["stability_ms"] < 1.0
    s.ensure_stability()
    assert s.stability is not None and s.want_stability
    from gcs_core.stability import analyze

    np.testing.assert_allclose(s.stability.gm_low_db, analyze(s.design_result).gm_low_db)
    s.want_stability = False
    s.set_R(1.1)
    assert s.stability is None
    s.pin()  # pinning computes the analysis of the pinned design
    assert s.pinned.stability is not None and s.pinned.design_result is s.design_result


def test_performance_run_reports_progress_and_indexes(state):
    seen = []
    state.param.watch(lambda e: seen.append(e.new), "perf_progress")
    t = [float(state.design_result.t_s[40]), float(state.design_result.lq.t_design_s)]
    state.run_performance(instants=t, reference="step", amplitude_deg=1.0, duration_s=3.0)
    assert seen == sorted(seen) and seen[-1] == 1.0 and len(seen) >= 2
    df = state.indexes_frame()
    assert list(df["run"]) == [f"step at t = {x:g} s" for x in t]
    assert df["pass"].dtype == bool and not state.perf_running and not state.perf_stale
    run = state.scenario_results[f"step at t = {t[0]:g} s"]
    # oracle: the reference is a 1° step and θ settles near it (integral action)
    assert np.rad2deg(run.sim["theta_ref"][0][-1]) == pytest.approx(1.0)
    assert abs(np.rad2deg(run.sim["theta"][0][-1]) - 1.0) < 0.2
    state.set_R(2.0)
    assert state.perf_stale
    with pytest.raises(InputError):
        state.run_performance(instants=[1e6])
    with pytest.raises(InputError):
        state.run_performance()


def test_a_failed_job_notifies_and_keeps_the_results(state, monkeypatch):
    """A performance run that fails in the worker (here the simulator refuses it): the error is a
    notification, the running flag is cleared and the previous results stay.  A scenario the
    project lacks is refused before any work, with the results kept too."""
    import app.jobs

    state.run_performance(instants=[float(state.design_result.lq.t_design_s)], duration_s=2.0)
    before = state.scenario_results
    with pytest.raises(InputError, match="no scenario 'no such scenario'"):
        state.run_performance(scenarios=["no such scenario"])
    assert not state.perf_running and state.scenario_results is before

    def refuse(*args, **kwargs):
        raise InputError("the simulator refuses", key="key 'scenarios'")

    monkeypatch.setattr(app.jobs, "simulate_batch", refuse)
    state.run_performance(instants=[float(state.design_result.lq.t_design_s)], duration_s=2.0)
    assert not state.perf_running and state.scenario_results is before
    assert state.messages[-1] == ("error", "key 'scenarios': the simulator refuses")
