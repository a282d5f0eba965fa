"""The data users have: a MATLAB ``.mat`` database and a gain table they already have
(``gains: {table: PATH}``), through design, analysis, simulation, export and report.

Oracles: ``np.interp`` of the table (resampling), the roots of Eq. 3's rigid polynomial with
KI = 0 (closed-loop poles of the ideal simplified loop), the type-0 steady state of a PD loop
(θ/θref = −Mβ·KP/(−Mα − Mβ·KP), which an integrator would drive to 1), files read back with
scipy/pandas, and bit equality with the LQ design where the table is that design.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.io import loadmat, savemat

from gcs_core import design
from gcs_core.cli import main
from gcs_core.project import load_project
from gcs_core.stability import analyze
from synthetic import write_project

IDEAL = {"actuator": None, "sensors": {"rate_gyro": None}, "notch": None,
         "analysis": {"plant": "simplified", "bending_modes": False}}
#: A PD schedule on its own (coarser) instants: KP [rad/rad], KD [s]; KI absent (0).
T_TAB = np.arange(0.0, 120.0 + 1e-9, 2.0)
KTHETA = 1.5 + 0.01 * T_TAB
KTHETAD = 0.6 + 0.002 * T_TAB
PD_MAPPING = {"t_s": "sched.time", "KP": "sched.Ktheta", "KD": "sched.Kthetad"}


def _pd_mat(folder: Path) -> Path:
    path = folder / "pd.mat"
    savemat(path, {"sched": {"time": T_TAB, "Ktheta": KTHETA, "Kthetad": KTHETAD}})
    return path


def _pd_project(folder: Path, **overrides) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    _pd_mat(folder)
    return write_project(folder, overrides={"gains": {"table": "pd.mat", "mapping": PD_MAPPING}, **overrides})


# -- .mat databases ---------------------------------------------------------------------------
def test_mat_export_round_trip_designs_bit_for_bit(tmp_path, capsys):
    """gcs export --format mat, a project whose database is that .mat, gcs design of both: the
    gain tables are the same bytes, and the designs the same doubles."""
    src = write_project(tmp_path / "src")
    assert main(["export", str(src), "--format", "mat", "--out", str(tmp_path / "x")]) == 0
    data = json.loads(src.read_text())
    data["database"] = {"mat": {"file": "x/gcs_export.mat"}}
    matp = tmp_path / "from_mat.json"
    matp.write_text(json.dumps(data))
    for p, out in ((src, "a"), (matp, "b")):
        assert main(["design", str(p), "--out", str(tmp_path / out)]) == 0
    for f in ("gain_table.csv", "coefficients.csv", "fault_inspection.csv"):
        if (tmp_path / "a" / f).exists():
            assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    a, b = design(load_project(src)), design(load_project(matp))
    for k in ("t_s", "KP", "KI", "KD", "KP_uncapped", "KD_uncapped"):
        assert getattr(a.gains, k).tobytes() == getattr(b.gains, k).tobytes(), k
    assert a.lq.to_dict() == b.lq.to_dict()
    assert b.database.inputs[0].name == "x/gcs_export.mat"
    assert b.database.inputs[0].sha256 == hashlib.sha256((tmp_path / "x" / "gcs_export.mat").read_bytes()).hexdigest()


def test_mat_database_with_mapping(tmp_path):
    """A struct database with a leading minus and a scale factor equals the CSV database."""
    csv = write_project(tmp_path / "csv", overrides={"analysis.bending_modes": False})
    cols = pd.read_csv(tmp_path / "csv" / "coefficients.csv")
    savemat(tmp_path / "csv" / "vls.mat", {
        "traj": {"time": cols["t_s"].to_numpy(), "V": cols["U"].to_numpy(), "qbar": cols["q_dyn"].to_numpy(),
                 "alpha_rad": np.deg2rad(cols["alpha_deg"].to_numpy())},
        "coef": {"A6": cols["M_alpha"].to_numpy(), "K1": -cols["M_beta"].to_numpy(), "A1": cols["M_q"].to_numpy(),
                 "Za": cols["Z_alpha"].to_numpy() / 2.0, "Zb": cols["Z_beta"].to_numpy()}})
    data = json.loads(csv.read_text())
    data["database"] = {"mat": {"file": "vls.mat", "mapping": {
        "t_s": "traj.time", "M_alpha": "coef.A6", "M_beta": "-coef.K1", "M_q": "coef.A1", "Z_alpha": "2*coef.Za",
        "Z_beta": "coef.Zb", "U": "traj.V", "q_dyn": "traj.qbar", "alpha_deg": "57.29577951308232*traj.alpha_rad"}}}
    matp = tmp_path / "csv" / "mat.json"
    matp.write_text(json.dumps(data))
    a, b = design(load_project(csv)), design(load_project(matp))
    assert b.lq.t_design_s == a.lq.t_design_s
    np.testing.assert_allclose(b.gains.KP, a.gains.KP, rtol=1e-12)
    assert b.database["M_beta"].tobytes() == a.database["M_beta"].tobytes()  # negation is exact


# -- a PD table from a .mat with Ktheta, Kthetad -----------------------------------------------
def test_pd_table_is_the_gains_used_and_lq_stays_for_comparison(tmp_path):
    p = _pd_project(tmp_path)
    r = design(load_project(p))
    lq_only = design(load_project(write_project(tmp_path / "lq")))
    t = r.t_s
    assert r.gains_from_table and r.gain_source == "table: pd.mat"
    assert r.gains.KP.tobytes() == np.interp(t, T_TAB, KTHETA).tobytes()
    assert r.gains.KD.tobytes() == np.interp(t, T_TAB, KTHETAD).tobytes()
    assert np.all(r.gains.KI == 0.0) and not np.any(r.gains.integrator_on)
    assert r.lq.to_dict() == lq_only.lq.to_dict()
    for k in ("KP", "KI", "KD", "integrator_on"):
        assert getattr(r.lq_gain_table, k).tobytes() == getattr(lq_only.gains, k).tobytes(), k
    assert not lq_only.gains_from_table and lq_only.lq_gain_table is lq_only.gains
    roles = {f.role: f for f in r.input_files}
    assert roles["gains"].name == "pd.mat"
    assert roles["gains"].sha256 == hashlib.sha256((tmp_path / "pd.mat").read_bytes()).hexdigest()
    assert "pd.mat" in r.gains_used


def test_pd_table_closed_loop_poles_are_the_rigid_pd_roots(tmp_path):
    """Ideal simplified loop: the visible closed-loop poles are the roots of
    s² − KD·Mβ·s − (Mα + Mβ·KP) at every instant (Eq. 3 with KI = 0)."""
    r = design(load_project(_pd_project(tmp_path, **IDEAL)))
    st = analyze(r)
    Ma, Mb = r.coefficients["M_alpha"], r.coefficients["M_beta"]
    KP, KD = np.interp(r.t_s, T_TAB, KTHETA), np.interp(r.t_s, T_TAB, KTHETAD)
    for i in range(0, r.t_s.size, 17):
        want = np.sort_complex(np.roots([1.0, -KD[i] * Mb[i], -(Ma[i] + Mb[i] * KP[i])]))
        got = np.sort_complex(st.poles[i][~st.poles_hidden[i]])
        assert got == pytest.approx(want, abs=1e-8), r.t_s[i]
    assert np.all(st.stable)


def test_pd_table_simulation_keeps_the_type0_steady_state_error(tmp_path):
    """A step on the frozen ideal loop with the table's KI = 0 settles at
    −Mβ·KP/(−Mα − Mβ·KP) of the step (the LQ design's integrator would bring it to 1)."""
    sc = {"name": "step", "reference": {"type": "step", "amplitude_deg": 1.0, "start_s": 0.5},
          "frozen_time_s": 50.0, "duration_s": 25.0}
    from gcs_core.simulation import simulate

    r = design(load_project(_pd_project(tmp_path, scenarios=[sc], **IDEAL)))
    sim = simulate(r).sims[0]
    at = r.database.at([50.0])
    Ma, Mb = float(at["M_alpha"][0]), float(at["M_beta"][0])
    KP = float(np.interp(50.0, T_TAB, KTHETA))
    want = -Mb * KP / (-Ma - Mb * KP)
    final = sim["theta"][0, -1] / sim["theta_ref"][0, -1]
    assert final == pytest.approx(want, rel=1e-3)
    assert abs(final - 1.0) > 0.05  # the check can fail: an integrator would reach 1


def test_pd_table_through_the_cli(tmp_path, capsys):
    """gcs run, gcs export: the table's gains are analysed, simulated, exported and reported,
    and every output says which gains were used."""
    sc = {"name": "step", "reference": {"type": "step", "amplitude_deg": 1.0, "start_s": 0.5},
          "frozen_time_s": 50.0, "duration_s": 3.0}
    p = _pd_project(tmp_path, scenarios=[sc], **{"analysis.bending_modes": False})
    out = tmp_path / "out"
    assert main(["run", str(p), "--out", str(out)]) in (0, 3)
    err = capsys.readouterr().err
    assert "gains used: the gain table pd.mat (project key 'gains.table')" in err
    g = pd.read_csv(out / "gain_table.csv")
    np.testing.assert_allclose(g["KP"], np.interp(g["t_s"], T_TAB, KTHETA), rtol=1e-11)
    assert np.all(g["KI"] == 0)
    lq = json.loads((out / "lq_design.json").read_text())
    assert lq["gain_source"] == "table: pd.mat"
    assert (out / "lq_gain_table.csv").is_file()
    html = (out / "report.html").read_text()
    assert "The gains used are the gain table pd.mat" in html and "for comparison" in html
    assert hashlib.sha256((tmp_path / "pd.mat").read_bytes()).hexdigest() in html
    assert main(["export", str(p), "--format", "json,c,mat", "--out", str(tmp_path / "x")]) == 0
    ex = json.loads((tmp_path / "x" / "gcs_export.json").read_text())
    assert ex["gain_source"] == "table: pd.mat"
    np.testing.assert_array_equal(ex["gains"]["KP"], np.interp(ex["gains"]["t_s"], T_TAB, KTHETA))
    assert " * Gains: table: pd.mat" in (tmp_path / "x" / "gcs_gains.h").read_text()
    m = loadmat(tmp_path / "x" / "gcs_export.mat")
    assert str(m["info"]["gain_source"][0, 0][0]) == "table: pd.mat"
    assert main(["design", str(p), "--out", str(tmp_path / "d")]) == 0
    assert "gains used: the gain table pd.mat" in capsys.readouterr().err


def test_report_says_which_gains_were_used(tmp_path):
    from gcs_core.report import build_report

    r = design(load_project(_pd_project(tmp_path)))
    rep = build_report(r, compute=False, date="2030-01-01T00:00:00+00:00")
    secs = {s.id: s for s in rep.sections}
    assert "The gains used are the gain table pd.mat" in secs["gains"].paragraphs[0]
    assert "shown for comparison" in secs["lq"].paragraphs[0]
    items = dict(secs["inputs"].tables[0].rows)
    assert items["gains used"].startswith("the gain table pd.mat")
    assert ("gains", "pd.mat", hashlib.sha256((tmp_path / "pd.mat").read_bytes()).hexdigest()) in rep.hashes
    kp = next(f for f in secs["gains"].figures if f.id == "gain_KP")
    labels = [s.label for s in kp.series]
    assert labels == ["KP (table used)", "KP of the LQ design (Eq. 7, comparison)"]
    assert kp.series[1].y.tobytes() == r.lq_gain_table.KP.tobytes()


def test_fault_inspection_applies_to_table_gains(tmp_path):
    ft = {"rate_gyro": {"bias_deg_s": 2.0}, "attitude": {"bias_deg": 0.1}, "max_fraction": 0.2, "cap": True}
    r = design(load_project(_pd_project(tmp_path, fault_tolerance=ft)))
    limit = 0.2 * np.deg2rad(3.0)
    kd_max = limit / np.deg2rad(2.0)
    assert np.all(np.interp(r.t_s, T_TAB, KTHETAD) > kd_max)  # every instant is capped …
    assert np.all(r.gains.capped) and np.allclose(r.gains.KD, kd_max, rtol=1e-12)
    assert r.gains.KD_uncapped.tobytes() == np.interp(r.t_s, T_TAB, KTHETAD).tobytes()
    assert r.fault_inspection is not None and r.fault_inspection.gyro_flag.all()
    assert np.allclose(r.lq_gain_table.KD[r.lq_gain_table.capped], kd_max)  # … and the LQ comparison alike


def test_csv_table_with_other_column_names_and_signs(tmp_path):
    """A CSV controller given as Ktheta and a Kthetad of the opposite sign, mapped to KP, KD."""
    write_project(tmp_path)
    pd.DataFrame({"time": T_TAB, "Ktheta": KTHETA, "Kthetad": -KTHETAD, "phase": ["boost"] * T_TAB.size}).to_csv(
        tmp_path / "pd.csv", index=False, float_format="%.17g")
    p = write_project(tmp_path, overrides={"gains": {"table": "pd.csv", "mapping": {
        "t_s": "time", "KP": "Ktheta", "KD": "-Kthetad"}}}, name="csvpd.json")
    r = design(load_project(p))
    assert r.gains.KD.tobytes() == np.interp(r.t_s, T_TAB, KTHETAD).tobytes()
    assert r.gain_source == "table: pd.csv"


def test_mapping_errors_name_the_project_key(tmp_path):
    from gcs_core.errors import InputError

    _pd_mat(tmp_path)
    p = write_project(tmp_path, overrides={"gains": {"table": "pd.mat", "mapping": {
        "t_s": "sched.time", "Kp": "sched.Ktheta", "KD": "sched.Kthetad"}}})
    with pytest.raises(InputError, match=r"project.json: key 'gains.mapping.Kp': unknown column "
                                         r"\(did you mean 'KP'\?\)"):
        load_project(p)
    p = write_project(tmp_path, overrides={"gains": {"table": "pd.mat", "mapping": {
        "t_s": "sched.time", "KP": "sched.Ktheta", "KD": "sched.Kthetad + 1"}}})
    with pytest.raises(InputError, match=r"project.json: key 'gains.mapping.KD': 'sched.Kthetad \+ 1' is not"):
        load_project(p)


def test_csv_table_equal_to_the_lq_table_gives_the_same_analysis_bit_for_bit(tmp_path):
    """gcs export's gain_table.csv (17 digits) given back as gains.table: the analysis is the
    LQ design's, bit for bit (the table is resampled at its own instants)."""
    src = write_project(tmp_path)
    assert main(["export", str(src), "--format", "csv", "--out", str(tmp_path / "x")]) == 0
    p = write_project(tmp_path, overrides={"gains": {"table": "x/gain_table.csv"}}, name="given.json")
    a, b = design(load_project(src)), design(load_project(p))
    assert b.gains_from_table and not a.gains_from_table
    for k in ("t_s", "KP", "KI", "KD", "integrator_on", "KP_uncapped", "KD_uncapped", "capped"):
        assert getattr(a.gains, k).tobytes() == getattr(b.gains, k).tobytes(), k
    sa, sb = analyze(a), analyze(b)
    for k in ("stable", "max_real_pole", "gm_low_db", "gm_high_db", "pm_deg", "delay_margin_s", "bend_peak_db",
              "bend_pm_deg", "poles"):
        assert np.asarray(getattr(sa, k)).tobytes() == np.asarray(getattr(sb, k)).tobytes(), k


def test_tune_refuses_a_given_table(tmp_path, capsys):
    p = _pd_project(tmp_path)
    assert main(["tune", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "key 'gains'" in capsys.readouterr().err


def test_tuned_project_keeps_its_mat_database_and_gain_table_paths(tmp_path):
    """gcs tune writes <name>_tuned.json into --out: every file path is rewritten relative to it."""
    from gcs_core.cli.tune_cmd import tuned_project_data

    _pd_mat(tmp_path)
    savemat(tmp_path / "db.mat", {"t": np.arange(3.0)})
    p = write_project(tmp_path, overrides={"database": {"mat": {"file": "db.mat", "mapping": {
        "t_s": "t", "M_alpha": "t", "M_beta": "t"}}}, "gains": {"table": "pd.mat"}})
    project = load_project(p)
    out = tmp_path / "runs" / "tuned"
    tuned = {**project.data, "lq": {**project.data["lq"], "Q": [1.0, 2.0, 3.0], "R": 0.5}}
    data = tuned_project_data(project, tuned, out)
    assert data["database"]["mat"]["file"] == "../../db.mat" and data["gains"]["table"] == "../../pd.mat"
    assert data["lq"]["Q"] == [1.0, 2.0, 3.0] and data["lq"]["R"] == 0.5
    assert project.data["gains"]["table"] == "pd.mat"  # the loaded project is not changed
