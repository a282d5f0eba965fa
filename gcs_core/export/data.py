"""What the exports hold, gathered once from a design (``docs/exports.md``).

Every writer (CSV, JSON, MATLAB .mat, C header) serialises this one
:class:`ExportData`, so the formats cannot disagree.  SI units and radians.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass

import numpy as np

from .digital import DigitalExport, digital_export

__all__ = ["ExportData", "export_data", "filter_columns", "GAIN_COLUMNS", "FILTER_COEFFICIENTS"]

#: Gain-table columns, in order (integrator_on and capped are 0/1 flags).
GAIN_COLUMNS = ("t_s", "KP", "KI", "KD", "integrator_on", "KP_uncapped", "KD_uncapped", "capped")
#: The continuous coefficients of a filter section, H(s) = (b2 s² + b1 s + b0)/(a2 s² + a1 s + a0):
#: the columns ``<name>_b2`` … ``<name>_a0`` of the ``filters`` table (per schedule instant).
FILTER_COEFFICIENTS = ("b2", "b1", "b0", "a2", "a1", "a0")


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
    filters : the filter chain's continuous coefficients over the schedule: ``t_s``, then
        ``<name>_b2`` … ``<name>_a0`` of each section in chain order (:data:`FILTER_COEFFICIENTS`),
        or ``None`` without filters.
    filter_sections : (name, type, order) of each section, in chain order.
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
    filters: dict | None
    events: tuple[tuple[str, float, str], ...]
    gain_source: str = "lq"
    digital: DigitalExport | None = None
    filter_sections: tuple[tuple[str, str, int], ...] = ()

    @property
    def n(self) -> int:
        return int(self.ss_t_s.size)


def _columns(table) -> dict:
    out = {"t_s": np.asarray(table.t_s, float)}
    out.update({k: np.asarray(v, float) for k, v in table.columns.items()})
    return out


def filter_columns(chain) -> tuple[dict | None, tuple[tuple[str, str, int], ...]]:
    """(columns, sections) of a :class:`~gcs_core.model.filters.FilterChain`: ``t_s`` and each
    section's ``<name>_b2`` … ``<name>_a0`` (:data:`FILTER_COEFFICIENTS`), and the (name, type,
    order) of each section; (None, ()) without a chain."""
    if chain is None or chain.K == 0:
        return None, ()
    cols = {"t_s": np.asarray(chain.t_s, float)}
    for k, name in enumerate(chain.names):
        coef = np.concatenate([chain.num[:, k], chain.den[:, k]], axis=1)
        for i, c in enumerate(FILTER_COEFFICIENTS):
            cols[f"{name}_{c}"] = np.asarray(coef[:, i], float)
    return cols, tuple((n, t, chain.order(k)) for k, (n, t) in enumerate(zip(chain.names, chain.types)))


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
    filters, sections = filter_columns(model.filters)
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
        outputs=tuple(ss.outputs), filters=filters, filter_sections=sections,
        events=tuple((e.name, float(e.t_s), e.kind) for e in design_result.events),
        gain_source=design_result.gain_source,
        digital=None if spec is None else digital_export(design_result, model, spec),
    )
