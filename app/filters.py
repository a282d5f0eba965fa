"""What the Filters tab needs to edit a project's filter chain (``docs/app.md``, "Filters").

The chain itself, its checks and its response are the core's (``gcs_core.model.filters``:
``filter_chain``, ``chain_response``, ``with_parameters``); this module only describes the
sections for the widgets: which scalar parameters a type has, in which form a parameter is given
(constant, tunable, scheduled, tracking a bending mode), its dotted key, the default section of a
type, and the bending-mode bands drawn on the Bode plot.
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass

import numpy as np

from gcs_core.errors import InputError
from gcs_core.model.filters import SECTION_TYPES, filter_chain
from gcs_core.stability.flex_dispersion import mode_frequency_ranges

__all__ = ["SECTION_TYPES", "PARAMETERS", "ParamView", "param_views", "default_section", "set_tune_range",
           "check_chain", "mode_bands", "COLUMN_SUFFIX"]

#: The scalar parameters of each section type: (key in the section, label, is a frequency).
PARAMETERS: dict[str, tuple[tuple[str, str, bool], ...]] = {
    "notch": (("omega_rad_s", "ω [rad/s]", True), ("zeta_zero", "ζ zero", False),
              ("zeta_pole", "ζ pole", False)),
    "lowpass": (("omega_rad_s", "ω [rad/s]", True), ("zeta", "ζ", False)),
    "lead_lag": (("omega_zero_rad_s", "ω zero [rad/s]", True), ("omega_pole_rad_s", "ω pole [rad/s]", True)),
    "biquad": (),
}
#: The database column that overrides a parameter at every instant is ``<name>_<suffix>``.
COLUMN_SUFFIX = {"omega_rad_s": "omega", "zeta_zero": "zeta_zero", "zeta_pole": "zeta_pole", "zeta": "zeta",
                 "omega_zero_rad_s": "omega_zero", "omega_pole_rad_s": "omega_pole"}
#: The slider range of a damping ratio (log10) and of a tracking ratio (log10).
ZETA_LOG_RANGE = (-3.0, 0.5)
RATIO_LOG_RANGE = (-0.5, 0.5)
FREQ_LOG_RANGE = (-1.0, 3.0)


@dataclass(frozen=True)
class ParamView:
    """One scalar parameter of a section as the widgets show it.

    ``form``: ``"constant"`` (a number, or ``{"value": …}`` with a ``tune`` range), ``"tracked"``
    (``ratio``·ωᵢ(t) of bending mode ``mode``), or ``"scheduled"`` (a time table: no slider).
    ``key`` is the dotted key of the number a slider moves (``filters[0].zeta_pole``, or
    ``filters[0].omega_rad_s.ratio`` when tracked); ``value`` that number; ``tune`` its
    (min, max) or None; ``log_range`` the slider's log10 range; ``column`` the database column
    that overrides the parameter, when the database has it."""

    section: int
    param: str
    label: str
    frequency: bool
    form: str
    key: str
    value: float | None
    tune: tuple[float, float] | None
    mode: int | None = None
    fallback_rad_s: float | None = None
    column: str | None = None

    @property
    def log_range(self) -> tuple[float, float]:
        if self.form == "tracked":
            return RATIO_LOG_RANGE
        return FREQ_LOG_RANGE if self.frequency else ZETA_LOG_RANGE

    @property
    def slider_label(self) -> str:
        if self.form == "tracked":
            return f"{self.label.split(' [')[0]} = ratio · ω{self.mode}(t), ratio"
        return self.label


def _leaf(node) -> tuple[float | None, tuple[float, float] | None]:
    """(value, tune range) of a number or ``{"value": …, "tune": {…}}``."""
    if isinstance(node, dict) and "value" in node:
        t = node.get("tune")
        return float(node["value"]), ((float(t["min"]), float(t["max"])) if t else None)
    if isinstance(node, (int, float)) and not isinstance(node, bool):
        return float(node), None
    return None, None


def param_views(filters: list, coefficients=None) -> list[list[ParamView]]:
    """The :class:`ParamView` of every scalar parameter of every section (``filters``: the
    project's list); ``coefficients`` (a table) names the overriding database columns."""
    out = []
    for i, sec in enumerate(filters):
        views = []
        for p, label, freq in PARAMETERS.get(sec.get("type"), ()):
            node = sec.get(p)
            col = f"{sec.get('name')}_{COLUMN_SUFFIX[p]}"
            col = col if coefficients is not None and col in coefficients else None
            key = f"filters[{i}].{p}"
            if isinstance(node, dict) and "track_mode" in node:
                v, t = _leaf(node.get("ratio", 1.0))
                fb = node.get("fallback_rad_s")
                views.append(ParamView(i, p, label, freq, "tracked", key + ".ratio", v, t, int(node["track_mode"]),
                                       float(fb) if fb is not None else None, col))
            elif isinstance(node, dict) and "table" in node:
                views.append(ParamView(i, p, label, freq, "scheduled", key, None, None, column=col))
            else:
                v, t = _leaf(node)
                views.append(ParamView(i, p, label, freq, "constant", key, v, t, column=col))
        out.append(views)
    return out


_KEY_RE = re.compile(r"filters\[(\d+)\]\.([a-z_]+)(\.ratio)?\Z")


def set_tune_range(filters: list, key: str, bounds: tuple[float, float] | None) -> list:
    """A copy of ``filters`` where the number at ``key`` carries the ``tune`` range ``bounds``
    = (min, max), or is a plain number again (``None``).  The range is checked by the core when
    the project is parsed (min < max, the value inside)."""
    m = _KEY_RE.match(key)
    if m is None:
        raise InputError("not a filter parameter", key=key)
    i, p, ratio = int(m.group(1)), m.group(2), bool(m.group(3))
    filters = copy.deepcopy(filters)
    if not 0 <= i < len(filters) or p not in filters[i]:
        raise InputError("no such filter parameter", key=key)
    holder, name = (filters[i][p], "ratio") if ratio else (filters[i], p)
    value, _ = _leaf(holder.get(name, 1.0) if ratio else holder[name])
    if value is None:
        raise InputError("a scheduled parameter cannot be tuned; give it a constant value first", key=key)
    holder[name] = value if bounds is None else {"value": value, "tune": {"min": float(bounds[0]),
                                                                          "max": float(bounds[1])}}
    return filters


def default_section(section_type: str, filters: list, coefficients=None) -> dict:
    """A new section of ``section_type`` with a unique name ``<type><n>``: a notch centred on the
    first bending mode's mean frequency (30 rad/s without one), a lowpass at 60 rad/s, a mild
    lead–lag (10 → 20 rad/s), a unity biquad."""
    if section_type not in SECTION_TYPES:
        raise InputError(f"unknown section type '{section_type}'; valid types: {', '.join(SECTION_TYPES)}",
                         key=f"filters[{len(filters)}].type")
    names = {f.get("name") for f in filters}
    n = len(filters) + 1
    while f"{section_type}{n}" in names:
        n += 1
    sec = {"type": section_type, "name": f"{section_type}{n}"}
    w1 = 30.0
    if coefficients is not None and "bend1_omega" in coefficients:
        w1 = float(f"{float(np.mean(coefficients['bend1_omega'])):.4g}")
    if section_type == "notch":
        sec.update(omega_rad_s=w1, zeta_zero=0.05, zeta_pole=0.5)
    elif section_type == "lowpass":
        sec.update(omega_rad_s=60.0, zeta=0.7)
    elif section_type == "lead_lag":
        sec.update(omega_zero_rad_s=10.0, omega_pole_rad_s=20.0)
    else:
        sec.update(num=[0.0, 0.0, 1.0], den=[0.0, 0.0, 1.0])
    return sec


def check_chain(project, coefficients) -> None:
    """The checks of a filter chain that need the database and the controller: tracked modes
    the database must have, and with a sampled controller every section's centre frequency
    below Nyquist (``DigitalControllerSpec.check_nyquist_above``, key ``filters[k].omega_rad_s``,
    first time).  Raises the core's ``InputError``."""
    from gcs_core.digital.controller import chain_arguments

    chain = filter_chain(project, coefficients)
    spec = project.digital_controller
    if chain is None or spec is None:
        return
    args = chain_arguments(chain)  # the sections, blocks and keys the sampled controller discretises
    for sec, block, key in zip(args["filters"], args["filter_blocks"], args["filter_keys"]):
        spec.check_nyquist_above(sec.centre_rad_s, key, chain.t_s, what=f"the {block} frequency")


def mode_bands(coefficients, mode_dispersions=()):
    """The bending modes' frequency ranges of ``coefficients`` (the schedule grid) widened by their
    ``analysis.mode_dispersions`` boxes: :func:`gcs_core.stability.flex_dispersion.mode_frequency_ranges`."""
    w = np.column_stack([np.asarray(coefficients[f"bend{j}_omega"], float)
                         for j in range(1, coefficients.n_bending + 1)] or [np.zeros((coefficients.t_s.size, 0))])
    return mode_frequency_ranges(w, mode_dispersions)
