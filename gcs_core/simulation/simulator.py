"""Batched time-domain simulator of the detailed closed loop (paper Fig. 1), GCS step 4.

Structure of one integration step k → k+1 (fixed step dt, every run of the batch at once)::

    delay line ──u_d──▶ [P block: actuator (2nd order) → plant Eq. 1/2 + bending → rate gyro]
                          │  nonlinearity on the actuator output (rate limit, position limit,
                          │  dead zone, backlash), fed back into P as a correction input δ
                          ▼
                 sensors (θ_m, ω_m) + faults ──▶ [C block: PI + rate controller → filter chain] ──u_c──▶ delay line

* **Exact discretisation.**  Each linear block is discretised exactly with a first-order hold
  on its inputs (matrix exponential of the augmented matrix, ``scipy.linalg.expm`` on stacked
  arrays), so a 20 Hz bending mode is propagated without integration error; only the signals
  crossing block boundaries (u_d, δ, the sensor readings) are assumed linear over a step.
* **Pure delay** as a delay line of the command (a buffer of u_c, linear interpolation for a
  fraction of a step): exact for a piecewise-linear command, no Padé.
* **Nonlinearities** between the linear blocks at every step: the actuator state is clamped
  (rate ±max_rate, position ±max_deflection) and the nozzle angle β = backlash(dead zone(β_act));
  the plant sees the difference δ = β − β_act through its own input (first-order hold).
* **Sampled controller** (``controller.sample_s``): the difference equations of
  :mod:`gcs_core.digital` (:mod:`.sampled`: PI + rate with the project's integrator form, the
  filter chain's sections discretised by the project's methods, gains and sections per tick), run
  at the ticks only;
  the command is held, so it enters the delay line as a staircase.  dt divides the period and,
  when it can, the delay τ_c + τ_a (compute plus actuator delay; else it is rounded to dt, with a
  warning).  The continuous anti-alias filters of ``controller.anti_alias`` are P-block states.
* **Time-varying plant** piecewise constant per *parameter segment* (:mod:`.segments`: edges at
  the events, integrator-off edges and scenario times, refined where the plant data change
  fast), evaluated at the segment mid-point from the database interpolated linearly.  A
  frozen-time scenario has one segment, split at the edges of a thrust-variant window.
* **Gains per step** (or per controller sample): the gain table's rows interpolated by the
  flight software's rule (:func:`scheduled_gains`, shared with :mod:`gcs_core.digital`), KI = 0
  and the integrator state held inside the integrator-off windows; the C block's discrete
  matrices are linear in the gains, so the kernel combines per-segment unit matrices with the
  gains of each step.
* **Disturbance moments** (:mod:`.disturbance`) enter q̇ through a fourth P-block input.
* **Batch**: states are arrays (runs × states).  Per-run dispersions (:class:`RunSet`) change
  the plant/actuator matrices (then discretised per segment for all runs at once) or only the
  exogenous inputs (wind, faults), in which case the matrices are shared.
* **Engines**: the step loop runs in the compiled kernel (:mod:`.kernel`, runs split over the
  threads of :mod:`gcs_core.threads`) or, as its test oracle, in the numpy reference
  (:mod:`.reference`); both take the same :class:`StepLoop`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from ..design.gains import integrator_windows
from ..digital.controller import SampledGains, gains_at_samples
from ..limits import check_simulation
from ..errors import InputError
from ..model.loop import build_loop_model
from ..model.statespace import filter_statespace, plant_statespace
from .disturbance import disturbance_moment, trim_nozzle
from .expm import expm_stacked
from .faults import fault_plan
from .sampled import digital_spec, sampled_controller, steps_per_period
from .scenario import Scenario
from .segments import DEFAULT_MAX_S, DEFAULT_TOL, blend_weights, segment_steps
from .wind import distance_flown, wind_angle_of_attack

__all__ = ["RunSet", "SimulationResult", "StepLoop", "simulate_batch", "foh_discretize", "scheduled_gains",
           "SIGNALS", "THETA_DIVERGED_RAD", "P_INPUTS"]

#: |θ| above this [rad] (or a non-finite state) marks a run as diverged; it is then stopped.
THETA_DIVERGED_RAD = 1.0

#: Recorded signals (SI units): name → description.
SIGNALS = {
    "theta_ref": "rad, attitude reference θref",
    "theta": "rad, true attitude θ",
    "theta_meas": "rad, attitude-sensor reading fed to the controller (bending and faults included)",
    "rate_meas": "rad/s, rate-gyro reading fed to the controller",
    "command": "rad, controller + filter-chain output u_c (actuator command before the delay)",
    "nozzle": "rad, nozzle deflection β (after the limits, dead zone and backlash)",
    "alpha_total": "rad, angle of attack including the wind (α + α_w)",
    "alpha_wind": "rad, wind angle of attack α_w = V_w/U",
}

_SCALE_FIELDS = ("M_alpha_scale", "M_beta_scale", "bend_omega_scale", "bend_zeta_scale",
                 "actuator_omega_scale", "actuator_delay_scale", "wind_scale", "gust_scale", "fault_scale",
                 "M_q_scale", "Z_alpha_scale", "Z_beta_scale")
_ZERO_FIELDS = ("time_shift_s", "gust_shift_s", "gyro_bias", "attitude_bias")


@dataclass(frozen=True)
class RunSet:
    """Per-run dispersions of a batch of n_runs runs; every field is an array of shape (n_runs,).

    Plant and actuator (matrices then differ per run): ``M_alpha_scale``, ``M_beta_scale``,
    ``M_q_scale``, ``Z_alpha_scale``, ``Z_beta_scale`` (multiply Mα, Mβ, Mq, Zα, Zβ),
    ``bend_omega_scale``, ``bend_zeta_scale`` (every bending mode), ``actuator_omega_scale``,
    ``time_shift_s`` (plant evaluated at t + Δt, gains at t).
    Exogenous (matrices shared): ``actuator_delay_scale`` (the delay line is read per run),
    ``wind_scale`` (all wind), ``gust_scale`` (gust speed), ``gust_shift_s`` (gust start shift
    [s]), ``fault_scale`` (every sensor-fault value), ``seed`` (turbulence and noise seeds,
    combined with the scenario's), ``gyro_bias`` [rad/s] and ``attitude_bias`` [rad] (signed
    instrument biases added to the readings from the first step on, before the scenario's sensor
    faults).
    """

    M_alpha_scale: np.ndarray
    M_beta_scale: np.ndarray
    bend_omega_scale: np.ndarray
    bend_zeta_scale: np.ndarray
    actuator_omega_scale: np.ndarray
    actuator_delay_scale: np.ndarray
    time_shift_s: np.ndarray
    wind_scale: np.ndarray
    gust_scale: np.ndarray
    gust_shift_s: np.ndarray
    fault_scale: np.ndarray
    seed: np.ndarray
    M_q_scale: np.ndarray
    Z_alpha_scale: np.ndarray
    Z_beta_scale: np.ndarray
    gyro_bias: np.ndarray
    attitude_bias: np.ndarray

    @classmethod
    def nominal(cls, n: int = 1) -> "RunSet":
        """``n`` identical nominal runs."""
        return cls.from_arrays(n)

    @classmethod
    def from_arrays(cls, n: int | None = None, **arrays) -> "RunSet":
        """A RunSet from some per-run arrays (scalars broadcast); the others are nominal."""
        unknown = set(arrays) - {f.name for f in fields(cls)}
        if unknown:
            raise InputError(f"unknown RunSet field(s) {sorted(unknown)}; valid: "
                             + ", ".join(f.name for f in fields(cls)))
        sizes = {np.size(v) for v in arrays.values() if np.ndim(v) > 0}
        if n is None:
            n = max(sizes) if sizes else 1
        if any(s not in (1, n) for s in sizes):
            raise InputError(f"RunSet arrays must all have {n} entries (got sizes {sorted(sizes)})")
        kw = {}
        for f in fields(cls):
            default = 1.0 if f.name in _SCALE_FIELDS else 0.0
            v = arrays.get(f.name, np.arange(n) if f.name == "seed" else default)
            dtype = np.int64 if f.name == "seed" else float
            kw[f.name] = np.broadcast_to(np.asarray(v, dtype=dtype), (n,)).copy()
        for name in _SCALE_FIELDS:
            if np.any(kw[name] < 0) or not np.all(np.isfinite(kw[name])):
                raise InputError(f"RunSet.{name} must be finite and ≥ 0")
        return cls(**kw)

    @property
    def n(self) -> int:
        return int(self.M_alpha_scale.size)

    def _varies(self, names) -> bool:
        for name in names:
            v = getattr(self, name)
            nominal = 0.0 if name in _ZERO_FIELDS else 1.0
            if np.any(v != nominal):
                return True
        return False

    @property
    def plant_dispersed(self) -> bool:
        """True when the P-block matrices differ between runs (or from nominal)."""
        return self._varies(("M_alpha_scale", "M_beta_scale", "bend_omega_scale", "bend_zeta_scale",
                             "actuator_omega_scale", "time_shift_s", "M_q_scale", "Z_alpha_scale",
                             "Z_beta_scale"))

    def select(self, idx) -> "RunSet":
        return RunSet(**{f.name: np.atleast_1d(getattr(self, f.name)[idx]) for f in fields(self)})

    def disperse(self, coeffs, n_rep: int) -> dict:
        """The dispersed plant columns of ``coeffs`` (a coefficient table at runs × ``n_rep``
        instants, runs outer): Mα, Mβ, Mq, Zα, Zβ times their scales, the aerodynamic part
        ``Z_alpha_aero`` times the Zα scale too (the ratio of the parts is kept, so the wind load
        is dispersed with the normal force), every bending ω and ζ times theirs."""
        rep = lambda a: np.repeat(a, n_rep)  # noqa: E731
        scales = {"M_alpha": self.M_alpha_scale, "M_beta": self.M_beta_scale, "M_q": self.M_q_scale,
                  "Z_alpha": self.Z_alpha_scale, "Z_alpha_aero": self.Z_alpha_scale, "Z_beta": self.Z_beta_scale}
        cols = {name: coeffs[name] * rep(f) for name, f in scales.items() if name in coeffs}
        for i in range(1, coeffs.n_bending + 1):
            cols[f"bend{i}_omega"] = coeffs[f"bend{i}_omega"] * rep(self.bend_omega_scale)
            cols[f"bend{i}_zeta"] = coeffs[f"bend{i}_zeta"] * rep(self.bend_zeta_scale)
        return cols


@dataclass(frozen=True)
class SimulationResult:
    """Time histories and per-run summary values of one batched simulation.

    ``t_s`` (n_rec,) recorded times [s, scenario axis]; ``signals`` name → (n_runs, n_rec) in SI
    (see :data:`SIGNALS`); per-run arrays (n_runs,): ``max_nozzle`` [rad], ``max_nozzle_rate``
    [rad/s], ``time_saturated`` [s] (position limit reached), ``diverged`` (bool),
    ``diverged_at`` [s] (NaN when not), ``max_dynamic_nozzle`` [rad] (max |β − β_trim|), full
    step resolution.  ``q_dyn`` (n_rec,) [Pa] is the dynamic pressure on the recorded times (for
    Qα), ``trim_nozzle`` (n_rec,) [rad] the trim nozzle angle of the nominal plant against the
    scenario's disturbance moment (zeros without disturbances, :mod:`.disturbance`).  ``dt`` is
    the integration step [s], ``n_segments`` the number of parameter segments (:mod:`.segments`).
    """

    scenario: Scenario
    t_s: np.ndarray
    signals: dict
    max_nozzle: np.ndarray
    max_nozzle_rate: np.ndarray
    time_saturated: np.ndarray
    diverged: np.ndarray
    diverged_at: np.ndarray
    q_dyn: np.ndarray
    dt: float
    nozzle_limit: float
    runs: RunSet
    warnings: tuple[str, ...] = field(default=())
    trim_nozzle: np.ndarray | None = None
    max_dynamic_nozzle: np.ndarray | None = None
    n_segments: int = 0

    @property
    def n_runs(self) -> int:
        return int(self.diverged.size)

    def __getitem__(self, name) -> np.ndarray:
        return self.signals[name]

    def to_pandas(self, run: int = 0):
        """The histories of one run: ``t_s`` then each signal in degrees (``*_deg`` columns,
        ``rate_meas_deg_s``), ``q_alpha`` [Pa·rad], and ``trim_nozzle_deg`` when the scenario has
        disturbances."""
        import pandas as pd

        data = {"t_s": self.t_s}
        for name, arr in self.signals.items():
            col = f"{name}_deg_s" if name == "rate_meas" else f"{name}_deg"
            data[col] = np.rad2deg(arr[run])
        data["q_alpha"] = self.q_dyn * self.signals["alpha_total"][run]
        if self.scenario.disturbances and self.trim_nozzle is not None:
            data["trim_nozzle_deg"] = np.rad2deg(self.trim_nozzle)
        return pd.DataFrame(data)


# --------------------------------------------------------------------------------------
def foh_discretize(A, B, dt):
    """Exact discretisation with a first-order hold on the inputs, stacked over leading axes.

    For ẋ = A x + B u with u linear over [t_k, t_k + dt]:
    x_{k+1} = Φ x_k + G0 u_k + G1 u_{k+1}.  Returns (Φ, G0, G1); the ZOH input matrix is
    G0 + G1.  One matrix exponential (:func:`.expm.expm_stacked`, batched) of the augmented matrix
    [[A dt, B dt, 0], [0, 0, I], [0, 0, 0]].
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    nx, nu = A.shape[-1], B.shape[-1]
    lead = A.shape[:-2]
    M = np.zeros(lead + (nx + 2 * nu, nx + 2 * nu))
    M[..., :nx, :nx] = A * dt
    M[..., :nx, nx:nx + nu] = B * dt
    M[..., nx:nx + nu, nx + nu:] = np.eye(nu)
    E = expm_stacked(M)
    Phi = E[..., :nx, :nx]
    g1 = E[..., :nx, nx:nx + nu]
    g2 = E[..., :nx, nx + nu:]
    return Phi, g1 - g2, g2


