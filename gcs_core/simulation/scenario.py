"""Scenarios of the time-domain evaluation (GCS step 4), parsed from the project's ``scenarios``.

Every time inside a scenario (``reference.start_s``, ``reference.program`` times, the gust's
``at_s``, a fault's ``from_s``, the thrust variant's and the disturbances' ``t0_s``/``t1_s``) is on
the scenario's time axis: **flight time** for a ``t_start_s``/``t_end_s`` scenario, **time since the start**
(0 … ``duration_s``) for a frozen-time scenario.  Values are converted to SI units and
radians here; the project file keeps degrees.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..tables import did_you_mean

__all__ = ["Reference", "GustSpec", "ProfileSpec", "DrydenSpec", "WindSpec", "FaultSpec",
           "ThrustVariant", "DisturbanceSpec", "Scenario", "parse_scenario", "parse_scenarios",
           "DEFAULT_DT_S", "DISTURBANCE_KEYS", "NOISE_DENSITY_KEYS"]

#: Default integration step [s]: 500 Hz, 25 steps per period of a 20 Hz bending mode.
DEFAULT_DT_S = 0.002


@dataclass(frozen=True)
class Reference:
    """θref(t): ``kind`` step | ramp | program | none; ``amplitude`` [rad], ``rate`` [rad/s],
    ``start`` [s, scenario axis]; ``program`` (k, 2) of (t [s], θ [rad]), linear in between.
    A ramp rises at ``rate`` from ``start`` and holds at ``amplitude`` when one is given."""

    kind: str
    amplitude: float = 0.0
    rate: float = 0.0
    start: float = 0.0
    program: np.ndarray | None = None

    def __call__(self, t) -> np.ndarray:
        """θref [rad] at times ``t`` [s]."""
        t = np.asarray(t, dtype=float)
        if self.kind == "step":
            return np.where(t >= self.start, self.amplitude, 0.0)
        if self.kind == "ramp":
            r = self.rate * np.maximum(t - self.start, 0.0)
            if self.amplitude:
                r = np.sign(self.amplitude) * np.minimum(np.abs(r), abs(self.amplitude))
            return r
        if self.kind == "program":
            p = self.program
            return np.interp(t, p[:, 0], p[:, 1])
        return np.zeros_like(t)


@dataclass(frozen=True)
class GustSpec:
    """1-cosine gust v(x) = (Vm/2)(1 − cos(πx/dm)), 0 ≤ x ≤ 2dm, x = ∫U dt since ``at``.
    ``speed`` Vm [m/s], ``half_length`` dm [m], ``at`` [s, scenario axis]."""

    speed: float
    half_length: float
    at: float


@dataclass(frozen=True)
class ProfileSpec:
    """Synthetic scalar wind profile over altitude [m/s, m] (see :mod:`.wind`)."""

    peak: float
    peak_altitude: float = 12000.0
    width: float = 4000.0
    surface: float = 0.0


@dataclass(frozen=True)
class DrydenSpec:
    """Dryden turbulence (MIL-HDBK-1797 forming filter): ``seed``, ``intensity`` σ [m/s],
    ``length`` L [m]."""

    seed: int
    intensity: float = 2.0
    length: float = 266.7  # 875 ft


@dataclass(frozen=True)
class WindSpec:
    profile: ProfileSpec | None = None
    gust: GustSpec | None = None
    dryden: DrydenSpec | None = None

    @property
    def any(self) -> bool:
        return any(x is not None for x in (self.profile, self.gust, self.dryden))


@dataclass(frozen=True)
class FaultSpec:
    """A sensor fault from ``start`` [s, scenario axis] on.

    ``sensor`` rate_gyro | attitude; ``kind`` and the unit of ``value`` (SI):

    * bias: added constant [rad/s for the gyro, rad for attitude];
    * drift: added value·(t − start) [rad/s² or rad/s];
    * scale: reading × (1 + value) [fraction];
    * noise: added white Gaussian noise, one independent sample per sensor sample held until
      the next (``sample_s`` [s] the sensor period, or ``None``: the controller period, else the
      integration step), given either as ``value`` = σ per sensor sample [rad/s or rad] or as
      ``density`` = the one-sided amplitude spectral density √S₁ [rad/s/√Hz or rad/√Hz], then
      σ = density·√(1/(2·sample_s)) (``docs/simulation.md``);
    * stuck: the reading holds the value it had at ``start`` (``value`` unused).
    """

    sensor: str
    kind: str
    value: float = 0.0
    start: float = 0.0
    seed: int = 0
    density: float | None = None
    sample_s: float | None = None


@dataclass(frozen=True)
class ThrustVariant:
    """Mβ multiplied by ``M_beta_scale`` over [t0, t1] [s, scenario axis]; the gains stay nominal."""

    M_beta_scale: float
    t0: float = -np.inf
    t1: float = np.inf


#: Valid keys (besides ``kind``, ``t0_s``, ``t1_s``) of each disturbance kind: (required, optional).
DISTURBANCE_KEYS = {
    "thrust_misalignment": ((), ("angle_deg", "offset_m")),
    "cg_offset": (("offset_m",), ()),
    "booster_imbalance": (("arm_m", "t0_s", "t1_s"), ("fraction", "lag_s", "share")),
}
#: The noise-density key of each sensor (one-sided amplitude spectral density).
NOISE_DENSITY_KEYS = {"rate_gyro": "noise_density_deg_s_rthz", "attitude": "noise_density_deg_rthz"}


@dataclass(frozen=True)
class DisturbanceSpec:
    """A disturbance moment over [t0, t1] [s, scenario axis] (``simulation/disturbance.py``).

    ``kind`` one of :data:`DISTURBANCE_KEYS`: ``thrust_misalignment`` (``angle`` ε [rad] of the
    steering thrust, same sense as the nozzle deflection β, and ``offset`` d [m] of its line),
    ``cg_offset`` (``offset`` y [m] of the c.g. off the thrust axis), ``booster_imbalance``
    (``arm`` r [m], the lateral position of the stronger thrust line, and either ``fraction``
    ΔT/T of the thrust column, or ``lag`` [s]: a booster group producing ``share`` of the thrust
    column whose tail-off lags the others by ``lag``).  Lateral offsets are positive toward the
    side a positive θ turns the nose to.
    """

    kind: str
    angle: float = 0.0
    offset: float = 0.0
    fraction: float = 0.0
    arm: float = 0.0
    lag: float = 0.0
    share: float = 1.0
    t0: float = -np.inf
    t1: float = np.inf


@dataclass(frozen=True)
class Scenario:
    """One scenario, SI units.

    ``t0``/``t1`` bound the scenario's time axis [s].  ``frozen_time`` is ``None`` for a
    time-varying run (flight time, coefficients and gains follow the flight) or the instant
    whose parameters are held (the axis is then 0 … duration).  ``dt`` is the integration step.
    """

    name: str
    reference: Reference
    t0: float
    t1: float
    frozen_time: float | None = None
    dt: float = DEFAULT_DT_S
    wind: WindSpec = field(default_factory=WindSpec)
    faults: tuple[FaultSpec, ...] = ()
    thrust_variant: ThrustVariant | None = None
    disturbances: tuple[DisturbanceSpec, ...] = ()

    @property
    def frozen(self) -> bool:
        return self.frozen_time is not None

    @property
    def duration(self) -> float:
        return self.t1 - self.t0

    def flight_time(self, t) -> np.ndarray:
        """Flight time [s] whose parameters apply at scenario time ``t``."""
        t = np.asarray(t, dtype=float)
        return np.full_like(t, self.frozen_time) if self.frozen else t


def _deg(x):
    return float(np.deg2rad(x))


_FAULT_UNIT = {  # project value (deg, deg/s, …) → SI factor
    "bias": np.pi / 180.0, "drift": np.pi / 180.0, "noise": np.pi / 180.0, "scale": 1.0, "stuck": 1.0,
}


def parse_scenario(sc: dict, source: str = "project", key: str = "scenarios[0]") -> Scenario:
    """A :class:`Scenario` from one entry of the project's ``scenarios`` list (already schema-valid)."""
    r = sc["reference"]
    kind = r["type"]
    prog = None
    if kind == "program":
        if not r.get("program"):
            raise InputError("a 'program' reference needs 'program': [[t_s, theta_deg], …]",
                             source=source, key=f"key '{key}.reference.program'")
        prog = np.asarray(r["program"], dtype=float)
        if np.any(np.diff(prog[:, 0]) <= 0):
            raise InputError("program times must be strictly increasing", source=source,
                             key=f"key '{key}.reference.program'")
        prog[:, 1] = np.deg2rad(prog[:, 1])
    if kind == "ramp" and "rate_deg_s" not in r:
        raise InputError("a 'ramp' reference needs 'rate_deg_s'", source=source,
                         key=f"key '{key}.reference.rate_deg_s'")
    if kind == "step" and "amplitude_deg" not in r:
        raise InputError("a 'step' reference needs 'amplitude_deg'", source=source,
                         key=f"key '{key}.reference.amplitude_deg'")
    if "frozen_time_s" in sc:
        frozen, t0, t1 = float(sc["frozen_time_s"]), 0.0, float(sc["duration_s"])
    else:
        frozen, t0, t1 = None, float(sc["t_start_s"]), float(sc["t_end_s"])
    ref = Reference(kind, _deg(r.get("amplitude_deg", 0.0)), _deg(r.get("rate_deg_s", 0.0)),
                    float(r.get("start_s", t0)), prog)
    w = sc.get("wind") or {}
    wind = WindSpec(
        profile=ProfileSpec(float(w["profile"]["peak_mps"]),
                            float(w["profile"].get("peak_altitude_m", 12000.0)),
                            float(w["profile"].get("width_m", 4000.0)),
                            float(w["profile"].get("surface_mps", 0.0))) if "profile" in w else None,
        gust=GustSpec(float(w["gust"]["speed_mps"]), float(w["gust"]["half_length_m"]),
                      float(w["gust"]["at_s"])) if "gust" in w else None,
        dryden=DrydenSpec(int(w["dryden"]["seed"]), float(w["dryden"].get("intensity_mps", 2.0)),
                          float(w["dryden"].get("length_m", 266.7))) if "dryden" in w else None,
    )
    faults = tuple(_parse_fault(f, i, t0, source, key) for i, f in enumerate(sc.get("sensor_faults", [])))
    tv = sc.get("thrust_variant")
    thrust = None if tv is None else ThrustVariant(float(tv["M_beta_scale"]), float(tv.get("t0_s", -np.inf)),
                                                   float(tv.get("t1_s", np.inf)))
    dist = tuple(_parse_disturbance(d, j, source, key) for j, d in enumerate(sc.get("disturbances", [])))
    return Scenario(name=sc["name"], reference=ref, t0=t0, t1=t1, frozen_time=frozen,
                    dt=float(sc.get("dt_s", DEFAULT_DT_S)), wind=wind, faults=faults,
                    thrust_variant=thrust, disturbances=dist)


