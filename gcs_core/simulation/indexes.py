"""Performance indexes of a simulated scenario and their verdicts (paper section 4.3).

Step indexes follow python-control's ``step_info`` definitions, with the final value taken as
the commanded step amplitude A (the attitude the loop must reach):

* rise time: time from 10 % to 90 % of A (first crossings, linearly interpolated);
* overshoot [%]: 100·(max θ − A)/A after the step, 0 when θ never exceeds A;
* settling time: time after the step at which θ last leaves the ±2 % band around A
  (measured from the step; NaN when the run ends outside the band);
* max attitude error: max |θref − θ| over the run; for a step it is taken from the end of the
  rise (first 90 % crossing) on, since the error right after the step is the step itself.

Nozzle budget (``simulation/disturbance.py``): ``trim_nozzle_deg`` is the trim nozzle angle
β_trim(t) (the steady deflection that balances the scenario's disturbance moment) at the instant
``trim_nozzle_at_s`` where |β_trim| is largest; ``max_dynamic_nozzle_deg`` = max |β(t) − β_trim(t)|
(every step), the largest excursion around the trim; ``nozzle_budget_deg`` = β_max − max |β_trim|
− max |β − β_trim|, what is left of the position limit β_max for everything else.  It is a lower
bound of β_max − max |β| (triangle inequality), 0 or less when the budget is spent.  Without
disturbances β_trim = 0 and the budget is β_max − max |β|.

Verdicts compare with ``project.requirements``: ``rise_time_s`` = [t_min, t_max] (t_min < t_R <
t_max), ``overshoot_pct`` (≤), ``settling_time_s`` (≤), ``nozzle_max_deg`` (max |β| ≤ the
requirement and the position limit not reached; default requirement: the actuator limit),
``max_attitude_error_deg`` (≤); a diverged run fails everything.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["StepIndexes", "step_indexes", "performance", "scenario_performance", "overall_pass"]


@dataclass(frozen=True)
class StepIndexes:
    """rise_time [s], overshoot [%], settling_time [s] (NaN when not reached/settled)."""

    rise_time: float
    overshoot: float
    settling_time: float
    t90: float


def _first_crossing(t, y, level):
    """First time y ≥ level (linear interpolation), NaN if never."""
    above = np.nonzero(y >= level)[0]
    if above.size == 0:
        return np.nan
    i = int(above[0])
    if i == 0:
        return float(t[0])
    y0, y1 = y[i - 1], y[i]
    return float(t[i - 1] + (level - y0) / (y1 - y0) * (t[i] - t[i - 1]))


def step_indexes(t, y, amplitude, start=0.0, band=0.02) -> StepIndexes:
    """Step indexes of the response ``y`` to a step of ``amplitude`` at ``start`` (same units)."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    keep = t >= start - 1e-12
    t, y = t[keep] - start, y[keep]
    if amplitude == 0 or t.size < 2:
        return StepIndexes(np.nan, np.nan, np.nan, np.nan)
    yn = y / amplitude  # normalised, target 1
    t10 = _first_crossing(t, yn, 0.1)
    t90 = _first_crossing(t, yn, 0.9)
    rise = t90 - t10
    overshoot = max(0.0, 100.0 * (float(np.max(yn)) - 1.0))
    outside = np.nonzero(np.abs(yn - 1.0) >= band)[0]
    if outside.size == 0:
        settling = float(t[0])
    elif outside[-1] == t.size - 1:
        settling = np.nan
    else:
        i = int(outside[-1])
        # interpolate the last exit from the band between samples i and i+1
        e0, e1 = abs(yn[i] - 1.0) - band, abs(yn[i + 1] - 1.0) - band
        frac = e0 / (e0 - e1) if e0 != e1 else 0.0
        settling = float(t[i] + frac * (t[i + 1] - t[i]))
    return StepIndexes(float(rise), float(overshoot), settling, float(t90))


def _num(x):
    x = float(x)
    return None if not np.isfinite(x) else x


