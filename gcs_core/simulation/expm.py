"""Matrix exponential of many small matrices at once (the simulator's exact discretisation).

``scipy.linalg.expm`` accepts stacked matrices but computes them one after the other, ≈ 0.1 ms
each; the simulator needs one per parameter segment (and per run for a dispersed plant).
:func:`expm_stacked` is the scaling-and-squaring algorithm with the [13/13] Padé approximant of
Higham (2005), "The scaling and squaring method for the matrix exponential revisited", SIAM J.
Matrix Anal. Appl. 26(4), Algorithm 2.3 (the method of ``scipy.linalg.expm`` and MATLAB's
``expm``), evaluated with batched matrix products: each matrix A is scaled by 2^−s with
s = max(0, ⌈log2(‖A‖₁/θ₁₃)⌉), θ₁₃ = 5.371920351148152, so that the Padé approximant is exact to
the unit round-off, then squared s times.  ``tests/core/test_simulation_expm.py`` checks it against
``scipy.linalg.expm`` and closed forms.
"""

from __future__ import annotations

import numpy as np

__all__ = ["expm_stacked"]

_THETA13 = 5.371920351148152
_B = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
      129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
      40840800.0, 960960.0, 16380.0, 182.0, 1.0)


def expm_stacked(A) -> np.ndarray:
    """e^A for A of shape (..., n, n), every matrix with its own scaling."""
    A = np.asarray(A, dtype=float)
    shape = A.shape
    n = shape[-1]
    M = A.reshape((-1, n, n))
    if M.shape[0] == 0:
        return np.empty(shape)
    norm = np.abs(M).sum(axis=1).max(axis=1)  # 1-norm: largest column sum
    with np.errstate(divide="ignore"):
        s = np.where(norm > _THETA13, np.ceil(np.log2(norm / _THETA13)), 0.0).astype(np.int64)
    M = M * np.ldexp(1.0, -s)[:, None, None]
    eye = np.eye(n)
    A2 = M @ M
    A4 = A2 @ A2
    A6 = A4 @ A2
    b = _B
    U = M @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * eye)
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * eye
    R = np.linalg.solve(V - U, V + U)
    for k in range(int(s.max(initial=0))):
        sq = s > k
        R[sq] = R[sq] @ R[sq]
    return R.reshape(shape)