#: Inputs of the P block.
P_INPUTS = ("u_d", "delta", "alpha_w", "disturbance")


@dataclass
class _Blocks:
    """Discrete matrices of the P block (and its outputs) for a set of instants."""

    Phi: np.ndarray  # (..., nx, nx)
    G0: np.ndarray   # (..., nx, 4) inputs P_INPUTS = [u_d, δ, α_w, d]
    G1: np.ndarray
    C: np.ndarray    # (..., 5, nx) outputs [θ_m, ω_m, θ, q, α (without α_w)]
    A: np.ndarray    # continuous matrices (the solve_ivp reference of benchmarks/bench_simulate.py)
    B: np.ndarray


def _p_block(model, act_omega, act_zeta, gyro, has_act, dt, anti_alias=None):
    """Continuous P block from a LoopModel (flattened instants) → discrete :class:`_Blocks`.
    Inputs :data:`P_INPUTS`: the delayed command u_d, the nozzle correction δ = β − β_act, the
    wind angle α_w (the plant's wind column) and the disturbance moment d [1/s²] added to q̇.
    ``anti_alias`` (sensor → :class:`~gcs_core.digital.AntiAliasSpec`, the sampled controller's
    ``controller.anti_alias``): each filter's states follow the gyro's, and the sensor row reads
    the filter's output."""
    ps = plant_statespace(model)
    n, npl = ps.A.shape[0], ps.A.shape[1]
    na = 2 if has_act else 0
    ng = 2 if gyro is not None else 0
    aa = [(i, anti_alias[s]) for i, s in enumerate(("attitude", "rate_gyro")) if anti_alias and s in anti_alias]
    nx = na + npl + ng + sum(f.order for _, f in aa)
    A = np.zeros((n, nx, nx))
    B = np.zeros((n, nx, len(P_INPUTS)))
    pl = slice(na, na + npl)
    A[:, pl, pl] = ps.A
    bb = ps.B[:, :, 0]
    if has_act:
        A[:, 0, 1] = 1.0
        A[:, 1, 0] = -act_omega**2
        A[:, 1, 1] = -2.0 * act_zeta * act_omega
        B[:, 1, 0] = act_omega**2
        A[:, pl, 0] = bb
    else:
        B[:, pl, 0] = bb
    B[:, pl, 1] = bb
    B[:, pl, 2] = ps.B[:, :, 1]
    B[:, na + ps.states.index("theta_dot"), 3] = 1.0
    C = np.zeros((n, 5, nx))
    C[:, :, pl] = ps.C
    if ng:
        g0 = na + npl
        w2 = gyro.omega**2
        A[:, g0, g0 + 1] = 1.0
        A[:, g0 + 1, pl] = w2 * ps.C[:, 1, :]
        A[:, g0 + 1, g0] = -w2
        A[:, g0 + 1, g0 + 1] = -2.0 * gyro.zeta * gyro.omega
        C[:, 1, :] = 0.0
        C[:, 1, g0] = 1.0
    j = na + npl + ng
    for row, f in aa:  # AA(s) = ω/(s + ω) or ω²/(s² + 2ζω s + ω²) on that sensor's reading
        raw = C[:, row, :].copy()
        w = f.omega_rad_s
        if f.order == 1:
            A[:, j, :] += w * raw
            A[:, j, j] -= w
        else:
            A[:, j, j + 1] = 1.0
            A[:, j + 1, :] += w * w * raw
            A[:, j + 1, j] -= w * w
            A[:, j + 1, j + 1] -= 2.0 * f.zeta * w
        C[:, row, :] = 0.0
        C[:, row, j] = 1.0
        j += f.order
    Phi, G0, G1 = foh_discretize(A, B, dt)
    return _Blocks(Phi, G0, G1, C, A, B)


