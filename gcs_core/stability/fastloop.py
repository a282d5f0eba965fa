"""Fast closed-form evaluation of the loop L(jω) for the stability hot path.

The same L as ``gcs_core.model.open_loop_response`` (the tests check agreement to 1e-12),
written for speed:

* the delay is kept apart: L(jω) = R(jω)·e^(−jωτ) with R rational, so magnitudes and the
  phase need no transcendental function (|L| = |R|, arg L = arg R − ωτ, exact);
* R is one fraction, the numerator and the denominator are products of the blocks'
  factors built in real arithmetic at s = jω (s² = −ω² is real), so there is a single
  complex division per point.  With the rigid plant Nr/Dr, modes kᵢ/Dᵢ, gyro ω_g²/D_g,
  P' = (KI + jKP·ω)·D_g and R' = −KD·ω_g²·ω² (real)::

      s·D_g·Dr·ΠDᵢ·ctrl = (P' + R')·Nr·ΠDᵢ + Dr·Σᵢ kᵢ(σ'ᵢP' + σᵢR')·Π_{l≠i}D_l

* the per-instant coefficients are computed once (a (n, n_coef) table): one fancy index
  gathers them for any list of (instant, ω) points (bracket refinement, peaks).

``R`` runs the numba kernels of ``_kernels.py`` (the same formulas point by point, compiled
once and cached on disk; ``jit=False`` or :meth:`LoopEvaluator.R_numpy` is the numpy path the
tests compare them with, to 1e-12).
"""

from __future__ import annotations

import numpy as np

from ..model import LoopModel
from . import _kernels as K

__all__ = ["LoopEvaluator", "CHUNK"]

#: Points per evaluation block (temporaries of ~16 k complex values stay in L2 cache).
CHUNK = 12_000


def _cplx(re, im):
    out = np.empty(np.broadcast(re, im).shape, complex)
    out.real = re
    out.imag = im
    return out


