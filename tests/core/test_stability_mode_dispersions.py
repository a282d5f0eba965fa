"""Flex robustness under mode uncertainty (``docs/stability.md`` § mode dispersions).

The oracle is L(jω) written out in this file from the block transfer functions (simplified plant
−Mβ/(s² − Mα), one bending mode, actuator with delay, rate gyro, notch), evaluated on a dense
frequency grid of the mode's band at every point of a dense grid over the box, with the flex rule
applied to it directly (interior local maxima, the region above flex_gain_db, the distance of its
phase from −180°)."""

import json

import numpy as np
import pytest
from scipy.optimize import brentq

from gcs_core import design, load_project
from gcs_core.errors import InputError
from gcs_core.project import ModeDispersionSpec, Requirements, parse_project
from gcs_core.samples import sample_path
from gcs_core.stability import analyze, run_robustness
from gcs_core.stability.flex_dispersion import box_samples, mode_worst_case
from gcs_core.stability.robustness import RobustnessCase

from stability_helpers import block_loop_response, make_model

MA, MB, KI = 0.5, -4.0, 0.3
KP = np.array([1.2, 1.5, 1.8])  # three instants, so that the stacking of the samples is checked
KD = np.array([0.6, 0.5, 0.4])
GYRO, ACT = (300.0, 0.7), (150.0, 0.7)
WB, ZB, SLOPE = 40.0, 0.01, 0.02
REQ = Requirements(flex_gain_db=-6.0, flex_pm_deg=30.0)


def _L(w, i, wb, zb, k, sg, tau, notch=None):
    """L(jω) at instant i (gains KP[i], KD[i]) with the mode (wb, zb, gain k, gyro slope sg), from
    the block transfer functions (``stability_helpers.block_loop_response``); ``w`` any shape."""
    return block_loop_response(w, Ma=MA, Mb=MB, KP=KP[i], KI=KI, KD=KD[i], gyro=GYRO, actuator=(*ACT, tau),
                               mode=(wb, zb, k, sg), notch=notch)


def _peak_db(i, wb, zb, k, sg, tau, notch=None, m=20_001):
    """The flex figure by the rule on a dense grid of the band wb·[0.75, 1.25]: the largest interior
    local maximum of |L| [dB] and its grid index, or |L(j·wb)| (attenuated, index None)."""
    w = np.linspace(0.75 * wb, 1.25 * wb, m)
    g = 20 * np.log10(np.abs(_L(w, i, wb, zb, k, sg, tau, notch)))
    inner = np.nonzero((g[1:-1] > g[:-2]) & (g[1:-1] >= g[2:]))[0] + 1
    if inner.size == 0:
        return 20 * np.log10(np.abs(_L(wb, i, wb, zb, k, sg, tau, notch))), None, w, g
    c = inner[np.argmax(g[inner])]
    return g[c], c, w, g


def _oracle_class(i, wb, zb, k, sg, tau, notch=None):
    """The flex class (stable loops) by the rule on the dense band grid."""
    peak, c, w, g = _peak_db(i, wb, zb, k, sg, tau, notch, m=200_001)
    if peak <= REQ.flex_gain_db:
        return "gain"
    c = int(np.argmin(np.abs(w - wb))) if c is None else c
    above = g > REQ.flex_gain_db
    lo = hi = c
    while lo > 0 and above[lo - 1]:
        lo -= 1
    while hi < w.size - 1 and above[hi + 1]:
        hi += 1
    ph = np.rad2deg(np.angle(_L(w[lo:hi + 1], i, wb, zb, k, sg, tau, notch)))
    dist = np.min(np.abs(180.0 - np.abs(ph)))
    return "phase" if dist >= REQ.flex_pm_deg else "insufficient"


def _model(k, tau, notch=None):
    return make_model(MA, MB, KP, KI, KD, actuator=(*ACT, tau), gyro=GYRO, modes=[(WB, ZB, k, SLOPE, 0.0)],
                      notch=notch)


BOX = ModeDispersionSpec(1, frequency=(0.9, 1.1), damping=(0.5, 1.5), slope=(0.9, 1.1), gain=(0.8, 1.2))