def chain_statespace(model):
    """The filter chain of a :class:`~gcs_core.model.LoopModel` (n instants, sections in series in
    list order) as stacked (A (n, nf, nf), B (n, nf), C (n, nf), D (n,)), nf = Σ section orders,
    from :func:`gcs_core.model.statespace.filter_statespace`; None without filters."""
    if not model.has_filters:
        return None
    ss = filter_statespace(model)
    return ss.A, ss.B[:, :, 0], ss.C[:, 0, :], ss.D[:, 0, 0]


def _c_continuous(KP, KI, KD, on, chain_ss):
    """Controller + filter chain (A, B, Cc, Dc) stacked over the instants, inputs [θref, θ_m, ω_m],
    states [ξ, chain states]: y_c = KP(θref − θ_m) + KI ξ − KD ω_m, ξ̇ = on·(θref − θ_m);
    u_c = F(y_c) with the chain F = (Af, Bf, Cf, Df) of :func:`chain_statespace` (None: u_c = y_c).
    So ẋ_f = Af x_f + Bf y_c and u_c = Cf x_f + Df y_c."""
    KP, KI, KD = (np.asarray(v, float) for v in (KP, KI, KD))
    n = KP.size
    nf = 0 if chain_ss is None else chain_ss[0].shape[-1]
    nc = 1 + nf
    A = np.zeros((n, nc, nc))
    B = np.zeros((n, nc, 3))
    Cc = np.zeros((n, nc))
    Dc = np.stack([KP, -KP, -KD], axis=1)
    onf = np.asarray(on, float)
    B[:, 0, 0] = onf
    B[:, 0, 1] = -onf
    Cc[:, 0] = KI
    if nf:
        Af, Bf, Cf, Df = chain_ss
        A[:, 1:, 1:] = Af
        A[:, 1:, 0] = KI[:, None] * Bf  # the chain's input y_c includes KI ξ
        B[:, 1:, :] = Bf[:, :, None] * Dc[:, None, :]
        Cc[:, 0] = Df * KI
        Cc[:, 1:] = Cf
        Dc = Df[:, None] * Dc
    return A, B, Cc, Dc


@dataclass(frozen=True)
class _CUnits:
    """Unit matrices of the discrete C block per segment (``kernel.advance``): ``Phi0`` (n, nc, nc),
    ``U`` (n, 7, nc), ``Cn`` (n, nc) (``Cn[:, 0]`` the chain's feedthrough Df, ``Cn[:, 1:]`` its
    output row Cf), ``xi`` (2,)."""

    Phi0: np.ndarray
    U: np.ndarray
    Cn: np.ndarray
    xi: np.ndarray


