"""The continuous side of the sampled loop: the plant seen by the digital controller.

:func:`discretize_plant_zoh` gives Z{ZOH · G(s) · e^{−sτ}} exactly (the modified z-transform,
as a state-space with the held past inputs as extra states), stacked over instants;
:func:`anti_alias_statespace` gives the continuous anti-alias filters to put in front of the
sampler, as a :class:`~gcs_core.model.statespace.StackedSS` block.
"""

from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ..model.statespace import StackedSS
from .spec import DigitalControllerSpec, split_delay
from .statespace import DiscreteStackedSS, zoh_integrals

__all__ = ["discretize_plant_zoh", "augmented_zoh_statespace", "zoh_delay_parts", "ZOHDelayParts", "anti_alias_statespace"]


@dataclass(frozen=True)
class ZOHDelayParts:
    """The sampled plant before augmentation: x_{k+1} = Φ x_k + Γ_old u_{k−d−1} + Γ_new u_{k−d},
    stacked (n, nx, nx), (n, nx, nu); τ = (d + f)·T.  ``Gamma_old`` is zero when f = 0."""

    Phi: np.ndarray
    Gamma_old: np.ndarray
    Gamma_new: np.ndarray
    d: int
    f: float
    sample_s: float

    def response(self, C, D, omega) -> np.ndarray:
        """H(e^{jωT}) = z^{−d}·[C (zI − Φ)⁻¹ (Γ_new + z⁻¹ Γ_old) + D·z^{−[f > 0]}], shape
        (n, n_omega, ny, nu): the same as the augmented model's response, with the nx × nx resolvent
        only (for a fast evaluator of L(z))."""
        omega = np.atleast_1d(np.asarray(omega, float))
        n, nx = self.Phi.shape[:2]
        C, D = np.asarray(C, float), np.asarray(D, float)
        out = np.empty((n, omega.size, C.shape[1], self.Gamma_new.shape[2]), dtype=complex)
        eye = np.eye(nx)
        for k, w in enumerate(omega):
            z = np.exp(1j * w * self.sample_s)
            X = np.linalg.solve(z * eye - self.Phi, self.Gamma_new + self.Gamma_old / z)
            out[:, k] = (C @ X + D * (1.0 / z if self.f > 0 else 1.0)) * z ** (-self.d)
        return out


def zoh_delay_parts(A, B, sample_s: float, delay_s: float = 0.0) -> ZOHDelayParts:
    """Φ, Γ_old, Γ_new of ẋ = A x + B u(t − τ) with u held over each period, stacked over
    instants: with τ = (d + f)·T the input over [kT, (k+1)T) is u_{k−d−1} for the first f·T and
    u_{k−d} after, so::

        Φ = e^{AT},  Γ_new = ∫₀^{(1−f)T} e^{Aη} dη B,  Γ_old = e^{A(1−f)T} ∫₀^{fT} e^{Aη} dη B

    (f = 0: Γ_old = 0, Γ_new = ∫₀ᵀ e^{Aη} dη B, the plain ZOH).  Two batched ``expm`` calls of the
    augmented matrices [[A h, B h], [0, 0]] (one if f = 0).
    """
    A, B = np.asarray(A, float), np.asarray(B, float)
    T = float(sample_s)
    if not T > 0:
        raise ValueError(f"sample_s must be > 0, got {sample_s!r}")
    if not delay_s >= 0:
        raise ValueError(f"delay_s must be ≥ 0, got {delay_s!r}")
    key = _parts_key(A, B, T, float(delay_s))
    with _PARTS_LOCK:
        parts = _PARTS_CACHE.get(key)
        if parts is not None:
            _PARTS_CACHE.move_to_end(key)
            return parts
    parts = _zoh_delay_parts(A, B, T, float(delay_s))
    with _PARTS_LOCK:  # the app's sessions analyse in several threads
        _PARTS_CACHE[key] = parts
        while len(_PARTS_CACHE) > _PARTS_CACHE_SIZE:
            _PARTS_CACHE.popitem(last=False)
    return parts


#: The last few sampled plants, keyed by the bytes of (A, B, T, τ): the plant does not change when
#: only the controller does (the tuner's designs, a Q/R slider), and its ``expm`` is most of the
#: sampled analysis.  The arrays of a cached result are read-only.
_PARTS_CACHE: OrderedDict = OrderedDict()
_PARTS_CACHE_SIZE = 4
_PARTS_LOCK = threading.Lock()