@pytest.mark.parametrize("k, tau", [(15.0, 0.004), (140.0, 0.004), (55.0, 0.03)])
def test_worst_peak_equals_a_dense_grid_over_the_box(k, tau):
    """The worst-case peak over the box (its samples) equals the largest peak over a dense grid of
    the box (11 frequencies × 6 dampings × 5 couplings slope·gain), each on a dense band grid, at
    every instant; and the sample that gives it is the grid point that does."""
    mw = mode_worst_case(_model(k, tau), [BOX], REQ)
    f = np.linspace(0.9, 1.1, 11)
    z = np.linspace(0.5, 1.5, 6)
    c = np.linspace(0.9 * 0.8, 1.1 * 1.2, 5)
    for i in range(KP.size):
        peaks = np.array([[[_peak_db(i, WB * a, ZB * b, k * cc, SLOPE, tau)[0] for cc in c] for b in z] for a in f])
        best = np.unravel_index(np.argmax(peaks), peaks.shape)
        assert mw.peak_db[i, 0] == pytest.approx(peaks[best], abs=2e-3)
        fa, zb_, cc = f[best[0]], z[best[1]], c[best[2]]
        assert mw.peak_corner[i, 0] == (f"vertex: ω {100 * (fa - 1):+.3g} %, ζ ×{zb_:.3g}, "
                                        f"slope ×{1.1 if cc > 1 else 0.9:.3g}, gain ×{1.2 if cc > 1 else 0.8:.3g}")
        # the box holds the nominal point: the worst case is never better than it
        assert mw.peak_db[i, 0] >= _peak_db(i, WB, ZB, k, SLOPE, tau)[0] - 1e-6


def test_a_frequency_shift_moves_the_mode_out_of_its_notch():
    """A notch on the nominal mode (40 rad/s, ζ_zero 0.01, ζ_pole 0.5): nominal the mode is notched
    out (gain-stabilised); 10 % higher it sits where the notch gives only −9 dB and its region
    comes within 30° of −180°: insufficient.  The worst case over ω +0 … +10 % is that, at ω +10 %,
    and the nominal class stays gain."""
    k, tau, notch = 300.0, 0.06, (WB, 0.01, 0.5)
    for i in range(KP.size):
        assert _oracle_class(i, WB, ZB, k, SLOPE, tau, notch) == "gain"
    assert _oracle_class(1, 1.1 * WB, ZB, k, SLOPE, tau, notch) == "insufficient"
    from gcs_core.stability import analyze_model
    st = analyze_model(_model(k, tau, notch), REQ)
    mw = mode_worst_case(st.model, [ModeDispersionSpec(1, frequency=(1.0, 1.1))], REQ, nominal_stable=st.stable)
    assert np.all(st.stable) and list(st.bend_class[:, 0]) == ["gain"] * 3
    assert mw.cls[1, 0] == "insufficient" and mw.corner[1, 0] == "vertex: ω +10 %"
    assert mw.peak_db[1, 0] == pytest.approx(_peak_db(1, 1.1 * WB, ZB, k, SLOPE, tau, notch)[0], abs=2e-3)
    assert mw.pm_deg[1, 0] < REQ.flex_pm_deg
    # a notch retuned on the shifted mode passes again
    st2 = analyze_model(_model(k, tau, (1.1 * WB, 0.01, 0.5)), REQ)
    mw2 = mode_worst_case(st2.model, [ModeDispersionSpec(1, frequency=(1.1, 1.1))], REQ, nominal_stable=st2.stable)
    assert mw2.cls[1, 0] == "gain"


