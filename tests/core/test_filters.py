"""The filter chain (``gcs_core.model.filters``, ``docs/project-format.md`` § filters).

Oracles: each section's H(jω) written out here in closed form and python-control's ``tf``; the
schema_version 1 → 2 migration against the v1 file itself; the bad inputs by their one-line
messages."""

from __future__ import annotations

import copy
import json

import control
import numpy as np
import pytest

from gcs_core import InputError, design, load_project, save_project
from gcs_core.model import filter_chain, loop_model_from_design, tunable_parameters, with_parameters
from gcs_core.project import parse_project
from gcs_core.samples import sample_path

from sample_helpers import one_notch_data

W = np.geomspace(0.1, 1000.0, 301)

#: (section, closed-form H(s), python-control (num, den)): the four types, with numbers chosen so
#: that each response has a feature inside W.
SECTIONS = [
    ({"type": "notch", "omega_rad_s": 25.0, "zeta_zero": 0.02, "zeta_pole": 0.6},
     lambda s: (s * s + 2 * 0.02 * 25 * s + 625) / (s * s + 2 * 0.6 * 25 * s + 625),
     ([1, 2 * 0.02 * 25, 625], [1, 2 * 0.6 * 25, 625])),
    ({"type": "lowpass", "omega_rad_s": 60.0, "zeta": 0.3},
     lambda s: 3600 / (s * s + 2 * 0.3 * 60 * s + 3600), ([3600], [1, 36, 3600])),
    ({"type": "lead_lag", "omega_zero_rad_s": 3.0, "omega_pole_rad_s": 12.0},
     lambda s: (1 + s / 3.0) / (1 + s / 12.0), ([1 / 3.0, 1], [1 / 12.0, 1])),
    ({"type": "lead_lag", "omega_zero_rad_s": 20.0, "omega_pole_rad_s": 5.0},  # a lag
     lambda s: (1 + s / 20.0) / (1 + s / 5.0), ([1 / 20.0, 1], [1 / 5.0, 1])),
    ({"type": "biquad", "num": [0.5, 3.0, 400.0], "den": [2.0, 40.0, 800.0]},
     lambda s: (0.5 * s * s + 3 * s + 400) / (2 * s * s + 40 * s + 800), ([0.5, 3, 400], [2, 40, 800])),
    ({"type": "biquad", "num": [0.0, 0.0, 7.0], "den": [0.0, 1.0, 7.0]},  # first order
     lambda s: 7 / (s + 7), ([7], [1, 7])),
]


@pytest.fixture(scope="module")
def pitch_data():
    """The pitch sample as the v1 → v2 migration gives it (its notch only, no tune ranges)."""
    return one_notch_data("vls_pitch")


@pytest.fixture(scope="module")
def pitch(pitch_data):
    return design(parse_project(pitch_data, path=sample_path("vls_pitch")))


def _with_filters(data, filters):
    d = copy.deepcopy(data)
    d["filters"] = filters
    return d


def _project(data, filters):
    return parse_project(_with_filters(data, filters), path=sample_path("vls_pitch"))


@pytest.mark.parametrize("section, closed, tf", SECTIONS, ids=lambda x: x.get("type") if isinstance(x, dict) else "")
def test_section_response_closed_form_and_python_control(pitch, pitch_data, section, closed, tf):
    chain = filter_chain(_project(pitch_data, [section]), pitch.coefficients)
    h = chain.section_response(0, 1j * W)
    assert h.shape == (pitch.coefficients.t_s.size, W.size)
    np.testing.assert_allclose(h[0], closed(1j * W), rtol=1e-13)
    ref = control.tf(*tf)(1j * W)
    np.testing.assert_allclose(h[-1], ref, rtol=1e-12)
    np.testing.assert_allclose(chain.response(1j * W), h, rtol=0)
    # the order, and the centre frequency √(a0/a2) or |a0/a1|
    den = np.asarray(tf[1], float)
    assert chain.order(0) == len(den) - 1
    assert chain.centre_rad_s()[0, 0] == pytest.approx(np.sqrt(den[-1] / den[0]) if den.size == 3
                                                       else den[-1] / den[0], rel=1e-14)


