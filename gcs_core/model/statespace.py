"""Stacked state-space models of the loop: arrays of shape (n_instants, …).

State order of the open loop (components that are ideal are left out)::

    [Padé delay (pade_order), actuator (β, β̇), plant (θ, θ̇[, α]), bending (η₁, η̇₁, …),
     rate gyro (ω_m, ω̇_m), integrator ξ = ∫(θref − θ_m), filter sections (order of each, in chain order)]

Input u (actuator command), output y (the negative of the controller + filter-chain output),
closed loop u = −y.  Where the integrator is off, ξ is replaced by a decoupled mode at
s = −INTEGRATOR_OFF_POLE so that the order is the same for the whole flight.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .loop import INTEGRATOR_OFF_POLE, Z_ALPHA_AERO_ASSUMED, LoopModel

__all__ = ["StackedSS", "series", "plant_statespace", "open_loop_statespace", "closed_loop_matrix",
           "pade_statespace", "pade_coefficients"]


@dataclass(frozen=True)
class StackedSS:
    """ẋ = A x + B u, y = C x + D u at each instant: A (n, nx, nx), B (n, nx, nu), C (n, ny, nx),
    D (n, ny, nu).  ``states``, ``inputs`` and ``outputs`` name the columns/rows."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    @property
    def nx(self) -> int:
        return self.A.shape[1]

    def response(self, omega) -> np.ndarray:
        """C (jωI − A)⁻¹ B + D, shape (n, n_omega, ny, nu), by a batched solve (reference path)."""
        omega = np.asarray(omega, dtype=float)
        n, nx = self.A.shape[:2]
        eye = np.eye(nx)
        out = np.empty((n, omega.size, self.C.shape[1], self.B.shape[2]), dtype=complex)
        for k, w in enumerate(omega):
            X = np.linalg.solve(1j * w * eye - self.A, self.B.astype(complex))
            out[:, k] = self.C @ X + self.D
        return out

    def to_control(self, i: int):
        """Instant ``i`` as a python-control ``StateSpace`` with the state, input and output names
        (for use with python-control / MATLAB-style tools; python-control is imported here only)."""
        import control

        return control.ss(self.A[i], self.B[i], self.C[i], self.D[i], states=list(self.states),
                          inputs=list(self.inputs), outputs=list(self.outputs))


def _stack(n, M):
    M = np.asarray(M, dtype=float)
    return np.broadcast_to(M, (n,) + M.shape[-2:]).copy() if M.ndim == 2 else M


def series(first: StackedSS, second: StackedSS) -> StackedSS:
    """``second`` fed by ``first`` (all outputs of first → all inputs of second)."""
    n = first.A.shape[0]
    n1, n2 = first.nx, second.nx
    A = np.zeros((n, n1 + n2, n1 + n2))
    A[:, :n1, :n1] = first.A
    A[:, n1:, :n1] = second.B @ first.C
    A[:, n1:, n1:] = second.A
    B = np.concatenate([first.B, second.B @ first.D], axis=1)
    C = np.concatenate([second.D @ first.C, second.C], axis=2)
    D = second.D @ first.D
    return StackedSS(A, B, C, D, first.states + second.states, first.inputs, second.outputs)


