"""Sensor faults on the rate gyro (its output ω_m) and the attitude sensor (θ_m).

A :class:`FaultPlan` is built once per simulation from the scenario's :class:`FaultSpec` list:
the additive part (bias, drift, noise) is precomputed on the time grid, the state-dependent part
(scale factor, stuck output) is applied by :meth:`FaultPlan.read` at each step.  Reading order:
``reading = true·(1 + scale) + bias + drift·(t − from) + noise``; a stuck sensor then holds the
reading it gave at its ``from`` time.

Noise is one independent Gaussian sample per *sensor* sample, held until the next one, so the
signal does not depend on the integration step: with the sensor period T_s (the fault's
``sample_s``, else the controller period, else the step) the samples are drawn from the fault's
own random stream, sample j covering [from + j·T_s, from + (j + 1)·T_s).  Given a one-sided
noise density N (√S₁, e.g. rad/s/√Hz) the per-sample σ is N·√(1/(2·T_s)): the held sequence
then has the one-sided PSD S₁·sinc²(f·T_s) ≈ S₁ below the sensor's Nyquist frequency and its
integral is a random walk of variance (S₁/2)·t whatever T_s (``docs/simulation.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .scenario import FaultSpec

__all__ = ["FaultPlan", "fault_plan", "noise_sigma", "SENSORS"]

SENSORS = ("attitude", "rate_gyro")


@dataclass
class FaultPlan:
    """Per-sensor fault signals on the step grid (index 0 … n_steps).

    ``additive[s]`` (1 or n_runs, n_steps + 1) or ``None``; ``scale[s]`` (1 or n_runs,) factor and
    ``scale_from[s]`` step index; ``stuck_from[s]`` step index or ``None``.  ``held`` keeps the
    stuck readings.
    """

    additive: dict
    scale: dict
    scale_from: dict
    stuck_from: dict
    held: dict

    @property
    def active(self) -> bool:
        return any(v is not None for d in (self.additive, self.scale, self.stuck_from) for v in d.values())

    def read(self, k: int, sensor: str, true):
        """The faulty reading of ``sensor`` at step ``k`` from the true value(s) ``true`` (n_runs,)
        (the numpy reference loop; the compiled kernel does the same per run)."""
        out = true
        sc = self.scale[sensor]
        if sc is not None and k >= self.scale_from[sensor]:
            out = out * (1.0 + sc)
        add = self.additive[sensor]
        if add is not None:
            out = out + add[:, k]
        ks = self.stuck_from[sensor]
        if ks is not None and k >= ks:
            if k == ks or sensor not in self.held:
                self.held[sensor] = np.array(np.broadcast_to(out, np.shape(true)), dtype=float)
            out = self.held[sensor]
        return out


def noise_sigma(f: FaultSpec, sample_s: float) -> float:
    """σ per sensor sample [rad or rad/s] of a noise fault sampled every ``sample_s`` [s]: its
    ``value``, or N·√(1/(2·sample_s)) for a one-sided noise density N."""
    return float(f.value) if f.density is None else float(f.density) / np.sqrt(2.0 * sample_s)


def fault_plan(faults: tuple[FaultSpec, ...], t, fault_scale=1.0, run_seeds=None,
               sample_s: float | None = None) -> FaultPlan:
    """Build the plan on the step times ``t`` (n_steps + 1,) [s, scenario axis].

    ``fault_scale`` (scalar or (n_runs,)) multiplies every fault value; ``run_seeds`` (n_runs,) makes the
    noise of each run independent (seed = fault seed, run seed).  ``sample_s`` [s] is the noise
    period of a fault that gives none (the controller period; default the step of ``t``).
    """
    t = np.asarray(t, dtype=float)
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    scale_r = np.atleast_1d(np.asarray(fault_scale, dtype=float))
    additive = {s: None for s in SENSORS}
    scale = {s: None for s in SENSORS}
    scale_from = {s: 0 for s in SENSORS}
    stuck = {s: None for s in SENSORS}
    for f in faults:
        k0 = int(np.searchsorted(t, f.start - 1e-12))
        on = (t >= f.start - 1e-12)[None, :]
        if f.kind in ("bias", "drift", "noise"):
            if f.kind == "bias":
                sig = np.where(on, f.value, 0.0) * scale_r[:, None]
            elif f.kind == "drift":
                sig = np.where(on, f.value * (t - f.start), 0.0) * scale_r[:, None]
            else:
                Ts = f.sample_s or sample_s or dt
                if Ts < dt * (1.0 - 1e-9):
                    raise InputError(f"the {f.sensor} noise is sampled at {1.0 / Ts:g} Hz, above the integration "
                                     f"rate {1.0 / dt:g} Hz: lower dt_s or sample_hz", key="key 'sample_hz'")
                j = np.floor(np.maximum(t - f.start, 0.0) / Ts + 1e-9).astype(np.int64)
                seeds = np.zeros(1, int) if run_seeds is None else np.atleast_1d(run_seeds)
                n_rows = max(seeds.size, scale_r.size)
                seeds = np.broadcast_to(seeds, (n_rows,))
                noise = np.stack([np.random.default_rng([f.seed, int(s), 7]).standard_normal(int(j[-1]) + 1)[j]
                                  for s in seeds])
                sig = np.where(on, noise, 0.0) * (noise_sigma(f, Ts) * scale_r[:, None])
            prev = additive[f.sensor]
            additive[f.sensor] = sig if prev is None else prev + sig
        elif f.kind == "scale":
            val = f.value * scale_r
            scale[f.sensor] = val if scale[f.sensor] is None else (1 + scale[f.sensor]) * (1 + val) - 1
            scale_from[f.sensor] = max(scale_from[f.sensor], k0) if scale[f.sensor] is not None else k0
        elif f.kind == "stuck":
            stuck[f.sensor] = k0 if stuck[f.sensor] is None else min(stuck[f.sensor], k0)
    return FaultPlan(additive, scale, scale_from, stuck, {})
