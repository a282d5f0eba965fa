"""The project's ``controller`` key: defaults, every accepted form, and every bad input as a
one-line InputError that names the key."""

import numpy as np
import pytest

from gcs_core.digital import (DigitalControllerSpec, build_digital_controller, lowpass_section, notch_section,
                              parse_digital_controller)
from gcs_core.errors import InputError


def test_continuous_controller_is_none():
    assert parse_digital_controller(None) is None
    assert parse_digital_controller({}) is None
    assert parse_digital_controller({"sample_s": None}) is None
    assert parse_digital_controller({"sample_s": None, "integrator": "tustin"}) is None


def test_defaults():
    s = parse_digital_controller({"sample_s": 0.02})
    assert isinstance(s, DigitalControllerSpec)
    assert s.sample_s == 0.02 and s.nyquist_rad_s == pytest.approx(np.pi / 0.02)
    assert dict(s.methods) == {"controller": "tustin", "notch": "tustin", "filters": "tustin"}
    assert dict(s.prewarp) == {"notch": "centre", "filters": "centre"}
    assert s.integrator == "tustin" and s.compute_delay_s == 0.0 and dict(s.anti_alias) == {}


def test_equal_specs_hash_equal():
    """Frozen and hashable, so the integrator may use a spec as a cache key."""
    d = {"sample_s": 0.02, "discretization": {"notch": "zoh"}, "anti_alias": {"attitude": {"omega_rad_s": 90}}}
    a, b = parse_digital_controller(d), parse_digital_controller(dict(d))
    assert a == b and hash(a) == hash(b)
    assert a != parse_digital_controller({**d, "sample_s": 0.01})


def test_every_accepted_form():
    s = parse_digital_controller({
        "sample_s": 0.01, "discretization": {"notch": "matched", "filters": "zoh"},
        "prewarp_rad_s": {"notch": "none", "filters": 100.0}, "compute_delay_s": 0.01,
        "integrator": "backward_euler",
        "anti_alias": {"rate_gyro": {"omega_rad_s": 60, "zeta": 0.7}, "attitude": {"omega_rad_s": 90}}},
        source="p.json")
    assert dict(s.methods) == {"controller": "tustin", "notch": "matched", "filters": "zoh"}
    assert dict(s.prewarp) == {"notch": None, "filters": 100.0}
    assert s.integrator == "backward_euler" and s.compute_delay_s == 0.01  # delay = T is allowed
    assert s.anti_alias["rate_gyro"].zeta == 0.7 and s.anti_alias["attitude"].zeta is None
    assert s.anti_alias["attitude"].order == 1 and s.source == "p.json"
    one = parse_digital_controller({"sample_s": 0.01, "discretization": "zoh", "prewarp_rad_s": 50})
    assert set(one.methods.values()) == {"zoh"} and set(one.prewarp.values()) == {50.0}
    assert one.integrator == "forward_euler"  # the step-invariant 1/s


def test_prewarp_applies_to_notch_and_filters():
    """A number prewarps every Tustin block there; "centre" uses each section's own frequency."""
    s = parse_digital_controller({"sample_s": 0.02, "prewarp_rad_s": 10.0})
    n = s.discretize(notch_section(24.0, 0.01, 0.5), "notch", "key 'notch.omega_rad_s'")
    f = s.discretize(lowpass_section(60.0, 0.7), "filters", "section 'lp'")
    for sec, cont in ((n, notch_section(24.0, 0.01, 0.5)), (f, lowpass_section(60.0, 0.7))):
        assert sec.response([10.0]) == pytest.approx(cont.response([10.0]), rel=1e-12)
    c = parse_digital_controller({"sample_s": 0.02}).discretize(notch_section(24.0, 0.01, 0.5), "notch", "k")
    assert abs(c.response([24.0])[0, 0]) == pytest.approx(0.02, rel=1e-10)