def _c_units(chain_ss, n, h) -> _CUnits:
    """The continuous C block's discrete matrices as functions of the gains, for n segments (the
    chain (Af, Bf, Cf, Df) of :func:`chain_statespace` at n instants, or None), step ``h`` [s],
    first-order hold on the sensor readings.  (A sampled controller is not this block: it runs the
    difference equations of :mod:`gcs_core.digital`, :mod:`.sampled`.)

    The block is ξ → chain in series and its inputs enter through e = θref − θ_m and ω_m only,
    so its exact discretisation is linear in the gains: Φ = Φ0 + KI·Φ_I (Φ_I couples ξ into the
    chain) and G = on·G_on + KP·G_P + KD·G_D + KI·G_I (G_I: the ξ ramp seen by the chain through
    KI).  Two discretisations give them, with the inputs (e → ξ, e → chain, −ω_m → chain): one at
    KI = 0 (Φ0, G_on, G_P, G_D) and one at KI = 1 (Φ0 + Φ_I, G_on + G_I); the kernel combines
    them with the gains of each step, and the output u_c = Df·(KI ξ + KP e − KD ω_m) + Cf·x_f."""
    KI = np.repeat([0.0, 1.0], n)
    ct = None if chain_ss is None else tuple(np.concatenate([a, a]) for a in chain_ss)
    A, _, _, _ = _c_continuous(np.zeros(2 * n), KI, np.zeros(2 * n), np.ones(2 * n), ct)
    nc = A.shape[-1]
    B = np.zeros((2 * n, nc, 3))
    B[:, 0, 0] = 1.0
    Cn = np.zeros((n, nc))
    Cn[:, 0] = 1.0
    if nc > 1:
        Af, Bf, Cf, Df = chain_ss
        B[:n, 1:, 1] = Bf
        B[:n, 1:, 2] = -Bf
        Cn[:, 0], Cn[:, 1:] = Df, Cf
    Phi, G0, G1 = foh_discretize(A, B, h)
    Phi, G0, G1 = (a.reshape((2, n) + a.shape[1:]) for a in (Phi, G0, G1))
    U = np.stack([Phi[1, :, :, 0] - Phi[0, :, :, 0], G0[0, :, :, 1], G1[0, :, :, 1],
                  G0[1, :, :, 0] - G0[0, :, :, 0], G1[1, :, :, 0] - G1[0, :, :, 0],
                  G0[0, :, :, 2], G1[0, :, :, 2]], axis=1)
    xi = np.array([G0[0, 0, 0, 0], G1[0, 0, 0, 0]])
    return _CUnits(Phi[0].copy(), U, Cn, xi)


def scheduled_gains(design_result, t_flight) -> SampledGains:
    """The gains the flight software applies at flight times ``t_flight`` [s] (nominal time, also
    for a time-shifted plant): the gain table's own rows (KP, KI, KD, integrator_on) by the rule of
    :func:`gcs_core.digital.controller.gains_at_samples`, the design's integrator-off windows giving
    the exact edges."""
    g = design_result.gains
    return gains_at_samples(g.t_s, g.KP, g.KI, g.KD, g.integrator_on, t_flight,
                            off_windows=integrator_windows(design_result))


def _check_range(design_result, scen: Scenario):
    db = design_result.database
    lo, hi = db.t_s[0], db.t_s[-1]
    if scen.frozen:
        bad = [scen.frozen_time] if not (lo - 1e-9 <= scen.frozen_time <= hi + 1e-9) else []
    else:
        bad = [x for x in (scen.t0, scen.t1) if not (lo - 1e-9 <= x <= hi + 1e-9)]
    if bad:
        raise InputError(f"scenario '{scen.name}': t = {bad[0]:g} s is outside the database time range "
                         f"[{lo:g}, {hi:g}] s", source=design_result.project.source, key="key 'scenarios'")


def _check_noise_rates(design_result, scen: Scenario, dt: float):
    for i, f in enumerate(scen.faults):
        if f.kind == "noise" and f.sample_s is not None and f.sample_s < dt * (1.0 - 1e-9):
            raise InputError(f"scenario '{scen.name}': the {f.sensor} noise is sampled at {1.0 / f.sample_s:g} Hz, "
                             f"above the integration rate {1.0 / dt:g} Hz; lower dt_s or sample_hz",
                             source=design_result.project.source, key=f"key 'sensor_faults[{i}].sample_hz'")


def _coefficients(design_result, t_plant, scen, t_scen, runs_sub, n_rep):
    """Coefficient table at plant times (flattened runs × segments) with the dispersions."""
    db = design_result.database
    c = db.at(np.clip(t_plant, db.t_s[0], db.t_s[-1]))
    cols = runs_sub.disperse(c, n_rep)  # runs outer, segments inner
    tv = scen.thrust_variant
    if tv is not None:  # the scenario's thrust variant: Mβ × scale in its window
        inside = (np.tile(t_scen, runs_sub.n) >= tv.t0) & (np.tile(t_scen, runs_sub.n) <= tv.t1)
        cols["M_beta"] = cols["M_beta"] * np.where(inside, tv.M_beta_scale, 1.0)
    return c.with_columns(**cols)


def _model_blocks(design_result, scen, t_eval, runs_sub, dt, plant, bending):
    """(P blocks, loop model) for runs_sub × the times ``t_eval`` [s, scenario axis] (flattened,
    runs outer)."""
    project = design_result.project
    n_seg = t_eval.size
    tf = scen.flight_time(t_eval)
    t_plant = (tf[None, :] + runs_sub.time_shift_s[:, None]).ravel()
    coeffs = _coefficients(design_result, t_plant, scen, t_eval, runs_sub, n_seg)
    g = scheduled_gains(design_result, tf)
    KP, KI, KD, on = (np.tile(a, runs_sub.n) for a in (g.KP, g.KI, g.KD, g.integrator_on))
    model = build_loop_model(project, coeffs, KP, KI, KD, on, plant=plant, bending=bending)
    act = project.actuator
    om = ze = None
    if act is not None:
        om = act.omega * np.repeat(runs_sub.actuator_omega_scale, n_seg)
        ze = np.full(om.shape, act.zeta)
    spec = digital_spec(project)
    return _p_block(model, om, ze, project.rate_gyro, act is not None, dt,
                    spec.anti_alias if spec is not None else None), model


def _per_step(segs, first, last) -> np.ndarray:
    """A per-segment quantity at each step (n_steps,), interpolated linearly from its value at the
    segment's first step to its value at the last, as the kernel interpolates the matrices."""
    j = segs.seg_of_step
    w = blend_weights(np.arange(j.size) - segs.edges[j], np.diff(segs.edges)[j] - 1, segs.every[j])
    return first[j] + w * (last[j] - first[j])


