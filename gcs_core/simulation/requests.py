"""The runs of a performance request (the app's Performance tab, and a report built on a Dask
worker from the same request): frozen-instant responses to a step or a ramp, then project
scenarios by name, each parsed into a :class:`~.scenario.Scenario`.

The request is plain data (numbers, the reference kind, scenario names), so a worker rebuilds
exactly the runs the server simulated from the project it re-validated.
"""

from __future__ import annotations

import math

from ..errors import InputError
from .scenario import parse_scenario

__all__ = ["REFERENCES", "performance_scenarios"]

#: The references of a frozen-instant response.
REFERENCES = ("step", "ramp")


def performance_scenarios(project, instants=(), reference: str = "step", amplitude_deg: float = 1.0,
                          duration_s: float = 5.0, scenarios=()) -> list:
    """``(kind, scenario, key)`` of every run: one frozen-instant response per flight time of
    ``instants`` [s] (``reference`` "step" of ``amplitude_deg`` [deg] or "ramp" of that rate
    [deg/s], lasting ``duration_s`` [s]; kind "instant"), then the project scenarios named in
    ``scenarios`` (kind "flight", or "instant" for a frozen-time one).  ``key`` names the
    request's field in an error."""
    if reference not in REFERENCES:
        raise InputError("the reference is 'step' or 'ramp'", key="reference")
    amplitude_deg, duration_s = float(amplitude_deg), float(duration_s)
    if not math.isfinite(amplitude_deg):
        raise InputError("must be a finite number", key="amplitude [deg]")
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise InputError("must be > 0", key="duration [s]")
    specs = []
    for t in instants:
        t = float(t)
        if not math.isfinite(t):
            raise InputError("must be a finite number", key="instants [s]")
        ref = ({"type": "step", "amplitude_deg": amplitude_deg} if reference == "step"
               else {"type": "ramp", "rate_deg_s": amplitude_deg})
        specs.append(("instant", {"name": f"{reference} at t = {t:g} s", "reference": ref,
                                  "frozen_time_s": t, "duration_s": duration_s}, "duration [s]"))
    by_name = {sc["name"]: sc for sc in project.scenarios}
    for name in scenarios:
        if name not in by_name:
            raise InputError(f"no scenario '{name}' in the project", key="key 'scenarios'")
        sc = by_name[name]
        specs.append(("flight" if "frozen_time_s" not in sc else "instant", sc, f"scenario '{name}'"))
    return [(kind, parse_scenario(spec, project.source, f"scenarios[{spec['name']}]"), key)
            for kind, spec, key in specs]