def test_box_samples():
    """Vertices, face centres, centre, 7 lattice points and the nominal point; fewer where an axis
    is not dispersed; every sample inside the box."""
    f, labels = box_samples(BOX)
    assert f.shape == (23, 4) and len(set(labels)) == 23
    assert sum(lb.startswith("vertex") for lb in labels) == 8 and labels[-1] == "nominal"
    coupling = f[:, 2] * f[:, 3]
    assert np.all((f[:, 0] >= 0.9) & (f[:, 0] <= 1.1) & (f[:, 1] >= 0.5) & (f[:, 1] <= 1.5))
    assert np.all((coupling >= 0.72 - 1e-12) & (coupling <= 1.32 + 1e-12))
    interior = [x for x, lb in zip(f, labels) if lb.startswith("interior")]
    assert len(interior) == 7 and len(set(np.round(np.array(interior)[:, 0], 9))) == 7  # a Latin hypercube
    f1, l1 = box_samples(ModeDispersionSpec(2, frequency=(0.9, 1.1)))
    assert l1[:3] == ("vertex: ω -10 %", "vertex: ω +10 %", "centre: ω +0 %") and len(l1) == 9
    off = box_samples(ModeDispersionSpec(1, damping=(0.5, 0.8)))[1]
    assert "nominal" not in off  # the box does not hold the nominal point


# -- projects -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def pitch():
    return load_project(sample_path("vls_pitch"))


SAMPLE_BOX = [{"mode": 1, "frequency_pct": 10, "damping_factor": [0.5, 1.5]},
              {"mode": 2, "frequency_pct": [-5, 5], "gain_factor": [0.9, 1.1]}]


def _without(project):
    data = json.loads(project.to_json())
    data["analysis"].pop("mode_dispersions", None)
    return parse_project(data, path=project.path)


def test_nominal_figures_do_not_change_with_a_box_or_without_one(pitch):
    """No box, an empty list and an entry that disperses nothing give the same stability.csv, with
    no worst-case column; a real box adds its columns and requirements and changes no nominal one."""
    base = _without(pitch)
    ref = analyze(design(base), zeros=False, limit_cycle_instants=[]).to_pandas()
    assert not any("worst" in c for c in ref.columns)
    for boxes in ([], [{"mode": 1}], [{"mode": 2, "damping_factor": [1, 1]}]):
        df = analyze(design(base.updated("analysis.mode_dispersions", boxes)), zeros=False,
                     limit_cycle_instants=[]).to_pandas()
        assert list(df.columns) == list(ref.columns)
        assert df.equals(ref)
    st = analyze(design(base.updated("analysis.mode_dispersions", SAMPLE_BOX)), zeros=False, limit_cycle_instants=[])
    df = st.to_pandas()
    new = [c for c in df.columns if c not in ref.columns]
    figures = ("peak_db", "peak_corner", "pm_deg", "class", "corner")
    assert new == [f"bend{j}_worst_{x}" for j in (1, 2) for x in figures] + ["pass_bend1_worst", "pass_bend2_worst"]
    nominal = [c for c in ref.columns if c != "pass_all"]
    assert df[nominal].equals(ref[nominal])
    assert np.all(df["pass_all"] <= ref["pass_all"])
    for j in (1, 2):
        assert np.all(df[f"bend{j}_worst_peak_db"] >= df[f"bend{j}_peak_db"] - 1e-9)  # the box holds nominal
        assert np.all(df[f"pass_bend{j}_worst"] <= df[f"pass_bend{j}"])
        assert set(df[f"bend{j}_worst_corner"]) <= set(st.mode_worst.samples[j - 1])


def test_time_shifts_gain_the_mode_dispersions(pitch):
    """A robustness case (vehicle 2 s ahead) gets the worst case over the boxes of its own loop, and
    its margins are those of the case without a box."""
    p = _without(pitch).updated("analysis.mode_dispersions", SAMPLE_BOX[:1])
    d = design(p)
    case = RobustnessCase("shift +2 s", time_shift_s=2.0)
    rob = run_robustness(d, cases=[case], limit_cycle_instants=[]).to_pandas()
    plain = run_robustness(d, cases=[case], limit_cycle_instants=[], mode_dispersions=False).to_pandas()
    assert "bend1_worst_class" in rob.columns and "bend1_worst_class" not in plain.columns
    for col in ("gm_low_db", "gm_high_db", "pm_deg", "bend1_peak_db", "bend1_class"):
        assert rob[col].equals(plain[col])
    assert np.all(rob["bend1_worst_peak_db"] >= rob["bend1_peak_db"] - 1e-9)


