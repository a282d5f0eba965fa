"""The flight software's filter chain at the flight instants (``docs/stability.md`` § the filter chain).

The project's ``filters`` (:mod:`gcs_core.project.filters`) become a :class:`FilterChain`: K
first- or second-order sections at n instants, each one numerator [b2, b1, b0] and one
denominator [a2, a1, a0] (descending powers of s) per instant, run in list order after the PI +
rate law::

    F(s) = Π_k (b2_k s² + b1_k s + b0_k) / (a2_k s² + a1_k s + a0_k)

Each scalar parameter is a constant, a time table of the project (linear in flight time, ends
held) or, for a frequency, ratio·ωᵢ(t) of bending mode i of the **nominal** database (the flight
software knows neither dispersions nor the trajectory shift); a database column
``<name>_<param>`` overrides it at every instant (:func:`scheduled_parameters`).  Every analysis
path (frequency response, state space, characteristic polynomial, fast kernels, sampled loop)
reads the chain from :attr:`gcs_core.model.LoopModel.filters`.

:func:`tunable_parameters` and :func:`with_parameters` are the one way the tuner and the app read
and change filter parameters in a project dict.
"""

from __future__ import annotations

import copy
import re
from dataclasses import dataclass

import numpy as np

from ..database import CoefficientTable
from ..errors import InputError
from ..project import Project
from ..project.filters import FREQUENCY_PARAMETERS, SECTION_TYPES, SectionSpec, column_suffix

__all__ = ["SECTION_TYPES", "FilterChain", "filter_chain", "chain_response", "scheduled_parameters",
           "section_coefficients", "TunableParameter", "tunable_parameters", "with_parameters"]


def scheduled_parameters(coefficients: CoefficientTable, block: str, constants: dict) -> dict[str, np.ndarray]:
    """The parameters of a flight-software block at the instants of ``coefficients``.

    ``constants`` maps each parameter name to its value (a float, or an (n,) array when the
    project schedules it in another way, e.g. a frequency tracking a bending mode); the
    database column ``<block>_<name>``, where the table has it, overrides that value.  Any
    subset of a block's columns may be given: the rule is per parameter, the same for every
    scheduled filter parameter."""
    n = coefficients.t_s.size
    out = {}
    for name, value in constants.items():
        col = f"{block}_{name}"
        out[name] = (np.asarray(coefficients[col], float) if col in coefficients
                     else np.broadcast_to(np.asarray(value, float), (n,)).copy())
    return out


def _quad_zeta(p) -> np.ndarray:
    """Damping of the roots of p = [x2, x1, x0] (…, 3): ζ = x1/(2√(x0·x2)) for a complex pair,
    ±1 for real roots (−1 when one is in the right half-plane), +inf without a root."""
    x2, x1, x0 = p[..., 0], p[..., 1], p[..., 2]
    out = np.full(x2.shape, np.inf)
    two = x2 != 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        r0 = np.where(two, x0 / np.where(two, x2, 1.0), 0.0)
        r1 = np.where(two, x1 / np.where(two, x2, 1.0), 0.0)
        z2 = np.where(r0 > 0.0, r1 / (2.0 * np.sqrt(np.abs(r0))), np.where(r1 >= 0.0, 1.0, -1.0))
        z2 = np.where(r0 < 0.0, -1.0, z2)
        z2 = np.clip(z2, -1.0, 1.0)
        one = ~two & (x1 != 0.0)
        z1 = np.where(x0 * x1 >= 0.0, 1.0, -1.0)
    out = np.where(two, z2, out)
    return np.where(one, z1, out)


