"""Adaptive grid, 2-D frequency grids in open_loop_response, lightly damped bending modes,
Padé state space vs the exact closed form, flex-mode classification."""

from dataclasses import replace

import numpy as np
import pytest

from gcs_core.model import loop_model_from_design, open_loop_response, open_loop_statespace
from gcs_core.pipeline import design
from gcs_core.project import Requirements, load_project
from gcs_core.stability import analyze_model
from gcs_core.stability.grid import adaptive_grid, base_grid

from stability_helpers import make_model


def test_open_loop_response_accepts_one_grid_per_instant(synthetic_project):
    design_result = design(load_project(synthetic_project(n_modes=2)))
    m = loop_model_from_design(design_result)
    w2 = np.logspace(-2, 2.5, 50)[None, :] * (1.0 + 0.01 * np.arange(m.n))[:, None]
    L2 = open_loop_response(m, w2)
    for i in (0, 50, 200):
        assert L2[i] == pytest.approx(open_loop_response(m.select([i]), w2[i])[0], rel=1e-13)


def test_padé_statespace_matches_exact_response_at_low_frequency(synthetic_project):
    design_result = design(load_project(synthetic_project({"notch": {"omega_rad_s": 20.0, "zeta_zero": 0.05,
                                                         "zeta_pole": 0.5}})))
    m = loop_model_from_design(design_result)
    ol = open_loop_statespace(m)
    w = np.logspace(-2, np.log10(0.2 / m.delay), 25)  # ωτ ≤ 0.2
    sel = np.arange(0, m.n, 40)
    ss = ol.response(w)[sel, :, 0, 0]
    exact = open_loop_response(m.select(sel), w)
    assert ss == pytest.approx(exact, rel=2e-5)


def test_adaptive_grid_resolves_every_step(synthetic_project):
    design_result = design(load_project(synthetic_project()))
    m = loop_model_from_design(design_result)
    g = adaptive_grid(m)
    ratio = g.L[:, 1:] / g.L[:, :-1]
    big = np.maximum(np.abs(g.L[:, 1:]), np.abs(g.L[:, :-1])) > 1e-4
    assert np.all(np.abs(np.angle(ratio[big], deg=True)) <= 20.0 + 1e-9)
    assert np.all(np.diff(g.omega, axis=1) >= 0)


def _mode_model(zeta, peak, wb=25.0):
    """Stable rigid loop + one mode whose resonant rate-loop term KD·σ·gain/(2ζω) ≈ ``peak``."""
    KD, slope = 0.6, -0.05
    gain = -peak * 2 * zeta * wb / (KD * slope)
    return make_model(-1.0, -4.0, 1.5, 0.5, KD, actuator=(60.0, 0.7, 0.0), gyro=(150.0, 0.7),
                      modes=[(wb, zeta, gain, slope, 0.0)])


def _modal_response(ol, w):
    """Oracle: L(jω) of the delay-free state space by its modal decomposition (eigenvectors)."""
    lam, V = np.linalg.eig(ol.A[0])
    cv = ol.C[0] @ V
    vb = np.linalg.solve(V, ol.B[0])
    return ((cv[0] * vb[:, 0])[None, :] / (1j * w[:, None] - lam[None, :])).sum(axis=1) + ol.D[0, 0, 0]


# a rigid stable loop plus one lightly damped mode:
# (zeta, peak of the mode term, by how many dB a 500-point log grid misses the peak at least)
MODE_CASES = [(0.002, 2.0, 3.0), (0.002, 0.3, 1.5), (0.005, 4.0, 0.5), (0.01, 0.6, 0.0), (0.002, 0.1, 0.0)]


@pytest.mark.parametrize("zeta,peak,coarse_miss_db", MODE_CASES)
def test_lightly_damped_mode_peak_and_crossings(zeta, peak, coarse_miss_db):
    """Oracle: the modal response of the (delay-free) state space on 400 000 points around the
    mode and brentq on it; a 500-point log grid over the whole range misses the peak."""
    from scipy.optimize import brentq

    wb = 25.0
    m = _mode_model(zeta, peak, wb)
    st = analyze_model(m)
    ol = open_loop_statespace(m)
    w = np.linspace(wb * 0.95, wb * 1.05, 400_001)
    mag = np.abs(_modal_response(ol, w))
    peak_ref = 20 * np.log10(mag.max())
    assert st.bend_peak_db[0, 0] == pytest.approx(peak_ref, abs=0.01)
    wc = np.logspace(-2, 3, 500)
    wc = wc[np.abs(wc - wb) < 0.05 * wb]
    coarse = np.abs(open_loop_response(m, wc)).max()
    assert 20 * np.log10(coarse) <= peak_ref - coarse_miss_db  # a coarse grid would miss it
    # gain crossings near the mode: each is a root of |L| − 1 found by brentq on the state space
    f = lambda x: np.abs(_modal_response(ol, np.array([x]))[0]) - 1.0  # noqa: E731
    gc = st.crossings.gain
    near = gc.omega[np.abs(gc.omega - wb) < 0.25 * wb]
    above = mag.max() > 1.0
    assert near.size == (2 if above else 0)
    for x in near:
        root = brentq(f, x * (1 - 1e-4), x * (1 + 1e-4), xtol=1e-14)
        assert x == pytest.approx(root, rel=1e-9)
    cls = st.bend_class[0, 0]
    if peak_ref <= -6.0:
        assert cls == "gain"
    elif not above:
        assert cls == "insufficient"
    else:
        assert cls in ("phase", "insufficient", "unstable")
        pm = st.bend_pm_deg[0, 0]
        assert cls != "phase" or abs(pm) >= 30.0


