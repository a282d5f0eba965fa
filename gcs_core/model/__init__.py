"""The detailed loop of the paper's Fig. 1, per flight instant (``docs/stability.md`` § the loop as implemented).

* :func:`build_loop_model` gathers every per-instant parameter (plant, bending, filter chain,
  gains) and the constant components (actuator, delay, gyro) into a :class:`LoopModel`;
  :func:`shifted_loop_model` is the one rule for time shifts and dispersions (the flight
  software on nominal time and nominal data, the vehicle at t + Δt), and
  :func:`filter_chain` the chain of filter sections the flight software applies
  (:class:`FilterChain`; constants, time tables, mode tracking, scheduled database columns).
* :func:`rigid_polynomials` gives the rigid plant θ/β (Eq. 1 or Eq. 2) as per-instant
  polynomial coefficients: the single source of those coefficients for every other path.
* :func:`open_loop_response` evaluates L(jω) with the exact delay e^(−jωτ), vectorised
  over instants × frequencies (closed-form transfer functions, no state-space solve).
* :func:`open_loop_statespace` assembles the stacked state-space open loop
  (delay as a Padé approximant), one state order for the whole flight.

The loop is broken at the actuator input u; the closed loop is u = −y, 1 + L(s) = 0.
"""

from .filters import (SECTION_TYPES, FilterChain, TunableParameter, chain_response, filter_chain,
                      tunable_parameters, with_parameters)
from .loop import LoopModel, build_loop_model, loop_model_from_design, shifted_loop_model
from .frequency import open_loop_response, plant_responses
from .rigid import rigid_polynomials
from .statespace import (StackedSS, closed_loop_matrix, open_loop_statespace, pade_coefficients,
                         plant_statespace)

__all__ = [
    "LoopModel",
    "build_loop_model",
    "loop_model_from_design",
    "shifted_loop_model",
    "SECTION_TYPES",
    "FilterChain",
    "TunableParameter",
    "chain_response",
    "filter_chain",
    "tunable_parameters",
    "with_parameters",
    "open_loop_response",
    "plant_responses",
    "rigid_polynomials",
    "StackedSS",
    "closed_loop_matrix",
    "open_loop_statespace",
    "pade_coefficients",
    "plant_statespace",
]
