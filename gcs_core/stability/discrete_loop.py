"""The sampled loop of every instant: L(z) = C(z)·F(z)·Z{ZOH·G_A·G_P·G_gyro·AA·e^(−sτ)}
(``docs/stability.md`` § sampled-data analysis, ``docs/digital-controller.md``).

:func:`discrete_loop` builds, for the n instants of a :class:`~gcs_core.model.LoopModel` and a
:class:`~gcs_core.digital.DigitalControllerSpec`:

* the continuous plant the sampler sees (:func:`sampler_plant`): actuator (without its delay),
  rigid plant and bending, rate gyro, anti-alias filters; u → (θ_m, ω_m);
* its exact sampled model with the delay τ = compute_delay_s + actuator delay, fractional part
  included (:func:`gcs_core.digital.discretize_plant_zoh`, modified z-transform);
* the discrete controller (:func:`gcs_core.digital.build_digital_controller`: integrator form,
  each filter section discretised per ``controller.discretization``: its "notch" block for a
  notch, "filters" otherwise), in its loop form y = −β_c.

Evaluation at z = e^{jωT} for any list of (instant, ω) points (:meth:`DiscreteLoop.L`): the
plant from the Hessenberg form of Φ = e^{AT} (one O(n_x²) solve per point, numba kernel
``discrete_kernels.plant_points``), the controller from its difference-equation coefficients in
closed form.  :meth:`DiscreteLoop.statespace` is the same loop as one augmented stacked
state-space model (the held past inputs as states), for the poles and ``loops.npz``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import threads
from ..digital import (DigitalController, DigitalControllerSpec, DiscreteStackedSS, ZOHDelayParts,
                       anti_alias_statespace, augmented_zoh_statespace, build_digital_controller, dseries,
                       zoh_delay_parts)
from ..digital.controller import chain_arguments
from ..model import LoopModel, StackedSS
from ..model.statespace import _second_order_ss, _select_io, plant_statespace, series
from . import discrete_kernels, plant_store

__all__ = ["DiscreteLoop", "discrete_loop", "sampler_plant", "hessenberg"]


def sampler_plant(model: LoopModel, spec: DigitalControllerSpec) -> StackedSS:
    """The continuous plant in front of the samplers, u → (θ_m, ω_m), stacked over instants:
    actuator ωa²/(s² + 2ζωa s + ωa²) (no delay: the delay is sampled exactly), rigid plant and
    bending (``plant_statespace``), rate gyro, then the anti-alias filters of ``spec``.  Ideal
    components are left out (no actuator: u = β)."""
    n = model.n
    parts = []
    act = model.actuator
    if act is not None:
        parts.append(_second_order_ss(n, np.full(n, act.omega), np.full(n, act.zeta), ("beta", "beta_dot"),
                                      ("u",), ("beta",)))
    parts.append(_select_io(plant_statespace(model), inputs=["beta"], outputs=["theta_meas", "rate_raw"]))
    if model.rate_gyro is not None:
        g = model.rate_gyro
        parts.append(_second_order_ss(n, np.full(n, g.omega), np.full(n, g.zeta), ("gyro", "gyro_dot"),
                                      ("theta_meas", "rate_raw"), ("theta_meas", "rate_meas"), passthrough=1))
    if spec.anti_alias:
        parts.append(anti_alias_statespace(spec, n))
    sys = parts[0]
    for p in parts[1:]:
        sys = series(sys, p)
    return StackedSS(sys.A, sys.B, sys.C, sys.D, sys.states, ("u",), ("theta_meas", "rate_meas"))


def hessenberg(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, Q) with A = Q·H·Qᵀ, H upper Hessenberg, Q orthogonal, stacked over the leading axis:
    Householder reflections, each applied to every instant at once (A (n, N, N))."""
    H = np.array(A, dtype=float, copy=True)
    n, N = H.shape[:2]
    Q = np.broadcast_to(np.eye(N), (n, N, N)).copy()
    for k in range(N - 2):
        x = H[:, k + 1:, k]
        nrm = np.linalg.norm(x, axis=1)
        alpha = -np.where(x[:, 0] >= 0.0, 1.0, -1.0) * nrm
        v = x.copy()
        v[:, 0] -= alpha
        vn = np.linalg.norm(v, axis=1)
        ok = vn > 1e-300
        v = np.where(ok[:, None], v / np.where(ok, vn, 1.0)[:, None], 0.0)
        H[:, k + 1:, :] -= 2.0 * v[:, :, None] * np.einsum("ni,nij->nj", v, H[:, k + 1:, :])[:, None, :]
        H[:, :, k + 1:] -= 2.0 * np.einsum("nij,nj->ni", H[:, :, k + 1:], v)[:, :, None] * v[:, None, :]
        Q[:, :, k + 1:] -= 2.0 * np.einsum("nij,nj->ni", Q[:, :, k + 1:], v)[:, :, None] * v[:, None, :]
        H[:, k + 2:, k] = 0.0
    return H, Q