def _parse_fault(f: dict, i: int, t0: float, source: str, key: str) -> FaultSpec:
    """One ``sensor_faults`` entry (schema-valid) → :class:`FaultSpec`, SI units."""
    k = f"{key}.sensor_faults[{i}]"
    kind, sensor = f["kind"], f["sensor"]
    start, seed = float(f.get("from_s", t0)), int(f.get("seed", i))
    density_keys = [d for d in NOISE_DENSITY_KEYS.values() if d in f]
    if kind != "noise":
        extra = density_keys + (["sample_hz"] if "sample_hz" in f else [])
        if extra:
            raise InputError(f"only a 'noise' fault takes '{extra[0]}'", source=source, key=f"key '{k}.{extra[0]}'")
        if kind != "stuck" and "value" not in f:
            raise InputError(f"a '{kind}' fault needs 'value'", source=source, key=f"key '{k}.value'")
        return FaultSpec(sensor, kind, float(f.get("value", 0.0)) * _FAULT_UNIT[kind], start, seed)
    own = NOISE_DENSITY_KEYS[sensor]
    for d in density_keys:
        if d != own:
            raise InputError(f"the {sensor} noise density is '{own}'", source=source, key=f"key '{k}.{d}'")
    sample_s = None
    if "sample_hz" in f:
        hz = f["sample_hz"]
        if not (isinstance(hz, (int, float)) and not isinstance(hz, bool) and np.isfinite(hz) and hz > 0):
            raise InputError(f"must be a sensor rate > 0 Hz, got {hz!r}", source=source, key=f"key '{k}.sample_hz'")
        sample_s = 1.0 / float(hz)
    if ("value" in f) == (own in f):
        raise InputError(f"a 'noise' fault needs exactly one of '{own}' (one-sided noise density) or 'value' "
                         "(σ per sensor sample, with 'sample_hz')", source=source, key=f"key '{k}'")
    if own in f:
        nd = float(f[own])
        if not (np.isfinite(nd) and nd >= 0):
            raise InputError(f"a noise density must be ≥ 0, got {f[own]!r}", source=source, key=f"key '{k}.{own}'")
        return FaultSpec(sensor, kind, 0.0, start, seed, density=nd * _FAULT_UNIT[kind], sample_s=sample_s)
    if sample_s is None:
        raise InputError("'value' is σ per sensor sample: give the sensor rate 'sample_hz' (or a noise density "
                         f"'{own}')", source=source, key=f"key '{k}.sample_hz'")
    sigma = float(f["value"])
    if not (np.isfinite(sigma) and sigma >= 0):
        raise InputError(f"σ per sample must be ≥ 0, got {f['value']!r}", source=source, key=f"key '{k}.value'")
    return FaultSpec(sensor, kind, sigma * _FAULT_UNIT[kind], start, seed, sample_s=sample_s)


