"""The README's three-command design loop on both shipped samples, through the CLI (issue 14
item 5): ``gcs run --strict`` on the shipped sample fails (exit 3); ``gcs tune --strict`` finds a
design that meets every requirement (exit 0) and writes the tuned project, its history and its
"bounded by" table; ``gcs run --strict`` on the tuned project passes (exit 0), requirement by
requirement, with the requirements, the scenarios, the schedule (gain-hold window included), the
staging filter and the mode-dispersion box unchanged.

Oracles beyond the tool's own verdict: the tuned stability table is checked column by column
against the requirements written out here (6 dB, 6 dB, 30°, and each mode gain- or
phase-stabilised at every instant, nominal and over its box), and the tuned step at max Qα
against the 10–90 % rise time and the overshoot computed here from the response in
``responses.npz``."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gcs_core.cli import EXIT_REQUIREMENT, main
from gcs_core.project import load_project
from gcs_core.samples import sample_path

pytestmark = pytest.mark.slow

#: The tuner's budget; from the shipped starts it stops well before (docs/tuning.md § the samples).
EVALS = 150


def _rise_and_overshoot(t, y, t0, amplitude):
    """10–90 % rise time [s] and overshoot [%] of the response ``y`` to a step of ``amplitude``
    applied at ``t0`` (both relative to the commanded value: the loop has an integrator)."""
    after = t >= t0
    t, y = t[after], y[after] / amplitude
    return t[np.argmax(y >= 0.9)] - t[np.argmax(y >= 0.1)], 100.0 * (y.max() - 1.0)


@pytest.mark.parametrize("sample", ["vls_pitch", "vls_yaw"])
def test_readme_loop_closes(sample, tmp_path, capsys):
    start = load_project(sample_path(sample))
    assert main(["run", sample, "--out", str(tmp_path / "start"), "--strict"]) == EXIT_REQUIREMENT
    code = main(["tune", sample, "--out", str(tmp_path / "tune"), "--max-evals", str(EVALS), "--strict"])
    err = capsys.readouterr().err
    assert "design meeting every requirement found" in err, err[-2000:]
    assert code == 0
    hist = pd.read_csv(tmp_path / "tune" / "tune_history.csv")
    assert hist["phase"].iloc[0] == "start" and not hist["met"].iloc[0]
    assert hist.loc[hist["full"], "met"].any()
    bounds = pd.read_csv(tmp_path / "tune" / "tune_bounds.csv")
    assert bounds["met"].all()

    tuned_path = tmp_path / "tune" / f"{sample}_tuned.json"
    tuned = load_project(tuned_path)
    for key in ("requirements", "scenarios", "actuator", "sensors", "schedule", "analysis", "controller"):
        assert tuned.data[key] == start.data[key], key
    assert tuned.data["schedule"]["gain_hold"] == start.data["schedule"]["gain_hold"]
    assert tuned.data["filters"][-1] == start.data["filters"][-1]  # the staging section is not tuned
    assert tuned.data["lq"]["R"] == start.data["lq"]["R"]

    out = tmp_path / "tuned"
    assert main(["run", str(tuned_path), "--out", str(out), "--strict"]) == 0
    req = start.data["requirements"]
    st = pd.read_csv(out / "stability.csv")
    assert st["stable"].astype(bool).all() and st["d_stable"].astype(bool).all()
    for col in ("gm_low_db", "gm_high_db", "d_gm_low_db", "d_gm_high_db"):
        assert st[col].min() >= req[col.removeprefix("d_")], col
    for col in ("pm_deg", "d_pm_deg"):
        assert st[col].abs().min() >= req["pm_deg"], col
    for mode in ("bend1", "bend2", "bend1_worst", "bend2_worst"):
        gain_ok = st[f"{mode}_peak_db"] <= req["flex_gain_db"]
        phase_ok = st[f"{mode}_pm_deg"] >= req["flex_pm_deg"]
        assert (gain_ok | phase_ok).all(), mode

    sc = next(s for s in start.data["scenarios"] if s["name"].startswith("Step 1 deg at max Q-alpha"))
    with np.load(out / "responses.npz") as npz:
        t, theta = npz[f"{sc['name']}/t_s"], npz[f"{sc['name']}/theta_deg"]
    rise, overshoot = _rise_and_overshoot(t, theta, sc["reference"]["start_s"], sc["reference"]["amplitude_deg"])
    lo, hi = req["rise_time_s"]
    assert lo <= rise <= hi and overshoot <= req["overshoot_pct"]