def _breakpoints(design_result, scen: Scenario, shifts, windows) -> list[float]:
    """Forced segment edges [s, scenario axis]: events (at t_e − Δt for each plant shift),
    integrator-off edges, reference start and program times, gust start and end, fault onsets,
    thrust-variant and disturbance window edges."""
    pts = [e.t_s - s for e in design_result.events for s in shifts]
    pts += [edge for w in windows for edge in w]
    ref = scen.reference
    if ref.kind in ("step", "ramp"):
        pts.append(ref.start)
    if ref.kind == "program":
        pts += list(ref.program[:, 0])
    if scen.wind.gust is not None:
        g, db = scen.wind.gust, design_result.database
        U = np.maximum(db["U"], design_result.project.analysis.min_velocity) if "U" in db else np.zeros(db.t_s.size)
        x = distance_flown(db.t_s, U)
        pts += [g.at, float(np.interp(np.interp(g.at, db.t_s, x) + 2.0 * g.half_length, x, db.t_s))]
    pts += [f.start for f in scen.faults]
    for w in ([scen.thrust_variant] if scen.thrust_variant is not None else []) + list(scen.disturbances):
        pts += [w.t0, w.t1]
    return [float(p) for p in pts if np.isfinite(p)]


def _step_grid(project, scen: Scenario):
    """(dt, n_steps, actuator delay, sampled period or None, m steps per period) with dt adjusted
    to the delay / the controller (:func:`.sampled.steps_per_period`: dt divides T and, when it
    can, the compute + actuator delay)."""
    act = project.actuator
    tau = act.delay if act is not None else 0.0
    spec = digital_spec(project)
    Ts = spec.sample_s if spec is not None else None
    dt = scen.dt
    m = 1
    if Ts:
        m = steps_per_period(Ts, tau + spec.compute_delay_s, dt)
        dt = Ts / m
    elif 0.0 < tau < dt:
        dt = tau
    n_steps = max(1, int(round(scen.duration / dt)))
    return dt, n_steps, tau, Ts, m


def _c64(a, dtype=np.float64):
    """C-contiguous, writable array of ``dtype``: one kernel specialisation for every call."""
    return np.require(a, dtype, ["C", "W"])


@dataclass(frozen=True)
class StepLoop:
    """The step loop of one batch of n_runs runs, as both engines take it: the compiled kernel
    (:func:`_kernel_loop`) and the numpy reference (:func:`.reference.reference_loop`).

    ``segment_blocks(j)`` gives the P-block matrices (:class:`_Blocks`) of parameter segment j at
    its first and at its last step (a pair), with a leading axis of 1 when ``shared`` (the same
    for every run) or of n_runs (dispersed plant); the steps in between interpolate them
    linearly.  ``seg_of_step`` (n_steps,) segment of each step; ``t`` (n_steps + 1,) [s];
    ``controller`` the C block's unit matrices per segment at its first and last step (a pair of
    :class:`_CUnits`); ``gains``
    (n_steps + 1, 4) the (KP, KI, KD, on) of each step; ``theta_ref`` (n_steps + 1,) [rad];
    ``alpha_w`` (1 or n_runs, n_steps + 1) [rad] or None; ``dist`` (1, n_steps + 1) the
    disturbance moment [1/s²] or None; ``trim`` (1, n_steps + 1) the trim nozzle [rad] or None;
    ``faults`` a :class:`.faults.FaultPlan`; ``sensor_bias`` (n_runs, 2) [rad, rad/s]; ``n_d``,
    ``f_d`` (n_runs,) the delay in whole steps and its fraction; ``pad`` the delay line's offset;
    ``u_c`` (n_runs,) the first command [rad]; ``xc`` (n_runs, nc) the first controller state;
    ``nx`` the P-block order; ``opts`` the flags and limits (``simulate_batch``); ``rec`` the
    record arrays (θ, α, [θ_m, ω_m], u_c, β), each (n_rec, n_runs[, 2]), filled in place;
    ``shared_blocks`` every segment's pair of P blocks at once when ``shared``; ``blend_every``
    (n_seg,) the steps between two updates of the interpolated matrices.  With a sampled
    controller ``controller`` is None and ``digital`` is the
    :class:`~gcs_core.digital.DigitalController` with one row per tick (ticks every
    ``opts["m_tick"]`` steps); its state layout is that of ``xc``.
    """

    segment_blocks: object
    shared: bool
    seg_of_step: np.ndarray
    n_steps: int
    t: np.ndarray
    controller: tuple
    gains: np.ndarray
    theta_ref: np.ndarray
    alpha_w: np.ndarray | None
    dist: np.ndarray | None
    trim: np.ndarray | None
    faults: object
    sensor_bias: np.ndarray
    n_d: np.ndarray
    f_d: np.ndarray
    pad: int
    u_c: np.ndarray
    xc: np.ndarray
    nx: int
    opts: dict
    rec: tuple
    progress: object = None
    shared_blocks: tuple | None = None
    blend_every: np.ndarray | None = None
    digital: object = None


