"""Fast closed-form evaluation of the loop L(jω) for the stability hot path.

The same L as ``gcs_core.model.open_loop_response`` (the tests check agreement to 1e-12),
written for speed:

* the delay is kept apart: L(jω) = L₀(jω)·e^(−jωτ) with L₀ rational, so magnitudes and the
  phase need no transcendental function (|L| = |L₀|, arg L = arg L₀ − ωτ, exact);
* L₀ is one fraction, the numerator and the denominator are products of the blocks' factors
  built in real arithmetic at s = jω (s² = −ω² is real), so there is a single complex division
  per point.  With the rigid plant Nr/Dr (``gcs_core.model.rigid_polynomials``), modes kᵢ/Dᵢ,
  gyro ω_g²/D_g, the PI term c_PI = (KI + jKP·ω)·D_g and the rate term c_D = −KD·ω_g²·ω² (real)::

      s·D_g·Dr·ΠDᵢ·ctrl = (c_PI + c_D)·Nr·ΠDᵢ + Dr·Σᵢ kᵢ(σ'ᵢ·c_PI + σᵢ·c_D)·Π_{l≠i}D_l

* the per-instant coefficients are computed once (a (n, n_coef) table, whose rigid-plant columns
  are the coefficients of ``rigid_polynomials``): one fancy index gathers them for any list of
  (instant, ω) points (bracket refinement, peaks).

:meth:`LoopEvaluator.rational` runs the numba kernels of ``loop_kernels.py`` (the same formulas
point by point, compiled once and cached on disk; ``jit=False`` or
:meth:`LoopEvaluator.rational_numpy` is the numpy path the tests compare them with, to 1e-12).
"""

from __future__ import annotations

import numpy as np

from .. import threads
from ..model import LoopModel, rigid_polynomials
from . import loop_kernels
from .loop_kernels import (CF_ACT_2ZW, CF_ACT_W2, CF_GYRO_2ZW, CF_GYRO_W2, CI_DEN0, CI_DEN1, CI_DEN2, CI_DETAILED,
                           CI_HAS_ACTUATOR, CI_HAS_GYRO, CI_KD, CI_KI, CI_KP, CI_MODE0, CI_N_MODES, CI_N_SECTIONS,
                           CI_NUM0, CI_NUM1, CI_SEC0, MODE_2ZW, MODE_GAIN, MODE_SLOPE_ATT, MODE_SLOPE_GYRO, MODE_W2,
                           N_CF, N_CI, N_MODE_COLS, N_SEC_COLS)

__all__ = ["LoopEvaluator", "CHUNK"]

#: Points per evaluation block (temporaries of ~16 k complex values stay in L2 cache).
CHUNK = 12_000
#: table column name of each bending-mode column (mode j: name + str(j)), by loop_kernels.MODE_* offset
_MODE_COL = {MODE_W2: "bw2", MODE_2ZW: "bd", MODE_GAIN: "bk", MODE_SLOPE_ATT: "ba", MODE_SLOPE_GYRO: "bg"}
#: table column names of filter section k (name + str(k)), in the loop_kernels.SEC_* order
_SEC_COLS = ("sb2", "sb1", "sb0", "sa2", "sa1", "sa0")


def _cplx(re, im):
    out = np.empty(np.broadcast(re, im).shape, complex)
    out.real = re
    out.imag = im
    return out


