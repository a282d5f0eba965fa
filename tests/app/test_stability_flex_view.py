"""The flex view of the Stability tab draws the worst case over each mode's box
(``analysis.mode_dispersions``) as a band from the nominal peak to the worst-case peak.  The live
chain computes it only when the user ticks it (it costs about one analysis per box sample and
mode); a report built in the app always has it."""

import json

import numpy as np

from app.state import ProjectState
from app.views.stability import StabilityView
from gcs_core.samples import sample_path


def _state(boxes, worst=True):
    data = json.loads(sample_path("vls_pitch").read_text())
    data["database"]["physical"] = str(sample_path("vls_pitch").parent / data["database"]["physical"])
    if boxes is None:
        data["analysis"].pop("mode_dispersions", None)
    else:
        data["analysis"]["mode_dispersions"] = boxes
    s = ProjectState(doc=None, strict_paths=False)
    s.load_project_text(json.dumps(data))
    s.ensure_stability()
    s.set_mode_worst(worst)
    return s


def test_band_from_nominal_to_worst_peak_and_failing_instants():
    s = _state([{"mode": 2, "frequency_pct": 10, "damping_factor": [0.5, 1.5]}])
    st = s.stability
    v = StabilityView(state=s)
    assert len(v.src_flex_worst) == 2 and v.src_flex_worst[0].data["t"] == []  # mode 1 has no box
    d = v.src_flex_worst[1].data
    np.testing.assert_array_equal(d["lo"], st.bend_peak_db[:, 1])
    np.testing.assert_array_equal(d["hi"], st.mode_worst.peak_db[:, 1])
    assert list(d["c"]) == list(st.mode_worst.corner[:, 1])
    bad = ~st.passes["bend2_worst"]
    assert bad.any() and list(v.src_fail["flex_worst"].data["t"]) == list(st.t_s[bad])
    labels = [getattr(i.label, "value", None) for i in v.ff.legend[0].items]
    assert labels.count("mode 2") == 1 and "worst case fails" in labels


def test_no_band_without_a_box():
    s = _state(None)
    v = StabilityView(state=s)
    assert s.stability.mode_worst is None and v.src_flex_worst == []
    labels = [getattr(i.label, "value", None) for i in v.ff.legend[0].items]
    assert "worst case fails" not in labels


def test_the_live_chain_skips_the_boxes_until_asked_and_the_report_has_them():
    from app.jobs import ReportRequest, build_report_files

    s = _state([{"mode": 2, "frequency_pct": 10, "damping_factor": [0.5, 1.5]}], worst=False)
    v = StabilityView(state=s)
    assert s.stability.mode_worst is None and v.mode_worst.visible and not v.mode_worst.value
    assert "off (tick it above)" in v.margin_note.object
    files = build_report_files(ReportRequest(s.design_result, s.stability, ()))
    assert b"stabilised over its box" in files.files["html"]
    v.show()
    v.mode_worst.value = True  # the checkbox turns it on in the chain
    assert s.want_mode_worst and s.stability.mode_worst is not None
    np.testing.assert_array_equal(v.src_flex_worst[1].data["hi"], s.stability.mode_worst.peak_db[:, 1])
