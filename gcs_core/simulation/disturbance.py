"""Disturbance moments of a scenario (thrust misalignment, c.g. offset, booster imbalance) and the
trim nozzle angle that balances them.

A disturbance adds d(t) [1/s², i.e. rad/s² of θ̈] to the pitch (yaw) equation of the plant,

    q̇ = Mα·(α + α_w) − Mq·q − Mβ·β + d(t),

and is what the integrator is for.  Signs follow ``docs/conventions.md``: θ positive nose up,
lateral positions positive toward the side a positive θ turns the nose to (the +n side), stations
x from the base toward the nose.  A force F_n along +n at station x gives the moment
F_n·(x − x_cg); a force F_x along the axis at lateral position y (relative to the c.g.) gives
−y·F_x.  With T the thrust and I the moment of inertia about the c.g. (database columns
``thrust_n``, ``inertia_kgm2``; l = x_cg − x_nozzle so that Mβ = −T·l/I):

* ``thrust_misalignment``, angle ε (same sense as β): the thrust line tilted like a nozzle
  deflection ε gives d = −Mβ·ε (column ``M_beta`` only).  Lateral offset d_o of the thrust line
  (parallel to the axis, toward +n): d = −T·d_o/I.
* ``cg_offset`` y (the c.g. displaced toward +n from the thrust axis): the thrust passes at −y,
  d = +T_ax·y/I, T_ax = ``thrust_axial_n`` (all the thrust along the axis) when the table has
  it, else ``thrust_n``.  The axial aerodynamic force is not included (no drag column).
* ``booster_imbalance``: over [t0, t1] (the tail-off) a thrust excess ΔT on a line at lateral
  position r (toward +n), d = −ΔT·r/I, with either ΔT = f·T(t) (``fraction``) or a tail-off
  lag: a booster group producing the share φ of the thrust column burns out δ later than the
  others, ΔT = φ·(T(t − δ) − T(t)) (``lag_s``, ``share``; the thrust table read at t − δ), which
  is zero on a thrust plateau and largest where the tail-off is steepest.

**Trim nozzle angle** (:func:`trim_nozzle`): the nozzle deflection the closed loop holds in
steady state against a constant d with the attitude on its reference (θ_m = θref, what the
integrator achieves), all rates zero.  With the bending modes at their static deflection
ηᵢ = gainᵢ·β/ωᵢ² the attitude is θ = −κ·β, κ = Σ σ'ᵢ·gainᵢ/ωᵢ²; then

* detailed plant (Eq. 1): α̇ = 0 gives α = (Zβ + g·κ)·β/Zα and q̇ = 0 gives
  β_trim = d / (Mβ − Mα·(Zβ + g·κ)/Zα);
* simplified plant (Eq. 2): β_trim = d / (Mβ + Mα·κ);

(rigid, κ = 0, simplified: β_trim = d/Mβ, the moment balance).  In the detailed plant the
steady angle of attack is reached through the slow drift mode (rate ≈ (Zα − Zβ·Mα/Mβ)/U),
so in a flight the nozzle approaches β_trim(t) over tens of seconds.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..units import G0
from .scenario import DisturbanceSpec, Scenario

__all__ = ["disturbance_moment", "trim_nozzle", "COLUMNS_NEEDED"]

#: Database columns each disturbance needs (besides M_beta).
COLUMNS_NEEDED = {
    "thrust_misalignment": ("M_beta",),
    "thrust_misalignment_offset": ("thrust_n", "inertia_kgm2"),
    "cg_offset": ("thrust_n", "inertia_kgm2"),
    "booster_imbalance": ("thrust_n", "inertia_kgm2"),
}


def _need(coeffs, names, scenario: Scenario, j: int, source):
    missing = [n for n in names if n not in coeffs]
    if missing:
        raise InputError(f"scenario '{scenario.name}': this disturbance needs the database column(s) "
                         + ", ".join(f"'{m}'" for m in missing), source=source,
                         key=f"key 'disturbances[{j}]'")


def disturbance_moment(scenario: Scenario, coeffs, t, source="project", at=None) -> np.ndarray:
    """d(t) [1/s²] on the scenario times ``t`` from the coefficient table ``coeffs`` at the plant
    times of ``t`` (:class:`~gcs_core.database.CoefficientTable` with the same length);
    ``at(lag)`` gives the table at those plant times minus ``lag`` [s] (a booster's tail-off
    lag)."""
    t = np.asarray(t, dtype=float)
    out = np.zeros(t.shape)
    for j, d in enumerate(scenario.disturbances):
        d: DisturbanceSpec
        inside = (t >= d.t0) & (t <= d.t1)
        if d.kind == "thrust_misalignment":
            m = np.zeros(t.shape)
            if d.angle:
                m = m - coeffs["M_beta"] * d.angle
            if d.offset:
                _need(coeffs, COLUMNS_NEEDED["thrust_misalignment_offset"], scenario, j, source)
                m = m - coeffs["thrust_n"] / coeffs["inertia_kgm2"] * d.offset
        elif d.kind == "cg_offset":
            _need(coeffs, COLUMNS_NEEDED["cg_offset"], scenario, j, source)
            T = coeffs["thrust_axial_n"] if "thrust_axial_n" in coeffs else coeffs["thrust_n"]
            m = T / coeffs["inertia_kgm2"] * d.offset
        else:  # booster_imbalance
            _need(coeffs, COLUMNS_NEEDED["booster_imbalance"], scenario, j, source)
            T = coeffs["thrust_n"]
            dT = d.fraction * T if d.lag == 0.0 else d.share * (at(d.lag)["thrust_n"] - T)
            m = -dT * d.arm / coeffs["inertia_kgm2"]
        out += np.where(inside, m, 0.0)
    return out


def trim_nozzle(model, d) -> np.ndarray:
    """β_trim [rad] = d / M_eff of the module docstring at the instants of a
    :class:`~gcs_core.model.loop.LoopModel` (``d`` [1/s²] broadcast on them).  Where the detailed
    plant has Zα = 0 (no steady angle of attack) the rigid moment balance d/(Mβ + Mα·κ) is used."""
    kappa = np.zeros(model.n)
    if model.n_modes:
        kappa = np.sum(model.bend_slope_att * model.bend_gain / model.bend_omega**2, axis=1)
    M_eff = model.M_beta + model.M_alpha * kappa
    if model.plant == "detailed":
        Za = np.asarray(model.Z_alpha, float) * np.ones(model.n)
        full = model.M_beta - model.M_alpha * (model.Z_beta + G0 * kappa) / np.where(Za != 0, Za, 1.0)
        M_eff = np.where(Za != 0, full, model.M_beta)
    return np.asarray(d, float) / M_eff