def _hessenberg_of(parts: ZOHDelayParts):
    """:func:`hessenberg` of ``parts.Phi``, kept on ``parts`` (``zoh_delay_parts`` returns the same
    object for the same plant, so a controller change does not transform Φ again)."""
    if "_hessenberg" not in parts.__dict__:
        H, Q = hessenberg(parts.Phi)
        for a in (H, Q):
            a.flags.writeable = False
        object.__setattr__(parts, "_hessenberg", (np.ascontiguousarray(H), Q))
    return parts.__dict__["_hessenberg"]


@dataclass(frozen=True)
class DiscreteLoop:
    """The sampled open loop u → y (closed loop u = −y) at n instants.

    ``plant`` the continuous plant of :func:`sampler_plant`; ``parts`` its sampled model
    (Φ, Γ_old, Γ_new, d, f) for the delay ``delay_s`` [s] = compute delay + actuator delay;
    ``controller`` the discrete controller; ``H``, ``c``, ``g_new``, ``g_old``, ``D`` the
    Hessenberg data of the fast evaluator.
    """

    model: LoopModel
    spec: DigitalControllerSpec
    plant: StackedSS
    parts: ZOHDelayParts
    controller: DigitalController
    delay_s: float
    H: np.ndarray = field(repr=False)
    c: np.ndarray = field(repr=False)
    g_new: np.ndarray = field(repr=False)
    g_old: np.ndarray = field(repr=False)
    D: np.ndarray = field(repr=False)

    @property
    def n(self) -> int:
        return self.model.n

    @property
    def sample_s(self) -> float:
        return self.spec.sample_s

    @property
    def nyquist_rad_s(self) -> float:
        return self.spec.nyquist_rad_s

    def plant_response(self, idx, omega) -> np.ndarray:
        """(θ_m, ω_m)/u of the sampled plant at z = e^{jω_m T} of instant ``idx[m]``: (m, 2)."""
        idx = np.ascontiguousarray(np.broadcast_to(np.asarray(idx, np.int64), np.shape(omega)).ravel())
        w = np.ascontiguousarray(np.asarray(omega, float).ravel())
        out = np.empty((w.size, 2), dtype=complex)
        p = self.parts
        threads.split(w.size, lambda lo, hi: discrete_kernels.plant_points(
            self.H, self.g_new, self.g_old, self.c, self.D, idx[lo:hi], w[lo:hi], p.sample_s, p.d, p.f > 0,
            out[lo:hi]), min_part=2048)
        return out

    def controller_response(self, idx, omega) -> tuple[np.ndarray, np.ndarray]:
        """(y/θ_m, y/ω_m) of the discrete controller at z = e^{jω_m T} of instant ``idx[m]``:
        (KP + KI·I(z))·S(z) and KD·S(z), I(z) = T·(c·z + 1 − c)/(z − 1) the integrator form,
        S the product of the discrete filter sections."""
        idx = np.asarray(idx, np.int64).ravel()
        w = np.asarray(omega, float).ravel()
        ctl = self.controller
        T = ctl.sample_s
        z = np.exp(1j * w * T)
        zi = 1.0 / z
        S = np.ones(w.size, dtype=complex)
        for sec in ctl.sections:
            b, a = sec.beta[idx], sec.alpha[idx]
            S *= (b[:, 0] + zi * (b[:, 1] + zi * b[:, 2])) / (1.0 + zi * (a[:, 0] + zi * a[:, 1]))
        KI = ctl.KI[idx]
        c = ctl.feedthrough
        with np.errstate(divide="ignore", invalid="ignore"):
            integ = np.where(KI != 0.0, KI * T * (c * z + 1.0 - c) / (z - 1.0), 0.0)
        return (ctl.KP[idx] + integ) * S, ctl.KD[idx] * S

    def kernel_args(self) -> tuple:
        """The loop's data for the kernels of ``discrete_kernels`` (its module docstring): the
        Hessenberg data, the sections' coefficients stacked (n, S, 3) and (n, S, 2), the gains,
        the integrator form's c, T [s], the whole delay samples d and [f > 0].  Built on first use."""
        if "_args" not in self.__dict__:
            ctl, p = self.controller, self.parts
            n, S = self.n, len(ctl.sections)
            beta, alpha = np.zeros((n, S, 3)), np.zeros((n, S, 2))
            for k, sec in enumerate(ctl.sections):
                beta[:, k], alpha[:, k] = sec.beta, sec.alpha
            gains = (np.ascontiguousarray(g, float) for g in (ctl.KP, ctl.KI, ctl.KD))
            object.__setattr__(self, "_args", (self.H, self.g_new, self.g_old, self.c, self.D,
                                               beta, alpha, *gains,
                                               float(ctl.feedthrough), float(p.sample_s), int(p.d), bool(p.f > 0)))
        return self.__dict__["_args"]

    def plant_store(self):
        """The :class:`~gcs_core.stability.plant_store.PlantPointStore` of this loop's sampled
        plant (shared by every loop with the same plant: only the controller differs)."""
        if "_store" not in self.__dict__:
            p = self.parts
            object.__setattr__(self, "_store", plant_store.store_for(
                self.H, self.g_new, self.g_old, self.c, self.D, sample_s=p.sample_s, delay_samples=p.d,
                fractional=p.f > 0))
        return self.__dict__["_store"]

    def L(self, idx, omega) -> np.ndarray:
        """L(e^{jωT}) at the points (``idx[m]``, ``omega[m]``) [rad/s], shape of ``omega``: the
        plant from :meth:`plant_store` (the points it does not hold by :meth:`plant_response`),
        the controller and the sum in the kernel ``discrete_kernels.loop_from_plant``."""
        shape = np.shape(omega)
        idx = np.ascontiguousarray(np.broadcast_to(np.asarray(idx, np.int64), shape).ravel())
        w = np.ascontiguousarray(np.asarray(omega, float).ravel())
        G = np.ascontiguousarray(self.plant_store().response(idx, w, self.plant_response))
        out = np.empty(w.size, dtype=complex)
        args = self.kernel_args()
        threads.split(w.size, lambda lo, hi: discrete_kernels.loop_from_plant(
            args, idx[lo:hi], w[lo:hi], G[lo:hi], out[lo:hi]), min_part=4096)
        return out.reshape(shape)

    def L_numpy(self, idx, omega) -> np.ndarray:
        """:meth:`L` from :meth:`plant_response` and :meth:`controller_response` (numpy): the
        kernel's twin, for the tests."""
        shape = np.shape(omega)
        idx = np.broadcast_to(np.asarray(idx, np.int64), shape).ravel()
        w = np.asarray(omega, float).ravel()
        g = self.plant_response(idx, w)
        kt, kr = self.controller_response(idx, w)
        return (kt * g[:, 0] + kr * g[:, 1]).reshape(shape)

    def response(self, omega) -> np.ndarray:
        """L(e^{jωT}) on a grid: ``omega`` (n_w,) common or (n, n_w) per instant → (n, n_w)."""
        w = np.asarray(omega, float)
        w = np.broadcast_to(w if w.ndim == 2 else w[None, :], (self.n, w.shape[-1]))
        idx = np.broadcast_to(np.arange(self.n)[:, None], w.shape)
        return self.L(idx, w)

    def statespace(self) -> DiscreteStackedSS:
        """The loop u → y as one stacked discrete state-space model: the sampled plant with the
        held inputs as states (``discretize_plant_zoh``, from the same ``parts``) in series with the controller's loop
        form (states of the plant, ``u[k-j]``, ``xi``, sections).  Built on first access."""
        if "_ss" not in self.__dict__:
            gd = augmented_zoh_statespace(self.parts, self.plant)
            loop = dseries(gd, self.controller.loop_statespace())
            object.__setattr__(self, "_ss", DiscreteStackedSS(loop.A, loop.B, loop.C, loop.D, loop.sample_s,
                                                              loop.states, ("u",), ("y",)))
        return self.__dict__["_ss"]


