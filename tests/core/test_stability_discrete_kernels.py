"""The fused kernels of the sampled-data analysis (``gcs_core.stability.discrete_kernels``) against
their numpy twins, and the grid they build against its own rule written out here.

The independent oracle of the loop value is the dense augmented state space
(``test_stability_discrete.py``: ``loop.response`` against ``loop.statespace().response``); these
tests pin the kernels to the numpy formulas on the sample vehicle's loop (296 instants, a notch,
a lead-lag and a scheduled lowpass, a 100 Hz flight computer)."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_core import design, load_project
from gcs_core.digital import parse_digital_controller
from gcs_core.model import loop_model_from_design
from gcs_core.stability.discrete import QUIET_LN, _crossings, discrete_grid
from gcs_core.samples import sample_path
from gcs_core.stability.discrete_loop import discrete_loop


@pytest.fixture(scope="module")
def sample_loop():
    project = load_project(sample_path("vls_pitch"))
    model = loop_model_from_design(design(project))
    return discrete_loop(model, project.digital_controller)


def _rel_err(a, b):
    """|a − b| relative to |b|, with a floor at 1e-9 of the row's largest |b| (near the zeros
    that the sections put at z = −1, |L| falls to 1e-22 and only the absolute error means anything)."""
    return np.abs(a - b) / np.maximum(np.abs(b), 1e-9 * np.max(np.abs(b)))


def test_the_loop_kernel_equals_its_numpy_twin_on_the_sample_grid(sample_loop):
    g = discrete_grid(sample_loop)
    fused = sample_loop.L(g.idx, g.omega)
    twin = sample_loop.L_numpy(g.idx, g.omega)
    assert g.idx.size > 50_000
    assert np.max(_rel_err(fused, twin)) < 1e-11


@pytest.mark.parametrize("cfg", [
    {"sample_s": 0.01},
    {"sample_s": 0.02, "compute_delay_s": 0.013, "integrator": "backward_euler"},
    {"sample_s": 0.015, "compute_delay_s": 0.004, "discretization": {"notch": "matched"},
     "anti_alias": {"rate_gyro": {"omega_rad_s": 80.0, "zeta": 0.7}, "attitude": {"omega_rad_s": 90.0}}},
])
def test_the_refined_crossings_equal_the_numpy_illinois(sample_loop, cfg):
    loop = discrete_loop(sample_loop.model, parse_digital_controller(cfg))
    g = discrete_grid(loop)
    fast, slow = _crossings(loop, g), _crossings(loop, g, jit=False)
    for kind in ("phase", "gain"):
        a, b = getattr(fast, kind), getattr(slow, kind)
        assert a.omega.size == b.omega.size > 0
        np.testing.assert_array_equal(a.instant, b.instant)
        # a root where f is flat moves with the 1e-12 noise of f: ω agrees to 1e-7 there
        np.testing.assert_allclose(a.omega, b.omega, rtol=1e-7)
        np.testing.assert_allclose(a.gain_db, b.gain_db, atol=1e-7)
        np.testing.assert_allclose(a.phase_deg, b.phase_deg, atol=1e-7)


def test_every_interval_of_the_grid_meets_the_step_limits(sample_loop):
    """The bisection checks only the halves of the intervals it split; the result must be what
    checking every interval gives: within each row, no loud interval moves by more than 20° or
    3 dB (unless its ends are closer than 1e-9 relative), and the rows are sorted."""
    g = discrete_grid(sample_loop, passes=20)
    same = g.idx[1:] == g.idx[:-1]
    assert np.all(g.omega[1:][same] > g.omega[:-1][same])
    L = g.L
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = L[1:] / L[:-1]
        dphase = np.abs(np.angle(ratio, deg=True))
        ddb = np.abs(20.0 * np.log10(np.abs(ratio)))
        loud = np.log(np.maximum(np.abs(L[1:]), np.abs(L[:-1]))) > QUIET_LN
    apart = g.omega[1:] > g.omega[:-1] * (1.0 + 1e-9)
    bad = same & loud & apart & ((dphase > 20.0) | (ddb > 3.0))
    assert not np.any(bad), f"{bad.sum()} intervals too coarse, first at ω = {g.omega[:-1][bad][:3]}"
    # and the grid holds the loop's values
    assert np.max(_rel_err(L, sample_loop.L_numpy(g.idx, g.omega))) < 1e-11
