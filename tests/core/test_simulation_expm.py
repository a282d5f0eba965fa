"""The batched matrix exponential of the simulator against scipy and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from gcs_core.simulation.expm import expm_stacked


@pytest.mark.parametrize("scale", [1e-9, 0.01, 1.0, 30.0])
def test_equals_scipy_on_stable_matrices(scale):
    rng = np.random.default_rng(1)
    n = 7
    A = rng.standard_normal((40, n, n)) * scale - 2.0 * scale * np.eye(n)  # stable, norms over many decades
    ours = expm_stacked(A)
    ref = expm(A)
    err = np.abs(ours - ref).max(axis=(1, 2)) / np.abs(ref).max(axis=(1, 2))
    assert err.max() < 1e-12


@pytest.mark.parametrize("w, zeta, dt", [(24.0, 0.01, 0.002), (420.0, 0.012, 0.002), (3.0, 0.0, 0.5)])
def test_second_order_mode_closed_form(w, zeta, dt):
    """e^{A·dt} of [[0, 1], [−ω², −2ζω]]: the free response of a damped oscillator."""
    A = np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]]) * dt
    wd = w * np.sqrt(1 - zeta**2)
    e = np.exp(-zeta * w * dt)
    c, s = np.cos(wd * dt), np.sin(wd * dt)
    ref = e * np.array([[c + zeta * w / wd * s, s / wd], [-w * w / wd * s, c - zeta * w / wd * s]])
    np.testing.assert_allclose(expm_stacked(A[None])[0], ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_shapes_and_empty_stacks():
    A = np.zeros((2, 3, 4, 4))
    np.testing.assert_allclose(expm_stacked(A), np.broadcast_to(np.eye(4), (2, 3, 4, 4)), rtol=0, atol=1e-15)
    assert expm_stacked(np.zeros((0, 3, 3))).shape == (0, 3, 3)
