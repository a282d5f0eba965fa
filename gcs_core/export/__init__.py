"""Data-file exports for digital and hardware-in-the-loop simulation (``docs/exports.md``).

>>> from gcs_core import load_project, design
>>> from gcs_core.export import write_exports
>>> write_exports(design(load_project("project.json")), "out/export", formats=("mat", "c"))

Formats: ``csv`` (one file per table), ``json`` (one document), ``mat`` (MATLAB/Simulink
structs via scipy.io) and ``c`` (a C99 header with ``static const`` tables, and with a sampled
controller the reference ``gcs_step()``, :mod:`.cstep`).
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from .cheader import C_FILE, c_header, write_c
from .cstep import C_CONTROLLER_FILES, C_REALS, controller_c_files
from .data import FILTER_COEFFICIENTS, GAIN_COLUMNS, ExportData, export_data, filter_columns
from .writers import (CSV_FILES, DIGITAL_CSV_FILES, JSON_FILE, MAT_FILE, mat_dict, statespace_long, to_json_dict,
                      write_csv, write_json, write_mat)

__all__ = ["EXPORT_FORMATS", "ExportData", "export_data", "write_exports", "parse_formats", "c_header",
           "mat_dict", "to_json_dict", "statespace_long", "GAIN_COLUMNS", "FILTER_COEFFICIENTS", "filter_columns",
           "CSV_FILES", "DIGITAL_CSV_FILES",
           "JSON_FILE", "MAT_FILE", "C_FILE", "C_CONTROLLER_FILES", "C_REALS", "controller_c_files"]

_WRITERS = {"csv": write_csv, "json": write_json, "mat": write_mat, "c": write_c}
#: The export formats, in the order they are written.
EXPORT_FORMATS = tuple(_WRITERS)


def parse_formats(text, known=EXPORT_FORMATS, option="--format") -> tuple[str, ...]:
    """``"csv,mat"`` → ``("csv", "mat")``; an unknown name is an :class:`InputError`."""
    items = [t.strip().lower() for t in (text.split(",") if isinstance(text, str) else text)]
    items = [t for t in items if t]
    if not items:
        raise InputError(f"give at least one format ({', '.join(known)})", key=option)
    for t in items:
        if t not in known:
            raise InputError(f"unknown format '{t}'; the formats are {', '.join(known)}", key=option)
    return tuple(dict.fromkeys(items))


def write_exports(result_or_data, out_dir, formats=EXPORT_FORMATS, c_real: str = "double") -> dict[str, list[Path]]:
    """Write the exports of a ``DesignResult`` (or an :class:`ExportData`) into ``out_dir``;
    return {format: [paths]}.  Every file is written atomically.  ``c_real`` ("double" or
    "float") is the arithmetic of the C controller step (projects with ``controller.sample_s``)."""
    formats = parse_formats(formats)
    if c_real not in C_REALS:
        raise InputError(f"unknown C type '{c_real}'; valid: {', '.join(C_REALS)}", key="--c-type")
    data = result_or_data if isinstance(result_or_data, ExportData) else export_data(result_or_data)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return {f: (write_c(data, out, c_real) if f == "c" else _WRITERS[f](data, out)) for f in formats}