BAD = {
    "min > max": ({"mode": 1, "damping_factor": [1.5, 0.5]}, "mode_dispersions[0].damping_factor", "min > max"),
    "negative slope factor": ({"mode": 1, "slope_factor": [-0.1, 1.1]}, "mode_dispersions[0].slope_factor", "≥ 0"),
    "zero damping factor": ({"mode": 1, "damping_factor": [0.0, 1.5]}, "mode_dispersions[0].damping_factor", "> 0"),
    "frequency -100 %": ({"mode": 1, "frequency_pct": [-100, 10]}, "mode_dispersions[0].frequency_pct", "-100"),
    "frequency ±150 %": ({"mode": 1, "frequency_pct": 150}, "mode_dispersions[0].frequency_pct", "100 %"),
    "unknown key": ({"mode": 1, "frequency_percent": 10}, "mode_dispersions[0].frequency_percent",
                    "did you mean 'frequency_pct'"),
    "mode 0": ({"mode": 0}, "mode_dispersions[0].mode", ""),
}


@pytest.mark.parametrize("name", list(BAD))
def test_bad_boxes_are_one_line_errors_naming_the_key(pitch, name):
    entry, key, text = BAD[name]
    data = json.loads(pitch.to_json())
    data["analysis"]["mode_dispersions"] = [entry]
    with pytest.raises(InputError) as e:
        parse_project(data)
    msg = str(e.value)
    assert "\n" not in msg and f"analysis.{key}" in msg and text in msg


def test_duplicate_mode_and_unknown_mode_index(pitch):
    data = json.loads(pitch.to_json())
    data["analysis"]["mode_dispersions"] = [{"mode": 1, "frequency_pct": 5}, {"mode": 1, "frequency_pct": 10}]
    with pytest.raises(InputError, match=r"analysis\.mode_dispersions\[1\]\.mode.*one entry per mode"):
        parse_project(data)
    p = _without(pitch).updated("analysis.mode_dispersions", [{"mode": 3, "frequency_pct": 5}])
    with pytest.raises(InputError) as e:
        analyze(design(p), zeros=False, limit_cycle_instants=[])
    assert "analysis.mode_dispersions[0].mode" in str(e.value) and "has 2" in str(e.value)


def test_cli_exits_2_on_an_unknown_mode_index(pitch, tmp_path, capsys, monkeypatch):
    from gcs_core.cli import main

    monkeypatch.delenv("GCS_DEBUG", raising=False)
    data = json.loads(_without(pitch).to_json())
    data["analysis"]["mode_dispersions"] = [{"mode": 7, "frequency_pct": 5}]
    data["database"]["physical"] = str(pitch.resolve(pitch.data["database"]["physical"], "database.physical"))
    f = tmp_path / "p.json"
    f.write_text(json.dumps(data))
    assert main(["analyze", str(f), "--out", str(tmp_path / "out")]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "analysis.mode_dispersions[0].mode" in err[0] and "Traceback" not in err[0]


@pytest.mark.parametrize("box, lo, hi", [
    (None, 20.0, 40.0),                           # no box: the range over the flight
    ({"frequency_pct": 10.0}, 18.0, 44.0),         # ±10 %
    ({"frequency_pct": [-10.0, 20.0]}, 18.0, 48.0),
    ({"frequency_pct": [5.0, 5.0]}, 21.0, 42.0),   # a shift-only box moves the range
])
def test_mode_frequency_ranges_widen_the_flight_range_by_the_box(box, lo, hi):
    from gcs_core.project.model import _mode_dispersion
    from gcs_core.stability.flex_dispersion import mode_frequency_ranges

    w = np.array([[20.0, 70.0], [30.0, np.nan], [40.0, 90.0]])  # (n, N); the NaN is ignored
    specs = () if box is None else (_mode_dispersion(0, {"mode": 1, **box}),)
    r1, r2 = mode_frequency_ranges(w, specs)
    assert (r1.mode, r1.nominal) == (1, (20.0, 40.0))
    assert (r1.lo, r1.hi) == (pytest.approx(lo), pytest.approx(hi))
    assert r1.dispersed == (box is not None)
    assert (r2.mode, r2.lo, r2.hi, r2.dispersed) == (2, 70.0, 90.0, False)
    assert mode_frequency_ranges(np.zeros((3, 0))) == ()