def discrete_loop(model: LoopModel, spec: DigitalControllerSpec) -> DiscreteLoop:
    """The sampled loop of ``model`` with the digital controller ``spec`` (see the module
    docstring).  Each section of the filter chain (constants, time tables, tracking or scheduled,
    as in ``model``) is discretised by ``spec``'s "notch" method for a notch, its "filters" method
    otherwise; a centre frequency at or above Nyquist raises an InputError naming
    ``filters[i].<its frequency>`` and the first such instant."""
    plant = sampler_plant(model, spec)
    delay = float(spec.compute_delay_s + model.delay)
    parts = zoh_delay_parts(plant.A, plant.B, spec.sample_s, delay)
    ctl = build_digital_controller(spec, model.KP, model.KI, model.KD, model.integrator_on, t_s=model.t_s,
                                   **chain_arguments(model.filters))
    H, Q = _hessenberg_of(parts)
    Qt = np.swapaxes(Q, 1, 2)
    c = np.ascontiguousarray(plant.C @ Q)
    g_new = np.ascontiguousarray((Qt @ parts.Gamma_new)[:, :, 0])
    g_old = np.ascontiguousarray((Qt @ parts.Gamma_old)[:, :, 0])
    D = np.ascontiguousarray(plant.D[:, :, 0])
    return DiscreteLoop(model, spec, plant, parts, ctl, delay, np.ascontiguousarray(H), c, g_new, g_old, D)
