"""The filter chain in the app's session state and on the Filters tab, without a browser: edits,
undo and redo of every design change, bad input kept out, the Bode plot against the closed form,
and the server compute of a filter edit on the sample (printed; no timed asserts)."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_core.errors import InputError

from app.filters import param_views
from app.history import DesignHistory
from app.state import ProjectState
from app.views.design import DesignControls
from app.views.filters import FiltersView
from synthetic import DELETE

NOTCH = {"type": "notch", "name": "notch1", "omega_rad_s": 20.0, "zeta_zero": 0.05, "zeta_pole": 0.5}


class Clock:
    """A clock the test moves: every design change is an undo step of its own unless it says so."""

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        self.t += 10.0
        return self.t


def v2(filters, **extra):
    return {"schema_version": 2, "notch": DELETE, "filters": filters, **extra}


@pytest.fixture
def fstate(project_file):
    s = ProjectState(doc=None, strict_paths=True)
    s.load_project_file(project_file(v2([dict(NOTCH)])))
    s.history = DesignHistory(clock=Clock())
    return s


def peaks(st):
    return np.nan_to_num(st.bend_peak_db, nan=-999.0, posinf=999.0, neginf=-999.0)


def notch_db(w, w0, zz, zp):
    """|H(jω)| [dB] of the notch, closed form."""
    num = w0**2 - w**2 + 2j * zz * w0 * w
    den = w0**2 - w**2 + 2j * zp * w0 * w
    return 20 * np.log10(np.abs(num / den))


# ------------------------------------------------------------------------------- edits and undo
def test_parameter_edit_reanalyses_and_undo_redo_restore(fstate):
    s = fstate
    st0, d0 = s.stability, s.design_result
    assert st0 is not None and s.filters_data == [NOTCH]
    s.set_filter_parameter("filters[0].zeta_pole", 0.15)
    assert s.project.data["filters"][0]["zeta_pole"] == 0.15
    assert s.design_result.project.data["filters"] == s.project.data["filters"]  # the chain ran on the edit
    assert not np.allclose(peaks(s.stability), peaks(st0)), "a shallower notch changes the mode-1 peak"
    assert s.can_undo and not s.can_redo and s.modified
    s.undo()
    assert s.project.data["filters"] == [NOTCH] and not s.modified and s.can_redo
    np.testing.assert_allclose(peaks(s.stability), peaks(st0))
    np.testing.assert_allclose(s.design_result.gains.KP, d0.gains.KP)
    s.redo()
    assert s.project.data["filters"][0]["zeta_pole"] == 0.15 and s.stability.bend_peak_db is not None


def test_structure_edits_and_undo_back_to_start(fstate):
    s = fstate
    s.add_filter("lowpass")
    s.add_filter("lead_lag")
    assert [f["name"] for f in s.filters_data] == ["notch1", "lowpass2", "lead_lag3"]
    s.move_filter(2, -2)
    assert [f["name"] for f in s.filters_data] == ["lead_lag3", "notch1", "lowpass2"]
    s.remove_filter(1)
    assert [f["type"] for f in s.filters_data] == ["lead_lag", "lowpass"]
    assert s.design_result.project.data["filters"] == s.filters_data
    for _ in range(4):
        s.undo()
    assert s.filters_data == [NOTCH] and not s.can_undo
    for _ in range(4):
        s.redo()
    assert [f["type"] for f in s.filters_data] == ["lead_lag", "lowpass"]


def test_tune_range_marks_and_clears(fstate):
    s = fstate
    s.set_filter_tune("filters[0].omega_rad_s", (15.0, 30.0))
    assert s.filters_data[0]["omega_rad_s"] == {"value": 20.0, "tune": {"min": 15.0, "max": 30.0}}
    s.set_filter_parameter("filters[0].omega_rad_s", 25.0)  # keeps the range (with_parameters)
    assert s.filters_data[0]["omega_rad_s"] == {"value": 25.0, "tune": {"min": 15.0, "max": 30.0}}
    s.set_filter_tune("filters[0].omega_rad_s", None)
    assert s.filters_data[0]["omega_rad_s"] == 25.0


def test_qr_design_instant_and_filters_share_one_history(fstate):
    s = fstate
    R0, t0 = s.project.data["lq"]["R"], s.design_result.lq.t_design_s
    controls = DesignControls(state=s)
    s.set_R(1.5)
    s.set_design_time(30.0)
    s.set_filter_parameter("filters[0].zeta_zero", 0.1)
    s.undo()
    assert s.filters_data == [NOTCH] and s.design_result.lq.t_design_s == 30.0
    s.undo()
    assert s.design_result.lq.t_design_s == pytest.approx(t0)
    assert controls.instant.value == "max Qα"
    s.undo()
    assert s.project.data["lq"]["R"] == R0 and controls.r_slider.value == pytest.approx(R0)
    assert not s.modified


def test_slider_drag_is_one_undo_step(fstate):
    s = fstate
    s.history = DesignHistory()  # the real clock: the values below arrive within the coalescing time
    for z in np.linspace(0.5, 0.2, 12):
        s.set_filter_parameter("filters[0].zeta_pole", float(z))
    for R in (0.5, 0.6, 0.7):
        s.set_R(R)
    s.undo()
    assert s.project.data["lq"]["R"] == 0.4 and s.filters_data[0]["zeta_pole"] == pytest.approx(0.2)
    s.undo()
    assert s.filters_data == [NOTCH] and not s.can_undo


def test_gain_edit_is_undoable(fstate):
    s = fstate
    t = float(s.design_result.gains.t_s[40])
    s.set_gain_edit("KP", t, 3.0)
    assert s.design_result.gains.KP[40] == 3.0
    s.undo()
    assert s.gain_edits == () and s.design_result.gains.KP[40] != 3.0


def test_loading_a_project_clears_the_history(fstate, project_file):
    fstate.set_R(2.0)
    fstate.load_project_file(project_file(v2([]), folder="other"))
    assert not fstate.can_undo and not fstate.can_redo
    fstate.undo()  # nothing to undo: no change
    assert fstate.filters_data == []


# ------------------------------------------------------------------------------- bad input
TRACKED = {"type": "notch", "name": "notch1", "omega_rad_s": {"track_mode": 1, "ratio": 1.0, "fallback_rad_s": 20.0},
           "zeta_zero": 0.05, "zeta_pole": 0.5}
BAD = [
    ("zeta ≤ 0", [NOTCH], lambda s: s.set_filter_parameter("filters[0].zeta_pole", 0.0), "filters[0].zeta_pole"),
    ("zeta_zero ≥ zeta_pole", [NOTCH], lambda s: s.set_filter_parameter("filters[0].zeta_zero", 0.9),
     "filters[0].zeta_zero"),
    ("frequency ≤ 0", [NOTCH], lambda s: s.set_filter_parameter("filters[0].omega_rad_s", -3.0),
     "filters[0].omega_rad_s"),
    ("ratio ≤ 0", [TRACKED], lambda s: s.set_filter_parameter("filters[0].omega_rad_s.ratio", 0.0),
     "filters[0].omega_rad_s"),
    ("tune min ≥ max", [NOTCH], lambda s: s.set_filter_tune("filters[0].zeta_pole", (0.6, 0.4)),
     "filters[0].zeta_pole"),
    ("value outside the tune range", [NOTCH], lambda s: s.set_filter_tune("filters[0].zeta_pole", (0.1, 0.3)),
     "filters[0].zeta_pole"),
    ("unknown type", [NOTCH], lambda s: s.set_filters([{**NOTCH, "type": "bandpass"}]), "filters[0].type"),
    ("unknown type added", [NOTCH], lambda s: s.add_filter("bandpass"), "filters[1].type"),
    ("mode the database lacks", [NOTCH],
     lambda s: s.set_filters([{**TRACKED, "omega_rad_s": {"track_mode": 3, "ratio": 1.0}}]), "filters[0].omega_rad_s"),
]


@pytest.mark.parametrize("what, filters, change, key", BAD, ids=[b[0] for b in BAD])
def test_bad_filter_input_is_refused_and_the_design_kept(project_file, what, filters, change, key):
    s = ProjectState(doc=None, strict_paths=True)
    s.load_project_file(project_file(v2(filters)))
    project, design_result, stability = s.project, s.design_result, s.stability
    with pytest.raises(InputError) as err:
        change(s)
    msg = str(err.value)
    assert "\n" not in msg and key in msg, msg
    assert s.project is project and s.design_result is design_result and s.stability is stability
    assert not s.can_undo and not s.modified


def test_section_above_nyquist_is_refused(project_file):
    s = ProjectState(doc=None, strict_paths=True)
    s.load_project_file(project_file(v2([dict(NOTCH), {"type": "lowpass", "name": "lp", "omega_rad_s": 30.0,
                                                         "zeta": 0.7}], controller={"sample_s": 0.05})))
    project = s.project
    with pytest.raises(InputError, match=r"filters\[1\]\.omega_rad_s.*Nyquist|Nyquist.*filters\[1\]\.omega_rad_s"):
        s.set_filter_parameter("filters[1].omega_rad_s", 70.0)  # π/T = 62.8 rad/s
    assert s.project is project


def test_bad_input_on_the_tab_is_one_notification_and_the_widgets_show_the_kept_design(fstate):
    s = fstate
    view = FiltersView(state=s)
    view.show()
    project = s.project
    ed = view._editors[0]
    zp = ed.sliders["filters[0].zeta_pole"]
    zp.entry.value = 0.0  # typed ζ ≤ 0
    assert [m for m in s.messages if m[0] == "error"], s.messages
    level, msg = s.messages[-1]
    assert level == "error" and "filters[0].zeta_pole" in msg and "\n" not in msg
    assert s.project is project and zp.value == 0.5 and zp.entry.value == 0.5
    n = len(s.messages)
    zz = view._editors[0].sliders["filters[0].zeta_zero"]
    zz.entry.value = 0.8  # above ζ pole
    assert len(s.messages) == n + 1 and "zeta_zero" in s.messages[-1][1]
    assert s.project is project and zz.entry.value == 0.05 and zz.value == 0.05
    tune, lo, hi = view._editors[0].tunes["filters[0].zeta_pole"]
    tune.value = True  # the default range (v/2, 2v) is fine
    assert s.filters_data[0]["zeta_pole"]["tune"] == {"min": 0.25, "max": 1.0}
    lo.value = 2.0  # min ≥ max
    assert "filters[0].zeta_pole" in s.messages[-1][1]
    assert view._editors[0].tunes["filters[0].zeta_pole"][1].value == 0.25
    view.add_type.value = "lowpass"
    view.add.clicks += 1
    assert [f["type"] for f in s.filters_data] == ["notch", "lowpass"] and len(view._editors) == 2


# ------------------------------------------------------------------------------- Bode plot
def test_bode_of_the_chain_is_the_closed_form_and_follows_a_typed_edit(fstate):
    s = fstate
    view = FiltersView(state=s)
    view.show()
    d = view.src_bode.data
    w = np.asarray(d["w"])
    np.testing.assert_allclose(d["mag_db"], notch_db(w, 20.0, 0.05, 0.5), atol=1e-9)
    i0 = int(np.argmin(np.abs(w - 20.0)))
    view._editors[0].sliders["filters[0].zeta_pole"].entry.value = 0.25
    d = view.src_bode.data
    np.testing.assert_allclose(d["mag_db"], notch_db(w, 20.0, 0.05, 0.25), atol=1e-9)
    assert d["mag_db"][i0] == pytest.approx(20 * np.log10(0.05 / 0.25), abs=0.5)
    # the margins on the tab follow the analysis of the edited design
    peak = s.stability.bend_peak_db[:, 0]
    np.testing.assert_allclose(np.asarray(view.src_flex.data["ys"][0]), np.where(np.isfinite(peak), peak, np.nan),
                               equal_nan=True)
    # the mode band: ω₁ over the schedule
    om = s.design_result.coefficients["bend1_omega"]
    assert view.src_bands.data["n0"] == [pytest.approx(om.min())] and view.src_bands.data["n1"] == [
        pytest.approx(om.max())]
    s.undo()
    np.testing.assert_allclose(view.src_bode.data["mag_db"], notch_db(w, 20.0, 0.05, 0.5), atol=1e-9)
    assert view._editors[0].sliders["filters[0].zeta_pole"].value == 0.5


def test_mode_bands_widened_by_the_dispersion_box(project_file):
    s = ProjectState(doc=None, strict_paths=True)
    s.load_project_file(project_file(v2([dict(NOTCH)], analysis={
        "plant": "detailed", "bending_modes": True, "mode_dispersions": [{"mode": 1, "frequency_pct": [-10, 20]}]})))
    view = FiltersView(state=s)
    view.show()
    om = s.design_result.coefficients["bend1_omega"]
    b = view.src_bands.data
    assert b["x0"][0] == pytest.approx(0.9 * om.min()) and b["x1"][0] == pytest.approx(1.2 * om.max())
    assert b["n0"][0] == pytest.approx(om.min()) and b["n1"][0] == pytest.approx(om.max())


# ------------------------------------------------------------------------------- compute time
def test_filter_edit_compute_time_on_the_sample(capsys):
    """The server compute of a filter edit on vls_pitch with every Stability view's analysis
    (design + stability, the sidebar's status line), printed for the report."""
    s = ProjectState(doc=None, strict_paths=True)
    s.load_default()
    assert s.filters_data, "the sample has a filter chain"
    pv = next(p for p in param_views(s.filters_data)[0] if p.param.startswith("zeta") and p.form == "constant")
    key, base = pv.key, s.filters_data[0]
    rows = []
    for f in (1.2, 1.1, 0.95, 1.05, 1.0):
        s.set_filter_parameter(key, pv.value * f)
        rows.append(s.timing)
    assert all(r["version"] for r in rows) and s.stability is not None
    total = sorted(r["design_ms"] + r["stability_ms"] for r in rows)
    with capsys.disabled():
        print(f"\nfilter edit on vls_pitch ({key}, {s.stability.t_s.size} instants): server compute "
              f"median {total[len(total) // 2]:.0f} ms, max {total[-1]:.0f} ms "
              f"(design {rows[-1]['design_ms']:.0f} ms, stability {rows[-1]['stability_ms']:.0f} ms); section {base}")
