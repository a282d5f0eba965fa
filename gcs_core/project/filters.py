"""The project's ``filters`` key: the flight software's chain of filter sections, parsed and checked.

::

    "filters": [
        {"type": "notch", "name": "notch",
         "omega_rad_s": {"track_mode": 1, "ratio": 1.0, "fallback_rad_s": 27.0},
         "zeta_zero": 0.01, "zeta_pole": 0.5},
        {"type": "lowpass", "omega_rad_s": {"value": 60.0, "tune": {"min": 40.0, "max": 90.0}}, "zeta": 0.7},
        {"type": "lead_lag", "omega_zero_rad_s": 3.0, "omega_pole_rad_s": {"table": {"t_s": [0, 100],
                                                                                     "values": [9, 12]}}},
        {"type": "biquad", "num": [0.0, 0.0, 100.0], "den": [1.0, 14.0, 100.0]}
    ]

This module holds the typed view (:class:`SectionSpec`, :class:`ParameterSpec`), the checks a
project file alone allows (one-line :class:`~gcs_core.errors.InputError` naming
``filters[i].<param>``), and the migration of the schema_version 1 ``notch`` key.  The chain at
the flight instants (time tables, mode tracking, database columns) is built by
:func:`gcs_core.model.filters.filter_chain`.  ``docs/project-format.md`` § filters.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..tables import did_you_mean

__all__ = ["SECTION_TYPES", "SECTION_PARAMETERS", "FREQUENCY_PARAMETERS", "ParameterSpec", "SectionSpec",
           "parse_filters", "column_suffix", "CENTRE_PARAMETER", "notch_to_section", "NAME_PATTERN"]

#: Section types, in the order of ``docs/project-format.md``.
SECTION_TYPES = ("notch", "lowpass", "lead_lag", "biquad")
#: Parameters of each section type (every one required).
SECTION_PARAMETERS = {
    "notch": ("omega_rad_s", "zeta_zero", "zeta_pole"),
    "lowpass": ("omega_rad_s", "zeta"),
    "lead_lag": ("omega_zero_rad_s", "omega_pole_rad_s"),
    "biquad": ("num", "den"),
}
#: Parameters that are frequencies [rad/s]: they may track a bending mode, and are tuned on a log scale.
FREQUENCY_PARAMETERS = ("omega_rad_s", "omega_zero_rad_s", "omega_pole_rad_s")
#: The parameter that holds each type's centre frequency (``FilterChain.centre_rad_s``): the key a
#: "centre frequency at or above Nyquist" error names.
CENTRE_PARAMETER = {"notch": "omega_rad_s", "lowpass": "omega_rad_s", "lead_lag": "omega_pole_rad_s", "biquad": "den"}
#: A section name (also the prefix of its database columns).
NAME_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")

_FORMS = {"value": ("value", "tune"), "table": ("table",), "track": ("track_mode", "ratio", "fallback_rad_s")}


def column_suffix(param: str) -> str:
    """The database column suffix of a parameter: its name without the unit suffix
    (``omega_rad_s`` → ``omega``, ``omega_zero_rad_s`` → ``omega_zero``, ``zeta_zero`` as is);
    the column of section ``name`` is ``<name>_<suffix>``."""
    return param[:-len("_rad_s")] if param.endswith("_rad_s") else param


@dataclass(frozen=True)
class ParameterSpec:
    """One scalar parameter of a section.

    ``kind`` is ``"constant"`` (``value``, with ``tune`` = (min, max) when the tuner may move it),
    ``"table"`` (``t_s`` [s] strictly increasing and ``values``, linear in flight time, ends held)
    or ``"track"`` (``ratio``·ω_``mode``(t) of the nominal database, ``ratio_tune`` its range,
    ``fallback`` [rad/s] where the database has no such mode, None for none).  ``key`` is the
    dotted key used in messages (``filters[0].omega_rad_s``)."""

    key: str
    kind: str
    value: float | None = None
    tune: tuple[float, float] | None = None
    t_s: tuple[float, ...] = ()
    values: tuple[float, ...] = ()
    mode: int | None = None
    ratio: float = 1.0
    ratio_tune: tuple[float, float] | None = None
    fallback: float | None = None

    def at(self, t_s) -> np.ndarray | None:
        """The value at flight times ``t_s`` (n,) for a constant or a table; None for a tracking
        parameter (it needs the database: :func:`gcs_core.model.filters.filter_chain`)."""
        t = np.asarray(t_s, float)
        if self.kind == "constant":
            return np.full(t.shape, self.value)
        if self.kind == "table":
            return np.interp(t, self.t_s, self.values)
        return None


@dataclass(frozen=True)
class SectionSpec:
    """One section of ``filters``: ``type`` (:data:`SECTION_TYPES`), ``name`` (unique; the
    default is ``<type><index+1>``), ``params`` (parameter name → :class:`ParameterSpec`, or for a
    ``biquad`` ``num``/``den`` → a tuple [x2, x1, x0]) and ``index`` in the list."""

    type: str
    name: str
    params: dict
    index: int

    @property
    def key(self) -> str:
        return f"filters[{self.index}]"


def _err(msg, source, key):
    return InputError(msg, source=source, key=f"key '{key}'")


def _number(v, source, key) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise _err(f"must be a finite number, got {_short(v)}", source, key)
    return float(v)


def _short(v) -> str:
    import json

    try:
        txt = json.dumps(v)
    except (TypeError, ValueError):
        txt = repr(v)
    return txt if len(txt) <= 60 else txt[:57] + "..."


def _keys(d, valid, source, key, what="key"):
    for k in d:
        if k not in valid:
            raise _err(f"unknown {what}{did_you_mean(k, valid)}; valid keys here are {', '.join(valid)}", source,
                       f"{key}.{k}")


def _positive(x, source, key, what):
    if not x > 0:
        raise _err(f"{what} must be > 0, got {x:g}", source, key)
    return x


def _what(param) -> str:
    if param in FREQUENCY_PARAMETERS:
        return "a frequency [rad/s]"
    return "a damping ratio" if param.startswith("zeta") else "a value"


def _tune(t, value, source, key, positive) -> tuple[float, float]:
    if not isinstance(t, dict):
        raise _err(f"must be {{\"min\": …, \"max\": …}}, got {_short(t)}", source, key)
    _keys(t, ("min", "max"), source, key)
    for k in ("min", "max"):
        if k not in t:
            raise _err(f"needs '{k}'", source, key)
    lo, hi = _number(t["min"], source, f"{key}.min"), _number(t["max"], source, f"{key}.max")
    if not lo < hi:
        raise _err(f"min = {lo:g} must be below max = {hi:g}", source, key)
    if positive and not lo > 0:
        raise _err(f"min = {lo:g} must be > 0 (the parameter must stay > 0)", source, f"{key}.min")
    if not lo <= value <= hi:
        raise _err(f"value {value:g} is outside the tuning range [{lo:g}, {hi:g}]", source, key)
    return lo, hi


def _value_or_tuned(v, source, key, what) -> tuple[float, tuple[float, float] | None]:
    """A number, or ``{"value": x, "tune": {...}}``: (value, tune range or None); > 0."""
    if isinstance(v, dict):
        _keys(v, _FORMS["value"], source, key)
        if "value" not in v:
            raise _err("needs 'value'", source, key)
        x = _positive(_number(v["value"], source, f"{key}.value"), source, f"{key}.value", what)
        tune = _tune(v["tune"], x, source, f"{key}.tune", True) if "tune" in v else None
        return x, tune
    return _positive(_number(v, source, key), source, key, what), None


def _parameter(v, param, source, key) -> ParameterSpec:
    what = _what(param)
    is_freq = param in FREQUENCY_PARAMETERS
    if isinstance(v, dict) and "table" in v:
        _keys(v, _FORMS["table"], source, key)
        tab = v["table"]
        tk = f"{key}.table"
        if not isinstance(tab, dict):
            raise _err(f"must be {{\"t_s\": [...], \"values\": [...]}}, got {_short(tab)}", source, tk)
        _keys(tab, ("t_s", "values"), source, tk)
        for k in ("t_s", "values"):
            if not isinstance(tab.get(k), list) or not tab[k]:
                raise _err(f"'{k}' must be a non-empty list of numbers", source, f"{tk}.{k}" if k in tab else tk)
        t = [_number(x, source, f"{tk}.t_s[{i}]") for i, x in enumerate(tab["t_s"])]
        vals = [_number(x, source, f"{tk}.values[{i}]") for i, x in enumerate(tab["values"])]
        if len(t) != len(vals):
            raise _err(f"t_s has {len(t)} entries and values {len(vals)}; give one value per time", source, tk)
        for i in range(1, len(t)):
            if not t[i] > t[i - 1]:
                raise _err(f"t_s must be strictly increasing, but t_s[{i}] = {t[i]:g} follows {t[i - 1]:g}",
                           source, f"{tk}.t_s[{i}]")
        for i, x in enumerate(vals):
            if not x > 0:
                raise InputError(f"{what} must be > 0, got {x:g}", source=source, key=f"key '{tk}.values[{i}]'",
                                 time_s=t[i])
        return ParameterSpec(key, "table", t_s=tuple(t), values=tuple(vals))
    if isinstance(v, dict) and ("track_mode" in v or "ratio" in v or "fallback_rad_s" in v):
        if not is_freq:
            raise _err(f"only a frequency can track a bending mode; {param} takes a number, "
                       "{\"value\", \"tune\"} or {\"table\"}", source, key)
        _keys(v, _FORMS["track"], source, key)
        mode = v.get("track_mode")
        if isinstance(mode, bool) or not isinstance(mode, int) or mode < 1:
            raise _err(f"must be a bending mode index ≥ 1, got {_short(mode)}", source, f"{key}.track_mode")
        ratio, rtune = _value_or_tuned(v.get("ratio", 1.0), source, f"{key}.ratio", "a tracking ratio")
        fb = v.get("fallback_rad_s")
        if fb is not None:
            fb = _positive(_number(fb, source, f"{key}.fallback_rad_s"), source, f"{key}.fallback_rad_s", what)
        return ParameterSpec(key, "track", mode=mode, ratio=ratio, ratio_tune=rtune, fallback=fb)
    if isinstance(v, dict):
        valid = _FORMS["value"] + _FORMS["table"] + (_FORMS["track"] if is_freq else ())
        for k in v:
            if k not in valid:
                raise _err(f"unknown key{did_you_mean(k, valid)}; valid keys here are {', '.join(valid)}", source,
                           f"{key}.{k}")
    elif not isinstance(v, (int, float)) or isinstance(v, bool):
        forms = "a number, {\"value\", \"tune\"}, {\"table\"}" + (" or {\"track_mode\", \"ratio\"}" if is_freq else "")
        raise _err(f"must be {forms}, got {_short(v)}", source, key)
    x, tune = _value_or_tuned(v, source, key, what)
    return ParameterSpec(key, "constant", value=x, tune=tune)


def _polynomial(v, source, key) -> tuple[float, float, float]:
    if not isinstance(v, list) or len(v) != 3:
        raise _err(f"must be [x2, x1, x0] (three coefficients, descending powers of s), got {_short(v)}",
                   source, key)
    return tuple(_number(x, source, f"{key}[{i}]") for i, x in enumerate(v))


def _fmt(p) -> str:
    return "[" + ", ".join(f"{x:g}" for x in p) + "]"


def _check_biquad(num, den, source, key):
    a2, a1, a0 = den
    if a2 == 0.0 and a1 == 0.0:
        raise _err(f"den = {_fmt(den)} has no pole; a section needs a2 ≠ 0 or a1 ≠ 0", source, f"{key}.den")
    coefs = (a2, a1, a0) if a2 != 0.0 else (a1, a0)
    if not (all(c > 0 for c in coefs) or all(c < 0 for c in coefs)):
        raise _err(f"den = {_fmt(den)} is not Hurwitz (every coefficient of the {('first', 'second')[len(coefs) - 2]}-"
                   "order denominator must be non-zero and of one sign, so that the poles are in the left half-plane)",
                   source, f"{key}.den")
    if a2 == 0.0 and num[0] != 0.0:
        raise _err(f"num = {_fmt(num)} has order 2 over a first-order den: the section must be proper "
                   "(b2 = 0 when a2 = 0)", source, f"{key}.num")
    if all(b == 0.0 for b in num):
        raise _err("num = [0, 0, 0] would open the loop", source, f"{key}.num")


def _section(i, d, source, names) -> SectionSpec:
    key = f"filters[{i}]"
    if not isinstance(d, dict):
        raise _err(f"a section must be an object with a 'type', got {_short(d)}", source, key)
    typ = d.get("type")
    if typ is None:
        raise _err(f"needs 'type', one of {', '.join(SECTION_TYPES)}", source, key)
    if not isinstance(typ, str) or typ not in SECTION_TYPES:
        hint = did_you_mean(typ, SECTION_TYPES) if isinstance(typ, str) else ""
        raise _err(f"unknown section type {_short(typ)}{hint}; valid types: {', '.join(SECTION_TYPES)}", source,
                   f"{key}.type")
    params = SECTION_PARAMETERS[typ]
    _keys(d, ("type", "name") + params, source, key, what=f"key for a {typ} section")
    name = d.get("name", f"{typ}{i + 1}")
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        raise _err(f"{_short(name)} is not a valid name (a letter, then letters, digits or '_')", source,
                   f"{key}.name")
    if name in names:
        raise _err(f"duplicate section name '{name}' (also filters[{names[name]}]); names must be unique", source,
                   f"{key}.name")
    names[name] = i
    for p in params:
        if p not in d:
            raise _err(f"a {typ} section needs {', '.join(params)}; '{p}' is missing", source, key)
    if typ == "biquad":
        num, den = _polynomial(d["num"], source, f"{key}.num"), _polynomial(d["den"], source, f"{key}.den")
        _check_biquad(num, den, source, key)
        return SectionSpec(typ, name, {"num": num, "den": den}, i)
    spec = {p: _parameter(d[p], p, source, f"{key}.{p}") for p in params}
    if typ == "notch":
        zz, zp = spec["zeta_zero"], spec["zeta_pole"]
        if zz.kind == "constant" and zp.kind == "constant" and not zz.value < zp.value:
            raise _err(f"a notch needs zeta_zero < zeta_pole, got zeta_zero = {zz.value:g} and zeta_pole = "
                       f"{zp.value:g}", source, f"{key}.zeta_zero")
        if zz.kind == "table" or zp.kind == "table":  # check on the union of the tables' times
            t = np.union1d(zz.t_s or (0.0,), zp.t_s or (0.0,))
            bad = ~(zz.at(t) < zp.at(t))
            if np.any(bad):
                j = int(np.argmax(bad))
                raise InputError(f"a notch needs zeta_zero < zeta_pole, got zeta_zero = {zz.at(t)[j]:g} and "
                                 f"zeta_pole = {zp.at(t)[j]:g}", source=source, key=f"key '{key}.zeta_zero'",
                                 time_s=t[j])
    return SectionSpec(typ, name, spec, i)


def parse_filters(entries, source: str = "project") -> tuple[SectionSpec, ...]:
    """The typed, checked view of the ``filters`` list (``None`` or missing: no filter).

    Every bad value raises a one-line :class:`InputError` naming ``filters[i].<param>`` (and the
    time of a table entry): an unknown type (with a "did you mean" hint), a damping, frequency or
    tracking ratio ≤ 0, ζ_zero ≥ ζ_pole for a notch, a tuning range with min ≥ max or a value
    outside it, a non-Hurwitz biquad denominator, a duplicate name, an unknown key."""
    if entries is None:
        return ()
    if not isinstance(entries, list):
        raise _err(f"must be a list of sections, got {_short(entries)}", source, "filters")
    names: dict[str, int] = {}
    return tuple(_section(i, d, source, names) for i, d in enumerate(entries))


def notch_to_section(notch: dict) -> dict:
    """The schema_version 2 section of a schema_version 1 ``notch`` object: a ``notch`` section
    named ``"notch"`` (so the database columns ``notch_omega``, … keep their meaning), its
    frequency ``{"track_mode": N, "ratio": r, "fallback_rad_s": ω}`` when it tracked mode N."""
    omega = notch["omega_rad_s"]
    if notch.get("track_bending_mode"):
        omega = {"track_mode": notch["track_bending_mode"], "ratio": notch.get("tracking_ratio", 1.0),
                 "fallback_rad_s": notch["omega_rad_s"]}
    return {"type": "notch", "name": "notch", "omega_rad_s": omega, "zeta_zero": notch["zeta_zero"],
            "zeta_pole": notch["zeta_pole"]}