def test_chain_is_the_product_in_list_order(pitch, pitch_data):
    chain = filter_chain(_project(pitch_data, [s for s, _, _ in SECTIONS]), pitch.coefficients)
    ref = np.prod([closed(1j * W) for _, closed, _ in SECTIONS], axis=0)
    np.testing.assert_allclose(chain.response(1j * W)[3], ref, rtol=1e-12)
    assert chain.names == ("notch1", "lowpass2", "lead_lag3", "lead_lag4", "biquad5", "biquad6")
    # min ζ: the notch's ζ_zero, the low-pass's ζ, 1 for real roots, the biquad's 40/(2√(800·2))
    z = chain.min_zeta()[0]
    np.testing.assert_allclose(z, [0.02, 0.3, 1.0, 1.0, min(3 / (2 * np.sqrt(400 * 0.5)), 40 / (2 * np.sqrt(1600))),
                                   1.0], rtol=1e-14)
    sub = chain.select(np.array([2, 5]))
    np.testing.assert_array_equal(sub.num, chain.num[[2, 5]])
    assert sub.t_s.tolist() == chain.t_s[[2, 5]].tolist()


def test_scheduled_tracking_and_column_parameters(pitch, pitch_data):
    c = pitch.coefficients
    table = {"t_s": [0.0, 50.0, 100.0], "values": [60.0, 90.0, 70.0]}
    filters = [{"type": "notch", "name": "n1", "omega_rad_s": {"track_mode": 2, "ratio": 1.1},
                "zeta_zero": 0.02, "zeta_pole": 0.5},
               {"type": "lowpass", "name": "lp", "omega_rad_s": {"table": table}, "zeta": 0.4},
               {"type": "notch", "name": "n3", "omega_rad_s": {"track_mode": 9, "fallback_rad_s": 33.0},
                "zeta_zero": 0.1, "zeta_pole": 0.5}]
    chain = filter_chain(_project(pitch_data, filters), c)
    np.testing.assert_allclose(chain.centre_rad_s()[:, 0], 1.1 * c["bend2_omega"], rtol=1e-15)
    np.testing.assert_allclose(chain.centre_rad_s()[:, 1], np.interp(c.t_s, table["t_s"], table["values"]),
                               rtol=1e-15)
    assert chain.centre_rad_s()[-1, 1] == 70.0  # end held
    np.testing.assert_array_equal(chain.centre_rad_s()[:, 2], 33.0)  # no mode 9: the fallback
    # a database column <name>_<param> overrides the project at every instant
    c2 = c.with_columns(lp_zeta=np.full(c.t_s.size, 0.25), n1_omega=np.full(c.t_s.size, 44.0))
    chain2 = filter_chain(_project(pitch_data, filters), c2)
    np.testing.assert_array_equal(chain2.centre_rad_s()[:, 0], 44.0)
    np.testing.assert_allclose(chain2.den[:, 1, 1], 2 * 0.25 * chain2.centre_rad_s()[:, 1], rtol=1e-15)


def test_a_tracked_mode_the_database_lacks_is_an_error(pitch, pitch_data):
    p = _project(pitch_data, [{"type": "notch", "omega_rad_s": {"track_mode": 5}, "zeta_zero": 0.02,
                               "zeta_pole": 0.5}])
    with pytest.raises(InputError, match=r"key 'filters\[0\]\.omega_rad_s\.track_mode': tracks bending mode 5, "
                                         r"which the database does not have"):
        filter_chain(p, pitch.coefficients)


# -- migration -------------------------------------------------------------------------------
def _v1(data):
    """The schema_version 1 form of the sample (its one notch section back as ``notch``)."""
    d = copy.deepcopy(data)
    sec = d.pop("filters")[0]
    d = {k: v for k, v in d.items()}
    w = sec["omega_rad_s"]
    d["notch"] = {"omega_rad_s": w["fallback_rad_s"], "zeta_zero": sec["zeta_zero"], "zeta_pole": sec["zeta_pole"],
                  "track_bending_mode": w["track_mode"], "tracking_ratio": w["ratio"]}
    d["schema_version"] = 1
    return d


def test_v1_file_migrates_to_the_sample_and_saves_as_v2(pitch_data, tmp_path):
    src = tmp_path / "vls_pitch.json"
    v1 = _v1(pitch_data)
    v1["database"] = {"physical": str(sample_path("vls_pitch").parent / "data" / "vls_pitch")}
    src.write_text(json.dumps(v1, indent=2))
    p = load_project(src)
    expect = dict(pitch_data, database=v1["database"])
    assert p.data["schema_version"] == 2 and "notch" not in p.data
    assert p.data["filters"] == expect["filters"]
    assert {k: v for k, v in p.data.items() if k != "filters"} == {k: v for k, v in expect.items() if k != "filters"}
    assert not p.modified  # "modified" means edited since read; the migration is part of reading
    out = save_project(p, tmp_path / "saved.json")
    assert json.loads(out.read_text())["schema_version"] == 2
    assert load_project(out).data == p.data


