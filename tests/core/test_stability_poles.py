"""Closed-loop poles, loop zeros, root locus and the ideal-simplified invariant."""

import numpy as np
import pytest
import scipy.linalg

from gcs_core.model import loop_model_from_design, open_loop_statespace
from gcs_core.pipeline import design
from gcs_core.project import load_project
from gcs_core.stability import analyze, analyze_model, root_locus
from gcs_core.stability.poles import loop_zeros

from stability_helpers import make_model

IDEAL = {"actuator": None, "sensors": {"rate_gyro": None}, "notch": None,
         "analysis": {"plant": "simplified", "bending_modes": False}}


@pytest.mark.parametrize("R", [0.4, 0.05, 2.0])
def test_ideal_simplified_closed_loop_poles_are_the_lq_poles(synthetic_project, R):
    design_result = design(load_project(synthetic_project({**IDEAL, "lq.R": R})))
    st = analyze(design_result)
    on = design_result.gains.integrator_on
    assert on.sum() > 100 and (~on).sum() > 0
    lq = np.sort_complex(design_result.lq.closed_loop_poles)
    for i in np.nonzero(on)[0]:
        p = np.sort_complex(st.poles[i][~st.poles_hidden[i]])
        assert p == pytest.approx(lq, abs=1e-8)
    # where the integrator is off the placeholder is hidden and the two others remain
    assert np.all(st.poles_hidden[~on].sum(axis=1) == 1) and np.all(st.poles_hidden[on].sum(axis=1) == 0)
    assert np.all(st.stable)


def _qz_zeros(ol, i):
    nx = ol.nx
    M = np.block([[ol.A[i], ol.B[i]], [ol.C[i], ol.D[i]]])
    N = np.zeros_like(M)
    N[:nx, :nx] = np.eye(nx)
    z = scipy.linalg.eigvals(M, N)
    return z[np.isfinite(z)]


def test_loop_zeros_match_qz_and_are_zeros_of_L(synthetic_project):
    design_result = design(load_project(synthetic_project({"notch": {"omega_rad_s": 20.0, "zeta_zero": 0.05,
                                                         "zeta_pole": 0.5}})))
    m = loop_model_from_design(design_result)
    ol = open_loop_statespace(m)
    z, valid = loop_zeros(m, ol)
    for i in (0, 3, 100, 150, 200):
        mine = np.sort_complex(z[i][valid[i]])
        ref = _qz_zeros(ol, i)
        lim = 10 * np.max(np.abs(np.linalg.eigvals(ol.A[i])))
        ref = ref[np.abs(ref) <= lim]
        if not m.integrator_on[i]:  # the hidden integrator placeholder is an invariant zero at −1
            ref = np.delete(ref, np.argmin(np.abs(ref + 1.0)))
        assert mine.size == ref.size
        d = np.abs(mine[:, None] - ref[None, :])
        assert np.all(np.min(d, axis=1) <= 1e-6 * np.maximum(np.abs(mine), 1.0))
        assert np.all(np.min(d, axis=0) <= 1e-6 * np.maximum(np.abs(ref), 1.0))
    # the notch zeros are zeros of the loop
    wn, zz = 20.0, 0.05
    notch_zero = -zz * wn + 1j * wn * np.sqrt(1 - zz**2)
    assert np.min(np.abs(z[100][valid[100]] - notch_zero)) < 1e-8


def test_root_locus_changes_stability_at_the_critical_gains():
    # conditionally stable rigid loop with an actuator: stable for k in (k_low, k_high)
    m = make_model(2.5, -4.5, 2.0, 0.7, 1.1, actuator=(30.0, 0.7, 0.0))
    st = analyze_model(m)
    k = np.sort(np.concatenate([np.logspace(-2, 2, 400), st.k_low * np.array([0.999, 1.001]),
                                st.k_high * np.array([0.999, 1.001])]))
    rl = root_locus(m, 0.0, k)
    inside = (k > st.k_low[0]) & (k < st.k_high[0])
    assert np.array_equal(rl.stable, inside)
    assert rl.ol_poles.size == rl.poles.shape[1]
    # each finite zero of L makes L vanish
    for z in rl.zeros:
        s = z
        ol = open_loop_statespace(m)
        val = ol.C[0] @ np.linalg.solve(s * np.eye(ol.nx) - ol.A[0], ol.B[0]) + ol.D[0]
        assert abs(val[0, 0]) < 1e-8
    df = rl.to_pandas()
    assert set(df.columns) == {"k", "branch", "re", "im"} and len(df) == k.size * rl.poles.shape[1]


def _eig_closed_loop(A, B, C, D, k):
    """Eigenvalues of A − k·B(1 + k·D)⁻¹C for a SISO state-space loop, written out here."""
    return np.linalg.eigvals(A - k * (B @ C) / (1.0 + k * D[0, 0]))


