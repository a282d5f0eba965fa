"""The fast loop evaluator of the stability hot path against model.open_loop_response, and the
interior flex peak against a dense oracle."""

import numpy as np
import pytest

from gcs_core.model import open_loop_response
from gcs_core.stability import analyze_model
from gcs_core.stability.fastloop import LoopEvaluator

from stability_helpers import make_model

CHAIN = [("lead_lag", {"omega_zero_rad_s": 4.0, "omega_pole_rad_s": 15.0}),
         ("lowpass", {"omega_rad_s": 70.0, "zeta": 0.25}),
         ("biquad", {"num": [0.5, 3.0, 900.0], "den": [1.0, 30.0, 900.0]}),
         ("biquad", {"num": [0.0, 1.0, 20.0], "den": [0.0, 2.0, 80.0]})]
CASES = [
    dict(Ma=2.5, Mb=-4.5, KP=2.0, KI=0.7, KD=1.1),
    dict(Ma=2.5, Mb=-4.5, KP=2.0, KI=0.0, KD=1.1, actuator=(40, 0.7, 0.02), gyro=(100, 0.5),
         modes=[(25, 0.002, 3.0, -0.05, 0.01)], notch=(30, 0.05, 0.5)),
    dict(Ma=-1.0, Mb=-4.0, KP=1.5, KI=0.5, KD=0.6, plant="detailed", Mq=0.3, Za=0.5, Zb=0.1, U=300.0,
         actuator=(40, 0.7, 0.0), modes=[(25, 0.002, 3, -0.05, 0.01), (60, 0.01, 1, 0.02, -0.01),
                                         (90, 0.01, 1, 0.02, -0.01)]),
    # a chain of every section type after the notch (first- and second-order, non-monic)
    dict(Ma=2.5, Mb=-4.5, KP=2.0, KI=0.7, KD=1.1, actuator=(40, 0.7, 0.02), gyro=(100, 0.5),
         modes=[(25, 0.002, 3.0, -0.05, 0.01)], notch=(30, 0.05, 0.5),
         filters=CHAIN),
]


@pytest.mark.parametrize("case", CASES)
def test_evaluator_matches_open_loop_response(case):
    c = dict(case)
    m = make_model(c.pop("Ma"), c.pop("Mb"), c.pop("KP"), c.pop("KI"), c.pop("KD"), **c)
    ev = LoopEvaluator(m)
    w = np.logspace(-3, 3, 40_000)  # above the evaluation block size: blocks are stitched
    assert ev.L(w[None, :]) == pytest.approx(open_loop_response(m, w), rel=1e-12)
    pts = np.zeros(w.size, int)
    assert ev.L(w, pts) == pytest.approx(open_loop_response(m, w)[0], rel=1e-12)


def test_flex_mode_without_interior_maximum_is_attenuated():
    """A mode whose band maximum of |L| sits at the band edge (the rigid roll-off) and that has no
    interior local maximum in ω·[0.75, 1.25] (dense oracle): attenuated, its figure is |L(jωᵢ)|
    (not the edge value), gain-stabilised."""
    m = make_model(-1.0, -4.0, 1.5, 0.5, 0.6, actuator=(60.0, 0.7, 0.01), gyro=(150.0, 0.7),
                   modes=[(80.0, 0.01, 0.5, -0.02, 0.0)])
    st = analyze_model(m)
    w = 80.0 * np.linspace(0.75, 1.25, 400_001)
    g = 20 * np.log10(np.abs(open_loop_response(m, w)[0]))
    assert not np.any((g[1:-1] > g[:-2]) & (g[1:-1] >= g[2:])) and np.argmax(g) == 0
    assert st.bend_attenuated[0, 0] and st.bend_peak_omega[0, 0] == 80.0
    assert st.bend_peak_db[0, 0] == pytest.approx(g[200_000], abs=1e-9) and g[0] > g[200_000] + 3.0
    assert st.bend_class[0, 0] == "gain" and st.bend_pm_deg[0, 0] == np.inf


def _model(case):
    c = dict(case)
    return make_model(c.pop("Ma"), c.pop("Mb"), c.pop("KP"), c.pop("KI"), c.pop("KD"), **c)


@pytest.mark.parametrize("case", CASES)
def test_numba_kernels_match_the_numpy_path(case):
    """The numba kernels (evaluator, fused grid with ln|L₀| and arg L₀, crossing refinement) against
    the numpy path of the same formulas (``jit=False``), to 1e-12 relative."""
    from gcs_core.stability.grid import adaptive_grid
    from gcs_core.stability.margins import grid_crossings

    m = _model(case)
    fast, ref = LoopEvaluator(m), LoopEvaluator(m, jit=False)
    assert fast.jit and not ref.jit
    w = np.logspace(-3, 3, 20_000)
    r_ref = ref.rational(w[None, :])
    assert fast.rational(w[None, :]) == pytest.approx(r_ref, rel=1e-12)
    pts = np.zeros(w.size, int)
    assert fast.rational(w, pts) == pytest.approx(r_ref[0], rel=1e-12)
    g_fast, g_ref = adaptive_grid(m, evaluator=fast), adaptive_grid(m, evaluator=ref)
    assert g_fast.omega.shape == g_ref.omega.shape
    np.testing.assert_allclose(g_fast.omega, g_ref.omega, rtol=1e-12)
    np.testing.assert_allclose(g_fast.rational, g_ref.rational, rtol=1e-12)
    np.testing.assert_allclose(g_fast.lnmag, g_ref.lnmag, rtol=1e-12, atol=1e-12)  # ½·ln(re² + im²)
    assert np.abs(wrap := np.angle(np.exp(1j * (g_fast.arg_rational - g_ref.arg_rational)))).max() <= 1e-12, wrap
    np.testing.assert_allclose(g_fast.phase_deg, g_ref.phase_deg, rtol=1e-12, atol=1e-9)
    c_fast = grid_crossings(fast, g_ref.omega, g_ref.phase_deg, g_ref.arg_rational, g_ref.lnmag)
    c_ref = grid_crossings(ref, g_ref.omega, g_ref.phase_deg, g_ref.arg_rational, g_ref.lnmag)
    for kind in ("phase", "gain"):
        a, b = getattr(c_fast, kind), getattr(c_ref, kind)
        assert a.omega.size == b.omega.size and a.omega.size > 0
        np.testing.assert_array_equal(a.instant, b.instant)
        np.testing.assert_allclose(a.omega, b.omega, rtol=1e-12)
        np.testing.assert_allclose(a.gain_db, b.gain_db, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(a.phase_deg, b.phase_deg, rtol=1e-12)