def test_v1_project_gives_bit_identical_stability(pitch, pitch_data, tmp_path):
    """The v1 form of the sample and the v2 sample give the same stability columns, bit for bit."""
    from gcs_core.stability import analyze_model

    v1 = _v1(pitch_data)
    p1 = parse_project(v1, path=sample_path("vls_pitch"))
    d1 = design(p1)
    idx = np.arange(0, pitch.gains.t_s.size, 7)
    a = analyze_model(loop_model_from_design(pitch).select(idx))
    b = analyze_model(loop_model_from_design(d1).select(idx))
    for name in ("gm_low_db", "gm_high_db", "pm_deg", "delay_margin_s", "bend_peak_db"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.poles, b.poles)


@pytest.mark.parametrize("notch, key", [
    ({"omega_rad_s": 20.0, "zeta_zero": 0.5, "zeta_pole": 0.1}, "key 'notch.zeta_zero'"),
    ({"omega_rad_s": -20.0, "zeta_zero": 0.05, "zeta_pole": 0.1}, "key 'notch.omega_rad_s'"),
    ({"omega_rad_s": 20.0, "zeta_zero": 0.05, "zeta_pole": 0.1, "tracking_ratoi": 1.0}, "key 'notch.tracking_ratoi'"),
    ({"omega_rad_s": 20.0, "zeta_zero": 0.05, "zeta_pole": 0.1, "track_bending_mode": 0},
     "key 'notch.track_bending_mode'"),
])
def test_bad_v1_notch_names_the_v1_key(pitch_data, notch, key):
    v1 = _v1(pitch_data)
    v1["notch"] = notch
    with pytest.raises(InputError, match=key.replace(".", r"\.").replace("'", "'")) as exc:
        parse_project(v1, path=sample_path("vls_pitch"))
    assert "\n" not in str(exc.value)


