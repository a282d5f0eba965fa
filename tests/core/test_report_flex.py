"""The report's "Bending modes" section: each mode's peak against time, its worst case over the box
of ``analysis.mode_dispersions`` as a band, and the table of nominal and worst-case classes."""

import numpy as np
import pytest

from gcs_core import design, load_project
from gcs_core.report import build as report_build
from gcs_core.report.html import _bokeh_figure
from gcs_core.report.model import STATUS_FAIL
from gcs_core.report.pdf import figure_to_pdf
from gcs_core.samples import sample_path
from gcs_core.stability import analyze


@pytest.fixture(scope="module")
def pitch():
    d = design(load_project(sample_path("vls_pitch")))
    return d, analyze(d, zeros=False, limit_cycle_instants=[])


def test_flex_section_draws_the_worst_case_band_and_counts_the_failures(pitch):
    d, st = pitch
    assert st.mode_worst is not None and st.mode_worst.dispersed.all()  # the sample gives both modes a box
    sec, checks, _ = report_build.stability_section(d, st)
    flex = next(s for s in sec.subsections if s.id == "stability-flex")
    fig = flex.figures[0]
    for j in range(st.n_modes):
        band = next(s for s in fig.series if s.label == f"mode {j + 1}: worst case over its box")
        assert band.kind == "band"
        np.testing.assert_array_equal(band.y, st.bend_peak_db[:, j])
        np.testing.assert_array_equal(band.y2, st.mode_worst.peak_db[:, j])
        row = flex.tables[0].rows[j]
        assert row[2] == str(int(np.sum(~st.passes[f"bend{j + 1}"])))
        assert row[5] == str(int(np.sum(~st.passes[f"bend{j + 1}_worst"])))
        check = next(c for c in checks if c.name.startswith(f"stability: bending mode {j + 1} stabilised over"))
        assert check.status == (STATUS_FAIL if not np.all(st.passes[f"bend{j + 1}_worst"]) else "PASS")
    assert figure_to_pdf(fig, 500.0, 200.0).startswith(b"%PDF")
    assert any(type(r.glyph).__name__ == "VArea" for r in _bokeh_figure(fig).renderers)


def test_flex_section_without_a_box(pitch):
    d, _ = pitch
    st = analyze(d, zeros=False, limit_cycle_instants=[], mode_dispersions=False)
    sec, checks, _ = report_build.stability_section(d, st)
    flex = next(s for s in sec.subsections if s.id == "stability-flex")
    assert all(s.kind != "band" for s in flex.figures[0].series)
    assert all(r[3] == "–" for r in flex.tables[0].rows)
    assert not any("over its box" in c.name for c in checks)
