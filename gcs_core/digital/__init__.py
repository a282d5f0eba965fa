"""The digital flight controller: one discretisation, shared by the simulator, the sampled-data
analysis and the exports (``docs/digital-controller.md``).

* :mod:`.spec`: the project's ``controller`` key → :class:`DigitalControllerSpec` (period,
  discretisation per block, prewarping, integrator form, compute delay, anti-alias filters).
* :mod:`.sections`: first/second-order sections, Tustin (prewarped), ZOH and matched
  discretisation vectorised over instants, Direct Form II transposed state-space.
* :mod:`.controller`: the PI + rate law and its sections at n rows (:class:`DigitalController`),
  its difference equations (``step``) and matrices (``statespace``, ``loop_statespace``), gains
  per sample (:func:`gains_at_samples`).
* :mod:`.plant`: the plant seen by the sampler, Z{ZOH·G·e^{−sτ}} with a fractional delay
  (:func:`discretize_plant_zoh`), and the anti-alias filters as a continuous block.
"""

from .controller import (CONTROLLER_INPUTS, INTEGRATOR_FEEDTHROUGH, DigitalController, SampledGains,
                         build_digital_controller, gains_at_samples)
from .plant import (ZOHDelayParts, anti_alias_statespace, augmented_zoh_statespace, discretize_plant_zoh,
                    zoh_delay_parts)
from .sections import (METHODS, ContinuousSection, DiscreteSection, c2d_matched, c2d_tustin, c2d_zoh,
                       discretize_section, lowpass_section, notch_section)
from .spec import (BLOCKS, CENTRE_PARAMETER, CONTROLLER_KEYS, INTEGRATOR_FORMS, SENSORS, AntiAliasSpec,
                   DigitalControllerSpec, section_block, section_key,
                   parse_digital_controller, split_delay)
from .statespace import DiscreteStackedSS, dseries, zoh_integrals

__all__ = [
    "AntiAliasSpec", "BLOCKS", "CENTRE_PARAMETER", "CONTROLLER_INPUTS", "CONTROLLER_KEYS", "ContinuousSection", "DigitalController",
    "DigitalControllerSpec", "DiscreteSection", "DiscreteStackedSS", "INTEGRATOR_FEEDTHROUGH", "INTEGRATOR_FORMS",
    "METHODS", "SENSORS", "SampledGains", "anti_alias_statespace", "build_digital_controller", "c2d_matched",
    "c2d_tustin", "c2d_zoh", "discretize_plant_zoh", "discretize_section", "dseries", "gains_at_samples",
    "lowpass_section", "notch_section", "parse_digital_controller", "section_block", "section_key", "split_delay", "zoh_delay_parts", "ZOHDelayParts", "zoh_integrals",
]
