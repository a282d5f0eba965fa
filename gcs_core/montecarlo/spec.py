"""The ``montecarlo`` section of a project: run count, seed, chunking and the dispersions.

Every run's random numbers come from its own generator ``numpy.random.default_rng([seed, run, 0])``
(and its turbulence / sensor-noise seed from ``default_rng([seed, run, 1])``), so a run's inputs
depend only on (seed, run index): never on the chunk size, the number of workers or the order in
which chunks finish.  Each dispersion takes a fixed position in :data:`DISPERSIONS` and uses the
uniform number drawn at that position (inverse-CDF sampling), so enabling or removing one
dispersion does not change the values drawn for the others.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr, ndtri

from ..errors import InputError

__all__ = ["Distribution", "Dispersion", "MonteCarloSpec", "DISPERSIONS", "parse_spec", "sample_runs",
           "run_seeds", "DEFAULTS", "SUGGESTED_DISPERSIONS", "montecarlo_settings"]

#: JSON key → (RunSet field, "factor" | "offset", SI conversion of the project value, CSV column).
#: Factors are dimensionless multipliers (nominal mean 1); offsets are added (nominal mean 0) and
#: are given in the unit of the key's suffix (s, deg/s, deg).
DISPERSIONS = {
    "M_alpha": ("M_alpha_scale", "factor", 1.0, "M_alpha_factor"),
    "M_beta": ("M_beta_scale", "factor", 1.0, "M_beta_factor"),
    "M_q": ("M_q_scale", "factor", 1.0, "M_q_factor"),
    "Z_alpha": ("Z_alpha_scale", "factor", 1.0, "Z_alpha_factor"),
    "Z_beta": ("Z_beta_scale", "factor", 1.0, "Z_beta_factor"),
    "bend_omega": ("bend_omega_scale", "factor", 1.0, "bend_omega_factor"),
    "bend_zeta": ("bend_zeta_scale", "factor", 1.0, "bend_zeta_factor"),
    "actuator_omega": ("actuator_omega_scale", "factor", 1.0, "actuator_omega_factor"),
    "actuator_delay": ("actuator_delay_scale", "factor", 1.0, "actuator_delay_factor"),
    "time_shift_s": ("time_shift_s", "offset", 1.0, "time_shift_s"),
    "wind_profile": ("wind_scale", "factor", 1.0, "wind_profile_factor"),
    "gust_speed": ("gust_scale", "factor", 1.0, "gust_speed_factor"),
    "gust_time_s": ("gust_shift_s", "offset", 1.0, "gust_time_s"),
    "fault_scale": ("fault_scale", "factor", 1.0, "fault_factor"),
    "gyro_bias_deg_s": ("gyro_bias", "offset", np.pi / 180.0, "gyro_bias_deg_s"),
    "attitude_bias_deg": ("attitude_bias", "offset", np.pi / 180.0, "attitude_bias_deg"),
}

#: Defaults of the ``montecarlo`` keys.  There is no default dispersion: a project without
#: ``montecarlo.dispersions`` runs the nominal plant in every run (only the turbulence and
#: sensor-noise seeds differ), in the CLI and in the app alike.
DEFAULTS = {"runs": 100, "seed": 0, "chunk_size": 25, "scenario": None, "confidence": 0.95,
            "stability": True, "record_step_s": 0.01}

#: A starting set of dispersions that a user may add to a project that has none (the app offers
#: it): the Mα and Mβ factors normal, σ 5 %, truncated at ±2σ (±10 %).  Never applied implicitly.
SUGGESTED_DISPERSIONS = {"M_alpha": {"dist": "normal", "sigma": 0.05, "truncate_sigma": 2.0},
                         "M_beta": {"dist": "normal", "sigma": 0.05, "truncate_sigma": 2.0}}


@dataclass(frozen=True)
class Distribution:
    """``kind`` "normal" (``mean``, ``sigma``, optional ``truncate_sigma`` k: drawn within
    mean ± k·σ) or "uniform" (``low``, ``high``), in the unit of the dispersion's key."""

    kind: str
    mean: float = 0.0
    sigma: float = 0.0
    low: float = 0.0
    high: float = 0.0
    truncate_sigma: float | None = None

    def from_uniform(self, u) -> np.ndarray:
        """Inverse CDF: the values for uniform numbers ``u`` in [0, 1)."""
        u = np.clip(np.asarray(u, dtype=float), 1e-16, 1.0 - 1e-16)
        if self.kind == "uniform":
            return self.low + u * (self.high - self.low)
        if self.truncate_sigma is not None:
            a, b = ndtr(-self.truncate_sigma), ndtr(self.truncate_sigma)
            u = a + u * (b - a)
        return self.mean + self.sigma * ndtri(u)

    def support(self) -> tuple[float, float]:
        """(lowest, highest) value a draw can take: the bounds of :meth:`from_uniform` over its
        whole (clipped) input range."""
        lo, hi = self.from_uniform(np.array([0.0, 1.0]))
        return float(lo), float(hi)

    @property
    def expected_mean(self) -> float:
        return 0.5 * (self.low + self.high) if self.kind == "uniform" else self.mean

    @property
    def expected_std(self) -> float:
        """σ of the distribution (truncated normal included)."""
        if self.kind == "uniform":
            return (self.high - self.low) / np.sqrt(12.0)
        k = self.truncate_sigma
        if k is None:
            return self.sigma
        phi = np.exp(-0.5 * k * k) / np.sqrt(2 * np.pi)
        z = ndtr(k) - ndtr(-k)
        return self.sigma * np.sqrt(1.0 - 2.0 * k * phi / z)

    def to_dict(self) -> dict:
        if self.kind == "uniform":
            return {"dist": "uniform", "low": self.low, "high": self.high}
        d = {"dist": "normal", "mean": self.mean, "sigma": self.sigma}
        if self.truncate_sigma is not None:
            d["truncate_sigma"] = self.truncate_sigma
        return d


