"""Root locus over a loop-gain multiplier k at one instant: poles of u = −k·y, vectorised over k.

The poles are the roots of the characteristic polynomials χ_k = den·Dp + k·num·Np
(``charpoly.closed_loop_poles_poly``), each k started from the roots of the one before (the
Aberth–Ehrlich continuation the analysis runs along the flight; a k where it does not converge
falls back to the eigenvalues of the state-space closed loop), so each pole column follows one
branch; ``tests/core/test_stability_poles.py`` checks them against the eigenvalues at every k."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import LoopModel, open_loop_statespace
from .charpoly import closed_loop_poles_poly
from .poles import hidden_mask, loop_zeros

__all__ = ["RootLocus", "root_locus"]


@dataclass(frozen=True)
class RootLocus:
    """``k`` (n_k,) loop-gain multipliers, ``poles`` (n_k, nx) [rad/s] with ``hidden`` (the
    integrator-off placeholder), the open-loop ``ol_poles`` (k = 0) and finite ``zeros`` of L
    (k → ∞), at instant ``t_s`` [s]."""

    t_s: float
    k: np.ndarray
    poles: np.ndarray
    hidden: np.ndarray
    ol_poles: np.ndarray
    zeros: np.ndarray

    @property
    def stable(self) -> np.ndarray:
        """(n_k,) bool: every reported pole in the open left half plane."""
        return np.all(np.where(self.hidden, -1.0, self.poles.real) < 0, axis=1)

    def to_pandas(self):
        """Long format: k, branch, re, im (hidden poles left out)."""
        import pandas as pd

        kk, br = np.meshgrid(self.k, np.arange(self.poles.shape[1]), indexing="ij")
        keep = ~self.hidden
        return pd.DataFrame({"k": kk[keep], "branch": br[keep], "re": self.poles.real[keep],
                             "im": self.poles.imag[keep]})


def root_locus(model: LoopModel, t_s: float, k=None) -> RootLocus:
    """Closed-loop poles of the Padé loop at the instant nearest ``t_s`` for each multiplier ``k``
    (default 200 values, log-spaced over 1e-2…1e2)."""
    i = int(np.argmin(np.abs(model.t_s - t_s)))
    k = np.logspace(-2, 2, 200) if k is None else np.asarray(k, float)
    m1 = model.select([i])
    ol = open_loop_statespace(m1)
    poles, hidden = closed_loop_poles_poly(m1.select(np.zeros(k.size, int)), k)
    olp = np.linalg.eigvals(ol.A[0])
    olp = olp[~hidden_mask(m1, olp[None, :])[0]]
    z, valid = loop_zeros(m1, ol)
    return RootLocus(float(model.t_s[i]), k, poles, hidden, olp, z[0][valid[0]])