@dataclass(frozen=True)
class FilterChain:
    """The chain the flight software applies at n instants.

    ``t_s`` (n,) [s]; ``names``, ``types`` (K,); ``num``, ``den`` (n, K, 3): [b2, b1, b0] and
    [a2, a1, a0] of each section, descending powers of s (b2 = a2 = 0 for a first-order one);
    ``centre`` (n, K) [rad/s] the sections' own frequencies (:meth:`centre_rad_s`), ``zeta``
    (n, K) their smallest dampings (:meth:`min_zeta`), both computed from ``den``/``num`` when not
    given (the builder gives the parameters themselves, so that a notch's ω and ζ are exactly the
    project's), and ``keys`` (K,) the project keys of the sections (``filters[i]``) for messages."""

    t_s: np.ndarray
    names: tuple[str, ...]
    types: tuple[str, ...]
    num: np.ndarray
    den: np.ndarray
    centre: np.ndarray | None = None
    keys: tuple[str, ...] = ()
    zeta: np.ndarray | None = None

    def __post_init__(self):
        if self.centre is None:
            object.__setattr__(self, "centre", self._centre_from_den())
        if self.zeta is None:
            object.__setattr__(self, "zeta", np.minimum(_quad_zeta(self.num), _quad_zeta(self.den)))
        if not self.keys:
            object.__setattr__(self, "keys", tuple(f"filters[{k}]" for k in range(self.K)))

    @property
    def K(self) -> int:
        return len(self.names)

    @property
    def n(self) -> int:
        return int(self.t_s.size)

    def order(self, k) -> int:
        """1 or 2: the order of section k (2 where any instant has a2 ≠ 0)."""
        return 2 if np.any(self.den[:, k, 0] != 0.0) else 1

    def _centre_from_den(self) -> np.ndarray:
        a2, a1, a0 = self.den[..., 0], self.den[..., 1], self.den[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(a2 != 0.0, np.sqrt(np.abs(a0 / np.where(a2 != 0.0, a2, 1.0))),
                            np.abs(a0 / np.where(a1 != 0.0, a1, 1.0)))

    def centre_rad_s(self) -> np.ndarray:
        """(n, K) [rad/s]: √(a0/a2) for a second-order section (the notch or low-pass frequency),
        |a0/a1| for a first-order one (the pole corner ω_p of a lead-lag)."""
        return self.centre

    def min_zeta(self) -> np.ndarray:
        """(n, K): the smallest damping of each section's zeros and poles (±1 for real roots, a
        negative value for a right half-plane zero)."""
        return self.zeta

    def section_response(self, k, s) -> np.ndarray:
        """H_k(s) of section k: ``s`` (m,) common or (n, m) per instant → (n, m)."""
        s = np.asarray(s)
        s = s if s.ndim == 2 else s[None, :]
        b, a = self.num[:, k, :, None], self.den[:, k, :, None]
        return (b[:, 0] * s * s + b[:, 1] * s + b[:, 2]) / (a[:, 0] * s * s + a[:, 1] * s + a[:, 2])

    def response(self, s) -> np.ndarray:
        """F(s), the product over the sections: ``s`` (m,) or (n, m) → (n, m) (1 with K = 0)."""
        s = np.asarray(s)
        out = np.ones((self.n, s.shape[-1]), complex)
        for k in range(self.K):
            out = out * self.section_response(k, s)
        return out

    def select(self, idx) -> "FilterChain":
        """The chain at a subset of instants (index array or slice)."""
        t = np.atleast_1d(self.t_s[idx])
        sel = lambda x: x[idx].reshape(t.size, *x.shape[1:])  # noqa: E731
        return FilterChain(t, self.names, self.types, sel(self.num), sel(self.den), sel(self.centre), self.keys,
                           sel(self.zeta))

    def continuous_sections(self):
        """One :class:`gcs_core.digital.ContinuousSection` per section (for the digital controller),
        with its centre frequency :meth:`centre_rad_s`."""
        from ..digital.sections import ContinuousSection

        return tuple(ContinuousSection(np.ascontiguousarray(self.num[:, k]), np.ascontiguousarray(self.den[:, k]),
                                       self.order(k), self.names[k], np.ascontiguousarray(self.centre[:, k]))
                     for k in range(self.K))


# -- building the chain from a project -----------------------------------------------------------
def section_coefficients(typ: str, p: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(num (n, 3), den (n, 3), centre (n,) [rad/s], smallest damping (n,)) of a section of type
    ``typ`` from its parameters ``p`` (arrays (n,), names as in the project)."""
    if typ == "notch":
        w, zz, zp = p["omega_rad_s"], p["zeta_zero"], p["zeta_pole"]
        one = np.ones_like(w)
        return (np.stack([one, 2.0 * zz * w, w * w], axis=1), np.stack([one, 2.0 * zp * w, w * w], axis=1), w,
                np.minimum(np.minimum(zz, zp), 1.0))
    if typ == "lowpass":
        w, z = p["omega_rad_s"], p["zeta"]
        zero, one = np.zeros_like(w), np.ones_like(w)
        return (np.stack([zero, zero, w * w], axis=1), np.stack([one, 2.0 * z * w, w * w], axis=1), w,
                np.minimum(z, 1.0))
    if typ == "lead_lag":  # (1 + s/ωz)/(1 + s/ωp) = (ωp/ωz·s + ωp)/(s + ωp): real zero and pole
        wz, wp = p["omega_zero_rad_s"], p["omega_pole_rad_s"]
        zero, one = np.zeros_like(wz), np.ones_like(wz)
        return np.stack([zero, wp / wz, wp], axis=1), np.stack([zero, one, wp], axis=1), wp, one
    raise ValueError(f"section_coefficients: no parameters for type {typ!r}")


def _parameter_values(sec: SectionSpec, c: CoefficientTable, source: str) -> dict[str, np.ndarray]:
    t = c.t_s
    values = {}
    for name, ps in sec.params.items():
        v = ps.at(t)
        if v is None:  # tracking a bending mode of the (nominal) database
            col = f"bend{ps.mode}_omega"
            if col in c:
                v = ps.ratio * c[col]
            elif ps.fallback is not None:
                v = np.full(t.shape, ps.fallback)
            else:
                raise InputError(f"tracks bending mode {ps.mode}, which the database does not have (it has "
                                 f"{c.n_bending} mode{'s' if c.n_bending != 1 else ''}); give fallback_rad_s or "
                                 "another track_mode", source=source, key=f"key '{ps.key}.track_mode'")
        values[column_suffix(name)] = v
    p = scheduled_parameters(c, sec.name, values)
    out = {}
    for name in sec.params:
        col = f"{sec.name}_{column_suffix(name)}"
        v = p[column_suffix(name)]
        bad = ~(v > 0.0)
        if np.any(bad):
            i = int(np.argmax(bad))
            what = "a frequency [rad/s]" if name in FREQUENCY_PARAMETERS else "a damping ratio"
            raise InputError(f"{what} must be > 0, got {v[i]:g}", source=c.source if col in c else source,
                             key=f"key '{sec.key}.{name}'" + (f", column '{col}'" if col in c else ""), time_s=t[i])
        out[name] = v
    if sec.type == "notch":
        bad = out["zeta_zero"] >= out["zeta_pole"]
        if np.any(bad):
            i = int(np.argmax(bad))
            cols = [f"{sec.name}_{k}" for k in ("zeta_zero", "zeta_pole") if f"{sec.name}_{k}" in c]
            raise InputError(f"a notch needs zeta_zero < zeta_pole, but zeta_zero = {out['zeta_zero'][i]:g} and "
                             f"zeta_pole = {out['zeta_pole'][i]:g} here", source=c.source if cols else source,
                             key=f"key '{sec.key}.zeta_zero'" + "".join(f", column '{x}'" for x in cols), time_s=t[i])
    return out


def filter_chain(project: Project, coefficients: CoefficientTable) -> FilterChain | None:
    """The chain the flight software applies at the instants of ``coefficients``, or None when
    the project has no filter.

    Pass the **nominal** table at the **nominal** times: the flight software knows neither the
    dispersions nor the trajectory shift (:func:`gcs_core.model.shifted_loop_model`).  A
    parameter ≤ 0, ζ_zero ≥ ζ_pole of a notch, or a tracked mode the database does not have
    (without ``fallback_rad_s``) is an :class:`InputError` naming ``filters[i].<param>`` and the
    first such time."""
    sections = project.filters
    if not sections:
        return None
    c = coefficients
    n = c.t_s.size
    K = len(sections)
    num, den, centre, zeta = np.zeros((n, K, 3)), np.zeros((n, K, 3)), np.zeros((n, K)), np.zeros((n, K))
    for k, sec in enumerate(sections):
        if sec.type == "biquad":
            num[:, k], den[:, k] = sec.params["num"], sec.params["den"]
            one = FilterChain(c.t_s[:1], (sec.name,), ("biquad",), num[:1, k:k + 1], den[:1, k:k + 1])
            centre[:, k], zeta[:, k] = one.centre[0, 0], one.zeta[0, 0]
        else:
            num[:, k], den[:, k], centre[:, k], zeta[:, k] = section_coefficients(
                sec.type, _parameter_values(sec, c, project.source))
    return FilterChain(np.asarray(c.t_s, float), tuple(s.name for s in sections), tuple(s.type for s in sections),
                       num, den, centre, tuple(s.key for s in sections), zeta)


def chain_response(project: Project, coefficients: CoefficientTable, w_rad_s):
    """(chain, F(jω) (n, m) complex) of the project's chain at the instants of ``coefficients``
    and the frequencies ``w_rad_s`` (m,) [rad/s] (the app's Bode plot); F = 1 (chain None)
    without filters."""
    chain = filter_chain(project, coefficients)
    s = 1j * np.asarray(w_rad_s, float)
    if chain is None:
        return None, np.ones((coefficients.t_s.size, s.size), complex)
    return chain, chain.response(s)


# -- tunable parameters --------------------------------------------------------------------------
@dataclass(frozen=True)
class TunableParameter:
    """A filter parameter the tuner may move: ``key`` dotted (``filters[0].omega_rad_s``, or
    ``filters[0].omega_rad_s.ratio`` for the ratio of a tracking frequency), its ``value`` and
    range [``min``, ``max``]; ``log`` True for frequencies and tracking ratios (search on a log
    scale)."""

    key: str
    value: float
    min: float
    max: float
    log: bool


def tunable_parameters(project: Project) -> tuple[TunableParameter, ...]:
    """Every filter parameter of ``project`` that has a ``tune`` range, in list order."""
    out = []
    for sec in project.filters:
        if sec.type == "biquad":
            continue
        for name, ps in sec.params.items():
            log = name in FREQUENCY_PARAMETERS
            if ps.kind == "constant" and ps.tune is not None:
                out.append(TunableParameter(ps.key, ps.value, ps.tune[0], ps.tune[1], log))
            elif ps.kind == "track" and ps.ratio_tune is not None:
                out.append(TunableParameter(f"{ps.key}.ratio", ps.ratio, ps.ratio_tune[0], ps.ratio_tune[1], True))
    return tuple(out)


_KEY = re.compile(r"filters\[(\d+)\]\.([a-z_]+)(\.ratio)?\Z")


def with_parameters(project_data: dict, values: dict) -> dict:
    """A deep copy of the project dict ``project_data`` with the filter parameters ``values``
    (key → value, keys as :attr:`TunableParameter.key`) set, keeping their ``tune`` ranges (a
    schema_version 1 dict is migrated first).  A key that names no constant or tracking-ratio
    parameter raises a ``KeyError``; the values are checked when the result is parsed."""
    from ..project.model import migrate_project_data

    data = copy.deepcopy(migrate_project_data(project_data))
    filters = data.get("filters") or []
    for key, value in values.items():
        m = _KEY.match(key)
        if m is None or int(m.group(1)) >= len(filters) or m.group(2) not in filters[int(m.group(1))]:
            raise KeyError(f"no filter parameter {key!r}")
        sec, name, ratio = filters[int(m.group(1))], m.group(2), m.group(3)
        cur = sec[name]
        if ratio:
            if not isinstance(cur, dict) or "track_mode" not in cur:
                raise KeyError(f"{key!r}: {m.group(1)}.{name} does not track a bending mode")
            r = cur.get("ratio", 1.0)
            cur["ratio"] = {**r, "value": float(value)} if isinstance(r, dict) else float(value)
        elif isinstance(cur, dict):
            if "value" not in cur:
                raise KeyError(f"{key!r} is scheduled (a table or a tracking frequency), not a constant")
            cur["value"] = float(value)
        else:
            sec[name] = float(value)
    return data