def _parts_key(A, B, T, delay_s) -> tuple:
    h = hashlib.blake2b(digest_size=16)
    for a in (A, B):
        h.update(str(a.shape).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest(), T, delay_s


def _zoh_delay_parts(A, B, T, delay_s) -> ZOHDelayParts:
    d, f = split_delay(delay_s, T)
    if f == 0.0:
        Phi, G_new = zoh_integrals(A, B, T)
        G_old = np.zeros_like(G_new)
    else:
        Phi_f, Gam_f = zoh_integrals(A, B, f * T)
        Phi_r, G_new = zoh_integrals(A, B, (1.0 - f) * T)
        Phi, G_old = Phi_r @ Phi_f, Phi_r @ Gam_f
    for a in (Phi, G_old, G_new):
        a.flags.writeable = False
    return ZOHDelayParts(Phi, G_old, G_new, d, f, T)


def discretize_plant_zoh(plant: StackedSS, sample_s: float, delay_s: float = 0.0) -> DiscreteStackedSS:
    """Exact sampled model of ẋ = A x + B u(t − τ), y = C x + D u(t − τ) with u held over each
    period (u(t) = u_k on [kT, (k+1)T)), observed at t = kT, stacked over n instants: the
    modified z-transform Z{ZOH · G(s) · e^{−sτ}} as a state-space.

    x_{k+1} = Φ x_k + Γ_old u_{k−d−1} + Γ_new u_{k−d} (:func:`zoh_delay_parts`).  The
    q = d + [f > 0] held past inputs w = [u_{k−q}, …, u_{k−1}] are extra states (oldest first,
    named ``"u[k-j]"``), shifted every period, so the result has nx + q·nu states, the same
    inputs (u_k) and outputs y_k = C x_k + D u(kT − τ).  ``delay_s`` is one number for every
    instant (the state count depends on it).
    """
    return augmented_zoh_statespace(zoh_delay_parts(plant.A, plant.B, sample_s, delay_s), plant)


def augmented_zoh_statespace(parts: ZOHDelayParts, plant: StackedSS) -> DiscreteStackedSS:
    """The state-space model of :func:`discretize_plant_zoh` from the parts
    :func:`zoh_delay_parts` already computed for ``plant`` (no second ``expm``)."""
    C, D = np.asarray(plant.C, float), np.asarray(plant.D, float)
    Phi, G_old, G_new, d, f, T = parts.Phi, parts.Gamma_old, parts.Gamma_new, parts.d, parts.f, parts.sample_s
    n, nx, nu = G_new.shape
    q = d + (1 if f > 0 else 0)
    N = nx + q * nu
    Ad = np.zeros((n, N, N))
    Bd = np.zeros((n, N, nu))
    Cd = np.zeros((n, C.shape[1], N))
    Dd = np.zeros((n, C.shape[1], nu))
    Ad[:, :nx, :nx] = Phi
    Cd[:, :, :nx] = C

    def w(j):  # columns of the held input u_{k−q+j} (j = 0 oldest … q−1 newest)
        return slice(nx + j * nu, nx + (j + 1) * nu)

    # u_{k−d} is w[q−d] (= w[1] when f > 0, w[0] when f = 0), or u_k itself when d = 0
    if d == 0:
        Bd[:, :nx, :] = G_new
    else:
        Ad[:, :nx, w(q - d)] = G_new
    if f > 0:
        Ad[:, :nx, w(0)] = G_old  # u_{k−d−1} = u_{k−q}
    for j in range(q - 1):
        Ad[:, w(j), w(j + 1)] = np.eye(nu)
    if q:
        Bd[:, w(q - 1), :] = np.eye(nu)
    # output at t = kT: u(kT − τ) = u_{k−d−1} if f > 0, u_{k−d} if f = 0
    if q == 0:
        Dd[:] = D
    else:
        Cd[:, :, w(0)] = D
    names = tuple(f"{u}[k-{q - j}]" for j in range(q) for u in plant.inputs)
    return DiscreteStackedSS(Ad, Bd, Cd, Dd, T, tuple(plant.states) + names, tuple(plant.inputs),
                             tuple(plant.outputs))


def anti_alias_statespace(spec: DigitalControllerSpec, n: int) -> StackedSS:
    """The anti-alias filters of ``spec`` as one continuous block, inputs ("theta_meas",
    "rate_meas") → outputs ("theta_meas", "rate_meas") (the readings in front of the samplers).

    Attitude filter first, then the rate-gyro filter (controllable form, states
    ``aa_attitude1…``, ``aa_rate_gyro1…``); a sensor without a filter passes straight through.
    Put it in series after the rate gyro in the continuous plant before
    :func:`discretize_plant_zoh`.
    """
    blocks = []
    for i, sensor in enumerate(("attitude", "rate_gyro")):
        aa = spec.anti_alias.get(sensor)
        if aa is not None:
            blocks.append((i, sensor, aa.section(n, name=f"aa_{sensor}").statespace()))
    nx = sum(b[2][0].shape[1] for b in blocks)
    A = np.zeros((n, nx, nx))
    B = np.zeros((n, nx, 2))
    C = np.zeros((n, 2, nx))
    D = np.zeros((n, 2, 2))
    D[:, 0, 0] = D[:, 1, 1] = 1.0
    states = []
    j = 0
    for i, sensor, (a, b, c, d) in blocks:
        k = a.shape[1]
        A[:, j:j + k, j:j + k] = a
        B[:, j:j + k, i:i + 1] = b
        C[:, i:i + 1, j:j + k] = c
        D[:, i, i] = d[:, 0, 0]
        states += [f"aa_{sensor}{m + 1}" for m in range(k)]
        j += k
    return StackedSS(A, B, C, D, tuple(states), ("theta_meas", "rate_meas"), ("theta_meas", "rate_meas"))
