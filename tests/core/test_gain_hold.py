"""Gain-hold windows (``schedule.gain_hold``): over (t0, t1] the gains keep their Eq. 7 values at t0.

Oracles: hold tables written out by hand; Eq. 7 evaluated here from the design's own ζ, ωd, p0
and the database's Mα, Mβ (the formula of the paper, not the code's); the gain table's integrator
flags; the loop model the analysis builds.
"""

from __future__ import annotations

import numpy as np
import pytest

from gcs_core import design, load_project
from gcs_core.database import Event
from gcs_core.design.gains import gain_hold_windows, hold_gains, resolve_gain_hold
from gcs_core.errors import InputError
from gcs_core.model.loop import loop_model_from_design

T = np.arange(0.0, 5.01, 0.5)      # 0, 0.5, …, 5 s
RAMP = 10.0 * T                     # a gain that is 10·t


@pytest.mark.parametrize("windows, expected", [
    ((), RAMP),
    # t0 on the grid: (1, 2] takes the value at 1 s
    (((1.0, 2.0),), [0, 5, 10, 10, 10, 25, 30, 35, 40, 45, 50]),
    # t0 between instants: linear in the grid (1.25 s -> 12.5); the instant 1.0 is before t0 and keeps its own
    (((1.25, 2.0),), [0, 5, 10, 12.5, 12.5, 25, 30, 35, 40, 45, 50]),
    # t1 between instants: 2.25 covers 1.5 and 2.0 only
    (((1.0, 2.25),), [0, 5, 10, 10, 10, 25, 30, 35, 40, 45, 50]),
    # a window before the grid holds the first instant's value
    (((-1.0, 0.75),), [0, 0, 10, 15, 20, 25, 30, 35, 40, 45, 50]),
    # a window with no instant inside changes nothing
    (((1.1, 1.2),), RAMP),
    # two windows, the second after the first
    (((0.5, 1.0), (3.0, 4.0)), [0, 5, 5, 15, 20, 25, 30, 30, 30, 45, 50]),
])
def test_hold_table(windows, expected):
    KP, KI, KD = hold_gains(T, (RAMP, 2 * RAMP, -RAMP), windows)
    np.testing.assert_allclose(KP, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(KI, 2 * np.asarray(expected, float), rtol=0, atol=1e-12)
    np.testing.assert_allclose(KD, -np.asarray(expected, float), rtol=0, atol=1e-12)


def test_hold_returns_new_arrays():
    g = RAMP.copy()
    hold_gains(T, (g, g, g), ((1.0, 2.0),))
    np.testing.assert_array_equal(g, RAMP)


EVENTS = (Event("Lift-off", 0.0, "liftoff"), Event("Stage 3 ignition", 100.5, "ignition"))


@pytest.mark.parametrize("entries, expected", [
    ([[1.0, 2.0]], ((1.0, 2.0),)),
    ([{"event": "Stage 3 ignition", "before_s": 0.5, "after_s": 2.0}], ((100.0, 102.5),)),
])
def test_resolve(entries, expected):
    assert resolve_gain_hold(entries, EVENTS) == expected


def test_unknown_event_names_the_gain_hold_key():
    with pytest.raises(InputError) as err:
        resolve_gain_hold([{"event": "Stage 3 ignitoin"}], EVENTS, source="p.json")
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith("p.json: key 'schedule.gain_hold[0].event': unknown event 'Stage 3 ignitoin'")
    assert "did you mean 'Stage 3 ignition'?" in msg


def _eq7(dr):
    """Eq. 7 of the paper from the LQ figures and the database columns on the schedule."""
    lq, c = dr.lq, dr.coefficients
    Ma, Mb = np.asarray(c["M_alpha"], float), np.asarray(c["M_beta"], float)
    z, w, p = lq.zeta, lq.omega_d, lq.p0
    return (-(Ma + 2 * z * w * p + w * w) / Mb, -(p * w * w) / Mb, -(p + 2 * z * w) / Mb)


def test_designed_gains_hold_inside_the_window_and_follow_eq7_elsewhere(synthetic_project):
    path = synthetic_project({"events": [{"name": "Staging", "t_s": 40.0, "kind": "ignition"}],
                              "schedule.integrator_off": [[41.0, 43.0]],
                              "schedule.gain_hold": [{"event": "Staging", "before_s": 1.0, "after_s": 4.0}]})
    dr = design(load_project(path))
    assert gain_hold_windows(dr) == ((39.0, 44.0),)
    g = dr.gains
    KP, KI, KD = _eq7(dr)
    inside = (g.t_s > 39.0) & (g.t_s <= 44.0)
    assert inside.sum() >= 4
    at_t0 = [float(np.interp(39.0, g.t_s, x)) for x in (KP, KI, KD)]
    np.testing.assert_allclose(g.KP[~inside], KP[~inside], rtol=1e-12)
    np.testing.assert_allclose(g.KD[~inside], KD[~inside], rtol=1e-12)
    np.testing.assert_allclose(g.KP[inside], at_t0[0], rtol=1e-12)
    np.testing.assert_allclose(g.KD[inside], at_t0[2], rtol=1e-12)
    # KI is held too, and 0 where the integrator is off (the off window wins)
    off = (g.t_s >= 41.0) & (g.t_s <= 43.0)
    assert np.all(g.KI[off] == 0.0) and not np.any(g.integrator_on[off])
    np.testing.assert_allclose(g.KI[inside & ~off], at_t0[1], rtol=1e-12)
    np.testing.assert_allclose(g.KI[~inside & ~off], KI[~inside & ~off], rtol=1e-12)
    # the Eq. 7 values really change over the window, so the test can fail
    assert np.ptp(KP[inside]) > 1e-3 * abs(at_t0[0])
    # the analysis and the simulator read the table: the loop model has the held gains
    m = loop_model_from_design(dr)
    np.testing.assert_array_equal(m.KP, g.KP)
    np.testing.assert_array_equal(m.KD, g.KD)


def test_no_window_is_the_eq7_table(synthetic_project):
    dr = design(load_project(synthetic_project()))
    assert gain_hold_windows(dr) == ()
    KP, _, KD = _eq7(dr)
    np.testing.assert_allclose(dr.gains.KP, KP, rtol=1e-12)
    np.testing.assert_allclose(dr.gains.KD, KD, rtol=1e-12)


def test_a_window_that_ends_before_it_starts_is_refused(synthetic_project):
    path = synthetic_project({"schedule.gain_hold": [[10.0, 5.0]]})
    with pytest.raises(InputError, match=r"key 'schedule.gain_hold\[0\]': window \[10, 5\] ends before it starts"):
        load_project(path)


def test_cli_exits_2_on_an_unknown_event(synthetic_project, tmp_path, capsys):
    from gcs_core.cli import main

    path = synthetic_project({"schedule.gain_hold": [{"event": "Stage 3 ignition"}]})
    code = main(["design", str(path), "--out", str(tmp_path / "o")])
    _, err = capsys.readouterr()
    assert code == 2 and len(err.strip().splitlines()) == 1 and "gain_hold[0].event" in err


def test_the_schema_refuses_an_unknown_key_in_a_window(synthetic_project):
    path = synthetic_project({"schedule.gain_hold": [{"event": "Lift-off", "after": 2.0}]})
    with pytest.raises(InputError, match="gain_hold"):
        load_project(path)


def test_the_report_shades_and_lists_the_windows(synthetic_project):
    from gcs_core.report.figures import time_context

    path = synthetic_project({"schedule.gain_hold": [[39.0, 44.0]]})
    dr = design(load_project(path))
    bands, _ = time_context(dr)
    held = [(b.lo, b.hi) for b in bands if b.kind == "hold"]
    assert held == [(39.0, 44.0)] and all(b.label == "gains held" for b in bands if b.kind == "hold")
    from gcs_core.report.build import gains_section

    sec = gains_section(dr)
    assert "gain-hold windows (39, 44] s" in sec.paragraphs[0]
    assert "blue: gains held" in sec.figures[0].caption
    plain = gains_section(design(load_project(synthetic_project(name="plain.json"))))
    assert "gain-hold" not in plain.paragraphs[0] and "blue" not in plain.figures[0].caption
