"""The log slider and its typed entry (``app/views/design.py``): a typed value is kept exactly,
even when the browser echoes the slider position snapped to its step (0.01 in log10), and a
real move of the slider still sets the value."""

import math

import pytest

from app.views.design import LogSlider


def test_a_typed_value_survives_the_snapped_echo_of_the_slider():
    s = LogSlider("R", 0.4, (-3, 3))
    s.entry.value = 0.25
    assert s.value == 0.25 and s.slider.value == pytest.approx(math.log10(0.25))
    s.slider.value = round(math.log10(0.25), 2)  # what the browser sends back: -0.60
    assert s.value == 0.25 and s.entry.value == 0.25


@pytest.mark.parametrize("x", [-0.61, -0.59, 0.0, 1.37])
def test_a_move_of_one_step_or_more_sets_the_value(x):
    s = LogSlider("R", 0.25, (-3, 3))
    s.slider.value = x
    assert s.value == pytest.approx(10.0 ** x) and s.entry.value == float(f"{10.0 ** x:.4g}")


def test_a_late_echo_of_a_typed_value_does_not_undo_an_undo():
    """Typed 0.25, then Undo shows 0.4 again (``sync``) before the browser's snapped echo of the typed
    value (−0.60) comes back: the echo is not a move of the user's, so 0.4 stays (and so does the
    echo of the undo itself, −0.40)."""
    s = LogSlider("R", 0.4, (-3, 3))
    s.entry.value = 0.25
    s.sync(0.4)
    s.slider.value = round(math.log10(0.25), 2)  # the late echo of the typed value
    assert s.value == 0.4 and s.entry.value == 0.4
    s.slider.value = round(math.log10(0.4), 2)  # the echo of the undo
    assert s.value == 0.4
    s.slider.value = -0.60  # a real move to where the old echo was: the echo was used up
    assert s.value == pytest.approx(10.0 ** -0.60)