def test_flex_classification_table():
    """Same mode, gain rising: gain-stabilised → insufficient (−6…0 dB) → phase-stabilised or not."""
    wb, zeta = 25.0, 0.005
    peaks, classes = [], []
    for peak in (0.2, 0.8, 3.0):
        m = _mode_model(zeta, peak, wb)
        st = analyze_model(m, Requirements(flex_gain_db=-6.0, flex_pm_deg=30.0))
        peaks.append(st.bend_peak_db[0, 0])
        classes.append(st.bend_class[0, 0])
        assert st.passes["bend1"][0] == (classes[-1] in ("gain", "phase"))
    assert peaks[0] < -6 < peaks[1] < 0 < peaks[2]
    assert classes[0] == "gain" and classes[1] == "insufficient"
    assert classes[2] in ("phase", "insufficient", "unstable")


def test_outputs_have_no_silent_nan(synthetic_project):
    design_result = design(load_project(synthetic_project({"notch": {"omega_rad_s": 20.0, "zeta_zero": 0.05,
                                                         "zeta_pole": 0.5}})))
    st = analyze_model(loop_model_from_design(design_result), design_result.project.requirements)
    df = st.to_pandas()
    for col in df.columns:
        if col.startswith("omega_"):  # NaN only where the matching margin is infinite
            margin = {"omega_gm_low_rad_s": "gm_low_db", "omega_gm_high_rad_s": "gm_high_db",
                      "omega_pm_rad_s": "pm_deg", "omega_dm_rad_s": "delay_margin_s"}[col]
            assert np.array_equal(df[col].isna(), np.isinf(df[margin]))
        elif df[col].dtype.kind == "f":
            assert not df[col].isna().any(), col
    nich = st.nichols()
    assert np.all(np.isfinite(nich.phase_deg)) and np.all(np.isfinite(nich.gain_db))


def test_rows_that_overflow_their_room_are_recomputed(synthetic_project, monkeypatch):
    """The fused grid kernel with almost no room per row (every refined row overflows and is
    computed again, wider) gives the same grid as the numpy path and as the default room."""
    import gcs_core.stability.grid as grid
    from gcs_core.stability.fastloop import LoopEvaluator

    m = loop_model_from_design(design(load_project(synthetic_project(n_modes=2))))
    ref = adaptive_grid(m)
    numpy_path = adaptive_grid(m, evaluator=LoopEvaluator(m, jit=False))
    monkeypatch.setattr(grid, "ROW_ROOM", 1e-3)
    tight = adaptive_grid(m)
    for f in ("omega", "rational", "phase_deg", "lnmag", "arg_rational"):
        np.testing.assert_array_equal(getattr(tight, f), getattr(ref, f), err_msg=f)
    np.testing.assert_allclose(tight.omega, numpy_path.omega, rtol=1e-12)
    np.testing.assert_allclose(tight.phase_deg, numpy_path.phase_deg, rtol=1e-12, atol=1e-9)
    assert ref.omega.shape[1] > base_grid(m, 10, 21).shape[1] + 4  # the bisection did add points


@pytest.mark.parametrize("notch, zeta_mode, shared", [
    ((25.0, 0.01, 0.5), 0.005, True),     # tracking notch on a denser mode: one cluster
    ((25.0, 0.002, 0.5), 0.005, False),   # a notch sharper than the mode keeps its own
    ((26.0, 0.01, 0.5), 0.005, False),    # off the mode: its own cluster
])
def test_notch_on_a_mode_shares_the_mode_cluster(notch, zeta_mode, shared):
    m = make_model(2.5, -4.5, 2.0, 0.7, 1.1, actuator=(40, 0.7, 0.02), gyro=(100, 0.5),
                   modes=[(25.0, zeta_mode, 3.0, -0.05, 0.01)], notch=notch)
    w = base_grid(m, 10, 21)
    alone = base_grid(replace(m, filters=None), 10, 21)
    assert (w.shape[1] == alone.shape[1]) == shared
    # either way the notch dip and the mode peak are resolved: margins as on a 20x denser grid
    st = analyze_model(m)
    fine = analyze_model(m, grid_options={"per_decade": 200, "cluster_points": 201})
    assert st.gm_high_db == pytest.approx(fine.gm_high_db, abs=1e-9)
    assert st.pm_deg == pytest.approx(fine.pm_deg, abs=1e-9)
    assert st.bend_peak_db == pytest.approx(fine.bend_peak_db, abs=1e-3)
