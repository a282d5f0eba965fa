"""CSV, JSON and MATLAB ``.mat`` writers of an :class:`~.data.ExportData` (``docs/exports.md``)."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from ..io_utils import atomic_write_bytes, atomic_write_text
from .data import ExportData

__all__ = ["write_csv", "write_json", "write_mat", "statespace_long", "to_json_dict",
           "CSV_FILES", "DIGITAL_CSV_FILES", "JSON_FILE", "MAT_FILE", "FLOAT_FORMAT"]

#: Floats in CSV files: 17 significant digits round-trip a double exactly.
FLOAT_FORMAT = "%.17g"
CSV_FILES = {"gains": "gain_table.csv", "coefficients": "coefficients.csv", "database": "database.csv",
             "statespace": "statespace.csv", "filters": "filters.csv"}
#: The CSV files of a sampled controller (``controller.sample_s``; the section list always, the
#: filter schedule only when a section is scheduled).
DIGITAL_CSV_FILES = {"rows": "digital_controller.csv", "rule": "digital_rule.csv",
                     "sections": "digital_sections.csv", "schedule": "digital_filter_schedule.csv"}
JSON_FILE = "gcs_export.json"
MAT_FILE = "gcs_export.mat"
JSON_FORMAT_VERSION = 1


def _frame(cols: dict):
    import pandas as pd

    return pd.DataFrame({k: np.asarray(v) for k, v in cols.items()})


def statespace_long(data: ExportData):
    """The stacked A, B, C, D as one long table: instant, t_s, matrix, row, row_name, col, col_name, value."""
    import pandas as pd

    names = {"A": (data.states, data.states), "B": (data.states, data.inputs),
             "C": (data.outputs, data.states), "D": (data.outputs, data.inputs)}
    parts = []
    for m, (rows, cols) in names.items():
        M = getattr(data, m)
        n, nr, nc = M.shape
        k, i, j = np.meshgrid(np.arange(n), np.arange(nr), np.arange(nc), indexing="ij")
        k, i, j = k.ravel(), i.ravel(), j.ravel()
        parts.append(pd.DataFrame({
            "instant": k, "t_s": data.ss_t_s[k], "matrix": m, "row": i,
            "row_name": np.asarray(rows, dtype=object)[i], "col": j,
            "col_name": np.asarray(cols, dtype=object)[j], "value": M.ravel(),
        }))
    return pd.concat(parts, ignore_index=True)


def _write_frame(path: Path, df) -> Path:
    return atomic_write_text(path, df.to_csv(index=False, float_format=FLOAT_FORMAT))


def write_csv(data: ExportData, out: Path) -> list[Path]:
    """``gain_table.csv``, ``coefficients.csv`` (schedule grid), ``database.csv`` (full
    resolution), ``statespace.csv`` (long format) and ``filters.csv`` (the filter chain's continuous
    coefficients, when there are filters); with a sampled controller the ``DIGITAL_CSV_FILES``."""
    out = Path(out)
    paths = [_write_frame(out / CSV_FILES["gains"], _frame(data.gains)),
             _write_frame(out / CSV_FILES["coefficients"], _frame(data.coefficients)),
             _write_frame(out / CSV_FILES["database"], _frame(data.database)),
             _write_frame(out / CSV_FILES["statespace"], statespace_long(data))]
    if data.filters is not None:
        paths.append(_write_frame(out / CSV_FILES["filters"], _frame(data.filters)))
    d = data.digital
    if d is not None:
        paths.append(_write_frame(out / DIGITAL_CSV_FILES["rows"], _frame(d.rows)))
        paths.append(_write_frame(out / DIGITAL_CSV_FILES["rule"], _frame(_rule_rows(d))))
        if d.sections:
            paths.append(_write_frame(out / DIGITAL_CSV_FILES["sections"], _frame(_section_columns(d.sections))))
        if d.filter_schedule is not None:
            paths.append(_write_frame(out / DIGITAL_CSV_FILES["schedule"], _frame(d.filter_schedule)))
    return paths


def _rule_rows(d) -> dict:
    """The digital controller's rule as key/value rows (``digital_rule.csv``)."""
    items = []
    for k, v in d.rule().items():
        if isinstance(v, dict):
            items += [(f"{k}.{b}", x) for b, x in v.items()]
        else:
            items.append((k, v))
    for i, (t0, t1) in enumerate(d.off_windows):
        items += [(f"integrator_off[{i}].t0_s", t0), (f"integrator_off[{i}].t1_s", t1)]
    return {"key": [k for k, _ in items], "value": [_plain(v) for _, v in items]}


def _section_columns(sections) -> dict:
    """The exported sections as columns (name, type, order, block, discretization, prewarp_rad_s,
    scheduled)."""
    rows = [s.to_dict() for s in sections]
    return {k: [_plain(r[k]) for r in rows] for k in rows[0]}


def _plain(v):
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    return float(v) if isinstance(v, (int, float, np.floating, np.integer)) else str(v)


def _digital_json(d) -> dict:
    return {**{k: (_plain(v) if not isinstance(v, dict) else {b: _plain(x) for b, x in v.items()})
               for k, v in d.rule().items()},
            "rows": _lists(d.rows), "integrator_off_windows": d.off_windows.tolist(),
            "sections": [{k: _plain(v) for k, v in s.to_dict().items()} for s in d.sections],
            "filter_schedule": None if d.filter_schedule is None else _lists(d.filter_schedule)}


def _lists(cols: dict) -> dict:
    return {k: np.asarray(v).tolist() for k, v in cols.items()}


