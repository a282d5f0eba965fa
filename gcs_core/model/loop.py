"""Per-instant parameters of the detailed loop (SI units, radians)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..database import CoefficientTable
from ..errors import InputError
from ..project import ActuatorSpec, Project, SecondOrderSpec
from ..units import G0
from .filters import FilterChain, filter_chain, scheduled_parameters

__all__ = ["LoopModel", "build_loop_model", "loop_model_from_design", "shifted_loop_model", "format_instants",
           "scheduled_parameters", "Z_ALPHA_AERO_ASSUMED"]

#: Z_alpha_aero [m/s²] assumed where the database has no such column: no aerodynamic drift
#: relief, the conservative choice for the wind load q·α_total and the nozzle angle (the
#: quasi-steady α_total = α_w·(Zα − Zα_aero)/(Zα − Zβ·Mα/Mβ) is largest for Zα_aero = 0;
#: ``docs/coefficients.md``).
Z_ALPHA_AERO_ASSUMED = 0.0

#: Rate [rad/s] of the decoupled placeholder that replaces the integrator state where the
#: integrator is off, so the state order is the same over the whole flight.
INTEGRATOR_OFF_POLE = 1.0


def format_instants(t: np.ndarray, max_items: int = 6) -> str:
    """Compress instants into ranges: ``"0–9.5 s, 60 s"``."""
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return "none"
    step = np.min(np.diff(t)) if t.size > 1 else 0.0
    runs, start, prev = [], t[0], t[0]
    for x in t[1:]:
        if x - prev > 1.5 * step:
            runs.append((start, prev))
            start = x
        prev = x
    runs.append((start, prev))
    txt = [f"{a:g} s" if a == b else f"{a:g}–{b:g} s" for a, b in runs[:max_items]]
    if len(runs) > max_items:
        txt.append(f"and {len(runs) - max_items} more")
    return ", ".join(txt)


@dataclass(frozen=True)
class LoopModel:
    """Everything needed to build L(s) at each of ``n`` instants.

    Per-instant arrays have shape (n,); bending arrays (n, N).  ``plant`` is ``"detailed"``
    (Eq. 1, states θ, θ̇, α) or ``"simplified"`` (Eq. 2, states θ, θ̇).  ``U`` is the
    velocity used in Eq. 1, already clamped to ``min_velocity`` (see ``docs/stability.md``).
    KI is 0 wherever ``integrator_on`` is False (``build_loop_model`` makes it so).
    """

    t_s: np.ndarray
    plant: str
    M_alpha: np.ndarray
    M_beta: np.ndarray
    M_q: np.ndarray
    Z_alpha: np.ndarray
    Z_beta: np.ndarray
    U: np.ndarray
    g: float
    KP: np.ndarray
    KI: np.ndarray
    KD: np.ndarray
    integrator_on: np.ndarray
    bend_omega: np.ndarray
    bend_zeta: np.ndarray
    bend_gain: np.ndarray
    bend_slope_gyro: np.ndarray
    bend_slope_att: np.ndarray
    #: the flight software's filter chain after the PI + rate law (``gcs_core.model.filters``), None for none
    filters: FilterChain | None = None
    actuator: ActuatorSpec | None = None
    rate_gyro: SecondOrderSpec | None = None
    pade_order: int = 2
    warnings: tuple[str, ...] = field(default=())
    #: (n,) aerodynamic part q·S·CNα/m of Z_alpha [m/s²], the only part of it the wind acts
    #: through; None when the database does not give it (``plant_statespace`` then takes
    #: :data:`Z_ALPHA_AERO_ASSUMED`, see ``docs/coefficients.md``).
    Z_alpha_aero: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(self.t_s.size)

    @property
    def n_modes(self) -> int:
        return int(self.bend_omega.shape[1])

    @property
    def delay(self) -> float:
        return self.actuator.delay if self.actuator is not None else 0.0

    @property
    def has_filters(self) -> bool:
        return self.filters is not None and self.filters.K > 0

    def select(self, idx) -> "LoopModel":
        """The model at a subset of instants (index array or slice)."""
        kw = {}
        for name in ("t_s", "M_alpha", "M_beta", "M_q", "Z_alpha", "Z_alpha_aero", "Z_beta", "U", "KP", "KI", "KD",
                     "integrator_on", "bend_omega", "bend_zeta", "bend_gain", "bend_slope_gyro",
                     "bend_slope_att"):
            v = getattr(self, name)
            kw[name] = None if v is None else np.atleast_1d(v[idx])
            if v is not None and v.ndim == 2 and kw[name].ndim == 1:
                kw[name] = kw[name][None, :]
        if self.filters is not None:
            kw["filters"] = self.filters.select(idx)
        return replace(self, **kw)


def build_loop_model(project: Project, coefficients: CoefficientTable, KP, KI, KD, integrator_on,
                     *, plant: str | None = None, bending: bool | None = None,
                     software: CoefficientTable | None = None) -> LoopModel:
    """Assemble the loop model from a project, the coefficients on the instants and the gains.

    ``coefficients`` (the vehicle: rigid plant and bending modes) and the gains share the
    instants.  ``software`` is the table the flight software reads its scheduled parameters
    from (the filter chain, :func:`gcs_core.model.filters.filter_chain`) on the same instants; by default
    ``coefficients`` itself.  For a trajectory time shift or a dispersion, build the model with
    :func:`shifted_loop_model`, which passes the nominal table here.
    """
    an = project.analysis
    plant = plant or an.plant
    bending = an.bending_modes if bending is None else bending
    c = coefficients
    t = c.t_s
    n = t.size
    warnings = []
    zeros = np.zeros(n)
    M_q = c.get("M_q", 0.0)
    Z_alpha = c.get("Z_alpha", 0.0)
    Z_beta = c.get("Z_beta", 0.0)
    if plant == "detailed" and "U" not in c:
        warnings.append("the database has no 'U' column: the detailed plant uses Eq. 2 with M_q "
                        "(the U → ∞ limit of Eq. 1)")
        plant_used = "simplified"
        U = np.full(n, np.inf)
    elif plant == "detailed":
        plant_used = "detailed"
        U_raw = c["U"]
        low = U_raw < an.min_velocity
        if np.any(low):
            warnings.append(f"U < {an.min_velocity:g} m/s at {format_instants(t[low])}: Eq. 1 uses "
                            f"U = {an.min_velocity:g} m/s there (analysis.min_velocity_mps)")
        U = np.maximum(U_raw, an.min_velocity)
    else:
        plant_used = "simplified"
        U = np.full(n, np.inf)
        M_q = zeros
    if plant == "simplified":
        M_q = zeros  # Eq. 2 neglects M_q
    N = c.n_bending if bending else 0
    shape = (n, N)
    bw, bz, bg, bsg, bsa = (np.zeros(shape) for _ in range(5))
    for i in range(N):
        m = c.bending(i + 1)
        bw[:, i], bz[:, i], bg[:, i] = m["omega"], m["zeta"], m["gain"]
        bsg[:, i], bsa[:, i] = m["slope_gyro"], m["slope_att"]
    sw = c if software is None else software
    if sw.t_s.shape != t.shape or not np.array_equal(sw.t_s, t):
        raise ValueError("build_loop_model: the flight-software table must be on the instants of the vehicle table")
    return LoopModel(
        t_s=t, plant=plant_used, M_alpha=c["M_alpha"], M_beta=c["M_beta"], M_q=M_q,
        Z_alpha=Z_alpha, Z_beta=Z_beta, U=U, g=G0,
        KP=np.asarray(KP, float), KI=np.where(integrator_on, np.asarray(KI, float), 0.0),
        KD=np.asarray(KD, float), integrator_on=np.asarray(integrator_on, bool),
        bend_omega=bw, bend_zeta=bz, bend_gain=bg, bend_slope_gyro=bsg, bend_slope_att=bsa,
        filters=filter_chain(project, sw),
        actuator=project.actuator, rate_gyro=project.rate_gyro, pade_order=an.pade_order,
        warnings=tuple(warnings), Z_alpha_aero=c.get("Z_alpha_aero"),
    )


def shifted_loop_model(project: Project, database: CoefficientTable, t_s, KP, KI, KD, integrator_on, *,
                       time_shift_s=0.0, vehicle=None, plant: str | None = None,
                       bending: bool | None = None) -> LoopModel:
    """The loop at nominal flight times ``t_s`` [s] with the vehicle ``time_shift_s`` [s] ahead:
    the one rule for time shifts (``docs/stability.md`` § flight software and vehicle).

    * **Flight software, on nominal time t**: the gains ``KP``, ``KI``, ``KD`` and
      ``integrator_on`` given at ``t_s`` (the caller's gain schedule, evaluated at t), and the
      filter chain (constants, time tables, mode tracking, scheduled columns:
      :func:`gcs_core.model.filters.filter_chain`) from the nominal ``database`` at t.
    * **Vehicle, on t + Δt**: the rigid plant and the bending modes from ``database`` at
      t + Δt (clipped to its time range), then ``vehicle(table)`` when given (dispersions,
      e.g. ``lambda c: c.scaled(M_alpha=1.2)``).

    ``time_shift_s`` is a scalar or one shift per instant (n,).
    """
    t_s = np.atleast_1d(np.asarray(t_s, float))
    lo, hi = database.t_s[0], database.t_s[-1]
    software = replace(database.at(np.clip(t_s, lo, hi)), t_s=t_s)
    shift = np.broadcast_to(np.asarray(time_shift_s, float), t_s.shape)
    veh = software if not np.any(shift) else replace(database.at(np.clip(t_s + shift, lo, hi)), t_s=t_s)
    if vehicle is not None:
        veh = vehicle(veh)
    return build_loop_model(project, veh, KP, KI, KD, integrator_on, plant=plant, bending=bending,
                            software=software)


def loop_model_from_design(design_result, *, time_shift_s: float = 0.0, scale: dict | None = None,
                           plant: str | None = None, bending: bool | None = None) -> LoopModel:
    """The loop model of a :class:`~gcs_core.pipeline.DesignResult` on its schedule grid.

    ``time_shift_s`` evaluates the vehicle (plant and bending modes) at t + Δt (clipped to the
    database range) while the flight software (gains, integrator windows, filters) stays on t:
    the paper's shift between the real and the anticipated trajectory
    (:func:`shifted_loop_model`).  ``scale`` multiplies vehicle coefficient columns, e.g.
    ``{"M_alpha": 1.2, "M_beta": 0.9}``; the filter chain stays the nominal one.
    """
    g = design_result.gains
    vehicle = (lambda c: c.scaled(**scale)) if scale else None
    return shifted_loop_model(design_result.project, design_result.database, g.t_s, g.KP, g.KI, g.KD,
                              g.integrator_on, time_shift_s=time_shift_s, vehicle=vehicle, plant=plant,
                              bending=bending)