def _kernel_loop(loop: StepLoop):
    """The step loop in the compiled kernel (:func:`.kernel.advance_batch`), one call per
    parameter segment.  Returns (max_beta, max_rate, max_dyn, sat_steps, diverged, diverged_at,
    div_idx), each (n_runs,); fills ``loop.rec``."""
    from . import kernel

    n_runs, n_steps, opt, faults = loop.u_c.size, loop.n_steps, loop.opts, loop.faults
    dummy2, dummy1 = np.zeros((1, 1)), np.zeros(1)
    iopt = np.zeros(kernel.N_IOPT, dtype=np.int64)
    fopt = np.zeros(kernel.N_FOPT)
    for key, name in ((kernel.I_HAS_ACT, "has_act"), (kernel.I_HAS_RATE, "has_rate"),
                      (kernel.I_SAMPLED, "sampled"), (kernel.I_M_TICK, "m_tick"),
                      (kernel.I_NONLINEAR, "nonlinear"), (kernel.I_ONLINE, "online"),
                      (kernel.I_REC_EVERY, "rec_every"), (kernel.I_I_THETA, "i_theta"),
                      (kernel.I_I_ALPHA, "i_alpha"), (kernel.I_CHECK_EVERY, "check_every")):
        iopt[key] = int(opt[name])
    for key, name in ((kernel.F_LIM, "lim"), (kernel.F_RATE_LIM, "rate_lim"), (kernel.F_RATE_DT, "rate_dt"),
                      (kernel.F_BACKLASH, "backlash"), (kernel.F_DEAD, "dead"), (kernel.F_THETA_DIV, "theta_div")):
        fopt[key] = float(opt[name])
    dgain, dsec, dord = _kernel_digital(loop.digital, fopt)
    iopt[kernel.I_HAS_WIND] = loop.alpha_w is not None
    iopt[kernel.I_HAS_DIST] = loop.dist is not None
    iopt[kernel.I_HAS_TRIM] = loop.trim is not None
    iopt[kernel.I_BLEND] = 1
    iopt[kernel.I_HAS_BIAS] = bool(np.any(loop.sensor_bias))
    iopt[kernel.I_PAD] = loop.pad
    iopt[kernel.I_N_STEPS] = n_steps
    iopt[kernel.I_FAULTS] = faults.active
    add, sc = {}, {}
    for sensor, i_add, i_sc, i_from, i_stuck in (
            ("attitude", kernel.I_ADD_ATT, kernel.I_SCALE_ATT, kernel.I_SCALE_FROM_ATT, kernel.I_STUCK_ATT),
            ("rate_gyro", kernel.I_ADD_GYRO, kernel.I_SCALE_GYRO, kernel.I_SCALE_FROM_GYRO, kernel.I_STUCK_GYRO)):
        a, c, ks = faults.additive[sensor], faults.scale[sensor], faults.stuck_from[sensor]
        iopt[i_add], iopt[i_sc] = a is not None, c is not None
        add[sensor] = _c64(np.broadcast_to(a, (n_runs, n_steps + 1))) if a is not None else dummy2
        sc[sensor] = _c64(np.broadcast_to(c, (n_runs,))) if c is not None else dummy1
        iopt[i_from] = int(faults.scale_from[sensor])
        iopt[i_stuck] = -1 if ks is None else int(ks)
    L = loop.pad + 2  # ring buffer of the command: reads reach back n_d + 1 steps, the write is ahead
    ring = np.zeros((n_runs, L))
    ring[:, loop.pad % L] = loop.u_c
    sv = np.zeros((n_runs, kernel.N_SV))
    sv[:, kernel.S_UC] = loop.u_c
    iv = np.zeros((n_runs, kernel.N_IV), dtype=np.int64)
    x, xc, meas0 = np.zeros((n_runs, loop.nx)), _c64(loop.xc), np.zeros((n_runs, 2))
    aw = _c64(loop.alpha_w) if loop.alpha_w is not None else dummy2
    dist = _c64(loop.dist) if loop.dist is not None else dummy2
    trim = _c64(loop.trim) if loop.trim is not None else dummy2
    theta_ref, t, gains = _c64(loop.theta_ref), _c64(loop.t), _c64(loop.gains)
    n_dk, f_dk = _c64(loop.n_d, np.int64), _c64(loop.f_d)
    bias = _c64(loop.sensor_bias)
    if loop.controller is not None:
        cu, cu_last = loop.controller
        xi = _c64(cu.xi)
        cPhi0, cU, cCn = _c64(cu.Phi0), _c64(cu.U), _c64(cu.Cn)
        dcPhi0, dcU, dcCn = _c64(cu_last.Phi0 - cu.Phi0), _c64(cu_last.U - cu.U), _c64(cu_last.Cn - cu.Cn)
    else:  # sampled: the digital controller's arrays instead (dummies of the same ranks)
        xi = dummy1
        cPhi0, cU, cCn = np.zeros((1, 1, 1)), np.zeros((1, 1, 1)), dummy2
        dcPhi0, dcU, dcCn = cPhi0, cU, cCn
    seg_of_step = loop.seg_of_step
    starts = np.concatenate([[0], np.flatnonzero(np.diff(seg_of_step)) + 1])
    ends = np.append(starts[1:], n_steps)

    def kernel_arrays(first, last):  # transposed for the kernel's column-wise products, and the changes
        a = (np.swapaxes(first.Phi, 1, 2), np.swapaxes(first.G0, 1, 2), np.swapaxes(first.G1, 1, 2), first.C[:, :2])
        b = (np.swapaxes(last.Phi, 1, 2), np.swapaxes(last.G0, 1, 2), np.swapaxes(last.G1, 1, 2), last.C[:, :2])
        return tuple(_c64(x) for x in a) + tuple(_c64(y - x) for x, y in zip(a, b))

    shared_all = kernel_arrays(*loop.shared_blocks) if loop.shared_blocks is not None else None
    for k0, k1 in zip(starts, ends):
        j = int(seg_of_step[k0])
        jc = j if loop.controller is not None else 0
        if shared_all is not None:  # contiguous views of the precomputed arrays
            arrays = tuple(a[j:j + 1] for a in shared_all)
        else:
            arrays = kernel_arrays(*loop.segment_blocks(j))
        if loop.progress is not None:
            loop.progress(k0 / n_steps)
        iopt[kernel.I_BLEND_EVERY] = int(loop.blend_every[j])
        kernel.advance_batch(n_runs, int(k0), int(k1), *arrays, cPhi0[jc], cU[jc], cCn[jc], dcPhi0[jc], dcU[jc],
                             dcCn[jc], xi, dgain, dsec, dord, gains, theta_ref, t, aw, dist, trim, n_dk, f_dk, bias,
                             add["attitude"], add["rate_gyro"], sc["attitude"], sc["rate_gyro"], iopt, fopt, x, xc,
                             meas0, ring, sv, iv, *loop.rec)
    diverged = iv[:, kernel.V_DIVERGED] != 0
    diverged_at = np.where(diverged, sv[:, kernel.S_DIV_AT], np.nan)
    return (sv[:, kernel.S_MAX_BETA].copy(), sv[:, kernel.S_MAX_RATE].copy(), sv[:, kernel.S_MAX_DYN].copy(),
            sv[:, kernel.S_SAT].copy(), diverged, diverged_at, iv[:, kernel.V_DIV_IDX].copy())


def _kernel_digital(ctrl, fopt):
    """The sampled controller's coefficients as the kernel reads them: (n_ticks, 4) rows
    (KP, KI, KD, on), (n_ticks, n_sections, 5) rows (β0, β1, β2, α1, α2) and (n_sections,) the
    sections' orders (1 or 2); the period and the integrator's c go to ``fopt``.  Dummies for a
    continuous controller."""
    from . import kernel

    if ctrl is None:
        return np.zeros((1, 4)), np.zeros((1, 0, 5)), np.zeros(0, dtype=np.int64)
    fopt[kernel.F_TS] = ctrl.sample_s
    fopt[kernel.F_C_INT] = ctrl.feedthrough
    dgain = np.stack([ctrl.KP, ctrl.KI, ctrl.KD, ctrl.integrator_on.astype(float)], axis=1)
    dsec = np.zeros((ctrl.n, len(ctrl.sections), 5))
    for q, sec in enumerate(ctrl.sections):
        dsec[:, q, :3], dsec[:, q, 3:] = sec.beta, sec.alpha
    dord = np.array([sec.order for sec in ctrl.sections], dtype=np.int64)
    return _c64(dgain), _c64(dsec), _c64(dord, np.int64)