# -- bad input: one line naming the key --------------------------------------------------------
NOTCH = {"type": "notch", "omega_rad_s": 20.0, "zeta_zero": 0.05, "zeta_pole": 0.5}
BAD = [
    ([{"type": "notchh"}], r"key 'filters\[0\]\.type': unknown section type \"notchh\" \(did you mean 'notch'\?\); "
                           r"valid types: notch, lowpass, lead_lag, biquad"),
    ([{"omega_rad_s": 1.0}], r"key 'filters\[0\]': needs 'type'"),
    ([dict(NOTCH, zeta_zero=0.0)], r"key 'filters\[0\]\.zeta_zero': a damping ratio must be > 0"),
    ([dict(NOTCH, zeta_pole=-0.5)], r"key 'filters\[0\]\.zeta_pole': a damping ratio must be > 0"),
    ([dict(NOTCH, zeta_zero=0.6)], r"key 'filters\[0\]\.zeta_zero': a notch needs zeta_zero < zeta_pole"),
    ([dict(NOTCH, omega_rad_s=0.0)], r"key 'filters\[0\]\.omega_rad_s': a frequency \[rad/s\] must be > 0"),
    ([{"type": "lowpass", "omega_rad_s": 50.0, "zeta": 0.0}], r"key 'filters\[0\]\.zeta': a damping ratio must be > 0"),
    ([{"type": "lead_lag", "omega_zero_rad_s": -1.0, "omega_pole_rad_s": 3.0}],
     r"key 'filters\[0\]\.omega_zero_rad_s': a frequency \[rad/s\] must be > 0"),
    ([dict(NOTCH, omega_rad_s={"track_mode": 1, "ratio": 0.0})],
     r"key 'filters\[0\]\.omega_rad_s\.ratio': a tracking ratio must be > 0"),
    ([dict(NOTCH, omega_rad_s={"track_mode": 1, "ratio": -1.0})],
     r"key 'filters\[0\]\.omega_rad_s\.ratio': a tracking ratio must be > 0"),
    ([dict(NOTCH, omega_rad_s={"track_mode": 0})], r"key 'filters\[0\]\.omega_rad_s\.track_mode': must be a bending"),
    ([dict(NOTCH, omega_rad_s={"value": 20.0, "tune": {"min": 30.0, "max": 10.0}})],
     r"key 'filters\[0\]\.omega_rad_s\.tune': min = 30 must be below max = 10"),
    ([dict(NOTCH, omega_rad_s={"value": 20.0, "tune": {"min": 20.0, "max": 20.0}})],
     r"key 'filters\[0\]\.omega_rad_s\.tune': min = 20 must be below max = 20"),
    ([dict(NOTCH, omega_rad_s={"value": 40.0, "tune": {"min": 10.0, "max": 30.0}})],
     r"key 'filters\[0\]\.omega_rad_s\.tune': value 40 is outside the tuning range \[10, 30\]"),
    ([dict(NOTCH, omega_rad_s={"track_mode": 1, "ratio": {"value": 1.0, "tune": {"min": 1.2, "max": 0.8}}})],
     r"key 'filters\[0\]\.omega_rad_s\.ratio\.tune': min = 1\.2 must be below max = 0\.8"),
    ([dict(NOTCH, zeta_zero={"value": 0.05, "tune": {"min": 0.0, "max": 0.1}})],
     r"key 'filters\[0\]\.zeta_zero\.tune\.min': min = 0 must be > 0"),
    ([{"type": "biquad", "num": [0, 0, 1], "den": [1, -2, 100]}], r"key 'filters\[0\]\.den': den = \[1, -2, 100\] is "
                                                                  r"not Hurwitz"),
    ([{"type": "biquad", "num": [0, 0, 1], "den": [0, 1, -3]}], r"key 'filters\[0\]\.den': .* not Hurwitz"),
    ([{"type": "biquad", "num": [1, 0, 1], "den": [0, 1, 3]}], r"key 'filters\[0\]\.num': .* must be proper"),
    ([{"type": "biquad", "num": [0, 1], "den": [1, 2, 3]}], r"key 'filters\[0\]\.num': must be \[x2, x1, x0\]"),
    ([NOTCH, dict(NOTCH, name="notch1")], r"key 'filters\[1\]\.name': duplicate section name 'notch1'"),
    ([dict(NOTCH, name="1st")], r"key 'filters\[0\]\.name': \"1st\" is not a valid name"),
    ([dict(NOTCH, zeta_zro=0.1)], r"key 'filters\[0\]\.zeta_zro': unknown key for a notch section \(did you mean "
                                  r"'zeta_zero'\?\)"),
    ([dict(NOTCH, omega_rad_s={"tabel": {}})], r"key 'filters\[0\]\.omega_rad_s\.tabel': unknown key \(did you mean "
                                               r"'table'\?\)"),
    ([dict(NOTCH, zeta_pole={"track_mode": 1})], r"key 'filters\[0\]\.zeta_pole': only a frequency can track"),
    ([dict(NOTCH, omega_rad_s={"table": {"t_s": [0, 10, 10], "values": [20, 21, 22]}})],
     r"key 'filters\[0\]\.omega_rad_s\.table\.t_s\[2\]': t_s must be strictly increasing"),
    ([dict(NOTCH, omega_rad_s={"table": {"t_s": [0, 10], "values": [20]}})],
     r"key 'filters\[0\]\.omega_rad_s\.table': t_s has 2 entries and values 1"),
    ([dict(NOTCH, omega_rad_s={"table": {"t_s": [0, 10], "values": [20, -1]}})],
     r"key 'filters\[0\]\.omega_rad_s\.table\.values\[1\]', t = 10 s: a frequency \[rad/s\] must be > 0"),
    ([dict(NOTCH, zeta_zero={"table": {"t_s": [0, 60], "values": [0.1, 0.7]}})],
     r"key 'filters\[0\]\.zeta_zero', t = 60 s: a notch needs zeta_zero < zeta_pole"),
    ([dict(NOTCH, omega_rad_s="fast")], r"key 'filters\[0\]\.omega_rad_s': must be a number"),
    ({"type": "notch"}, r"key 'filters': must be a list of sections"),
]


@pytest.mark.parametrize("filters, match", BAD)
def test_bad_filters_one_line_naming_the_key(pitch_data, filters, match):
    with pytest.raises(InputError, match=match) as exc:
        _project(pitch_data, filters)
    assert str(exc.value).startswith("vls_pitch.json: ") and "\n" not in str(exc.value)


