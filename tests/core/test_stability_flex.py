"""Flex-mode classification (``docs/stability.md`` § flex modes) on hand-built loops.

The oracle is L(jω) written out in this file from the transfer functions of the blocks
(simplified plant −Mβ/(s² − Mα), one bending mode, actuator with delay, rate gyro, notch), on a
dense grid of the mode's band, with the rule applied to it directly: interior local maxima, the
connected region where |L| > flex_gain_db, the distance of its phase from −180°."""

import numpy as np
import pytest
from scipy.optimize import brentq

from gcs_core.project import Requirements
from gcs_core.stability import analyze_model
from gcs_core.stability.flex import mode_bands

from stability_helpers import block_loop_response, make_model

MA, MB, KP, KI, KD = 0.5, -4.0, 1.5, 0.3, 0.5
GYRO = (300.0, 0.7)
WB, ZB = 40.0, 0.01


def _L(w, tau, k, slope_gyro, notch=None, act=(150.0, 0.7)):
    """L(jω) of the loop broken at the actuator input, from the block transfer functions."""
    return block_loop_response(w, Ma=MA, Mb=MB, KP=KP, KI=KI, KD=KD, gyro=GYRO, actuator=(*act, tau),
                               mode=(WB, ZB, k, slope_gyro), notch=notch)


def _oracle(tau, k, slope_gyro, notch, gain_db, pm_deg):
    """(peak_db, peak_w, attenuated, region (lo, hi), phase distance, class) by the rule."""
    w = np.linspace(0.75 * WB, 1.25 * WB, 500_001)
    L = _L(w, tau, k, slope_gyro, notch)
    g = 20 * np.log10(np.abs(L))
    inner = np.nonzero((g[1:-1] > g[:-2]) & (g[1:-1] >= g[2:]))[0] + 1
    if inner.size:
        c = inner[np.argmax(g[inner])]
        attenuated = False
    else:
        c = 250_000
        attenuated = True
    peak, wp = g[c], w[c]
    if peak <= gain_db:
        return peak, wp, attenuated, (np.nan, np.nan), np.inf, "gain"
    above = g > gain_db
    lo = c
    while lo > 0 and above[lo - 1]:
        lo -= 1
    hi = c
    while hi < w.size - 1 and above[hi + 1]:
        hi += 1
    f = lambda x: 20 * np.log10(np.abs(_L(np.array([x]), tau, k, slope_gyro, notch)[0])) - gain_db  # noqa: E731
    w_lo = w[0] if lo == 0 else brentq(f, w[lo - 1], w[lo], xtol=1e-13)
    w_hi = w[-1] if hi == w.size - 1 else brentq(f, w[hi], w[hi + 1], xtol=1e-13)
    ph = np.rad2deg(np.angle(L[lo:hi + 1]))
    dist = np.min(np.abs(180.0 - np.abs(ph)))  # distance from ±180° = from −180° + k·360°
    cls = "phase" if dist >= pm_deg else "insufficient"
    return peak, wp, attenuated, (w_lo, w_hi), dist, cls


# name: (delay [s], modal gain, mode slope at the gyro, notch or None, expected class, attenuated)
LOOPS = {
    "gain-stabilised resonance at -14 dB": (0.004, 15.0, 0.02, None, "gain", False),
    "phase-stabilised resonance at +5 dB": (0.004, 140.0, 0.02, None, "phase", False),
    "insufficient at -3 dB, phase near -180 deg": (0.06, 55.0, 0.02, None, "insufficient", False),
    "notched out (tracking notch on the mode)": (0.004, 140.0, 0.02, (WB, ZB, 0.5), "gain", True),
}


@pytest.mark.parametrize("name", list(LOOPS))
def test_flex_class_of_hand_built_loops(name):
    tau, k, sg, notch, expect, attenuated = LOOPS[name]
    req = Requirements(flex_gain_db=-6.0, flex_pm_deg=30.0)
    m = make_model(MA, MB, KP, KI, KD, actuator=(150.0, 0.7, tau), gyro=GYRO, modes=[(WB, ZB, k, sg, 0.0)],
                   notch=notch)
    st = analyze_model(m, req)
    peak, wp, att, (w_lo, w_hi), dist, cls = _oracle(tau, k, sg, notch, -6.0, 30.0)
    assert st.stable[0]
    assert (cls, att) == (expect, attenuated)  # the case is what its name says
    assert st.bend_class[0, 0] == cls and bool(st.bend_attenuated[0, 0]) == att
    assert st.passes["bend1"][0] == (cls in ("gain", "phase"))
    assert st.bend_peak_db[0, 0] == pytest.approx(peak, abs=1e-6)
    assert st.bend_peak_omega[0, 0] == pytest.approx(wp, rel=2e-6)
    if cls == "gain":
        assert st.bend_pm_deg[0, 0] == np.inf and np.isnan(st.flex.region_lo[0, 0])
    else:
        assert st.flex.region_lo[0, 0] == pytest.approx(w_lo, rel=1e-9)
        assert st.flex.region_hi[0, 0] == pytest.approx(w_hi, rel=1e-9)
        # the minimum over grid points and the exact ends: exact where the phase is monotone
        # between grid points, within the grid's resolution otherwise
        assert st.bend_pm_deg[0, 0] == pytest.approx(dist, abs=0.05)
    if name.startswith("phase"):
        assert 4.5 < peak < 5.5
    if name.startswith("insufficient"):
        assert -3.5 < peak < -2.5 and np.abs(180 - np.abs(np.rad2deg(np.angle(_L(np.array([wp]), tau, k, sg)[0])))) < 5
    if name.startswith("notched"):
        assert st.bend_peak_omega[0, 0] == WB