class LoopEvaluator:
    """L(jω) = R(jω)·e^(−jωτ) of a :class:`LoopModel`, vectorised (see module doc).

    ``R(w, idx)``: ``w`` (n, m) one row per instant (``idx`` None), or ``w`` (P,) with
    ``idx`` (P,) instant indices.  ``L`` likewise; ``tau`` [s] the pure delay.
    """

    def __init__(self, model: LoopModel, jit: bool = True):
        self.model = model
        self.jit = bool(jit)
        m = model
        n = m.n
        N = m.n_modes
        self.n_modes = N
        self.detailed = m.plant == "detailed"
        cols = {}
        Ma, Mb, Mq = (np.asarray(x, float) for x in (m.M_alpha, m.M_beta, m.M_q))
        if self.detailed:
            inv_u = 1.0 / np.asarray(m.U, float)
            za, zb = m.Z_alpha * inv_u, m.Z_beta * inv_u
            cols["nr0"] = -(Mb * za - Ma * zb)       # Nr = nr0 + j·nr1·ω
            cols["nr1"] = -Mb
            cols["a0"] = Ma * m.g * inv_u           # Dr = (a0 − a2ω²) + j(a1ω − ω³)
            cols["a1"] = Mq * za - Ma
            cols["a2"] = Mq + za
        else:
            cols["nr0"] = -Mb
            cols["nr1"] = np.zeros(n)
            cols["a0"] = -Ma                         # Dr = (−Ma − ω²) + j·Mq·ω
            cols["a1"] = Mq
        cols["KP"], cols["KI"], cols["KD"] = (np.asarray(x, float) for x in (m.KP, m.KI, m.KD))
        for j in range(N):
            w = m.bend_omega[:, j]
            cols[f"bw2{j}"] = w * w
            cols[f"bd{j}"] = 2.0 * m.bend_zeta[:, j] * w
            cols[f"bk{j}"] = m.bend_gain[:, j]
            cols[f"ba{j}"] = m.bend_slope_att[:, j]
            cols[f"bg{j}"] = m.bend_slope_gyro[:, j]
        if m.has_notch:
            w = m.notch_omega
            cols["nw2"] = w * w
            cols["nz"] = 2.0 * m.notch_zeta_zero * w
            cols["np"] = 2.0 * m.notch_zeta_pole * w
        self.names = tuple(cols)
        self.table = np.ascontiguousarray(np.column_stack([np.broadcast_to(np.asarray(v, float), (n,))
                                                           for v in cols.values()]))
        self._col = {k: i for i, k in enumerate(self.names)}
        a = m.actuator
        self.actuator = None if a is None else (a.omega * a.omega, 2.0 * a.zeta * a.omega)
        self.tau = float(a.delay) if a is not None and a.delay else 0.0
        g = m.rate_gyro
        self.gyro = None if g is None else (g.omega * g.omega, 2.0 * g.zeta * g.omega)
        self._full = {k: self.table[:, i:i + 1] for k, i in self._col.items()}
        col = self._col.get
        self.ci = tuple([int(self.detailed), int(self.gyro is not None), int(self.actuator is not None),
                            int(m.has_notch), N] + [col(k, -1) for k in (
                                "nr0", "nr1", "a0", "a1", "a2", "KP", "KI", "KD", "bw20", "nw2", "nz", "np")])
        self.cf = tuple(float(x) for x in (self.gyro or (0.0, 0.0)) + (self.actuator or (0.0, 0.0)))

    def _coefs(self, idx):
        if idx is None:
            return self._full
        t = self.table[np.asarray(idx, int)]
        return {k: t[:, i] for k, i in self._col.items()}

    def R(self, w, idx=None) -> np.ndarray:
        """The rational part of L (delay removed) at ω = ``w`` [rad/s] (numba kernels unless
        ``jit=False``)."""
        if not self.jit:
            return self.R_numpy(w, idx)
        w = np.asarray(w, float)
        if idx is None:
            if w.ndim == 1:
                w = np.broadcast_to(w, (self.model.n, w.size))
            w = np.ascontiguousarray(w)
            out = np.empty(w.shape, complex)
            t, ci, cf = self.table, self.ci, self.cf
            K.split(w.shape[0], lambda a, b: K.eval_rows(t[a:b], ci, cf, w[a:b], out[a:b]))
            return out
        wf = np.ascontiguousarray(w).ravel()
        idx = np.ascontiguousarray(np.broadcast_to(np.asarray(idx, np.int64), w.shape)).ravel()
        out = np.empty(wf.size, complex)
        K.eval_points(self.table, self.ci, self.cf, wf, idx, out)
        return out.reshape(w.shape)

    def R_logabs_angle(self, w, idx=None):
        """(R, ln|R|, arg R [rad]) at ω = ``w`` [rad/s] (see :meth:`R`)."""
        R = self.R(w, idx)
        with np.errstate(divide="ignore"):
            return R, np.log(np.abs(R)), np.angle(R)

    def R_numpy(self, w, idx=None) -> np.ndarray:
        """The numpy path of :meth:`R`.

        Evaluated in blocks of about ``CHUNK`` points, so that the temporaries stay in cache
        (2–3× faster than whole-array numpy expressions on large grids)."""
        w = np.asarray(w, float)
        if idx is None:
            if w.ndim == 1:
                w = np.broadcast_to(w, (self.model.n, w.size))
            rows = max(1, CHUNK // max(w.shape[1], 1))
            if w.shape[0] <= rows:
                return self._R(self._full, w)
            out = np.empty(w.shape, complex)
            for a in range(0, w.shape[0], rows):
                b = min(a + rows, w.shape[0])
                out[a:b] = self._R({k: v[a:b] for k, v in self._full.items()}, w[a:b])
            return out
        idx = np.asarray(idx, int)
        if w.size <= CHUNK:
            return self._R(self._coefs(idx), w)
        out = np.empty(w.shape, complex)
        for a in range(0, w.size, CHUNK):
            b = min(a + CHUNK, w.size)
            out[a:b] = self._R(self._coefs(idx[a:b]), w[a:b])
        return out

    def _R(self, c, w):
        w2 = w * w
        # rigid plant
        nr = _cplx(c["nr0"], c["nr1"] * w) if self.detailed else c["nr0"] + 0j * w
        if self.detailed:
            dr = _cplx(c["a0"] - c["a2"] * w2, (c["a1"] - w2) * w)
        else:
            dr = _cplx(c["a0"] - w2, c["a1"] * w)
        # gyro and the controller terms P' (complex), R' (real)
        if self.gyro is not None:
            g2, gd = self.gyro
            dg = _cplx(g2 - w2, gd * w)
            P = dg * _cplx(c["KI"], c["KP"] * w)
            Rr = (-c["KD"] * g2) * w2
        else:
            dg = None
            P = _cplx(c["KI"], c["KP"] * w)
            Rr = -c["KD"] * w2
        num_common = P + Rr  # (P' + R')
        N = self.n_modes
        if N:
            D = [_cplx(c[f"bw2{j}"] - w2, c[f"bd{j}"] * w) for j in range(N)]
            # prefix/suffix products: Π_{l≠i} D_l
            pre = [None] * N
            acc = None
            for j in range(N):
                pre[j] = acc
                acc = D[j] if acc is None else acc * D[j]
            prodD = acc
            suf = None
            modal = None
            for j in range(N - 1, -1, -1):
                others = pre[j] if suf is None else (suf if pre[j] is None else pre[j] * suf)
                term = P * c[f"ba{j}"] + Rr * c[f"bg{j}"]
                term = term * c[f"bk{j}"]
                if others is not None:
                    term = term * others
                modal = term if modal is None else modal + term
                suf = D[j] if suf is None else suf * D[j]
            num = num_common * nr * prodD + dr * modal
            den = dr * prodD
        else:
            num = num_common * nr
            den = dr
        den = den * _cplx(0.0, w)  # s
        if dg is not None:
            den = den * dg
        if self.actuator is not None:
            a2, ad = self.actuator
            num = num * a2
            den = den * _cplx(a2 - w2, ad * w)
        if "nw2" in c:
            re = c["nw2"] - w2
            num = num * _cplx(re, c["nz"] * w)
            den = den * _cplx(re, c["np"] * w)
        return num / den

    def delay_factor(self, w) -> np.ndarray:
        """e^(−jωτ)."""
        if not self.tau:
            return np.ones(np.shape(w), complex)
        x = self.tau * np.asarray(w, float)
        return _cplx(np.cos(x), -np.sin(x))

    def L(self, w, idx=None) -> np.ndarray:
        """L(jω) with the exact delay."""
        r = self.R(w, idx)
        return r * self.delay_factor(w) if self.tau else r
