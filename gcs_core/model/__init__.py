"""The detailed loop of the paper's Fig. 1, per flight instant (``docs/loop-model.md``).

* :func:`build_loop_model` gathers every per-instant parameter (plant, bending, notch,
  gains) and the constant components (actuator, delay, gyro) into a :class:`LoopModel`.
* :func:`open_loop_response` evaluates L(jω) with the exact delay e^(−jωτ), vectorised
  over instants × frequencies (closed-form transfer functions, no state-space solve).
* :func:`open_loop_statespace` assembles the stacked state-space open loop
  (delay as a Padé approximant), one state order for the whole flight.

The loop is broken at the actuator input u; the closed loop is u = −y, 1 + L(s) = 0.
"""

from .loop import LoopModel, build_loop_model, loop_model_from_design
from .frequency import open_loop_response, plant_responses
from .statespace import (StackedSS, closed_loop_matrix, open_loop_statespace, pade_coefficients,
                         plant_statespace)

__all__ = [
    "LoopModel",
    "build_loop_model",
    "loop_model_from_design",
    "open_loop_response",
    "plant_responses",
    "StackedSS",
    "closed_loop_matrix",
    "open_loop_statespace",
    "pade_coefficients",
    "plant_statespace",
]