class LoopEvaluator:
    """L(jω) = L₀(jω)·e^(−jωτ) of a :class:`LoopModel`, vectorised (see module doc).

    ``rational(w, idx)`` is L₀: ``w`` (n, m) one row per instant (``idx`` None), or ``w`` (P,)
    with ``idx`` (P,) instant indices.  ``L`` likewise; ``tau`` [s] the pure delay.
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
        num, den = rigid_polynomials(m)  # Nr = Σ num_k s^k, Dr = Σ den_k s^k (monic)
        for k in range(num.shape[1]):
            cols[f"num{k}"] = num[:, k]
        for k in range(den.shape[1] - 1):
            cols[f"den{k}"] = den[:, k]
        cols["KP"], cols["KI"], cols["KD"] = (np.asarray(x, float) for x in (m.KP, m.KI, m.KD))
        for j in range(N):  # N_MODE_COLS columns per mode, in the loop_kernels.MODE_* order
            w = m.bend_omega[:, j]
            mode = {MODE_W2: w * w, MODE_2ZW: 2.0 * m.bend_zeta[:, j] * w, MODE_GAIN: m.bend_gain[:, j],
                    MODE_SLOPE_ATT: m.bend_slope_att[:, j], MODE_SLOPE_GYRO: m.bend_slope_gyro[:, j]}
            for k in range(N_MODE_COLS):
                cols[f"{_MODE_COL[k]}{j}"] = mode[k]
        K = m.filters.K if m.has_filters else 0
        self.n_sections = K
        for k in range(K):  # N_SEC_COLS columns per section: [b2, b1, b0], [a2, a1, a0]
            for j, x in enumerate(np.concatenate([m.filters.num[:, k], m.filters.den[:, k]], axis=1).T):
                cols[f"{_SEC_COLS[j]}{k}"] = x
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
        ci = [-1] * N_CI
        ci[CI_DETAILED], ci[CI_HAS_GYRO] = int(self.detailed), int(self.gyro is not None)
        ci[CI_HAS_ACTUATOR], ci[CI_N_SECTIONS], ci[CI_N_MODES] = int(self.actuator is not None), K, N
        assert N_SEC_COLS == len(_SEC_COLS)
        for i, name in ((CI_NUM0, "num0"), (CI_NUM1, "num1"), (CI_DEN0, "den0"), (CI_DEN1, "den1"),
                        (CI_DEN2, "den2"), (CI_KP, "KP"), (CI_KI, "KI"), (CI_KD, "KD"), (CI_MODE0, "bw20"),
                        (CI_SEC0, "sb20")):
            ci[i] = self._col.get(name, -1)
        #: the kernels' flags and column indices (``loop_kernels.CI_*``)
        self.ci = tuple(ci)
        cf = [0.0] * N_CF
        cf[CF_GYRO_W2], cf[CF_GYRO_2ZW] = self.gyro or (0.0, 0.0)
        cf[CF_ACT_W2], cf[CF_ACT_2ZW] = self.actuator or (0.0, 0.0)
        #: the kernels' constant components (``loop_kernels.CF_*``)
        self.cf = tuple(float(x) for x in cf)

    def _coefs(self, idx):
        if idx is None:
            return self._full
        t = self.table[np.asarray(idx, int)]
        return {k: t[:, i] for k, i in self._col.items()}

    def rational(self, w, idx=None) -> np.ndarray:
        """L₀, the rational part of L (its delay removed), at ω = ``w`` [rad/s] (numba kernels
        unless ``jit=False``)."""
        if not self.jit:
            return self.rational_numpy(w, idx)
        w = np.asarray(w, float)
        if idx is None:
            if w.ndim == 1:
                w = np.broadcast_to(w, (self.model.n, w.size))
            w = np.ascontiguousarray(w)
            out = np.empty(w.shape, complex)
            t, ci, cf = self.table, self.ci, self.cf
            threads.split(w.shape[0], lambda a, b: loop_kernels.eval_rows(t[a:b], ci, cf, w[a:b], out[a:b]))
            return out
        wf = np.ascontiguousarray(w).ravel()
        idx = np.ascontiguousarray(np.broadcast_to(np.asarray(idx, np.int64), w.shape)).ravel()
        out = np.empty(wf.size, complex)
        loop_kernels.eval_points(self.table, self.ci, self.cf, wf, idx, out)
        return out.reshape(w.shape)

    def rational_logabs_angle(self, w, idx=None):
        """(L₀, ln|L₀|, arg L₀ [rad]) at ω = ``w`` [rad/s] (see :meth:`rational`)."""
        rat = self.rational(w, idx)
        with np.errstate(divide="ignore"):
            return rat, np.log(np.abs(rat)), np.angle(rat)

    def rational_numpy(self, w, idx=None) -> np.ndarray:
        """The numpy path of :meth:`rational`.

        Evaluated in blocks of about ``CHUNK`` points, so that the temporaries stay in cache
        (2–3× faster than whole-array numpy expressions on large grids)."""
        w = np.asarray(w, float)
        if idx is None:
            if w.ndim == 1:
                w = np.broadcast_to(w, (self.model.n, w.size))
            rows = max(1, CHUNK // max(w.shape[1], 1))
            if w.shape[0] <= rows:
                return self._rational(self._full, w)
            out = np.empty(w.shape, complex)
            for a in range(0, w.shape[0], rows):
                b = min(a + rows, w.shape[0])
                out[a:b] = self._rational({k: v[a:b] for k, v in self._full.items()}, w[a:b])
            return out
        idx = np.asarray(idx, int)
        if w.size <= CHUNK:
            return self._rational(self._coefs(idx), w)
        out = np.empty(w.shape, complex)
        for a in range(0, w.size, CHUNK):
            b = min(a + CHUNK, w.size)
            out[a:b] = self._rational(self._coefs(idx[a:b]), w[a:b])
        return out

    def _rational(self, c, w):
        w2 = w * w
        # rigid plant (rigid_polynomials): Nr = num0 [+ j·num1·ω], Dr monic
        nr = _cplx(c["num0"], c["num1"] * w) if self.detailed else c["num0"] + 0j * w
        if self.detailed:
            dr = _cplx(c["den0"] - c["den2"] * w2, (c["den1"] - w2) * w)
        else:
            dr = _cplx(c["den0"] - w2, c["den1"] * w)
        # gyro, the PI term c_PI (complex) and the rate term c_D (real)
        if self.gyro is not None:
            g2, gd = self.gyro
            dg = _cplx(g2 - w2, gd * w)
            pi_term = dg * _cplx(c["KI"], c["KP"] * w)
            rate_term = (-c["KD"] * g2) * w2
        else:
            dg = None
            pi_term = _cplx(c["KI"], c["KP"] * w)
            rate_term = -c["KD"] * w2
        num_common = pi_term + rate_term
        N = self.n_modes
        if N:
            D = [_cplx(c[f"bw2{j}"] - w2, c[f"bd{j}"] * w) for j in range(N)]
            # prefix/suffix products: Π_{l≠i} D_l
            pre = [None] * N
            acc = None
            for j in range(N):
                pre[j] = acc
                acc = D[j] if acc is None else acc * D[j]
            prod_d = acc
            suf = None
            modal = None
            for j in range(N - 1, -1, -1):
                others = pre[j] if suf is None else (suf if pre[j] is None else pre[j] * suf)
                term = pi_term * c[f"ba{j}"] + rate_term * c[f"bg{j}"]
                term = term * c[f"bk{j}"]
                if others is not None:
                    term = term * others
                modal = term if modal is None else modal + term
                suf = D[j] if suf is None else suf * D[j]
            num = num_common * nr * prod_d + dr * modal
            den = dr * prod_d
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
        for k in range(self.n_sections):  # (b0 − b2·ω²) + j·b1·ω over (a0 − a2·ω²) + j·a1·ω
            num = num * _cplx(c[f"sb0{k}"] - c[f"sb2{k}"] * w2, c[f"sb1{k}"] * w)
            den = den * _cplx(c[f"sa0{k}"] - c[f"sa2{k}"] * w2, c[f"sa1{k}"] * w)
        return num / den

    def delay_factor(self, w) -> np.ndarray:
        """e^(−jωτ)."""
        if not self.tau:
            return np.ones(np.shape(w), complex)
        x = self.tau * np.asarray(w, float)
        return _cplx(np.cos(x), -np.sin(x))

    def L(self, w, idx=None) -> np.ndarray:
        """L(jω) with the exact delay."""
        rat = self.rational(w, idx)
        return rat * self.delay_factor(w) if self.tau else rat
