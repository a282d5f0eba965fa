"""Open-loop frequency response L(jω), vectorised over instants × frequencies.

Closed-form transfer functions of each block (Horner evaluation), the exact delay
e^(−jωτ); no state-space solve, no python-control object.  ``statespace.py`` builds the
same loop as matrices, and the tests check that both agree.
"""

from __future__ import annotations

import numpy as np

from .loop import LoopModel
from .rigid import rigid_polynomials

__all__ = ["plant_responses", "open_loop_response", "second_order", "filter_response", "actuator_response"]


def second_order(s, omega, zeta):
    """ω²/(s² + 2ζωs + ω²)."""
    return omega**2 / (s * s + 2.0 * zeta * omega * s + omega**2)


def filter_response(model: LoopModel, s):
    """The filter chain F(s) = Π_k H_k(s) per instant, (n, n_omega); 1 without filters."""
    if not model.has_filters:
        return np.ones_like(s)
    return model.filters.response(s)


def actuator_response(model: LoopModel, s):
    """Actuator with its exact delay: ωa²/(s² + 2ζωa s + ωa²)·e^(−sτ); 1 when ideal."""
    a = model.actuator
    if a is None:
        return np.ones_like(s)
    out = second_order(s, a.omega, a.zeta)
    if a.delay:
        out = out * np.exp(-s * a.delay)
    return out


def _s_of(omega) -> np.ndarray:
    """s = jω shaped for broadcasting against per-instant columns: a 1-D grid (n_omega,)
    common to every instant gives (1, n_omega); a 2-D grid (n_instants, n_omega), one row
    per instant, is used as is."""
    omega = np.asarray(omega, dtype=float)
    return 1j * (omega if omega.ndim == 2 else omega.reshape(1, -1))


def _horner(c, s):
    """Σₖ c[:, k]·sᵏ (ascending coefficients, one row per instant) at ``s`` (1 or n, n_omega);
    a constant polynomial stays a real (n, 1) column."""
    out = c[:, -1:]
    for k in range(c.shape[1] - 2, -1, -1):
        out = out * s + c[:, k:k + 1]
    return out


def _horner_monic(c, s):
    """:func:`_horner` of a monic polynomial (last column 1), started as s + c_{d−1}."""
    out = s + c[:, -2:-1]
    for k in range(c.shape[1] - 3, -1, -1):
        out = out * s + c[:, k:k + 1]
    return out


def plant_responses(model: LoopModel, omega) -> tuple[np.ndarray, np.ndarray]:
    """(θ_m/β, ω_raw/β) at s = jω, each of shape (n_instants, n_omega).

    ``omega`` [rad/s] is a common grid (n_omega,) or one grid per instant (n_instants, n_omega).

    θ_m is the attitude-sensor reading θ + Σσ'ᵢηᵢ, ω_raw the rate at the gyro
    θ̇ + Σσᵢη̇ᵢ before the gyro dynamics.
    """
    s = _s_of(omega)
    num, den = rigid_polynomials(model)
    g_theta = _horner(num, s) / _horner_monic(den, s)
    g_rate = s * g_theta
    if model.n_modes:
        w = model.bend_omega[:, None, :]
        z = model.bend_zeta[:, None, :]
        k = model.bend_gain[:, None, :]
        ss = s[:, :, None]
        eta = k / (ss * ss + 2.0 * z * w * ss + w * w)  # η/β per mode
        g_theta = g_theta + np.sum(model.bend_slope_att[:, None, :] * eta, axis=2)
        g_rate = g_rate + np.sum(model.bend_slope_gyro[:, None, :] * eta * ss, axis=2)
    return g_theta, g_rate


def open_loop_response(model: LoopModel, omega) -> np.ndarray:
    """L(jω) of the loop broken at the actuator input (closed loop u = −y), shape (n, n_omega).

    L = F(s)·G_A(s)·e^(−sτ)·[(KP + KI/s)·θ_m/β + KD·G_gyro(s)·ω_raw/β], F the filter chain.
    ``omega`` [rad/s] is a common grid (n_omega,) or one grid per instant (n_instants, n_omega).
    """
    s = _s_of(omega)
    g_theta, g_rate = plant_responses(model, omega)
    if model.rate_gyro is not None:
        g_rate = g_rate * second_order(s, model.rate_gyro.omega, model.rate_gyro.zeta)
    ctrl = (model.KP[:, None] + model.KI[:, None] / s) * g_theta + model.KD[:, None] * g_rate
    return filter_response(model, s) * actuator_response(model, s) * ctrl
