"""Closed-loop poles and loop zeros, stacked over instants (``docs/stability.md`` § poles).

* Poles: ``np.linalg.eigvals`` on the stacked closed-loop matrices A − kB(I + kD)⁻¹C
  (u = −k·y, Padé delay).  ``analyze`` finds the same poles faster as the roots of the
  characteristic polynomials (``charpoly.py``) and falls back to this path.  Where the integrator is off, the decoupled placeholder at
  s = −INTEGRATOR_OFF_POLE is marked ``hidden`` and left out of every figure.
* Zeros of L: the finite eigenvalues of the pencil ([[A, B], [C, D]], diag(I, 0)),
  computed for all instants at once by a shift-invert transformation
  μ = 1/(λ − σ) of the pencil into a standard eigenproblem (infinite eigenvalues → μ = 0).
  Eigenvalues with |λ| above ``ZERO_LIMIT_FACTOR`` times the largest pole modulus
  (closed-loop poles in ``analyze``) are taken as infinite.  The closed-loop zeros (r → y with u = r − y) are the
  zeros of L.
"""

from __future__ import annotations

import numpy as np

from .. import threads
from ..model import LoopModel, StackedSS
from ..model.loop import INTEGRATOR_OFF_POLE

__all__ = ["scaled_closed_loop", "closed_loop_poles", "hidden_mask", "loop_zeros", "max_real_part"]

ZERO_LIMIT_FACTOR = 10.0


def scaled_closed_loop(ol: StackedSS, k=1.0) -> np.ndarray:
    """A − k·B(I + k·D)⁻¹C for u = −k·y; ``k`` scalar or (n,) (broadcast over the stack)."""
    k = np.asarray(k, dtype=float).reshape(-1, 1, 1) if np.ndim(k) else float(k)
    nu = ol.B.shape[2]
    M = np.linalg.inv(np.eye(nu) + k * ol.D)
    return ol.A - k * (ol.B @ M @ ol.C)


def hidden_mask(model: LoopModel, eig: np.ndarray) -> np.ndarray:
    """True for the integrator-off placeholder eigenvalue (one per instant where it is off)."""
    hidden = np.zeros(eig.shape, dtype=bool)
    off = ~np.asarray(model.integrator_on, bool)
    if eig.shape[0] != off.size:
        off = np.broadcast_to(off, eig.shape[:1])
    if np.any(off):
        idx = np.nonzero(off)[0]
        j = np.argmin(np.abs(eig[idx] + INTEGRATOR_OFF_POLE), axis=1)
        hidden[idx, j] = True
    return hidden


def closed_loop_poles(model: LoopModel, ol: StackedSS, k=1.0) -> tuple[np.ndarray, np.ndarray]:
    """(poles (n, nx) complex [rad/s], hidden (n, nx) bool) of the loop closed by u = −k·y."""
    eig = np.linalg.eigvals(scaled_closed_loop(ol, k))
    return eig, hidden_mask(model, eig)


def max_real_part(poles: np.ndarray, hidden: np.ndarray) -> np.ndarray:
    """max Re(p) [1/s] over the reported poles, per instant."""
    return np.max(np.where(hidden, -np.inf, poles.real), axis=-1)


def loop_zeros(model: LoopModel, ol: StackedSS, pole_scale=None) -> tuple[np.ndarray, np.ndarray]:
    """(zeros (n, nx + 1) complex [rad/s], valid (n, nx + 1) bool) of the SISO loop L(s).

    Invalid entries are the infinite zeros (and the integrator-off placeholder, which is an
    uncontrollable mode and so an invariant zero); their values are NaN.  ``pole_scale`` (n,)
    [rad/s] is the largest pole modulus of each instant (default: of the open loop).
    """
    n, nx = ol.A.shape[:2]
    M = np.zeros((n, nx + 1, nx + 1))
    M[:, :nx, :nx] = ol.A
    M[:, :nx, nx:] = ol.B
    M[:, nx:, :nx] = ol.C
    M[:, nx:, nx:] = ol.D
    Nm = np.zeros((nx + 1, nx + 1))
    Nm[:nx, :nx] = np.eye(nx)
    if pole_scale is None:
        pole_scale = np.max(np.abs(threads.map_rows(np.linalg.eigvals, ol.A)), axis=1)
    scale = np.maximum(pole_scale, 1.0)
    # σ: a real shift away from the spectrum's usual places, scaled per instant
    sigma = -0.61803398875 * scale
    mu = threads.map_rows(lambda Ms: np.linalg.eigvals(np.linalg.solve(Ms, np.broadcast_to(Nm, Ms.shape))),
                          M - sigma[:, None, None] * Nm)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = sigma[:, None] + 1.0 / mu
    valid = np.isfinite(lam) & (np.abs(lam) <= ZERO_LIMIT_FACTOR * scale[:, None])
    lam = np.where(valid, lam, np.nan + 0j)
    off = ~np.asarray(model.integrator_on, bool)
    if np.any(off):
        idx = np.nonzero(off)[0]
        d = np.where(valid[idx], np.abs(lam[idx] + INTEGRATOR_OFF_POLE), np.inf)
        j = np.argmin(d, axis=1)
        valid[idx, j] = False
        lam[idx, j] = np.nan
    return lam, valid
