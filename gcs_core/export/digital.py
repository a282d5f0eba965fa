"""The discrete controller as exported for flight code (``docs/exports.md`` § digital controller).

For a project with ``controller.sample_s`` the exports carry, besides the gain table, every
coefficient of the difference equations the simulator runs (:mod:`gcs_core.digital`, the one
discretisation):

* per gain-table row: KP, KI, KD, the integrator flag and every filter section's discrete
  coefficients ``<name>_b0, _b1, _b2, _a1, _a2`` at that row's time
  (``DigitalController.coefficients``, sections in chain order);
* the rule that turns the rows into the gains of a sample (``gains_at_samples``): KP, KD
  interpolated; the flag of the row at or before t (``row_flag``: the rows inside an
  integrator-off window counted as on) and off inside the windows; KI interpolated over the
  rows where the table's integrator is on (``ki_t_s``, ``ki_KI``), 0 where off;
* for every **scheduled** section (a parameter tracking a bending mode, a time table, or a
  ``<name>_<param>`` database column) its continuous parameters on the grid where they are
  piecewise linear (the database rows and the project's time-table instants) plus the
  discretisation rule (block, method, prewarp), because the flight software discretises such a
  section at each sample; interpolating the exported β/α of the rows would not be the
  discretisation of the interpolated parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..design.gains import integrator_mask, integrator_windows
from ..digital.controller import build_digital_controller, chain_arguments
from ..digital.spec import section_block
from ..model.filters import filter_chain

__all__ = ["DigitalExport", "SectionExport", "digital_export", "SECTION_COEFFICIENTS", "SECTION_PARAMETERS",
           "section_parameters", "schedule_grid"]

#: Coefficient names of a discrete section, H(z) = (b0 + b1 z⁻¹ + b2 z⁻²)/(1 + a1 z⁻¹ + a2 z⁻²).
SECTION_COEFFICIENTS = ("b0", "b1", "b2", "a1", "a2")
#: The continuous parameters of a scheduled section, per type (``docs/project-format.md``).
SECTION_PARAMETERS = {"notch": ("omega_rad_s", "zeta_zero", "zeta_pole"), "lowpass": ("omega_rad_s", "zeta"),
                      "lead_lag": ("omega_zero_rad_s", "omega_pole_rad_s"), "biquad": ()}


@dataclass(frozen=True)
class SectionExport:
    """One section of the exported chain: ``name``, ``type``, ``order`` (1 or 2), ``block`` (the
    ``discretization`` block: "notch" or "filters"), ``method`` and ``prewarp`` of that block,
    ``scheduled`` (its coefficients change over the flight)."""

    name: str
    type: str
    order: int
    block: str
    method: str
    prewarp: object
    scheduled: bool

    def to_dict(self) -> dict:
        return {"name": self.name, "type": self.type, "order": self.order, "block": self.block,
                "discretization": self.method, "prewarp_rad_s": self.prewarp, "scheduled": self.scheduled}


@dataclass(frozen=True, eq=False)
class DigitalExport:
    """The sampled controller of a project, for the exports.

    ``sample_s`` T [s]; ``compute_delay_s`` [s]; ``integrator`` the form and ``integrator_c``
    its c (ξ_k = s_k + c·T·on_k·e_k); ``methods`` block → method; ``prewarp`` block → "centre",
    "none" or a frequency [rad/s]; ``rows`` column → (n,) on the gain-table rows (``t_s``, ``KP``,
    ``KI``, ``KD``, ``integrator_on``, ``row_flag``, then ``<name>_b0`` … ``<name>_a2`` of each
    section); ``ki_t_s``, ``ki_KI`` the rows where the integrator is on; ``off_windows`` (n_w, 2)
    [s]; ``sections`` the chain (:class:`SectionExport`, in order); ``filter_schedule`` None (no
    scheduled section) or column → array on the schedule grid (``t_s``, then
    ``<name>_<param>`` of each scheduled section, :data:`SECTION_PARAMETERS`).
    """

    sample_s: float
    compute_delay_s: float
    integrator: str
    integrator_c: float
    methods: dict
    prewarp: dict
    rows: dict
    ki_t_s: np.ndarray
    ki_KI: np.ndarray
    off_windows: np.ndarray
    sections: tuple[SectionExport, ...]
    filter_schedule: dict | None

    @property
    def scheduled_sections(self) -> tuple[SectionExport, ...]:
        return tuple(s for s in self.sections if s.scheduled)

    def rule(self) -> dict:
        """The metadata as plain values (JSON, .mat, the C comment)."""
        return {"sample_s": self.sample_s, "compute_delay_s": self.compute_delay_s, "integrator": self.integrator,
                "integrator_c": self.integrator_c, "discretization": dict(self.methods),
                "prewarp_rad_s": dict(self.prewarp),
                "sections": " ".join(s.name for s in self.sections),
                "scheduled_sections": " ".join(s.name for s in self.scheduled_sections),
                "law": "e = theta_ref - theta_m; xi = s + c*T*on*e; s += T*on*e; "
                       "v = KP*e + KI*xi - KD*omega_m; beta_c = the sections in order applied to v (DF2T)"}


def section_parameters(section_type: str, num, den) -> dict[str, np.ndarray]:
    """The continuous parameters (:data:`SECTION_PARAMETERS`) of a section of ``section_type``
    from its coefficients ``num``, ``den`` (n, 3) = [x2, x1, x0]: ω = √(a0/a2), ζ_pole (ζ) =
    a1/(2ω·a2), ζ_zero = b1/(2ω·b2) of a notch or low-pass; ω_zero = b0/b1, ω_pole = a0/a1 of a
    lead-lag (1 + s/ω_z)/(1 + s/ω_p).  Whatever the normalisation of the coefficients."""
    num, den = np.asarray(num, float), np.asarray(den, float)
    if section_type in ("notch", "lowpass"):
        w = np.sqrt(den[:, 2] / den[:, 0])
        zp = den[:, 1] / (2.0 * w * den[:, 0])
        if section_type == "lowpass":
            return {"omega_rad_s": w, "zeta": zp}
        return {"omega_rad_s": w, "zeta_zero": num[:, 1] / (2.0 * w * num[:, 0]), "zeta_pole": zp}
    if section_type == "lead_lag":
        return {"omega_zero_rad_s": num[:, 2] / num[:, 1], "omega_pole_rad_s": den[:, 2] / den[:, 1]}
    return {}


def _table_times(value) -> list[float]:
    """Every ``table.t_s`` instant inside a section parameter of the project file (any nesting)."""
    out = []
    if isinstance(value, dict):
        table = value.get("table")
        if isinstance(table, dict) and isinstance(table.get("t_s"), list):
            out += [float(x) for x in table["t_s"]]
        for v in value.values():
            out += _table_times(v)
    elif isinstance(value, list):
        for v in value:
            out += _table_times(v)
    return out


def schedule_grid(design_result) -> np.ndarray:
    """The instants [s] between which every scheduled filter parameter is linear: the database
    rows and the project's time-table instants (inside the database range)."""
    db = design_result.database
    t = [np.asarray(db.t_s, float)]
    times = [x for x in _table_times(design_result.project.data.get("filters") or [])
             if db.t_s[0] <= x <= db.t_s[-1]]
    if times:
        t.append(np.asarray(times, float))
    return np.unique(np.concatenate(t))


