"""The robustness cases run at the same time (``gcs_core.threads.concurrently``): each result is the one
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


def test_a_sampled_design_analyses_both_ways_at_once_with_the_lone_results(cases_design, monkeypatch):
    """analyze() runs the continuous and the sampled-data analysis at the same time; each equals
    the lone analysis, and a rate whose Nyquist frequency is below the crossover is still refused
    with the crossover error (checked after both have run)."""
    from gcs_core.errors import InputError
    from gcs_core.model import loop_model_from_design
    from gcs_core.stability import analyze_model
    from gcs_core.stability.discrete import analyze_discrete

    project = cases_design.project.updated("controller", {"sample_s": 0.01})
    sampled = design(project)
    monkeypatch.setattr(threads, "n_cpus", lambda: 2)
    both = analyze(sampled, mode_dispersions=False)
    model = loop_model_from_design(sampled)
    lone = analyze_model(model, project.requirements, frequency_range=project.analysis.frequency_range)
    _same(both, lone)
    assert "_zeros_pair" in both.__dict__  # computed while the sampled analysis ran, kept by replace()
    np.testing.assert_array_equal(both.zeros, lone.zeros)
    np.testing.assert_array_equal(both.zeros_valid, lone.zeros_valid)
    d = analyze_discrete(model, project.digital_controller, project.requirements, continuous=lone)
    for f in ("stable", "gm_low_db", "gm_high_db", "pm_deg", "delay_margin_s"):
        np.testing.assert_array_equal(getattr(both.discrete, f), getattr(d, f), err_msg=f)
    slow = design(project.updated("controller", {"sample_s": 2.0}))
    with pytest.raises(InputError, match="controller.sample_s.*crossover"):
        analyze(slow, mode_dispersions=False)