def _parse_disturbance(d: dict, j: int, source: str, key: str) -> DisturbanceSpec:
    """One ``disturbances`` entry → :class:`DisturbanceSpec` (SI units)."""
    k = f"{key}.disturbances[{j}]"
    kind = d.get("kind")
    if kind not in DISTURBANCE_KEYS:
        raise InputError(f"unknown disturbance kind {kind!r}{did_you_mean(str(kind), DISTURBANCE_KEYS)}; valid "
                         "kinds are " + ", ".join(DISTURBANCE_KEYS), source=source, key=f"key '{k}.kind'")
    required, optional = DISTURBANCE_KEYS[kind]
    valid = ("kind",) + required + optional + tuple(w for w in ("t0_s", "t1_s") if w not in required)
    for name in d:
        if name not in valid:
            raise InputError(f"a '{kind}' disturbance takes {', '.join(valid[1:])}{did_you_mean(name, valid)}",
                             source=source, key=f"key '{k}.{name}'")
    for name in required:
        if name not in d:
            raise InputError(f"a '{kind}' disturbance needs '{name}'", source=source, key=f"key '{k}.{name}'")
    num = {}
    for name in valid[1:]:
        if name in d:
            v = d[name]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise InputError(f"must be a finite number, got {v!r}", source=source, key=f"key '{k}.{name}'")
            num[name] = float(v)
    if kind == "booster_imbalance":
        if ("fraction" in d) == ("lag_s" in d):
            raise InputError("a 'booster_imbalance' needs exactly one of 'fraction' (ΔT/T) or 'lag_s' (a "
                             "tail-off lag, with 'share')", source=source, key=f"key '{k}'")
        if "share" in d and "lag_s" not in d:
            raise InputError("'share' goes with 'lag_s'", source=source, key=f"key '{k}.share'")
        if num.get("lag_s", 0.0) < 0 or not 0 < num.get("share", 1.0) <= 1:
            bad = "lag_s" if num.get("lag_s", 0.0) < 0 else "share"
            raise InputError("must be ≥ 0" if bad == "lag_s" else "must be in (0, 1]", source=source,
                             key=f"key '{k}.{bad}'")
    t0, t1 = num.get("t0_s", -np.inf), num.get("t1_s", np.inf)
    if not t1 > t0:
        raise InputError(f"the window ends at {t1:g} s, before it starts ({t0:g} s)", source=source,
                         key=f"key '{k}.t1_s'")
    return DisturbanceSpec(kind, angle=float(np.deg2rad(num.get("angle_deg", 0.0))), offset=num.get("offset_m", 0.0),
                           fraction=num.get("fraction", 0.0), arm=num.get("arm_m", 0.0), lag=num.get("lag_s", 0.0),
                           share=num.get("share", 1.0), t0=t0, t1=t1)



def parse_scenarios(project) -> tuple[Scenario, ...]:
    """Every scenario of a :class:`~gcs_core.project.Project`, checked against its database range
    later by the simulator."""
    return tuple(parse_scenario(sc, project.source, f"scenarios[{i}]")
                 for i, sc in enumerate(project.scenarios))