def test_phase_class_needs_the_whole_region_not_only_the_0db_crossings():
    """A resonance whose 0 dB crossings have |PM| ≥ 30° but whose region above −6 dB reaches
    −180° between −6 and 0 dB: insufficient (the distance is 0: a −180° crossing with |L| > −6 dB)."""
    tau, k = 0.05, 60.0
    m = make_model(MA, MB, KP, KI, KD, actuator=(150.0, 0.7, tau), gyro=GYRO, modes=[(WB, ZB, k, 0.02, 0.0)])
    st = analyze_model(m, Requirements(flex_gain_db=-6.0, flex_pm_deg=30.0))
    _, _, _, (w_lo, w_hi), dist, cls = _oracle(tau, k, 0.02, None, -6.0, 30.0)
    pc = st.crossings.phase
    inside = (pc.omega >= w_lo) & (pc.omega <= w_hi)
    assert inside.any() and np.all(pc.gain_db[inside] > -6.0)
    assert cls == "insufficient" and dist == pytest.approx(0.0, abs=0.2)
    assert st.bend_class[0, 0] == "insufficient" and st.bend_pm_deg[0, 0] == 0.0


def test_mode_pole_attribution_nearest_not_band():
    """Mode 2 (46 rad/s, destabilised) has an unstable closed-loop pair at ≈ 45.8 rad/s, inside
    mode 1's full band 40·[0.75, 1.25]: the pole belongs to mode 2 (nearest open-loop mode pole);
    mode 1 stays gain-stabilised.  The bands are cut at √(40·46)."""
    m = make_model(MA, MB, KP, KI, KD, actuator=(150.0, 0.7, 0.06), gyro=GYRO,
                   modes=[(40.0, ZB, 5.0, 0.02, 0.0), (46.0, ZB, 120.0, 0.02, 0.0)])
    st = analyze_model(m)
    p = st.poles[0][~st.poles_hidden[0]]
    hot = p[p.real > 0]
    assert hot.size == 2 and np.all(np.abs(np.abs(hot.imag) - 45.8) < 0.5) and 30.0 < 45.8 < 50.0
    assert list(st.bend_class[0]) == ["gain", "unstable"] and not st.stable[0]
    lo, hi = mode_bands(m.bend_omega)
    assert hi[0, 0] == pytest.approx(np.sqrt(40.0 * 46.0)) and lo[0, 1] == pytest.approx(np.sqrt(40.0 * 46.0))
    assert lo[0, 0] == pytest.approx(30.0) and hi[0, 1] == pytest.approx(1.25 * 46.0)


def test_bands_of_modes_at_the_same_frequency_are_not_cut():
    lo, hi = mode_bands(np.array([[10.0, 10.0, 30.0]]))
    np.testing.assert_allclose(lo[0], [7.5, 7.5, 22.5])
    np.testing.assert_allclose(hi[0], [12.5, 12.5, 37.5])


@pytest.fixture(scope="module")
def vls_pitch_stability():
    from gcs_core import design, load_project
    from gcs_core.model import loop_model_from_design
    from gcs_core.samples import sample_path

    design_result = design(load_project(sample_path("vls_pitch")))
    return analyze_model(loop_model_from_design(design_result), design_result.project.requirements)


def test_sample_mode_1_is_no_longer_a_band_edge_alarm(vls_pitch_stability):
    """On the sample, no mode-1 figure sits at the band edge any more: either an interior peak
    strictly inside the band, or the gain at ω₁ of an attenuated mode."""
    st = vls_pitch_stability
    w1 = st.model.bend_omega[:, 0]
    pw = st.bend_peak_omega[:, 0]
    att = st.bend_attenuated[:, 0]
    assert np.all(pw[att] == w1[att])
    assert np.all((pw[~att] > st.flex.band_lo[~att, 0]) & (pw[~att] < st.flex.band_hi[~att, 0]))
    assert np.all(np.abs(pw / w1 - 0.75) > 1e-3)