def digital_export(design_result, model, spec) -> DigitalExport:
    """The :class:`DigitalExport` of a design with the sampled controller ``spec``
    (:class:`~gcs_core.digital.DigitalControllerSpec`); ``model`` its loop model on the gain rows."""
    g = design_result.gains
    windows = integrator_windows(design_result)
    chain = model.filters if model.filters is not None and model.filters.K else None
    ctrl = build_digital_controller(spec, g.KP, g.KI, g.KD, g.integrator_on, t_s=g.t_s, **chain_arguments(chain))
    coef = ctrl.coefficients()
    rows = {"t_s": np.asarray(g.t_s, float), "KP": coef["KP"], "KI": coef["KI"], "KD": coef["KD"],
            "integrator_on": coef["integrator_on"].astype(np.int64),
            "row_flag": (np.asarray(g.integrator_on, bool) | ~integrator_mask(g.t_s, windows)).astype(np.int64)}
    prewarp = {k: ("none" if v is None else v) for k, v in spec.prewarp.items()}
    sections, schedule = [], None
    if chain is not None:
        for sec in ctrl.sections:
            for c in SECTION_COEFFICIENTS:
                rows[f"{sec.name}_{c}"] = coef[f"{sec.name}_{c}"]
        grid = schedule_grid(design_result)
        full = filter_chain(design_result.project, design_result.database.at(grid))
        schedule = {"t_s": grid}
        for k, (name, typ) in enumerate(zip(chain.names, chain.types)):
            varies = bool(np.any(np.ptp(full.num[:, k], axis=0) > 0) or np.any(np.ptp(full.den[:, k], axis=0) > 0)
                          or np.any(np.ptp(chain.num[:, k], axis=0) > 0) or np.any(np.ptp(chain.den[:, k], axis=0) > 0))
            block = section_block(typ)
            sections.append(SectionExport(name, typ, chain.order(k), block, spec.methods[block], prewarp[block],
                                          varies))
            if varies:
                for p, v in section_parameters(typ, full.num[:, k], full.den[:, k]).items():
                    schedule[f"{name}_{p}"] = v
        if not any(s.scheduled for s in sections):
            schedule = None
    on = np.asarray(g.integrator_on, bool)
    return DigitalExport(
        sample_s=spec.sample_s, compute_delay_s=spec.compute_delay_s, integrator=spec.integrator,
        integrator_c=ctrl.feedthrough, methods=dict(spec.methods), prewarp=prewarp, rows=rows,
        ki_t_s=np.asarray(g.t_s, float)[on], ki_KI=np.asarray(g.KI, float)[on],
        off_windows=np.asarray(windows, float).reshape(-1, 2), sections=tuple(sections), filter_schedule=schedule)
