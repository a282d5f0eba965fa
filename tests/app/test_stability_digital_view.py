"""The Stability and Project tabs with a flight-computer rate (issue 13 item 5): the sampled
margins drawn over the continuous ones, a z-plane pole map with the unit circle, the rate, the
verdict and the folded bending modes; nothing of it for a continuous controller."""

import json

import numpy as np
import pytest

from app.state import ProjectState
from app.views.project import ProjectView
from app.views.stability import StabilityView
from gcs_core.digital.spec import describe_controller, parse_digital_controller
from gcs_core.samples import sample_path


def _state(controller):
    data = json.loads(sample_path("vls_pitch").read_text())
    data["database"]["physical"] = str(sample_path("vls_pitch").parent / data["database"]["physical"])
    data["controller"] = controller
    s = ProjectState(doc=None, strict_paths=False)
    s.load_project_text(json.dumps(data))
    s.ensure_stability()
    return s


@pytest.fixture(scope="module")
def sampled():
    s = _state({"sample_s": 0.01, "compute_delay_s": 0.002})
    v = StabilityView(state=s)
    v.show()
    return s, v


def test_sampled_margins_over_the_continuous_ones(sampled):
    s, v = sampled
    d = s.stability.discrete
    assert d is not None and all(r.visible for r in v._sampled_lines)
    np.testing.assert_array_equal(v.src_md.data["t"], d.t_s)
    finite = np.isfinite(d.gm_high_db)
    np.testing.assert_array_equal(np.asarray(v.src_md.data["gm_high"])[finite], d.gm_high_db[finite])
    np.testing.assert_array_equal(np.asarray(v.src_md.data["pm"]), np.abs(d.pm_deg))


def test_z_plane_map_with_the_unit_circle(sampled):
    s, v = sampled
    d = s.stability.discrete
    assert v.plane.visible and (v.zp is None or not v.zp.visible)
    v.plane.value = "z-plane"
    assert v.zp.visible and not v.pz.visible
    z = np.asarray(v.src_zpoles.data["re"]) + 1j * np.asarray(v.src_zpoles.data["im"])
    assert z.size == int(np.sum(~d.poles_hidden))
    assert np.all(np.abs(z) < 1.0) == bool(np.all(d.stable))  # inside the circle ⇔ the verdict
    i = int(np.argmin(np.abs(d.t_s - s.selected_time)))
    sel = np.asarray(v.src_sel_zpoles.data["re"]) + 1j * np.asarray(v.src_sel_zpoles.data["im"])
    np.testing.assert_array_equal(np.sort_complex(sel), np.sort_complex(d.poles[i, ~d.poles_hidden[i]]))
    v.plane.value = "s-plane"


def test_rate_verdict_and_aliasing_are_stated(sampled):
    s, v = sampled
    text = v.digital_note.object
    assert "sampled at T = 10 ms (100 Hz)" in text and "computation delay 2 ms" in text
    assert s.stability.discrete.summary() in text
    folded = np.any(s.stability.discrete.flex.aliased, axis=0)
    assert ("**Aliasing**" in text) == bool(np.any(folded))
    for j in np.flatnonzero(folded):
        assert f"| mode {j + 1} |" in text
    pv = ProjectView(state=s)
    pv.show()
    assert "| controller | sampled at T = 10 ms" in pv.summary.object.replace("\\", "")


def test_nothing_sampled_for_a_continuous_controller():
    s = _state({"sample_s": None})
    v = StabilityView(state=s)
    v.show()
    assert s.stability.discrete is None
    assert not any(r.visible for r in v._sampled_lines) and not v.plane.visible and not v.digital_note.visible
    assert v.zp is None and v.pz.visible


@pytest.mark.parametrize("controller, text", [
    (None, "continuous (no controller.sample_s)"),
    ({"sample_s": 0.02}, "sampled at T = 20 ms (50 Hz), tustin, integrator tustin, computation delay 0 ms"),
    ({"sample_s": 0.01, "discretization": "zoh", "compute_delay_s": 0.004},
     "sampled at T = 10 ms (100 Hz), zoh, integrator forward euler, computation delay 4 ms"),
])
def test_describe_controller(controller, text):
    assert describe_controller(parse_digital_controller(controller)) == text
