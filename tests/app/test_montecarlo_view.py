"""The Monte Carlo tab's scenario choice shows the scenario a run will use: the core's default
(``select_scenario(project, None)``: the first full-flight scenario) is selected and labelled,
never an empty choice.  Panel is imported in a subprocess, as in ``test_state.py``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_the_default_scenario_is_selected_and_labelled():
    code = f"""
import json, sys
sys.path.insert(0, {str(ROOT)!r})
from app.state import ProjectState
from app.views.montecarlo import MonteCarloView
s = ProjectState(want_stability=False)
s.load_default()
v = MonteCarloView(state=s)
v.show()
print(json.dumps({{"value": v.scenario.value, "labels": list(v.scenario.options),
                  "scenarios": [(sc["name"], "frozen_time_s" in sc) for sc in s.project.scenarios]}}))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=180, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    first_full_flight = next(name for name, frozen in got["scenarios"] if not frozen)
    assert got["value"] == first_full_flight
    assert f"{first_full_flight} (default)" in got["labels"]
    assert len(got["labels"]) == len(got["scenarios"])