@pytest.mark.parametrize("sample, t_s, k", [
    ("vls_pitch", 37.0, np.logspace(-2, 2, 120)),      # modes, notch, lag-lead, lowpass: 19 states
    ("vls_pitch", 101.0, np.logspace(-2, 2, 120)),     # the staging lowpass and the held gains
    ("vls_pitch", 0.0, np.linspace(3.0, 0.01, 57)),    # k decreasing and linear
    ("vls_yaw", 62.0, np.concatenate([[0.0], np.logspace(-3, 3, 90)])),  # k = 0: the open loop
])
def test_root_locus_poles_are_the_state_space_eigenvalues_at_every_k(sample, t_s, k):
    """The continuation of the characteristic roots along k gives, at every k, the eigenvalues of
    the state-space closed loop (as sets, relative 1e-6; the integrator-off placeholder hidden)."""
    from gcs_core.samples import sample_path

    m = loop_model_from_design(design(load_project(sample_path(sample))))
    rl = root_locus(m, t_s, k)
    i = int(np.argmin(np.abs(m.t_s - t_s)))
    ol = open_loop_statespace(m.select([i]))
    A, B, C, D = ol.A[0], ol.B[0], ol.C[0], ol.D[0]
    assert rl.poles.shape == (k.size, ol.nx) and rl.t_s == m.t_s[i]
    for j, kj in enumerate(k):
        ref = _eig_closed_loop(A, B, C, D, kj)
        mine = rl.poles[j]
        if not m.integrator_on[i]:
            assert rl.hidden[j].sum() == 1
        d = np.abs(mine[:, None] - ref[None, :])
        scale = 1e-6 * np.maximum(np.abs(ref), 1.0)
        # a matching: each eigenvalue is near a root and each root near an eigenvalue
        assert np.all(np.min(d, axis=0) <= scale), (kj, np.sort_complex(mine), np.sort_complex(ref))
        assert np.all(np.min(d, axis=1) <= 1e-6 * np.maximum(np.abs(mine), 1.0))
        assert rl.stable[j] == bool(np.all(ref.real < 0))  # the placeholder lies at s < 0


def _sample_loop(sample):
    from dataclasses import replace

    from gcs_core.samples import sample_path

    m = loop_model_from_design(design(load_project(sample_path(sample))))
    st = analyze_model(m)
    scale = np.max(np.where(st.poles_hidden, 0.0, np.abs(st.poles)), axis=1)
    return replace(m, pade_order=st.loop_pade_order), st.loop, scale


@pytest.mark.parametrize("sample", ["vls_pitch", "vls_yaw"])
def test_loop_zeros_from_the_numerator_roots_are_the_pencil_zeros(sample):
    """The roots of num·Np (charpoly.zeros_roots) converge at every instant of the samples (integrator
    off at lift-off included) and are, as sets, the finite eigenvalues of the state-space pencil
    (poles.loop_zeros), relative 1e-6; each makes L vanish."""
    from gcs_core.stability.charpoly import zeros_roots

    m, ol, scale = _sample_loop(sample)
    lam, valid, ok = zeros_roots(m, ol.nx, scale)
    ref, ref_valid = loop_zeros(m, ol, scale)
    assert ok.all() and (~m.integrator_on).sum() > 0
    assert lam.shape == ref.shape and np.array_equal(valid.sum(axis=1), ref_valid.sum(axis=1))
    for i in range(m.n):
        a, b = lam[i][valid[i]], ref[i][ref_valid[i]]
        d = np.abs(a[:, None] - b[None, :])
        assert np.all(np.min(d, axis=0) <= 1e-6 * np.maximum(np.abs(b), 1.0)), (m.t_s[i], a, b)
        assert np.all(np.min(d, axis=1) <= 1e-6 * np.maximum(np.abs(a), 1.0)), (m.t_s[i], a, b)
    assert np.all(np.isnan(lam[~valid]))
    for i in (0, 74, 202):  # |L(z)| ≪ |L| nearby, unless a pole of L cancels z (the notch on the mode)
        poles = np.linalg.eigvals(ol.A[i])
        for z in lam[i][valid[i]]:
            G = lambda s: (ol.C[i] @ np.linalg.solve(s * np.eye(ol.nx) - ol.A[i], ol.B[i]) + ol.D[i])[0, 0]
            if np.min(np.abs(poles - z)) > 1e-6 * abs(z):
                assert abs(G(z)) <= 1e-6 * abs(G(z * (1 + 1e-3) + 1e-3))


def test_loop_zeros_fall_back_to_the_pencil_where_the_roots_do_not_converge(monkeypatch):
    from gcs_core.stability import charpoly, polyroots

    m, ol, scale = _sample_loop("vls_pitch")
    monkeypatch.setattr(polyroots, "aberth_continuation", lambda p, z0, maxit, out, ok: None)  # ok stays False
    lam, valid = charpoly.loop_zeros_poly(m, ol.nx, scale)
    ref, ref_valid = loop_zeros(m, ol, scale)
    assert np.array_equal(valid, ref_valid)
    assert np.allclose(lam[valid], ref[ref_valid], rtol=1e-12, atol=0)