# (controller dict, the key the message must name, a fragment of the message)
BAD = [
    ({"sample_s": 0.0}, "controller.sample_s", "must be > 0"),
    ({"sample_s": -0.01}, "controller.sample_s", "must be > 0"),
    ({"sample_s": "20 ms"}, "controller.sample_s", "finite number"),
    ({"sample_s": True}, "controller.sample_s", "finite number"),
    ({"sample_s": float("nan")}, "controller.sample_s", "finite number"),
    ({"sample_s": 0.02, "compute_delay_s": 0.03}, "controller.compute_delay_s", "longer than the sample period"),
    ({"sample_s": 0.02, "compute_delay_s": -0.001}, "controller.compute_delay_s", "≥ 0"),
    ({"sample_s": 0.02, "discretization": "bilinear"}, "controller.discretization", "unknown discretization"),
    ({"sample_s": 0.02, "discretization": "tusin"}, "controller.discretization", "did you mean 'tustin'"),
    ({"sample_s": 0.02, "discretization": {"notch": "foh"}}, "controller.discretization.notch", "valid: tustin"),
    ({"sample_s": 0.02, "discretization": {"gyro": "zoh"}}, "controller.discretization.gyro", "unknown key"),
    ({"sample_s": 0.02, "integrator": "trapezoid"}, "controller.integrator", "unknown integrator form"),
    ({"sample_s": 0.02, "integrator": "forward-euler"}, "controller.integrator", "did you mean 'forward_euler'"),
    ({"sample_s": 0.02, "prewarp_rad_s": 157.08}, "controller.prewarp_rad_s", "Nyquist"),
    ({"sample_s": 0.02, "prewarp_rad_s": 200.0}, "controller.prewarp_rad_s", "at or above the Nyquist"),
    ({"sample_s": 0.02, "prewarp_rad_s": {"notch": 160.0}}, "controller.prewarp_rad_s.notch", "Nyquist"),
    ({"sample_s": 0.02, "prewarp_rad_s": 0.0}, "controller.prewarp_rad_s", "must be > 0"),
    ({"sample_s": 0.02, "prewarp_rad_s": "center"}, "controller.prewarp_rad_s", "\"centre\" or \"none\""),
    ({"sample_s": 0.02, "prewarp_rad_s": {"controller": 5.0}}, "controller.prewarp_rad_s.controller", "unknown key"),
    ({"sample_s": 0.02, "anti_alias": {"gyro": {"omega_rad_s": 50}}}, "controller.anti_alias.gyro",
     "did you mean 'rate_gyro'"),
    ({"sample_s": 0.02, "anti_alias": {"rate_gyro": {"zeta": 0.7}}}, "controller.anti_alias.rate_gyro",
     "needs omega_rad_s"),
    ({"sample_s": 0.02, "anti_alias": {"rate_gyro": {"omega_rad_s": -5}}},
     "controller.anti_alias.rate_gyro.omega_rad_s", "must be > 0"),
    ({"sample_s": 0.02, "anti_alias": {"attitude": {"omega_rad_s": 50, "zeta": 0}}},
     "controller.anti_alias.attitude.zeta", "must be > 0"),
    ({"sample_s": 0.02, "anti_alias": {"attitude": {"omega_rad_s": 50, "damping": 0.7}}},
     "controller.anti_alias.attitude.damping", "unknown key"),
    ({"sample_s": 0.02, "anti_alias": [50]}, "controller.anti_alias", "must be an object"),
    ({"sample_s": 0.02, "sampling_s": 0.01}, "controller.sampling_s", "did you mean 'sample_s'"),
    ({"sample_s": None, "integrator": "euler"}, "controller.integrator", "unknown integrator form"),
]


@pytest.mark.parametrize("controller,key,fragment", BAD, ids=[f"{b[1]}-{i}" for i, b in enumerate(BAD)])
def test_bad_input_is_a_one_line_error_naming_the_key(controller, key, fragment):
    with pytest.raises(InputError) as err:
        parse_digital_controller(controller, source="vls.json")
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(f"vls.json: key '{key}': "), msg
    assert fragment in msg, msg


def test_controller_not_an_object():
    with pytest.raises(InputError, match=r"key 'controller': must be an object"):
        parse_digital_controller(0.02)


# frequency checks that need the loop or the sections (the integrator calls them)
def test_check_nyquist_above_names_the_key_and_the_time():
    s = parse_digital_controller({"sample_s": 0.05}, source="vls.json")  # Nyquist 62.8 rad/s
    s.check_nyquist_above(np.array([2.0, 30.0]), "key 'controller.sample_s'")
    with pytest.raises(InputError) as err:
        s.check_nyquist_above(np.array([2.0, 70.0, 80.0]), "key 'controller.sample_s'", t_s=[10.0, 20.0, 30.0],
                              what="the rigid crossover")
    msg = str(err.value)
    assert msg.startswith("vls.json: key 'controller.sample_s', t = 20 s: the rigid crossover 70 rad/s") and "62.83185" in msg


@pytest.mark.parametrize("method", ["tustin", "zoh", "matched"])
def test_section_at_or_above_nyquist_is_an_error_naming_the_key(method):
    s = parse_digital_controller({"sample_s": 0.02, "discretization": method}, source="vls.json")
    w = np.array([24.0, 100.0, np.pi / 0.02, 200.0])
    with pytest.raises(InputError) as err:
        build_digital_controller(s, 1.0, 0.1, 0.5, True, notch=(w, 0.01, 0.5), t_s=[0.0, 10.0, 20.0, 30.0])
    assert str(err.value).startswith("vls.json: key 'notch.omega_rad_s', t = 20 s: the centre frequency of section "
                                     "'notch' 157.0796 rad/s")
    with pytest.raises(InputError, match=r"section 'lp': the centre frequency of section 'lp' 180 rad/s"):
        build_digital_controller(s, 1.0, 0.1, 0.5, True, filters=(lowpass_section(180.0, 0.7, name="lp"),))