def pade_coefficients(delay: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) of the [n/n] Padé approximant of e^(−sτ), n = ``order``, τ = ``delay`` [s]:
    descending powers of s, den[0] = 1 (read-only arrays, cached).

    Closed form (G. H. Golub and C. F. Van Loan, *Matrix Computations*, 3rd ed., 1996, §11.3.1,
    the approximant Rpq(z) = Npq(z)/Dpq(z) of e^z with p = q = n and z = −sτ)::

        N(s) = Σₖ cₖ·(−sτ)ᵏ,   D(s) = Σₖ cₖ·(sτ)ᵏ,   cₖ = (2n − k)!·n! / ((2n)!·k!·(n − k)!),  k = 0…n

    evaluated as the running product cₖ·τᵏ = cₖ₋₁·τᵏ⁻¹ · τ·(n − k + 1)/(2n − k + 1)/k (Golub and
    Van Loan's Algorithm 11.3.1), then divided by the leading coefficient of D.  These are the
    operations of ``control.pade(delay, order)`` in the same order, so the coefficients equal
    python-control's to the last bit.  τ = 0 gives (1,)/(1,).
    """
    return _pade_cached(float(delay), int(order))


@lru_cache(maxsize=32)
def _pade_cached(delay: float, order: int):
    if not delay >= 0:
        raise ValueError(f"the Padé delay must be >= 0 s (got {delay!r})")
    if order < 0:
        raise ValueError(f"the Padé order must be >= 0 (got {order})")
    num, den = [1.0], [1.0]
    if delay != 0:
        n = order
        num, den = [0.0] * (n + 1), [0.0] * (n + 1)
        num[n] = den[n] = cn = cd = 1.0
        for k in range(1, n + 1):
            cn *= -delay * (n - k + 1) / (2 * n - k + 1) / k
            cd *= delay * (n - k + 1) / (2 * n - k + 1) / k
            num[n - k], den[n - k] = cn, cd
    lead = den[0]
    num, den = np.array(num) / lead, np.array(den) / lead
    num.flags.writeable = den.flags.writeable = False
    return num, den


def _controllable_canonical(num, den):
    """(A, B, C, D) of the proper SISO num/den with den[0] = 1 in controllable canonical form: the
    realisation (and the arithmetic) of ``scipy.signal.tf2ss``; a static gain keeps one zero state."""
    num, den = np.asarray(num, float), np.asarray(den, float)
    k = den.size
    num = np.concatenate([np.zeros(k - num.size), num])
    D = num[:1].reshape(1, 1)
    if k == 1:
        return np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), D
    A = np.vstack([-den[1:].reshape(1, -1), np.eye(k - 2, k - 1)])
    B = np.eye(k - 1, 1)
    C = (num[1:] - num[0] * den[1:]).reshape(1, -1)
    return A, B, C, D


def pade_statespace(n: int, delay: float, order: int) -> StackedSS:
    """Padé approximant of e^(−sτ) of the given order, controllable canonical form."""
    A, B, C, D = _controllable_canonical(*pade_coefficients(delay, order))
    st = tuple(f"pade{i + 1}" for i in range(A.shape[0]))
    return StackedSS(_stack(n, A), _stack(n, B), _stack(n, C), _stack(n, D), st, ("u",), ("u_delayed",))


def _second_order_ss(n, omega, zeta, names, inp, out, passthrough=0):
    """ω²/(s²+2ζωs+ω²) on the last of ``1 + passthrough`` inputs; the first ``passthrough``
    inputs go straight through (used to carry θ_m past the gyro)."""
    A = np.zeros((n, 2, 2))
    A[:, 0, 1] = 1.0
    A[:, 1, 0] = -omega**2
    A[:, 1, 1] = -2.0 * zeta * omega
    nu = 1 + passthrough
    B = np.zeros((n, 2, nu))
    B[:, 1, passthrough] = omega**2
    C = np.zeros((n, nu, 2))
    C[:, passthrough, 0] = 1.0
    D = np.zeros((n, nu, nu))
    for i in range(passthrough):
        D[:, i, i] = 1.0
    return StackedSS(A, B, C, D, names, inp, out)


def plant_statespace(model: LoopModel) -> StackedSS:
    """Rigid plant and bending modes.  Inputs (β, α_w); outputs (θ_m, ω_raw, θ, θ̇, α, η̈-free α).

    Detailed (Eq. 1), with α the angle between the body axis and the inertial velocity and
    α_w the wind angle of attack (α + α_w is the angle to the air-relative velocity)::

        θ̇ = q
        q̇ = Mα·(α + α_w) − Mq·q − Mβ·β
        α̇ = q − (Zα/U)·α − (Zα_aero/U)·α_w + (Zβ/U)·β − (g/U)·θ

    The normal force is q·S·CNα·(α + α_w) + (T − D)·α: the aerodynamic force sees the air, the
    axial thrust minus drag follows the body axis, so the wind acts only through Mα and
    Zα_aero = q·S·CNα/m (Zα = Zα_aero + (T − D)/m; ``docs/coefficients.md``).  Without a
    ``Z_alpha_aero`` the model takes :data:`~.loop.Z_ALPHA_AERO_ASSUMED`.  The θ/β transfer
    function is exactly Eq. 1 divided by s (the β path does not involve α_w).  Simplified (Eq. 2):
    q̇ = Mα·(θ + α_w) − Mq·q − Mβ·β (Mq = 0 for Eq. 2 proper).  Bending mode i:
    η̈ᵢ + 2ζᵢωᵢη̇ᵢ + ωᵢ²ηᵢ = gainᵢ·β; θ_m = θ + Σσ'ᵢηᵢ, ω_raw = q + Σσᵢη̇ᵢ.
    Outputs: θ_m, ω_raw, θ, q, α_total (α + α_w; θ + α_w in the simplified plant).
    """
    n = model.n
    det = model.plant == "detailed"
    nr = 3 if det else 2
    N = model.n_modes
    nx = nr + 2 * N
    A = np.zeros((n, nx, nx))
    B = np.zeros((n, nx, 2))
    C = np.zeros((n, 5, nx))
    D = np.zeros((n, 5, 2))
    Ma, Mb, Mq = model.M_alpha, model.M_beta, model.M_q
    A[:, 0, 1] = 1.0
    A[:, 1, 1] = -Mq
    B[:, 1, 0] = -Mb
    B[:, 1, 1] = Ma
    if det:
        inv_u = 1.0 / model.U
        A[:, 1, 2] = Ma
        A[:, 2, 0] = -model.g * inv_u
        A[:, 2, 1] = 1.0
        A[:, 2, 2] = -model.Z_alpha * inv_u
        B[:, 2, 0] = model.Z_beta * inv_u
        z_aero = model.Z_alpha_aero if model.Z_alpha_aero is not None else Z_ALPHA_AERO_ASSUMED
        B[:, 2, 1] = -z_aero * inv_u
        C[:, 4, 2] = 1.0
    else:
        A[:, 1, 0] = Ma
        C[:, 4, 0] = 1.0
    D[:, 4, 1] = 1.0
    C[:, 0, 0] = 1.0
    C[:, 1, 1] = 1.0
    C[:, 2, 0] = 1.0
    C[:, 3, 1] = 1.0
    states = ["theta", "theta_dot"] + (["alpha"] if det else [])
    for i in range(N):
        j = nr + 2 * i
        w, z = model.bend_omega[:, i], model.bend_zeta[:, i]
        A[:, j, j + 1] = 1.0
        A[:, j + 1, j] = -w**2
        A[:, j + 1, j + 1] = -2.0 * z * w
        B[:, j + 1, 0] = model.bend_gain[:, i]
        C[:, 0, j] = model.bend_slope_att[:, i]
        C[:, 1, j + 1] = model.bend_slope_gyro[:, i]
        states += [f"eta{i + 1}", f"eta{i + 1}_dot"]
    return StackedSS(A, B, C, D, tuple(states), ("beta", "alpha_wind"),
                     ("theta_meas", "rate_raw", "theta", "theta_dot", "alpha_total"))


def _select_io(sys: StackedSS, inputs=None, outputs=None) -> StackedSS:
    ii = [sys.inputs.index(x) for x in inputs] if inputs else list(range(len(sys.inputs)))
    oo = [sys.outputs.index(x) for x in outputs] if outputs else list(range(len(sys.outputs)))
    return StackedSS(sys.A, sys.B[:, :, ii], sys.C[:, oo, :], sys.D[:, oo][:, :, ii], sys.states,
                     tuple(sys.inputs[i] for i in ii), tuple(sys.outputs[o] for o in oo))


def controller_statespace(model: LoopModel) -> StackedSS:
    """Inputs (θ_m, ω_m); output y_c = KP·θ_m − KI·ξ + KD·ω_m with ξ̇ = −θ_m (θref = 0).

    This is minus the PI-plus-rate law β_c = KP·e + KI·∫e − KD·ω_m with e = θref − θ_m.
    Integrator off: KI = 0 and ξ̇ = −INTEGRATOR_OFF_POLE·ξ (decoupled, hidden).
    """
    n = model.n
    on = model.integrator_on
    A = np.where(on, 0.0, -INTEGRATOR_OFF_POLE).reshape(n, 1, 1)
    B = np.zeros((n, 1, 2))
    B[:, 0, 0] = np.where(on, -1.0, 0.0)
    C = (-np.where(on, model.KI, 0.0)).reshape(n, 1, 1)
    D = np.zeros((n, 1, 2))
    D[:, 0, 0] = model.KP
    D[:, 0, 1] = model.KD
    return StackedSS(A, B, C, D, ("xi",), ("theta_meas", "rate_meas"), ("y_c",))


def filter_statespace(model: LoopModel) -> StackedSS:
    """The filter chain y_c → y, its sections in series, each in controllable canonical form
    (states ``<name>1``, ``<name>2`` of a second-order section, ``<name>1`` of a first-order one)."""
    chain = model.filters
    sys = None
    for k, sec in enumerate(chain.continuous_sections()):
        A, B, C, D = sec.statespace()
        states = tuple(f"{sec.name}{i + 1}" for i in range(sec.order))
        part = StackedSS(A, B, C, D, states, ("y_c",) if k == 0 else (f"f{k}",), (f"f{k + 1}",))
        sys = part if sys is None else series(sys, part)
    return StackedSS(sys.A, sys.B, sys.C, sys.D, sys.states, ("y_c",), ("y",))


def open_loop_statespace(model: LoopModel) -> StackedSS:
    """The open loop u → y of every instant, delay as Padé(``model.pade_order``)."""
    n = model.n
    parts = []
    act = model.actuator
    if act is not None and act.delay > 0:
        parts.append(pade_statespace(n, act.delay, model.pade_order))
    if act is not None:
        parts.append(_second_order_ss(n, np.full(n, act.omega), np.full(n, act.zeta),
                                      ("beta", "beta_dot"), ("u",), ("beta",)))
    plant = _select_io(plant_statespace(model), inputs=["beta"], outputs=["theta_meas", "rate_raw"])
    parts.append(plant)
    if model.rate_gyro is not None:
        g = model.rate_gyro
        parts.append(_second_order_ss(n, np.full(n, g.omega), np.full(n, g.zeta), ("gyro", "gyro_dot"),
                                      ("theta_meas", "rate_raw"), ("theta_meas", "rate_meas"),
                                      passthrough=1))
    parts.append(controller_statespace(model))
    if model.has_filters:
        parts.append(filter_statespace(model))
    sys = parts[0]
    for p in parts[1:]:
        sys = series(sys, p)
    return StackedSS(sys.A, sys.B, sys.C, sys.D, sys.states, ("u",), ("y",))


def closed_loop_matrix(ol: StackedSS) -> np.ndarray:
    """A of the closed loop u = −y: A − B (I + D)⁻¹ C, stacked."""
    nu = ol.B.shape[2]
    M = np.linalg.inv(np.eye(nu) + ol.D)
    return ol.A - ol.B @ M @ ol.C
