"""Root locus over a loop-gain multiplier k at one instant: poles of u = −k·y, vectorised over k."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import threads
from ..model import LoopModel, open_loop_statespace
from .poles import hidden_mask, loop_zeros, scaled_closed_loop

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
    rep = type(ol)(np.repeat(ol.A, k.size, 0), np.repeat(ol.B, k.size, 0), np.repeat(ol.C, k.size, 0),
                   np.repeat(ol.D, k.size, 0), ol.states, ol.inputs, ol.outputs)
    poles = threads.map_rows(np.linalg.eigvals, scaled_closed_loop(rep, k)).astype(complex)
    mk = m1.select(np.zeros(k.size, int))
    hidden = hidden_mask(mk, poles)
    olp = np.linalg.eigvals(ol.A[0])
    olp = olp[~hidden_mask(m1, olp[None, :])[0]]
    z, valid = loop_zeros(m1, ol)
    return RootLocus(float(model.t_s[i]), k, poles, hidden, olp, z[0][valid[0]])
