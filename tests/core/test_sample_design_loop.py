"""The README's three-command design loop on both shipped samples, through the CLI (issue 14
item 5): ``gcs run --strict`` on the shipped sample fails (exit 3); ``gcs tune`` writes the tuned
project, its history and its "bounded by" table, and never returns a design worse than the start;
``gcs run --strict`` on the tuned project gives the verdict ``gcs tune`` announced (exit 0 exactly
when it said a design meets every requirement), requirement by requirement, with the
requirements, the scenarios and the mode-dispersion box unchanged.

The budget here is small (``EVALS`` designs; the whole test about 55 s per sample on the loaded 2-core machine): the
search from the shipped start does not reach a passing design within it, nor within 300 designs
(``docs/tuning.md`` § the samples), so this checks the loop's agreement, not its closing."""

from __future__ import annotations

import pandas as pd
import pytest

from gcs_core.cli import EXIT_REQUIREMENT, main
from gcs_core.project import load_project
from gcs_core.samples import sample_path

pytestmark = pytest.mark.slow

EVALS = 12


@pytest.mark.parametrize("sample", ["vls_pitch", "vls_yaw"])
def test_readme_loop_agrees_with_itself(sample, tmp_path, capsys):
    start = load_project(sample_path(sample))
    assert main(["run", sample, "--out", str(tmp_path / "start"), "--strict"]) == EXIT_REQUIREMENT
    code = main(["tune", sample, "--out", str(tmp_path / "tune"), "--max-evals", str(EVALS), "--strict"])
    err = capsys.readouterr().err
    assert "bounded by" in err
    met = "design meeting every requirement found" in err
    assert code == (0 if met else EXIT_REQUIREMENT)
    hist = pd.read_csv(tmp_path / "tune" / "tune_history.csv")
    assert hist["phase"].iloc[0] == "start" and not hist["met"].iloc[0]
    bounds = pd.read_csv(tmp_path / "tune" / "tune_bounds.csv")
    assert bounds["met"].all() == met
    assert hist.loc[hist["full"], "violation"].min() <= hist["violation"].iloc[0]
    tuned_path = tmp_path / "tune" / f"{sample}_tuned.json"
    tuned = load_project(tuned_path)
    for key in ("requirements", "scenarios", "actuator", "sensors", "schedule"):
        assert tuned.data[key] == start.data[key], key
    assert tuned.data["analysis"] == start.data["analysis"]
    assert tuned.data["lq"]["R"] == start.data["lq"]["R"]
    assert main(["run", str(tuned_path), "--out", str(tmp_path / "tuned"), "--strict"]) == (
        0 if met else EXIT_REQUIREMENT)
    st = pd.read_csv(tmp_path / "tuned" / "stability.csv")
    rows = dict(zip(bounds["name"], bounds["met"]))
    for req in ("gm_low_db", "gm_high_db", "pm_deg"):
        assert bool(st[f"pass_{req}"].all()) == bool(rows[req]), req
    for col in (c for c in st.columns if c.startswith("pass_bend")):
        mode = col.removeprefix("pass_")
        flags = [v for k, v in rows.items() if k in (f"{mode}_peak_db", f"{mode}_pm_deg")]
        assert flags and bool(st[col].all()) == bool(flags[0]), mode
