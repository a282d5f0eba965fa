"""The digital controller of a project: the ``controller`` key, parsed and checked.

::

    "controller": {
        "sample_s": 0.02,                    # period T [s]; null = continuous controller
        "discretization": "tustin",          # or {"controller": …, "notch": …, "filters": …}
        "prewarp_rad_s": null,               # null/"centre", "none", a number, or per block
        "compute_delay_s": 0.004,            # sampling → command output, 0 ≤ delay ≤ T
        "integrator": "tustin",              # forward_euler | backward_euler | tustin
        "anti_alias": {"rate_gyro": {"omega_rad_s": 60, "zeta": 0.7},
                       "attitude": {"omega_rad_s": 80}}
    }

Every bad value raises a one-line :class:`~gcs_core.errors.InputError` naming the key.  See
``docs/digital-controller.md`` for what each key means.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np

from ..errors import InputError
from ..tables import did_you_mean
from .sections import METHODS, ContinuousSection, DiscreteSection, discretize_section, lowpass_section

__all__ = ["DigitalControllerSpec", "AntiAliasSpec", "parse_digital_controller", "describe_controller",
           "split_delay", "section_block", "section_key", "BLOCKS", "CENTRE_PARAMETER",
           "INTEGRATOR_FORMS", "SENSORS", "CONTROLLER_KEYS"]

#: Blocks that ``discretization`` may name.  A filter section of the project's chain
#: (``filters``) is discretised by the "notch" block when its type is ``notch`` and by the
#: "filters" block otherwise (:func:`section_block`).
BLOCKS = ("controller", "notch", "filters")
#: The parameter a section's centre frequency comes from, per section type (for error keys).
CENTRE_PARAMETER = {"notch": "omega_rad_s", "lowpass": "omega_rad_s", "lead_lag": "omega_pole_rad_s",
                    "biquad": "den"}
#: Blocks that Tustin prewarping applies to (the integrator has its own ``integrator`` form).
PREWARP_BLOCKS = ("notch", "filters")
#: Forms of the discrete integrator.
INTEGRATOR_FORMS = ("forward_euler", "backward_euler", "tustin")
#: Sensors that may have a continuous anti-alias filter in front of the sampler.
SENSORS = ("rate_gyro", "attitude")
#: Keys of the project's ``controller`` object.
CONTROLLER_KEYS = ("sample_s", "discretization", "prewarp_rad_s", "compute_delay_s", "integrator", "anti_alias")
#: The integrator form each controller discretisation gives 1/s: Tustin → Tustin; ZOH (step
#: invariant) → T/(z − 1) = forward Euler; matched (pole z = 1, the zero at infinity at z = −1,
#: low-frequency gain matched) → (T/2)(z + 1)/(z − 1) = Tustin.
DEFAULT_INTEGRATOR = {"tustin": "tustin", "zoh": "forward_euler", "matched": "tustin"}


def section_block(section_type: str) -> str:
    """The ``discretization``/``prewarp_rad_s`` block of a filter section of type
    ``section_type``: "notch" for a notch, "filters" for every other type."""
    return "notch" if section_type == "notch" else "filters"


def section_key(index: int, section_type: str) -> str:
    """The error key of section ``index`` (0-based) of the project's ``filters`` where its centre
    frequency is out of range: ``key 'filters[i].omega_rad_s'`` (``omega_pole_rad_s`` of a
    lead-lag, ``den`` of a biquad)."""
    return f"key 'filters[{index}].{CENTRE_PARAMETER.get(section_type, 'omega_rad_s')}'"


def split_delay(delay_s: float, sample_s: float) -> tuple[int, float]:
    """τ = (d + f)·T with d ≥ 0 an integer and 0 ≤ f < 1; f within 1e-9 of 0 or 1 snaps to a whole
    number of samples."""
    r = float(delay_s) / float(sample_s)
    d = int(np.floor(r + 1e-9))
    f = r - d
    return d, (0.0 if abs(f) < 1e-9 else f)


@dataclass(frozen=True)
class AntiAliasSpec:
    """Continuous low-pass in front of a sampler: ω²/(s² + 2ζω s + ω²), or ω/(s + ω) when
    ``zeta`` is None.  ``omega_rad_s`` [rad/s]."""

    omega_rad_s: float
    zeta: float | None = None

    @property
    def order(self) -> int:
        return 1 if self.zeta is None else 2

    def section(self, n: int = 1, name: str = "anti_alias") -> ContinuousSection:
        """The filter as a continuous section at n instants (for its transfer function, response)."""
        return lowpass_section(np.full(n, self.omega_rad_s), None if self.zeta is None else np.full(n, self.zeta),
                               name=name)

    def transfer_function(self) -> tuple[np.ndarray, np.ndarray]:
        """(num, den), descending powers of s."""
        w = self.omega_rad_s
        if self.zeta is None:
            return np.array([w]), np.array([1.0, w])
        return np.array([w * w]), np.array([1.0, 2.0 * self.zeta * w, w * w])


@dataclass(frozen=True)
class DigitalControllerSpec:
    """The parsed ``controller`` key of a project with a sampled controller.

    ``sample_s`` T [s]; ``methods`` block → "tustin" | "zoh" | "matched" for every block of
    :data:`BLOCKS`; ``prewarp`` block → "centre" (the section's own frequency), None (plain
    bilinear) or a frequency [rad/s], for the blocks of :data:`PREWARP_BLOCKS`; ``integrator`` the
    integrator form; ``compute_delay_s`` [s]; ``anti_alias`` sensor → :class:`AntiAliasSpec`;
    ``source`` the file name used in errors.
    """

    sample_s: float
    methods: Mapping[str, str] = field(default_factory=lambda: MappingProxyType(dict.fromkeys(BLOCKS, "tustin")))
    prewarp: Mapping[str, object] = field(default_factory=lambda: MappingProxyType(dict.fromkeys(PREWARP_BLOCKS,
                                                                                                 "centre")))
    integrator: str = "tustin"
    compute_delay_s: float = 0.0
    anti_alias: Mapping[str, AntiAliasSpec] = field(default_factory=lambda: MappingProxyType({}))
    source: str = "project"

    def __hash__(self):  # the mappings are read-only views: hash their items (usable as a cache key)
        return hash((self.sample_s, tuple(self.methods.items()), tuple(self.prewarp.items()), self.integrator,
                     self.compute_delay_s, tuple(self.anti_alias.items()), self.source))

    @property
    def nyquist_rad_s(self) -> float:
        """π/T [rad/s]."""
        return float(np.pi / self.sample_s)

    def check_nyquist_above(self, omega_rad_s, key: str, t_s=None, what: str = "the frequency") -> None:
        """Raise an :class:`InputError` naming ``key`` (and the first offending time of ``t_s``)
        where ``omega_rad_s`` (scalar or (n,)) is not below the Nyquist frequency π/T.

        The stability analysis calls it with the rigid crossover frequencies; :meth:`discretize`
        with each section's centre frequency.
        """
        w = np.atleast_1d(np.asarray(omega_rad_s, float))
        bad = ~(w < self.nyquist_rad_s)
        if np.any(bad):
            i = int(np.argmax(bad))
            t = None if t_s is None else float(np.atleast_1d(t_s)[i])
            raise InputError(f"{what} {w[i]:.7g} rad/s is at or above the controller's Nyquist frequency "
                             f"π/T = {self.nyquist_rad_s:.7g} rad/s (T = {self.sample_s * 1e3:.7g} ms)",
                             source=self.source, key=key, time_s=t)

    def discretize(self, section: ContinuousSection, block: str, key: str, t_s=None) -> DiscreteSection:
        """``section`` discretised with this block's method and prewarp ("notch" or "filters"),
        after checking that its centre frequency is below Nyquist (error names ``key``)."""
        if block not in PREWARP_BLOCKS:
            raise ValueError(f"block must be one of {PREWARP_BLOCKS}, got {block!r}")
        self.check_nyquist_above(section.centre_rad_s, key, t_s, what=f"the {block} frequency")
        return discretize_section(section, self.sample_s, self.methods[block], self.prewarp[block])


# ---- parsing ------------------------------------------------------------------------------
def _err(msg, source, key):
    return InputError(msg, source=source, key=f"key 'controller.{key}'")


def _number(v, source, key):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise _err(f"must be a finite number, got {v!r}", source, key)
    return float(v)


def _choice(v, valid, source, key, what):
    if not isinstance(v, str) or v not in valid:
        hint = did_you_mean(v, valid) if isinstance(v, str) else ""
        raise _err(f"unknown {what} {v!r}{hint}; valid: {', '.join(valid)}", source, key)
    return v


def _keys(d, valid, source, key):
    if not isinstance(d, dict):
        raise _err(f"must be an object with keys {', '.join(valid)}, got {d!r}", source, key)
    for k in d:
        if k not in valid:
            raise _err(f"unknown key{did_you_mean(k, valid)}; valid keys here are {', '.join(valid)}", source,
                       f"{key}.{k}")


def _prewarp(v, T, source, key):
    if v is None or v == "centre":
        return "centre"
    if v == "none":
        return None
    if isinstance(v, str):
        raise _err(f"must be a frequency [rad/s], \"centre\" or \"none\", got {v!r}", source, key)
    w = _number(v, source, key)
    if not w > 0:
        raise _err(f"must be > 0 rad/s, got {w:g}", source, key)
    if T is not None and not w < np.pi / T:
        raise _err(f"prewarping at {w:.7g} rad/s is at or above the Nyquist frequency π/T = {np.pi / T:.7g} rad/s "
                   f"(T = {T * 1e3:.7g} ms)", source, key)
    return w


def _anti_alias(d, source, key):
    _keys(d, ("omega_rad_s", "zeta"), source, key)
    if "omega_rad_s" not in d:
        raise _err("needs omega_rad_s (and zeta for a second-order filter)", source, key)
    w = _number(d["omega_rad_s"], source, f"{key}.omega_rad_s")
    if not w > 0:
        raise _err(f"must be > 0 rad/s, got {w:g}", source, f"{key}.omega_rad_s")
    z = None
    if d.get("zeta") is not None:
        z = _number(d["zeta"], source, f"{key}.zeta")
        if not z > 0:
            raise _err(f"must be > 0, got {z:g}", source, f"{key}.zeta")
    return AntiAliasSpec(w, z)


def parse_digital_controller(controller: dict | None, source: str = "project") -> DigitalControllerSpec | None:
    """Parse the project's ``controller`` dict; None for a continuous controller (no dict, or
    ``sample_s`` absent or null).  The other keys are checked in either case."""
    c = {} if controller is None else controller
    if not isinstance(c, dict):
        raise InputError(f"must be an object with keys {', '.join(CONTROLLER_KEYS)}, got {c!r}", source=source,
                         key="key 'controller'")
    for k in c:
        if k not in CONTROLLER_KEYS:
            raise InputError(f"unknown key{did_you_mean(k, CONTROLLER_KEYS)}; valid keys here are "
                             f"{', '.join(CONTROLLER_KEYS)}", source=source, key=f"key 'controller.{k}'")
    T = c.get("sample_s")
    if T is not None:
        T = _number(T, source, "sample_s")
        if not T > 0:
            raise _err(f"must be > 0 s (or null for a continuous controller), got {T:g}", source, "sample_s")

    disc = c.get("discretization", "tustin")
    if isinstance(disc, dict):
        _keys(disc, BLOCKS, source, "discretization")
        methods = {b: _choice(disc.get(b, "tustin"), METHODS, source, f"discretization.{b}", "discretization")
                   for b in BLOCKS}
    else:
        m = _choice(disc, METHODS, source, "discretization", "discretization")
        methods = dict.fromkeys(BLOCKS, m)

    pw = c.get("prewarp_rad_s")
    if isinstance(pw, dict):
        _keys(pw, PREWARP_BLOCKS, source, "prewarp_rad_s")
        prewarp = {b: _prewarp(pw.get(b), T, source, f"prewarp_rad_s.{b}") for b in PREWARP_BLOCKS}
    else:
        w = _prewarp(pw, T, source, "prewarp_rad_s")
        prewarp = dict.fromkeys(PREWARP_BLOCKS, w)

    if c.get("integrator") is None:
        integrator = DEFAULT_INTEGRATOR[methods["controller"]]
    else:
        integrator = _choice(c["integrator"], INTEGRATOR_FORMS, source, "integrator", "integrator form")

    delay = _number(c.get("compute_delay_s", 0.0), source, "compute_delay_s")
    if delay < 0:
        raise _err(f"must be ≥ 0 s, got {delay:g}", source, "compute_delay_s")
    if T is not None and delay > T * (1 + 1e-12):
        raise _err(f"{delay:g} s is longer than the sample period sample_s = {T:g} s (0 ≤ delay ≤ T)", source,
                   "compute_delay_s")

    aa = c.get("anti_alias") or {}
    _keys(aa, SENSORS, source, "anti_alias")
    anti_alias = {s: _anti_alias(v, source, f"anti_alias.{s}") for s, v in aa.items() if v is not None}

    if T is None:
        return None
    return DigitalControllerSpec(T, MappingProxyType(methods), MappingProxyType(prewarp), integrator,
                                 min(delay, T), MappingProxyType(anti_alias), source)


def describe_controller(spec: DigitalControllerSpec | None) -> str:
    """One line for summaries: ``"continuous"`` or the rate, the discretisation of each block, the
    integrator form and the computation delay (display units: ms, Hz)."""
    if spec is None:
        return "continuous (no controller.sample_s)"
    T = spec.sample_s
    methods = set(spec.methods.values())
    disc = next(iter(methods)) if len(methods) == 1 else ", ".join(f"{b} {m}" for b, m in spec.methods.items())
    aa = f", anti-alias on {', '.join(spec.anti_alias)}" if spec.anti_alias else ""
    return (f"sampled at T = {T * 1e3:g} ms ({1.0 / T:g} Hz), {disc}, integrator {spec.integrator.replace('_', ' ')}, "
            f"computation delay {spec.compute_delay_s * 1e3:g} ms{aa}")
