"""The report's digital-controller section (issue 13 item 6), on the pitch sample run by a
100 Hz flight computer with a 2 ms computation delay.

Oracles: the folded frequency of each bending mode written out here (ω_a = min over k of
|ω − 2πk/T|, the alias nearest to 0), the sampled-data minima recomputed from the result's
arrays, and the section's presence following ``controller.sample_s`` alone."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_core import design, load_project
from gcs_core.report import ResultBundle, build_report
from gcs_core.samples import sample_path
from gcs_core.stability import analyze

T_S = 0.01


def _sections(report):
    for s in report.sections:
        yield s
        yield from _sections_of(s)


def _sections_of(section):
    for sub in section.subsections:
        yield sub
        yield from _sections_of(sub)


@pytest.fixture(scope="module")
def sampled():
    project = load_project(sample_path("vls_pitch"))
    project = project.updated("controller", {"sample_s": T_S, "compute_delay_s": 0.002})
    result = design(project)
    stab = analyze(result, mode_dispersions=False)
    return result, stab, build_report(ResultBundle(result, stab), compute=False, date="2026-01-01T00:00:00Z")


def test_the_section_exists_only_for_a_sampled_controller(sampled):
    _, _, report = sampled
    assert [s.id for s in _sections(report) if s.id == "stability-digital"] == ["stability-digital"]
    result = design(load_project(sample_path("vls_pitch")).updated("controller", {"sample_s": None}))
    plain = build_report(ResultBundle(result, analyze(result, mode_dispersions=False)), compute=False,
                         date="2026-01-01T00:00:00Z")
    assert not [s for s in _sections(plain) if s.id == "stability-digital"]
    assert not [c for c in plain.summary if "sampled" in c.name]


def test_controller_table_states_the_rate_and_the_delay(sampled):
    _, _, report = sampled
    sec = next(s for s in _sections(report) if s.id == "stability-digital")
    rows = dict(sec.tables[0].rows)
    assert rows["sample period T"] == "10 ms (100 Hz)"
    assert rows["computation delay"] == "2 ms (0.2 samples)"
    assert rows["Nyquist frequency π/T"].startswith(f"{np.pi / T_S:.4g}")


def test_sampled_minima_and_checks_follow_the_discrete_result(sampled):
    _, stab, report = sampled
    d = stab.discrete
    sec = next(s for s in _sections(report) if s.id == "stability-digital")
    margins = {r[0]: r for r in sec.tables[1].rows}
    i = int(np.argmin(d.gm_high_db))
    assert margins["gm_high"][2].startswith(f"{d.gm_high_db[i]:.4g} dB")
    assert margins["gm_high"][5] == ("PASS" if np.all(d.gm_high_db[d.stable] >= 6.0) else "FAIL")
    checks = {c.name: c for c in report.summary if "sampled at T = 10 ms" in c.name}
    assert checks["stability, sampled at T = 10 ms: closed loop stable"].status == (
        "PASS" if np.all(d.stable) else "FAIL")
    failing_pm = int(np.sum(~(d.stable & (np.abs(d.pm_deg) >= 30.0))))
    pm = checks["stability, sampled at T = 10 ms: pm_deg"]
    assert (pm.status == "FAIL") == (failing_pm > 0)
    if failing_pm:
        assert f"fails at {failing_pm} instant(s)" in pm.value


def test_aliasing_table_lists_the_folded_modes(sampled):
    result, stab, report = sampled
    sec = next(s for s in _sections(report) if s.id == "stability-digital")
    table = sec.tables[2]
    wn = np.pi / T_S
    for j in range(stab.n_modes):
        w = np.asarray(result.coefficients[f"bend{j + 1}_omega"], float)
        above = w > wn
        rows = [r for r in table.rows if r[0] == f"mode {j + 1}"]
        assert bool(rows) == bool(np.any(above))
        if rows:
            k = np.round(w[above] / (2 * wn))  # the nearest multiple of the sampling frequency
            folded = np.abs(w[above] - 2 * wn * k)
            lo, hi = rows[0][2].removesuffix(" rad/s").split(" – ")
            assert float(lo) == pytest.approx(folded.min(), rel=1e-3)
            assert float(hi) == pytest.approx(folded.max(), rel=1e-3)
            assert f"({int(above.sum())} instants)" in rows[0][1]


def test_the_verdict_is_the_sampled_loop_s_too():
    """A design whose continuous loop meets every requirement (the one-notch sample, R = 6.4) but
    whose 50 Hz sampled loop does not: ``passed`` (``gcs analyze --strict``, the report's overall
    status) is False."""
    from sample_helpers import one_notch_project

    project = one_notch_project("vls_pitch").updated("lq.R", 6.4).updated("controller", {"sample_s": 0.02})
    st = analyze(design(project), mode_dispersions=False)
    assert np.all(st.passes["all"]), "premise: the continuous analysis passes"
    assert not st.discrete.passed and not st.passed
