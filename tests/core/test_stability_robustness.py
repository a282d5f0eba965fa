"""The robustness cases run at the same time (``robustness._concurrently``): each result is the one
a lone analysis of that case gives, to the bit, whatever the threads do."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_core import threads
from gcs_core.pipeline import design
from gcs_core.project import load_project
from gcs_core.stability import analyze, analyze_with_robustness, run_robustness

FIELDS = ("stable", "gm_low_db", "gm_high_db", "pm_deg", "delay_margin_s", "bend_peak_db", "bend_class")


@pytest.fixture()
def cases_design(synthetic_project):
    p = synthetic_project({"analysis": {"plant": "detailed", "bending_modes": True, "time_shifts_s": [-2.0, 3.0],
                                        "dispersions": [{"name": "hot", "M_alpha": 1.3, "M_beta": 0.8},
                                                        {"name": "cold", "M_alpha": 0.8}]},
                           "notch": {"omega_rad_s": 20.0, "zeta_zero": 0.05, "zeta_pole": 0.5},
                           "schedule": {"step_s": 2.0, "t_start_s": 0.0, "t_end_s": 100.0}})
    return design(load_project(p))


def _same(a, b):
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


@pytest.mark.parametrize("cpus", [1, 2, 4])
def test_concurrent_cases_equal_lone_analyses(cases_design, monkeypatch, cpus):
    monkeypatch.setattr(threads, "n_cpus", lambda: cpus)
    nominal, rob = analyze_with_robustness(cases_design)
    assert [c.name for c in rob.cases] == ["shift -2 s", "shift +3 s", "hot", "cold"]
    _same(nominal, analyze(cases_design))
    assert nominal.with_zeros and not any(r.with_zeros for r in rob.results)
    for c, r in zip(rob.cases, rob.results):
        _same(r, analyze(cases_design, time_shift_s=c.time_shift_s, scale=dict(c.scale) or None, zeros=False))
    again = run_robustness(cases_design)
    for r, s in zip(rob.results, again.results):
        _same(r, s)
    # the cases differ from each other (the test would pass on four copies of one analysis otherwise)
    assert len({r.gm_low_db.tobytes() for r in rob.results}) == 4