@dataclass(frozen=True)
class Dispersion:
    """One dispersed quantity: its JSON ``key``, position in :data:`DISPERSIONS`, distribution."""

    key: str
    position: int
    dist: Distribution

    @property
    def field(self) -> str:
        return DISPERSIONS[self.key][0]

    @property
    def kind(self) -> str:
        return DISPERSIONS[self.key][1]

    @property
    def column(self) -> str:
        return DISPERSIONS[self.key][3]


@dataclass(frozen=True)
class MonteCarloSpec:
    """The parsed ``montecarlo`` section (with command-line overrides applied).

    ``runs`` number of runs; ``seed`` master seed; ``chunk_size`` runs per task; ``scenario``
    the scenario name (None: the first full-flight one); ``confidence`` level of the
    probability intervals; ``stability`` compute the dispersed margins; ``record_step_s``
    spacing of the recorded histories [s] (fixed so that the results never depend on the batch
    size); ``dispersions`` in :data:`DISPERSIONS` order.
    """

    runs: int
    seed: int
    chunk_size: int
    scenario: str | None
    confidence: float
    stability: bool
    record_step_s: float
    dispersions: tuple[Dispersion, ...]

    @property
    def n_chunks(self) -> int:
        return -(-self.runs // self.chunk_size)

    def chunk_bounds(self, chunk: int) -> tuple[int, int]:
        """[start, stop) run indices of ``chunk``."""
        start = chunk * self.chunk_size
        return start, min(start + self.chunk_size, self.runs)

    def to_dict(self) -> dict:
        """The ``montecarlo`` JSON content (plain data, what workers receive)."""
        return {"runs": self.runs, "seed": self.seed, "chunk_size": self.chunk_size,
                "scenario": self.scenario, "confidence": self.confidence, "stability": self.stability,
                "record_step_s": self.record_step_s,
                "dispersions": {d.key: d.dist.to_dict() for d in self.dispersions}}


def _dist(d: dict, key: str, kind: str, source: str) -> Distribution:
    where = f"key 'montecarlo.dispersions.{key}'"
    if d["dist"] == "uniform":
        lo, hi = float(d["low"]), float(d["high"])
        if not hi >= lo:
            raise InputError(f"uniform bounds need low ≤ high (got {lo:g}, {hi:g})", source=source, key=where)
        if kind == "factor" and lo < 0:
            raise InputError(f"a factor cannot be negative (low = {lo:g})", source=source, key=where)
        return Distribution("uniform", low=lo, high=hi)
    mean = float(d.get("mean", 1.0 if kind == "factor" else 0.0))
    k = d.get("truncate_sigma")
    return Distribution("normal", mean=mean, sigma=float(d["sigma"]), truncate_sigma=None if k is None else float(k))


def montecarlo_settings(project, **overrides) -> dict:
    """The ``montecarlo`` settings of a project: :data:`DEFAULTS`, then the project's section, then
    the ``overrides`` (runs, seed, chunk_size, scenario, …) that are not None.  ``dispersions`` is
    the project's (``{}`` when it has none).  The one rule of ``gcs montecarlo`` and of the app."""
    raw = copy.deepcopy(DEFAULTS)
    raw.update(copy.deepcopy(project.data.get("montecarlo") or {}))
    raw.update({k: v for k, v in overrides.items() if v is not None})
    raw["dispersions"] = raw.get("dispersions") or {}
    return raw


def parse_spec(project, **overrides) -> MonteCarloSpec:
    """The :class:`MonteCarloSpec` of :func:`montecarlo_settings` (``overrides`` replace the
    project's values when not None)."""
    raw = montecarlo_settings(project, **overrides)
    src = project.source
    for k in ("runs", "chunk_size"):
        if int(raw[k]) < 1:
            raise InputError(f"must be ≥ 1 (got {raw[k]})", source=src, key=f"key 'montecarlo.{k}'")
    if int(raw["seed"]) < 0:
        raise InputError(f"must be ≥ 0 (got {raw['seed']})", source=src, key="key 'montecarlo.seed'")
    disp = raw["dispersions"]
    unknown = sorted(set(disp) - set(DISPERSIONS))
    if unknown:
        raise InputError(f"unknown dispersion(s) {unknown}; valid: {', '.join(DISPERSIONS)}", source=src,
                         key="key 'montecarlo.dispersions'")
    items = tuple(Dispersion(k, i, _dist(disp[k], k, DISPERSIONS[k][1], src))
                  for i, k in enumerate(DISPERSIONS) if k in disp)
    return MonteCarloSpec(runs=int(raw["runs"]), seed=int(raw["seed"]), chunk_size=int(raw["chunk_size"]),
                          scenario=raw.get("scenario"), confidence=float(raw["confidence"]),
                          stability=bool(raw["stability"]), record_step_s=float(raw["record_step_s"]),
                          dispersions=items)


def run_seeds(seed: int, runs) -> np.ndarray:
    """The turbulence / sensor-noise seed of each run (int64), from ``default_rng([seed, run, 1])``."""
    return np.array([np.random.default_rng([seed, int(r), 1]).integers(0, 2**31 - 1) for r in runs],
                    dtype=np.int64)


def sample_runs(spec: MonteCarloSpec, runs) -> dict:
    """Dispersion key → values (len(runs),) in the project's units (factors, s, deg/s, deg)."""
    runs = np.atleast_1d(np.asarray(runs, dtype=np.int64))
    n = len(DISPERSIONS)
    u = np.stack([np.random.default_rng([spec.seed, int(r), 0]).random(n) for r in runs]) if runs.size \
        else np.zeros((0, n))
    out = {}
    for d in spec.dispersions:
        v = d.dist.from_uniform(u[:, d.position])
        out[d.key] = np.maximum(v, 0.0) if d.kind == "factor" else v
    return out