def test_schema_version_2_with_notch_is_refused(pitch_data):
    d = _with_filters(pitch_data, [])
    d["notch"] = {"omega_rad_s": 20.0, "zeta_zero": 0.05, "zeta_pole": 0.5}
    with pytest.raises(InputError, match=r"key 'notch': `notch` is schema_version 1; use `filters`"):
        parse_project(d)


# -- tunable parameters ------------------------------------------------------------------------
def test_tunable_parameters_and_with_parameters(pitch_data):
    filters = [dict(NOTCH, omega_rad_s={"track_mode": 1, "ratio": {"value": 1.0, "tune": {"min": 0.8, "max": 1.2}}}),
               {"type": "lowpass", "omega_rad_s": {"value": 60.0, "tune": {"min": 40.0, "max": 90.0}},
                "zeta": {"value": 0.5, "tune": {"min": 0.2, "max": 0.9}}},
               {"type": "lead_lag", "omega_zero_rad_s": 3.0, "omega_pole_rad_s": 9.0}]
    p = _project(pitch_data, filters)
    tp = tunable_parameters(p)
    assert [(t.key, t.value, t.min, t.max, t.log) for t in tp] == [
        ("filters[0].omega_rad_s.ratio", 1.0, 0.8, 1.2, True), ("filters[1].omega_rad_s", 60.0, 40.0, 90.0, True),
        ("filters[1].zeta", 0.5, 0.2, 0.9, False)]
    new = with_parameters(p.data, {"filters[0].omega_rad_s.ratio": 0.9, "filters[1].zeta": 0.3,
                                   "filters[2].omega_pole_rad_s": 12.0})
    assert new["filters"][0]["omega_rad_s"]["ratio"] == {"value": 0.9, "tune": {"min": 0.8, "max": 1.2}}
    assert new["filters"][1]["zeta"] == {"value": 0.3, "tune": {"min": 0.2, "max": 0.9}}
    assert new["filters"][2]["omega_pole_rad_s"] == 12.0
    assert p.data["filters"][1]["zeta"]["value"] == 0.5  # a copy
    assert [t.value for t in tunable_parameters(parse_project(new))] == [0.9, 60.0, 0.3]
    with pytest.raises(KeyError):
        with_parameters(p.data, {"filters[5].zeta": 0.3})
    with pytest.raises(KeyError):
        with_parameters(p.data, {"filters[2].omega_pole_rad_s.ratio": 1.0})
    with pytest.raises(InputError, match=r"filters\[1\]\.zeta\.tune': value 0\.95 is outside"):
        parse_project(with_parameters(p.data, {"filters[1].zeta": 0.95}))


def test_chain_response_for_the_bode_plot(pitch, pitch_data):
    from gcs_core.model import chain_response

    p = _project(pitch_data, [s for s, _, _ in SECTIONS[:3]])
    chain, F = chain_response(p, pitch.coefficients, W)
    ref = np.prod([closed(1j * W) for _, closed, _ in SECTIONS[:3]], axis=0)
    np.testing.assert_allclose(F[10], ref, rtol=1e-12)
    assert chain.K == 3 and F.shape == (pitch.coefficients.t_s.size, W.size)
    none, F0 = chain_response(_project(pitch_data, []), pitch.coefficients, W)
    assert none is None and np.all(F0 == 1.0)


def test_v1_file_through_the_cli_gives_the_same_files(pitch_data, tmp_path):
    """`gcs analyze` on the v1 form of the sample and on the v2 sample: stability.csv, crossings.csv
    and robustness.csv byte for byte."""
    from gcs_core.cli import main

    data = dict(pitch_data, database={"physical": str(sample_path("vls_pitch").parent / "data" / "vls_pitch")})
    v1 = tmp_path / "v1.json"
    v1.write_text(json.dumps(_v1(data), indent=2))
    v2 = tmp_path / "v2.json"
    v2.write_text(json.dumps(data, indent=2))
    assert main(["analyze", str(v1), "--out", str(tmp_path / "o1")]) == 0
    assert main(["analyze", str(v2), "--out", str(tmp_path / "o2")]) == 0
    for name in ("stability.csv", "crossings.csv", "robustness.csv"):
        assert (tmp_path / "o1" / name).read_bytes() == (tmp_path / "o2" / name).read_bytes(), name