def simulate_batch(design_result, scenario: Scenario, runs: RunSet | None = None, *,
                   record_step_s: float | None = None, param_step_s: float | None = None,
                   param_tol: float | None = None, plant: str | None = None, bending: bool | None = None,
                   progress=None, engine: str = "numba",
                   time_shift_range: tuple[float, float] | None = None) -> SimulationResult:
    """Simulate ``runs`` (default: one nominal run) of ``scenario`` on ``design_result``.

    Parameters
    ----------
    design_result : :class:`~gcs_core.pipeline.DesignResult` (database, gain table, project).
    scenario : a parsed :class:`~.scenario.Scenario`.
    runs : per-run dispersions, see :class:`RunSet`.
    record_step_s : spacing of the recorded histories [s]; default every step when
        n_runs·n_steps ≤ 4·10⁶, else about 10 ms.  Maxima and saturation time use every step.
    param_step_s : longest parameter segment [s] (default :data:`.segments.DEFAULT_MAX_S`).
    param_tol : relative change of each plant entry allowed within a segment (default
        :data:`.segments.DEFAULT_TOL`; :mod:`.segments` gives the rule).
    plant, bending : override ``analysis.plant`` ("simplified" | "detailed") and
        ``analysis.bending_modes``.
    progress : optional callable ``progress(fraction)`` called once per segment.
    engine : "numba" (default: the compiled step loop of :mod:`.kernel`, runs split over the
        threads of :mod:`gcs_core.threads`) or "numpy" (:mod:`.reference`, the same arithmetic
        vectorised over runs; ~1e-12 agreement).
    time_shift_range : (lowest, highest) time shift [s] the segments are cut for (the events at
        t_e − Δt for Δt in {0, lowest, highest}); default the batch's own extremes.  A Monte Carlo
        passes its dispersion's support, so that a run's results never depend on the other runs
        of its batch.
    """
    if engine not in ("numba", "numpy"):
        raise InputError(f"simulate_batch: engine must be 'numba' or 'numpy', got {engine!r}")
    project = design_result.project
    runs = runs if runs is not None else RunSet.nominal(1)
    n_runs = runs.n
    _check_range(design_result, scenario)
    dt, n_steps, tau, Ts, m_tick = _step_grid(project, scenario)
    check_simulation(scenario.duration, dt, source=project.source, key=f"key 'scenarios' ('{scenario.name}')")
    _check_noise_rates(design_result, scenario, dt)
    t = scenario.t0 + dt * np.arange(n_steps + 1)
    windows = integrator_windows(design_result)
    if time_shift_range is None:
        time_shift_range = (float(np.min(runs.time_shift_s)), float(np.max(runs.time_shift_s)))
    elif np.any(runs.time_shift_s < time_shift_range[0]) or np.any(runs.time_shift_s > time_shift_range[1]):
        raise InputError(f"time_shift_range {time_shift_range} does not contain every run's time shift")
    shifts = tuple(sorted({0.0, float(time_shift_range[0]), float(time_shift_range[1])}))
    segs = segment_steps(design_result, scenario, n_steps, dt,
                         breakpoints=_breakpoints(design_result, scenario, shifts, windows), shifts=shifts,
                         tol=DEFAULT_TOL if param_tol is None else param_tol,
                         max_len=DEFAULT_MAX_S if param_step_s is None else param_step_s, plant=plant,
                         bending=bending)
    seg_of_step, n_seg = segs.seg_of_step, segs.n
    t_eval = np.concatenate([segs.t_first, segs.t_last])  # each segment's first and last step
    warnings = []

    # ---- P blocks at the first and last step of each segment: shared (1 group) or per run ----
    nominal = RunSet.nominal(1)
    p_all, model0 = _model_blocks(design_result, scenario, t_eval, nominal, dt, plant, bending)
    shared = not runs.plant_dispersed
    p_shared = None
    if shared:
        p_shared = tuple(_Blocks(b.Phi[sl], b.G0[sl], b.G1[sl], b.C[sl], None, None)
                         for b, sl in ((p_all, slice(0, n_seg)), (p_all, slice(n_seg, 2 * n_seg))))

    def segment_blocks(j):
        if shared:
            return tuple(_Blocks(b.Phi[j:j + 1], b.G0[j:j + 1], b.G1[j:j + 1], b.C[j:j + 1], None, None)
                         for b in p_shared)
        blk = _model_blocks(design_result, scenario, np.array([segs.t_first[j], segs.t_last[j]]), runs, dt,
                            plant, bending)[0]
        return tuple(_Blocks(blk.Phi[i::2], blk.G0[i::2], blk.G1[i::2], blk.C[i::2], None, None) for i in (0, 1))

    warnings.extend(model0.warnings)
    act = project.actuator
    has_act = act is not None
    spec = digital_spec(project)
    nx = (2 if has_act else 0) + (3 if model0.plant == "detailed" else 2) + 2 * model0.n_modes \
        + (2 if project.rate_gyro is not None else 0) \
        + (sum(f.order for f in spec.anti_alias.values()) if spec is not None else 0)
    i_theta = 2 if has_act else 0
    i_alpha = (2 if has_act else 0) + (2 if model0.plant == "detailed" else 0)

    # ---- controller: gains per step from the gain table, unit matrices per segment ----------
    tf_steps = scenario.flight_time(t)
    g = scheduled_gains(design_result, tf_steps)
    gains = np.stack([g.KP, g.KI, g.KD, g.integrator_on.astype(float)], axis=1)
    sampled = bool(Ts)
    cu = ctrl = None
    if sampled:  # the difference equations of gcs_core.digital, one row per tick (.sampled)
        ctrl = sampled_controller(design_result, spec, tf_steps[::m_tick])
    else:  # the filter chain of the loop model (the flight software's rule, nominal time)
        cu2 = _c_units(chain_statespace(model0), 2 * n_seg, dt)
        cu = tuple(_CUnits(cu2.Phi0[sl], cu2.U[sl], cu2.Cn[sl], cu2.xi)
                   for sl in (slice(0, n_seg), slice(n_seg, 2 * n_seg)))

    # ---- delay line ----------------------------------------------------------------------
    tau_r = tau * runs.actuator_delay_scale
    if sampled:  # the held command leaves the computer τ_c after the tick
        tau_r = tau_r + spec.compute_delay_s
        n_d = np.rint(tau_r / dt).astype(int)
        f_d = np.zeros(n_runs)
        err = np.max(np.abs(n_d * dt - tau_r)) if n_runs else 0.0
        if err > 1e-6:
            warnings.append(f"the compute + actuator delay is rounded to a multiple of dt = {dt * 1e3:.4g} ms "
                            f"(error up to {err * 1e3:.3g} ms) with the sampled controller")
    else:
        n_d = np.floor(tau_r / dt + 1e-9).astype(int)
        f_d = np.where(n_d >= 1, tau_r / dt - n_d, 0.0)
        f_d = np.where(f_d < 1e-9, 0.0, f_d)
    pad = int(n_d.max()) + 2

    # ---- exogenous signals ---------------------------------------------------------------
    theta_ref = scenario.reference(t)
    db = design_result.database
    tf_clip = np.clip(tf_steps, db.t_s[0], db.t_s[-1])
    U_raw = np.interp(tf_clip, db.t_s, db["U"]) if "U" in db else np.full(t.size, np.inf)
    U = np.maximum(U_raw, project.analysis.min_velocity)
    q_dyn_steps = np.interp(tf_clip, db.t_s, db["q_dyn"]) if "q_dyn" in db else np.zeros(t.size)
    alpha_w = None
    if scenario.wind.any:
        alpha_w, wind_warnings = wind_angle_of_attack(scenario, db, t, tf_clip, U, runs, plane=project.plane,
                                                      plant=model0.plant, source=project.source)
        warnings.extend(wind_warnings)
    faults = fault_plan(scenario.faults, t, runs.fault_scale, runs.seed, sample_s=Ts or None)
    sensor_bias = np.stack([runs.attitude_bias, runs.gyro_bias], axis=1)  # (n_runs, 2) [rad, rad/s]
    dist = trim = None
    trim_pts = np.zeros(t.size)
    if scenario.disturbances:
        shift = float(runs.time_shift_s[0]) if np.all(runs.time_shift_s == runs.time_shift_s[0]) else 0.0
        if shift == 0.0 and np.any(runs.time_shift_s != 0.0):
            warnings.append("the disturbance moment follows the nominal trajectory time (the runs' time shifts "
                            "differ)")
        t_plant = tf_steps + shift
        d_pts = disturbance_moment(scenario, db.at(np.clip(t_plant, db.t_s[0], db.t_s[-1])), t,
                                   source=project.source,
                                   at=lambda lag: db.at(np.clip(t_plant - lag, db.t_s[0], db.t_s[-1])))
        inv = trim_nozzle(model0, 1.0)  # 1/M_eff at each segment's first and last step
        m_eff = _per_step(segs, 1.0 / inv[:n_seg], 1.0 / inv[n_seg:])
        trim_pts = d_pts / np.append(m_eff, m_eff[-1])
        dist, trim = d_pts[None, :], trim_pts[None, :]

    # ---- limits --------------------------------------------------------------------------
    lim = project.max_deflection_rad
    rate_lim = act.max_rate if has_act else np.inf
    backlash = act.backlash if has_act else 0.0
    dead = act.dead_zone if has_act else 0.0
    rate_dt = rate_lim * dt

    # ---- recording -----------------------------------------------------------------------
    if record_step_s is None:
        rec_every = 1 if n_runs * n_steps <= 4_000_000 else max(1, int(round(0.01 / dt)))
    else:
        rec_every = max(1, int(round(record_step_s / dt)))
    rec_idx = np.arange(0, n_steps + 1, rec_every)
    n_rec = rec_idx.size
    rec = {name: np.zeros((n_runs, n_rec)) for name in SIGNALS}
    r_theta, r_alpha, r_cmd, r_noz = (np.zeros((n_rec, n_runs)) for _ in range(4))
    r_meas = np.zeros((n_rec, n_runs, 2))
    online = rec_every > 1

    # ---- first command and controller state (gains of t0, sensors at rest) ----------------
    if sampled:  # tick at t0, sensors at rest
        u0 = np.zeros((n_runs, 3))
        u0[:, 0] = theta_ref[0]
        xc, u_c = ctrl.step(ctrl.initial_state(n_runs), u0, 0)
    else:
        xc = np.zeros((n_runs, cu[0].Phi0.shape[-1]))
        u_c = cu[0].Cn[seg_of_step[0], 0] * (gains[0, 0] * theta_ref[0]) + np.zeros(n_runs)  # Df·KP·θref
    rec["theta_ref"][:] = theta_ref[rec_idx][None, :]
    if alpha_w is not None:
        rec["alpha_wind"][:] = np.broadcast_to(alpha_w[:, rec_idx], (n_runs, n_rec))
    r_cmd[0] = u_c

    loop = StepLoop(
        segment_blocks=segment_blocks, shared=shared, seg_of_step=seg_of_step, n_steps=n_steps, t=t,
        controller=cu, gains=gains, theta_ref=theta_ref, alpha_w=alpha_w, dist=dist, trim=trim, faults=faults,
        sensor_bias=sensor_bias, n_d=n_d, f_d=f_d, pad=pad, u_c=u_c, xc=xc, nx=nx,
        opts=dict(has_act=has_act, has_rate=bool(np.isfinite(rate_lim)), sampled=sampled, m_tick=m_tick,
                  nonlinear=backlash > 0 or dead > 0, online=online, rec_every=rec_every, i_theta=i_theta,
                  i_alpha=i_alpha, check_every=64, lim=lim, rate_lim=rate_lim, rate_dt=rate_dt,
                  backlash=backlash, dead=dead, theta_div=THETA_DIVERGED_RAD),
        rec=(r_theta, r_alpha, r_meas, r_cmd, r_noz), progress=progress,
        shared_blocks=p_shared if shared else None, blend_every=segs.every, digital=ctrl)
    if engine == "numba":
        max_beta, max_rate, max_dyn, sat_steps, diverged, diverged_at, div_idx = _kernel_loop(loop)
    else:
        from .reference import reference_loop

        max_beta, max_rate, max_dyn, sat_steps, diverged, diverged_at, div_idx = reference_loop(loop)
    if progress is not None:
        progress(1.0)
    rec["theta"][:] = r_theta.T
    rec["alpha_total"][:] = r_alpha.T + (alpha_w[:, rec_idx] if alpha_w is not None else 0.0)
    rec["theta_meas"][:] = r_meas[:, :, 0].T
    rec["rate_meas"][:] = r_meas[:, :, 1].T
    rec["command"][:] = r_cmd.T
    rec["nozzle"][:] = r_noz.T
    for r in np.nonzero(diverged)[0]:  # hold the last finite values after a divergence
        i0 = int(div_idx[r])
        for name, arr in rec.items():
            if name not in ("theta_ref", "alpha_wind"):
                arr[r, i0 + 1:] = arr[r, i0]
        warnings.append(f"run {r}: diverged at t = {diverged_at[r]:g} s (|θ| > "
                        f"{np.rad2deg(THETA_DIVERGED_RAD):.0f}° or non-finite state)")
    if not online:
        noz = rec["nozzle"]
        max_beta = np.max(np.abs(noz), axis=1)
        max_rate = np.max(np.abs(np.diff(noz, axis=1)), axis=1, initial=0.0) / (dt * rec_every)
        max_dyn = np.max(np.abs(noz - trim_pts[rec_idx][None, :]), axis=1)
    else:
        max_rate = max_rate / dt
        if trim is None:
            max_dyn = max_beta
    return SimulationResult(
        scenario=scenario, t_s=t[rec_idx], signals=rec, max_nozzle=max_beta,
        max_nozzle_rate=max_rate, time_saturated=sat_steps * dt, diverged=diverged,
        diverged_at=diverged_at, q_dyn=q_dyn_steps[rec_idx], dt=dt, nozzle_limit=lim, runs=runs,
        warnings=tuple(dict.fromkeys(warnings)), trim_nozzle=trim_pts[rec_idx], max_dynamic_nozzle=max_dyn,
        n_segments=segs.n,
    )