def performance(sim, run: int = 0, requirements=None) -> dict:
    """The ``performance.json`` entry of one run of a :class:`~.simulator.SimulationResult`."""
    sc = sim.scenario
    t = sim.t_s
    theta = sim["theta"][run]
    ref = sim["theta_ref"][run]
    diverged = bool(sim.diverged[run])
    out = {"scenario": sc.name, "reference": sc.reference.kind,
           "frozen_time_s": sc.frozen_time, "t_start_s": sc.t0, "t_end_s": sc.t1, "dt_s": sim.dt}
    err = np.abs(ref - theta)
    si = None
    if sc.reference.kind == "step":
        si = step_indexes(t, theta, sc.reference.amplitude, sc.reference.start)
        out.update(rise_time_s=_num(si.rise_time), overshoot_pct=_num(si.overshoot),
                   settling_time_s=_num(si.settling_time))
        if np.isfinite(si.t90):
            err = err[t >= sc.reference.start + si.t90]
    else:
        out.update(rise_time_s=None, overshoot_pct=None, settling_time_s=None)
    out["max_attitude_error_deg"] = float(np.rad2deg(np.max(err))) if err.size else 0.0
    out["max_nozzle_deg"] = float(np.rad2deg(sim.max_nozzle[run]))
    out["max_nozzle_rate_deg_s"] = float(np.rad2deg(sim.max_nozzle_rate[run]))
    out["saturated"] = bool(sim.time_saturated[run] > 0)
    out["time_saturated_s"] = float(sim.time_saturated[run])
    out.update(nozzle_budget(sim, run))
    if sc.wind.any:
        qa = sim.q_dyn * sim["alpha_total"][run]
        out["max_q_alpha"] = float(np.max(np.abs(qa)))
    out["diverged"] = diverged
    out["diverged_at_s"] = _num(sim.diverged_at[run])
    out["verdict"] = verdicts(out, requirements, sim.nozzle_limit)
    out["pass"] = all(v["pass"] for v in out["verdict"].values()) and not diverged
    return out


def nozzle_budget(sim, run: int = 0) -> dict:
    """``trim_nozzle_deg``, ``trim_nozzle_at_s``, ``max_dynamic_nozzle_deg``, ``nozzle_budget_deg``
    of one run (module docstring)."""
    trim = sim.trim_nozzle if sim.trim_nozzle is not None else np.zeros(sim.t_s.size)
    i = int(np.argmax(np.abs(trim)))
    dyn = sim.max_dynamic_nozzle[run] if sim.max_dynamic_nozzle is not None else sim.max_nozzle[run]
    return {"trim_nozzle_deg": float(np.rad2deg(trim[i])),
            "trim_nozzle_at_s": float(sim.t_s[i]) if trim[i] != 0 else None,
            "max_dynamic_nozzle_deg": float(np.rad2deg(dyn)),
            "nozzle_budget_deg": float(np.rad2deg(sim.nozzle_limit - abs(trim[i]) - dyn))}


def verdicts(idx: dict, req, nozzle_limit: float) -> dict:
    """Verdict per requirement: ``{name: {"value", "required", "pass"}}``."""
    v = {}
    div = idx["diverged"]
    if req is None:
        from ..project.model import Requirements

        req = Requirements()
    if idx.get("rise_time_s", None) is not None or (req.rise_time_s and idx["reference"] == "step"):
        if req.rise_time_s:
            tr = idx["rise_time_s"]
            lo, hi = req.rise_time_s
            v["rise_time_s"] = {"value": tr, "required": [lo, hi],
                                "pass": bool(tr is not None and lo < tr < hi and not div)}
    if idx["reference"] == "step" and req.overshoot_pct is not None:
        os_ = idx["overshoot_pct"]
        v["overshoot_pct"] = {"value": os_, "required": req.overshoot_pct,
                              "pass": bool(os_ is not None and os_ <= req.overshoot_pct and not div)}
    if idx["reference"] == "step" and req.settling_time_s is not None:
        ts = idx["settling_time_s"]
        v["settling_time_s"] = {"value": ts, "required": req.settling_time_s,
                                "pass": bool(ts is not None and ts <= req.settling_time_s and not div)}
    noz_req = req.nozzle_max_deg if req.nozzle_max_deg is not None else float(np.rad2deg(nozzle_limit))
    v["nozzle_max_deg"] = {"value": idx["max_nozzle_deg"], "required": noz_req,
                           "pass": bool(idx["max_nozzle_deg"] <= noz_req + 1e-9 and not idx["saturated"]
                                        and not div)}
    if req.max_attitude_error_deg is not None:
        e = idx["max_attitude_error_deg"]
        v["max_attitude_error_deg"] = {"value": e, "required": req.max_attitude_error_deg,
                                       "pass": bool(e <= req.max_attitude_error_deg and not div)}
    v["stable"] = {"value": not div, "required": True, "pass": not div}
    return v


def scenario_performance(sims, requirements=None) -> dict:
    """``performance.json`` content for several scenarios (run 0 of each): scenarios + overall pass."""
    entries = [performance(s, 0, requirements) for s in sims]
    return {"scenarios": entries, "pass": overall_pass(entries)}


def overall_pass(entries) -> bool:
    return bool(all(e["pass"] for e in entries))
