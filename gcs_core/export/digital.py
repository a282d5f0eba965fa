"""The discrete controller as exported for flight code (``docs/exports.md`` § digital controller).

For a project with ``controller.sample_s`` the exports carry, besides the gain table, every
coefficient of the difference equations the simulator runs (:mod:`gcs_core.digital`, the one
discretisation):

* per gain-table row: KP, KI, KD, the integrator flag and the discrete notch coefficients
  β0, β1, β2, α1, α2 at that row's time (``DigitalController.coefficients``);
* the rule that turns the rows into the gains of a sample (``gains_at_samples``): KP, KD
  interpolated; the flag of the row at or before t (``row_flag``: the rows inside an
  integrator-off window counted as on) and off inside the windows; KI interpolated over the
  rows where the table's integrator is on (``ki_t_s``, ``ki_KI``), 0 where off;
* for a **scheduled** notch (tracking a bending mode, or ``notch_*`` columns) the continuous
  parameters on the database grid plus the discretisation rule (method, prewarp), because the
  flight software discretises the notch of each sample; interpolating the exported β/α of the
  rows would not be the discretisation of the interpolated frequency.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..design.gains import integrator_mask, integrator_windows
from ..digital.controller import build_digital_controller
from ..model.loop import notch_parameters

__all__ = ["DigitalExport", "digital_export", "NOTCH_COEFFICIENTS"]

#: Coefficient names of a discrete section, H(z) = (b0 + b1 z⁻¹ + b2 z⁻²)/(1 + a1 z⁻¹ + a2 z⁻²).
NOTCH_COEFFICIENTS = ("b0", "b1", "b2", "a1", "a2")


@dataclass(frozen=True, eq=False)
class DigitalExport:
    """The sampled controller of a project, for the exports.

    ``sample_s`` T [s]; ``compute_delay_s`` [s]; ``integrator`` the form and ``integrator_c``
    its c (ξ_k = s_k + c·T·on_k·e_k); ``methods`` block → method; ``prewarp`` block → "centre",
    "none" or a frequency [rad/s]; ``rows`` column → (n,) on the gain-table rows (``t_s``, ``KP``,
    ``KI``, ``KD``, ``integrator_on``, ``row_flag``, ``notch_b0`` … ``notch_a2`` with a notch);
    ``ki_t_s``, ``ki_KI`` the rows where the integrator is on; ``off_windows`` (n_w, 2) [s];
    ``notch_schedule`` None (no notch, or the same notch at every instant) or column → array on
    the database grid (``t_s``, ``omega_rad_s``, ``zeta_zero``, ``zeta_pole``).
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
    notch_schedule: dict | None

    @property
    def has_notch(self) -> bool:
        return "notch_b0" in self.rows

    def rule(self) -> dict:
        """The metadata as plain values (JSON, .mat, the C comment)."""
        return {"sample_s": self.sample_s, "compute_delay_s": self.compute_delay_s, "integrator": self.integrator,
                "integrator_c": self.integrator_c, "discretization": dict(self.methods),
                "prewarp_rad_s": dict(self.prewarp),
                "notch_scheduled": self.notch_schedule is not None,
                "law": "e = theta_ref - theta_m; xi = s + c*T*on*e; s += T*on*e; "
                       "v = KP*e + KI*xi - KD*omega_m; beta_c = notch(v) (DF2T)"}


def digital_export(design_result, model, spec) -> DigitalExport:
    """The :class:`DigitalExport` of a design with the sampled controller ``spec``
    (:class:`~gcs_core.digital.DigitalControllerSpec`); ``model`` its loop model on the gain rows."""
    g = design_result.gains
    windows = integrator_windows(design_result)
    notch = ((model.notch_omega, model.notch_zeta_zero, model.notch_zeta_pole) if model.has_notch else None)
    ctrl = build_digital_controller(spec, g.KP, g.KI, g.KD, g.integrator_on, notch=notch, t_s=g.t_s)
    coef = ctrl.coefficients()
    rows = {"t_s": np.asarray(g.t_s, float), "KP": coef["KP"], "KI": coef["KI"], "KD": coef["KD"],
            "integrator_on": coef["integrator_on"].astype(np.int64),
            "row_flag": (np.asarray(g.integrator_on, bool) | ~integrator_mask(g.t_s, windows)).astype(np.int64)}
    for c in NOTCH_COEFFICIENTS:
        if f"notch_{c}" in coef:
            rows[f"notch_{c}"] = coef[f"notch_{c}"]
    on = np.asarray(g.integrator_on, bool)
    schedule = None
    if notch is not None:
        db = design_result.database
        p = notch_parameters(design_result.project, db)
        if any(np.ptp(a) > 0 for a in p) or any(np.ptp(a) > 0 for a in notch):
            schedule = {"t_s": np.asarray(db.t_s, float), "omega_rad_s": np.asarray(p[0], float),
                        "zeta_zero": np.asarray(p[1], float), "zeta_pole": np.asarray(p[2], float)}
    prewarp = {k: ("none" if v is None else v) for k, v in spec.prewarp.items()}
    return DigitalExport(
        sample_s=spec.sample_s, compute_delay_s=spec.compute_delay_s, integrator=spec.integrator,
        integrator_c=ctrl.feedthrough, methods=dict(spec.methods), prewarp=prewarp, rows=rows,
        ki_t_s=np.asarray(g.t_s, float)[on], ki_KI=np.asarray(g.KI, float)[on],
        off_windows=np.asarray(windows, float).reshape(-1, 2), notch_schedule=schedule)
