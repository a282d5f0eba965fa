"""numba kernel of the sampled-data analysis: the sampled plant Z{ZOH·G·e^(−sτ)} at points
z = e^{jωT} from its Hessenberg form (``docs/stability.md`` § sampled-data analysis).

With Φ = Q·H·Qᵀ (H upper Hessenberg, :func:`gcs_core.stability.discrete_loop.hessenberg`) the
plant response at z is::

    G(z) = z^{−d}·[c·(zI − H)⁻¹·(g_new + z⁻¹·g_old) + D·z^{−[f > 0]}],
    c = C·Q,  g_new = Qᵀ·Γ_new,  g_old = Qᵀ·Γ_old

(``gcs_core.digital.plant.ZOHDelayParts.response`` without the n_x³ solve): one Hessenberg
solve per point, O(n_x²), Gaussian elimination with partial pivoting between the two rows that
hold each column's non-zeros (the only candidates in a Hessenberg matrix).  Checked against the
augmented state-space response to 1e-12 in ``tests/core/test_stability_discrete.py``.
"""

from __future__ import annotations

import cmath

import numpy as np
from numba import njit

from .loop_kernels import JIT_OPTIONS

__all__ = ["plant_points"]


@njit(**JIT_OPTIONS)
def plant_points(H, g_new, g_old, c, D, idx, omega, sample_s, d, fpos, out):
    """``out[m, :]`` = G(e^{jω_m T}) of instant ``idx[m]`` (all outputs).

    H (n, nx, nx) upper Hessenberg; g_new, g_old (n, nx); c (n, ny, nx); D (n, ny); ``idx``
    (m,) int64, ``omega`` (m,) [rad/s]; ``d`` whole samples of delay, ``fpos`` True when the
    fractional part f > 0; ``out`` (m, ny) complex128.
    """
    nx = H.shape[1]
    ny = c.shape[1]
    M = np.empty((nx, nx), dtype=np.complex128)
    r = np.empty(nx, dtype=np.complex128)
    for m in range(idx.size):
        i = idx[m]
        z = cmath.exp(1j * omega[m] * sample_s)
        zi = 1.0 / z
        for p in range(nx):
            r[p] = g_new[i, p] + zi * g_old[i, p]
            for q in range(nx):
                M[p, q] = -H[i, p, q]
            M[p, p] += z
        # elimination: column k has non-zeros in rows k and k + 1 only
        for k in range(nx - 1):
            a, b = M[k + 1, k], M[k, k]
            if abs(a.real) + abs(a.imag) > abs(b.real) + abs(b.imag):
                for q in range(k, nx):
                    tmp = M[k, q]
                    M[k, q] = M[k + 1, q]
                    M[k + 1, q] = tmp
                tmp = r[k]
                r[k] = r[k + 1]
                r[k + 1] = tmp
            if M[k + 1, k] != 0.0:
                lk = M[k + 1, k] / M[k, k]
                for q in range(k + 1, nx):
                    M[k + 1, q] -= lk * M[k, q]
                r[k + 1] -= lk * r[k]
        for k in range(nx - 1, -1, -1):
            acc = r[k]
            for q in range(k + 1, nx):
                acc -= M[k, q] * r[q]
            r[k] = acc / M[k, k]
        zd = cmath.exp(-1j * (omega[m] * sample_s * d))
        zf = zi if fpos else 1.0 + 0.0j
        for o in range(ny):
            acc = D[i, o] * zf
            for q in range(nx):
                acc += c[i, o, q] * r[q]
            out[m, o] = acc * zd
