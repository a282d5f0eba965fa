"""The report's "Filter chain" section: one table row per section, and the chain's Bode figures
with the bending-mode bands.

Oracles: each section's H(jω) written out here from the project's parameters (the gain figure is
20·log10 of their product's magnitude); the bands are the database's bending frequencies over the
schedule, widened by the project's mode-dispersion frequency range."""

import numpy as np
import pytest

from gcs_core import design, load_project
from gcs_core.report import build_report
from gcs_core.report.filters import describe_parameter, filters_section
from gcs_core.report.html import _bokeh_figure
from gcs_core.report.pdf import figure_to_pdf

CHAIN = [{"type": "notch", "name": "notch1", "omega_rad_s": {"track_mode": 1, "ratio": 1.0, "fallback_rad_s": 20.0},
          "zeta_zero": 0.05, "zeta_pole": 0.5},
         {"type": "lead_lag", "name": "lead", "omega_zero_rad_s": {"value": 4.0, "tune": {"min": 2.0, "max": 8.0}},
          "omega_pole_rad_s": 12.0},
         {"type": "lowpass", "name": "lp", "omega_rad_s": {"table": {"t_s": [0.0, 100.0], "values": [40.0, 50.0]}},
          "zeta": 0.6}]


def _h(design_result, t_s, w):
    """F(jω) at flight time t_s from the parameters above (mode 1 of the database, the table)."""
    s = 1j * w
    wn = float(np.interp(t_s, design_result.database.t_s, design_result.database["bend1_omega"]))
    notch = (s * s + 2 * 0.05 * wn * s + wn * wn) / (s * s + 2 * 0.5 * wn * s + wn * wn)
    lead = (1 + s / 4.0) / (1 + s / 12.0)
    wl = float(np.interp(t_s, [0.0, 100.0], [40.0, 50.0]))
    lp = wl * wl / (s * s + 2 * 0.6 * wl * s + wl * wl)
    return notch * lead * lp


@pytest.fixture(scope="module")
def chain_design(tmp_path_factory):
    from synthetic import write_project

    folder = tmp_path_factory.mktemp("report_filters")
    return design(load_project(write_project(folder, overrides={"filters": CHAIN}, n_modes=2)))


def test_filter_table_has_one_row_per_section(chain_design):
    sec = filters_section(chain_design)
    table = sec.tables[0]
    assert [r[:3] for r in table.rows] == [("1", "notch1", "notch"), ("2", "lead", "lead_lag"), ("3", "lp", "lowpass")]
    assert "ω1(t)" in table.rows[0][4] and "tuned in 2–8" in table.rows[1][4] and "time table" in table.rows[2][4]
    w1 = chain_design.database["bend1_omega"]
    g = chain_design.gains.t_s
    lo, hi = (float(np.interp(x, chain_design.database.t_s, w1)) for x in (g[0], g[-1]))
    assert table.rows[0][5].startswith(f"{lo:.4g}") and table.rows[0][5].endswith(f"{hi:.4g}")
    assert table.rows[1][5] == "12"


def test_bode_gain_is_the_product_of_the_sections(chain_design):
    sec = filters_section(chain_design)
    gain, phase = sec.figures
    t_d = float(chain_design.gains.t_s[np.argmin(np.abs(chain_design.gains.t_s - chain_design.lq.t_design_s))])
    line = gain.series[0]
    np.testing.assert_allclose(line.y, 20 * np.log10(np.abs(_h(chain_design, t_d, line.x))), atol=1e-9)
    band = next(s for s in gain.series if s.kind == "band")  # the chain is scheduled: its range is shaded
    assert np.all(band.y <= line.y + 1e-9) and np.all(band.y2 >= line.y - 1e-9)
    w1 = chain_design.database["bend1_omega"]
    mode1 = next(b for b in gain.bands if b.label.startswith("mode 1"))
    assert mode1.lo <= float(np.min(w1)) + 1e-9 or "dispersion" in mode1.label
    assert len(gain.bands) == 2
    assert figure_to_pdf(gain, 500.0, 200.0).startswith(b"%PDF")
    assert _bokeh_figure(phase).renderers
    # a Bode plot: log frequency axis over three decades, in the PDF and the HTML alike
    assert gain.x_log and phase.x_log
    assert line.x[-1] / line.x[0] >= 999.0
    from bokeh.models import LogScale

    assert isinstance(_bokeh_figure(gain).x_scale, LogScale)


def test_report_without_filters_has_no_filter_section(tmp_path):
    from synthetic import write_project

    d = design(load_project(write_project(tmp_path, overrides={"filters": []})))
    assert filters_section(d) is None
    rep = build_report(d, compute=False)
    assert all(s.id != "filters" for s in rep.sections)
    inputs = rep.sections[0].tables[0]
    assert dict(inputs.rows)["filters"] == "none"


@pytest.mark.parametrize("value, text", [(27.0, "27"), ({"value": 27.0, "tune": {"min": 20.0, "max": 35.0}},
                                                          "27 (tuned in 20–35)"),
                                         ({"track_mode": 2, "ratio": 0.9}, "0.9 × ω2(t) of the nominal database"),
                                         ({"table": {"t_s": [0, 1], "values": [3, 5]}}, "time table, 2 points, 3–5"),
                                         ([1.0, 0.5, 400.0], "[1, 0.5, 400]")])
def test_describe_parameter(value, text):
    assert describe_parameter(value) == text