def to_json_dict(data: ExportData) -> dict:
    """The JSON export as a plain dict (floats are exact: JSON keeps the shortest round-trip repr).
    ``gain_source`` is there only when the gains are a given table (not the LQ design's)."""
    out = {
        "format": "gcs-export",
        "format_version": JSON_FORMAT_VERSION,
        "project": data.project_name,
        "gcs_version": data.version,
        "generated": data.generated,
        "units": "SI, radians; matrices stacked as [instant][row][column]",
        "lq_design": data.lq,
        "events": [{"name": n, "t_s": t, "kind": k} for n, t, k in data.events],
        "gains": _lists(data.gains),
        "coefficients": _lists(data.coefficients),
        "database": _lists(data.database),
        "statespace": {"t_s": data.ss_t_s.tolist(), "states": list(data.states), "inputs": list(data.inputs),
                       "outputs": list(data.outputs), "A": data.A.tolist(), "B": data.B.tolist(),
                       "C": data.C.tolist(), "D": data.D.tolist(),
                       "closed_loop": "u = -y"},
        "filters": None if data.filters is None else {
            "sections": [{"name": n, "type": t, "order": o} for n, t, o in data.filter_sections],
            "coefficients": "H(s) = (b2 s^2 + b1 s + b0)/(a2 s^2 + a1 s + a0) per section, in chain order",
            **_lists(data.filters)},
    }
    if data.gain_source != "lq":
        out["gain_source"] = data.gain_source
    if data.digital is not None:
        out["digital_controller"] = _digital_json(data.digital)
    return out


def write_json(data: ExportData, out: Path) -> list[Path]:
    text = json.dumps(to_json_dict(data), ensure_ascii=False, allow_nan=False, separators=(",", ":"))
    return [atomic_write_text(Path(out) / JSON_FILE, text + "\n")]


def _col(v) -> np.ndarray:
    return np.asarray(v, dtype=float).reshape(-1, 1)


def _cell(names) -> np.ndarray:
    arr = np.empty((len(names), 1), dtype=object)
    for i, s in enumerate(names):
        arr[i, 0] = s
    return arr


def mat_dict(data: ExportData) -> dict:
    """The variables of the ``.mat`` file: one struct per table, n×1 double columns,
    matrices as nx×nx×n arrays (``statespace.A(:,:,k)`` is instant k), names as cell arrays.
    ``info.gain_source`` is there only when the gains are a given table."""
    lq = data.lq
    poles = np.asarray(lq["closed_loop_poles"], float)
    extra = {}
    d = data.digital
    if d is not None:
        rule = d.rule()
        extra["digital"] = {
            **{k: (v if not isinstance(v, dict) else {b: _plain(x) for b, x in v.items()})
               for k, v in rule.items() if not isinstance(v, bool)},
            "rows": {k: _col(v) for k, v in d.rows.items()},
            "integrator_off_windows": np.asarray(d.off_windows, float).reshape(-1, 2),
            "sections": {k: (_cell([str(x) for x in v]) if any(isinstance(x, str) for x in v) else _col(v))
                         for k, v in _section_columns(d.sections).items()} if d.sections else {"present": 0.0},
            "filter_schedule": ({"present": 0.0} if d.filter_schedule is None
                                else {"present": 1.0, **{k: _col(v) for k, v in d.filter_schedule.items()}})}
    info = {"project": data.project_name, "gcs_version": data.version, "generated": data.generated,
            "units": "SI, radians", "closed_loop": "u = -y"}
    if data.gain_source != "lq":
        info["gain_source"] = data.gain_source
    return {
        "info": info,
        "lq": {"t_design_s": lq["t_design_s"], "M_alpha": lq["M_alpha"], "M_beta": lq["M_beta"],
               "Q": np.asarray(lq["Q"], float), "R": lq["R"], "K_lqr": np.asarray(lq["K_lqr"], float).reshape(1, -1),
               "KP": lq["KP"], "KI": lq["KI"], "KD": lq["KD"], "zeta": lq["zeta"], "omega_d": lq["omega_d"],
               "p0": lq["p0"], "closed_loop_poles": (poles[:, 0] + 1j * poles[:, 1]).reshape(-1, 1)},
        "gains": {k: _col(v) for k, v in data.gains.items()},
        "coefficients": {k: _col(v) for k, v in data.coefficients.items()},
        "database": {k: _col(v) for k, v in data.database.items()},
        "statespace": {"t_s": _col(data.ss_t_s), "A": np.moveaxis(data.A, 0, -1),
                       "B": np.moveaxis(data.B, 0, -1), "C": np.moveaxis(data.C, 0, -1),
                       "D": np.moveaxis(data.D, 0, -1), "states": _cell(data.states),
                       "inputs": _cell(data.inputs), "outputs": _cell(data.outputs)},
        "filters": ({"present": 0.0} if data.filters is None
                    else {"present": 1.0, "names": _cell([s[0] for s in data.filter_sections]),
                          "types": _cell([s[1] for s in data.filter_sections]),
                          "orders": _col([s[2] for s in data.filter_sections]),
                          **{k: _col(v) for k, v in data.filters.items()}}),
        "events": {"name": _cell([e[0] for e in data.events]), "t_s": _col([e[1] for e in data.events]),
                   "kind": _cell([e[2] for e in data.events])},
        **extra,
    }


def write_mat(data: ExportData, out: Path) -> list[Path]:
    """``gcs_export.mat`` (MATLAB 5 format, readable by MATLAB, Octave and scipy.io.loadmat)."""
    from scipy.io import savemat

    buf = io.BytesIO()
    savemat(buf, mat_dict(data), oned_as="column", do_compression=True, long_field_names=True)
    return [atomic_write_bytes(Path(out) / MAT_FILE, buf.getvalue())]
