"""The ``controller`` keys of issue 13 through the command line: every bad value is one line on
stderr naming the key, exit 2, nothing written; a good one adds the ``d_`` columns to
``stability.csv`` and the discrete loop to ``loops.npz``."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gcs_core.cli import main
from synthetic import write_project

# (controller, words the one line must hold)
BAD = [
    ({"sample_s": 0.0}, ["key 'controller.sample_s'", "must be > 0"]),
    ({"sample_s": -0.02}, ["key 'controller.sample_s'", "must be > 0"]),
    ({"sample_s": "20 ms"}, ["key 'controller.sample_s'", "finite number"]),
    ({"sample_s": 0.02, "compute_delay_s": 0.025},
     ["key 'controller.compute_delay_s'", "longer than the sample period"]),
    ({"sample_s": 0.02, "compute_delay_s": -0.001}, ["key 'controller.compute_delay_s'", "≥ 0"]),
    ({"sample_s": 0.02, "discretization": "bilinear"},
     ["key 'controller.discretization'", "unknown discretization"]),
    ({"sample_s": 0.02, "discretization": {"notch": "foh"}},
     ["key 'controller.discretization.notch'", "valid: tustin"]),
    ({"sample_s": 0.02, "discretization": {"gyro": "zoh"}},
     ["key 'controller.discretization.gyro'", "unknown key"]),
    ({"sample_s": 0.02, "integrator": "forward-euler"}, ["key 'controller.integrator'", "did you mean 'forward_euler'"]),
    ({"sample_s": 0.02, "prewarp_rad_s": 157.08}, ["key 'controller.prewarp_rad_s'", "Nyquist"]),
    ({"sample_s": 0.02, "prewarp_rad_s": {"notch": 400.0}}, ["key 'controller.prewarp_rad_s.notch'", "Nyquist"]),
    ({"sample_s": 0.02, "anti_alias": {"rate_gyro": {"omega_rad_s": -5.0}}},
     ["key 'controller.anti_alias.rate_gyro.omega_rad_s'", "must be > 0"]),
    ({"sample_s": 0.02, "sampel": 1}, ["key 'controller.sampel'", "unknown key"]),
    # a Nyquist frequency π/T below the rigid crossover: found by the analysis, named with the time
    ({"sample_s": 2.0}, ["key 'controller.sample_s'", "rigid crossover", "Nyquist", "t = "]),
]


@pytest.mark.parametrize("controller,words", BAD, ids=[str(i) for i in range(len(BAD))])
def test_bad_controller_key_is_one_line_exit_2(tmp_path, capsys, monkeypatch, controller, words):
    monkeypatch.delenv("GCS_DEBUG", raising=False)
    path = write_project(tmp_path, overrides={"controller": controller, "analysis.time_shifts_s": [],
                                              "analysis.dispersions": []})
    code = main(["analyze", str(path), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, err
    assert len(lines) == 1, err
    assert lines[0].startswith("gcs: error: project.json: "), lines[0]
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not list(tmp_path.glob("o/stability.csv"))


def test_sampled_controller_adds_d_columns_and_discrete_loop(tmp_path, capsys):
    path = write_project(tmp_path, overrides={"controller": {"sample_s": 0.02, "compute_delay_s": 0.005},
                                              "analysis.time_shifts_s": [], "analysis.dispersions": []})
    assert main(["analyze", str(path), "--out", str(tmp_path / "o")]) == 0
    df = pd.read_csv(tmp_path / "o" / "stability.csv")
    for c in ("d_stable", "d_gm_low_db", "d_gm_high_db", "d_pm_deg", "d_delay_margin_s", "d_delay_margin_samples",
              "d_max_abs_pole", "d_bend1_aliased", "d_bend1_folded_rad_s", "d_bend1_folded_gain_db", "d_bend1_class",
              "d_delta_pm_deg", "d_pass_all"):
        assert c in df.columns, c
    # the comparison is the difference of the two columns; the continuous columns are unchanged
    assert np.allclose(df["d_delta_pm_deg"], df["d_pm_deg"].abs() - df["pm_deg"].abs())
    z = np.load(tmp_path / "o" / "loops.npz")
    assert float(z["sample_s"]) == 0.02
    n = len(df)
    assert z["Ad"].shape[0] == n and z["Bd"].shape[2] == 1 and z["Cd"].shape[1] == 1
    # loops.npz's discrete loop closes to the reported poles' largest |z|
    Acl = z["Ad"] - z["Bd"] @ np.linalg.inv(np.eye(1) + z["Dd"]) @ z["Cd"]
    mag = np.max(np.abs(np.linalg.eigvals(Acl)), axis=1)
    assert mag == pytest.approx(df["d_max_abs_pole"].to_numpy(), rel=1e-9)
    assert np.all((mag < 1) == df["d_stable"].astype(bool))


def test_continuous_project_has_no_d_columns(tmp_path):
    path = write_project(tmp_path, overrides={"analysis.time_shifts_s": [], "analysis.dispersions": []})
    assert main(["analyze", str(path), "--out", str(tmp_path / "o")]) == 0
    df = pd.read_csv(tmp_path / "o" / "stability.csv")
    assert not [c for c in df.columns if c.startswith("d_")]
    assert "Ad" not in np.load(tmp_path / "o" / "loops.npz")
