"""The simulator's sampled controller: the difference equations of :mod:`gcs_core.digital` at the
controller ticks (``docs/digital-controller.md``, ``docs/simulation.md`` § sampled controller).

With ``controller.sample_s`` = T the flight software runs at t_j = t₀ + j·T (scenario axis): the
gains of the gain table at the tick's flight time (:func:`~gcs_core.digital.gains_at_samples`,
the design's integrator-off windows giving the edges), the filter chain of the flight-software
rule (:func:`gcs_core.model.filters.filter_chain`, nominal time) at the same instant, both
discretised by :func:`~gcs_core.digital.build_digital_controller` row by row.  The simulator's
integration step divides T (and, when it can, the total delay τ_c + τ_a), so the ticks fall on
steps and the held command enters the delay line as an exact staircase.
"""

from __future__ import annotations

import numpy as np

from ..digital.controller import DigitalController, build_digital_controller, chain_arguments, gains_at_samples
from ..digital.spec import DigitalControllerSpec, parse_digital_controller
from ..design.gains import integrator_windows
from ..model.filters import filter_chain

__all__ = ["digital_spec", "steps_per_period", "sampled_controller"]

#: Longest search for a step that divides both the period and the delay: at most this many
#: times the steps of the scenario's own dt per period.
MAX_REFINE = 4


def digital_spec(project) -> DigitalControllerSpec | None:
    """The project's parsed ``controller`` key (None: a continuous controller)."""
    return parse_digital_controller(project.data.get("controller"), project.source)


def steps_per_period(sample_s: float, delay_s: float, dt_s: float) -> int:
    """Steps m per controller period T (dt = T/m ≤ ``dt_s``): the smallest m ≥ ⌈T/dt_s⌉ (up to
    :data:`MAX_REFINE` times it) for which the delay ``delay_s`` [s] is a whole number of steps,
    else ⌈T/dt_s⌉ (the delay is then rounded to the step, with a warning)."""
    m0 = max(1, int(np.ceil(sample_s / dt_s - 1e-9)))
    r = delay_s / sample_s
    for m in range(m0, MAX_REFINE * m0 + 1):
        if abs(r * m - np.rint(r * m)) < 1e-6:
            return m
    return m0


def sampled_controller(design_result, spec: DigitalControllerSpec, t_flight_ticks) -> DigitalController:
    """The discrete controller with one row per tick, at flight times ``t_flight_ticks`` [s]
    (nominal time: a time-shifted plant keeps the flight software's schedule).

    Chain: PI + rate → the project's filter sections in list order; KP, KD interpolated, KI
    between the rows where the integrator is on, the flag from the windows
    (:func:`gains_at_samples`)."""
    g = design_result.gains
    tf = np.asarray(t_flight_ticks, float)
    gs = gains_at_samples(g.t_s, g.KP, g.KI, g.KD, g.integrator_on, tf,
                          off_windows=integrator_windows(design_result))
    db = design_result.database
    chain = filter_chain(design_result.project, db.at(np.clip(tf, db.t_s[0], db.t_s[-1])))
    return build_digital_controller(spec, gs.KP, gs.KI, gs.KD, gs.integrator_on, t_s=tf, **chain_arguments(chain))
