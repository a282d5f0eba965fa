"""What the exports hold, gathered once from a design (``docs/exports.md``).

Every writer (CSV, JSON, MATLAB .mat, C header) serialises this one
:class:`ExportData`, so the formats cannot disagree.  SI units and radians.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass

import numpy as np

from .digital import DigitalExport, digital_export

__all__ = ["ExportData", "export_data", "GAIN_COLUMNS", "NOTCH_COLUMNS"]

#: Gain-table columns, in order (integrator_on and capped are 0/1 flags).
GAIN_COLUMNS = ("t_s", "KP", "KI", "KD", "integrator_on", "KP_uncapped", "KD_uncapped", "capped")
#: Notch parameter columns (per schedule instant).
NOTCH_COLUMNS = ("t_s", "omega_rad_s", "zeta_zero", "zeta_pole")


@dataclass(frozen=True, eq=False)
class ExportData:
    """The exported tables.

    Attributes
    ----------
    project_name, version, generated : identity (``generated`` is ISO 8601 UTC).
    lq : the LQ design as :meth:`LQDesign.to_dict` gives it.
    gains : column → array over the schedule (:data:`GAIN_COLUMNS`; flags as 0/1 integers).
    coefficients : column → array on the schedule grid (``t_s`` first).
    database : column → array at the database's own instants (``t_s`` first).
    ss_t_s : instants of the state-space models [s] (the schedule).
    A, B, C, D : stacked open-loop state-space matrices, shape (n, ·, ·) (u → y, u = −y closes the loop).
    states, inputs, outputs : names of the state-space columns and rows.
    notch : column → array over the schedule (:data:`NOTCH_COLUMNS`), or ``None`` without a notch.
    events : (name, t_s, kind) of the flight events.
    gain_source : ``"lq"`` (Eq. 7 of the LQ design) or ``"table: PATH"`` (the project's given
        gain table, which ``gains`` then holds; ``lq`` is the LQ design for comparison).
    digital : the sampled controller's coefficients and rule (:class:`~.digital.DigitalExport`),
        or ``None`` for a continuous controller (``controller.sample_s`` null).
    """

    project_name: str
    version: str
    generated: str
    lq: dict
    gains: dict
    coefficients: dict
    database: dict
    ss_t_s: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    notch: dict | None
    events: tuple[tuple[str, float, str], ...]
    gain_source: str = "lq"
    digital: DigitalExport | None = None

    @property
    def n(self) -> int:
        return int(self.ss_t_s.size)


def _columns(table) -> dict:
    out = {"t_s": np.asarray(table.t_s, float)}
    out.update({k: np.asarray(v, float) for k, v in table.columns.items()})
    return out


def export_data(design_result, generated: str | None = None) -> ExportData:
    """Gather the exports of a :class:`~gcs_core.pipeline.DesignResult`."""
    from .. import __version__
    from ..digital.spec import parse_digital_controller
    from ..model import loop_model_from_design, open_loop_statespace

    g = design_result.gains
    gains = {}
    for c in GAIN_COLUMNS:
        v = np.asarray(getattr(g, c))
        gains[c] = v.astype(np.int64) if v.dtype == bool else v.astype(float)
    model = loop_model_from_design(design_result)
    ss = open_loop_statespace(model)
    notch = None
    if model.has_notch:
        notch = {"t_s": np.asarray(model.t_s, float), "omega_rad_s": np.asarray(model.notch_omega, float),
                 "zeta_zero": np.asarray(model.notch_zeta_zero, float),
                 "zeta_pole": np.asarray(model.notch_zeta_pole, float)}
    project = design_result.project
    spec = parse_digital_controller(project.data.get("controller"), project.source)
    if generated is None:
        generated = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    return ExportData(
        project_name=design_result.project.name, version=__version__, generated=generated,
        lq=design_result.lq.to_dict(), gains=gains, coefficients=_columns(design_result.coefficients),
        database=_columns(design_result.database), ss_t_s=np.asarray(model.t_s, float),
        A=np.asarray(ss.A, float), B=np.asarray(ss.B, float), C=np.asarray(ss.C, float),
        D=np.asarray(ss.D, float), states=tuple(ss.states), inputs=tuple(ss.inputs),
        outputs=tuple(ss.outputs), notch=notch,
        events=tuple((e.name, float(e.t_s), e.kind) for e in design_result.events),
        gain_source=design_result.gain_source,
        digital=None if spec is None else digital_export(design_result, model, spec),
    )
