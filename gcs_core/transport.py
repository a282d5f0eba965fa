"""The plain-data form in which a session's design inputs reach a worker of a Dask cluster
(``docs/app.md`` § Dask): the project as its canonical JSON text, the coefficient table as its
arrays, the gain-table edits as numbers.

Everything a user typed or uploaded is untrusted when it reaches a worker, so no object built
from it travels: :func:`design_inputs` makes a dict of strings, numbers and float arrays, and the
worker rebuilds the project and the table with the loaders' own validation
(:func:`~gcs_core.project.loads_project`, ``from_columns``, ``parse_events``, ``gain_edit``), so
it never depends on the sender having validated them.  The provenance a report prints (the
project file's name, the SHA-256 of the bytes read when the session opened it) travels as the
strings it is, so a report built on a worker carries the same input hashes as one built in the
server.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from .errors import InputError
from .io_utils import InputFile

__all__ = ["design_inputs", "project_from_inputs", "table_from_inputs", "design_from_inputs"]


def _file_row(f: InputFile) -> list:
    return [f.name, f.sha256, int(f.n_bytes), f.role]


def _input_file(row, key: str) -> InputFile:
    try:
        name, sha, n, role = row
        return InputFile(str(name), str(sha), int(n), str(role))
    except (TypeError, ValueError):
        raise InputError("not a (name, SHA-256, bytes, role) row", source="design inputs", key=key) from None


def design_inputs(project, database, gain_edits=()) -> dict:
    """The plain dict of ``project`` (a :class:`~gcs_core.project.Project`), its ``database``
    (a :class:`~gcs_core.database.CoefficientTable`) and the user's gain-table edits
    ``((column, t_s, value), …)``."""
    return {
        "project": {
            "text": project.to_json(),
            "path": str(project.path) if project.path is not None else None,
            "base_dir": str(project.base_dir),
            "origin": _file_row(project.origin) if project.origin is not None else None,
            "origin_json_sha256": project.origin_json_sha256,
        },
        "database": {
            "t_s": np.asarray(database.t_s, float),
            "columns": {str(k): np.asarray(v, float) for k, v in database.columns.items()},
            "events": [e.to_dict() for e in database.events],
            "source": str(database.source),
            "warnings": [str(w) for w in database.warnings],
            "inputs": [_file_row(f) for f in database.inputs],
        },
        "gain_edits": [[str(c), float(t), float(v)] for c, t, v in gain_edits],
    }


def project_from_inputs(inputs: dict):
    """The :class:`~gcs_core.project.Project` of :func:`design_inputs`, parsed and validated from
    its JSON text (strict JSON, the schema) with the server's paths rule whatever the sender's:
    no absolute path and no ``..`` (the gain table a project names is the one file a worker
    reads)."""
    from .project import loads_project

    p = inputs["project"]
    path = Path(p["path"]) if p.get("path") else None
    project = loads_project(str(p["text"]), base_dir=Path(str(p["base_dir"])),
                            strict_paths=True,
                            source=path.name if path is not None else None)
    origin = _input_file(p["origin"], "origin") if p.get("origin") is not None else None
    sha = p.get("origin_json_sha256")
    return replace(project, path=path, origin=origin, origin_json_sha256=None if sha is None else str(sha))


def table_from_inputs(inputs: dict):
    """The :class:`~gcs_core.database.CoefficientTable` of :func:`design_inputs`, validated as a
    loaded table is (``from_columns``: finite values, the bending modes complete, the ranges)."""
    from .database import parse_events
    from .database.coefficients import from_columns

    d = inputs["database"]
    source = str(d.get("source", "database"))
    columns = {str(k): np.asarray(v, float) for k, v in dict(d["columns"]).items()}
    t_s = np.asarray(d["t_s"], float)
    if t_s.ndim != 1 or any(np.shape(v) != t_s.shape for v in columns.values()):
        raise InputError("every column must have one value per flight instant", source=source)
    if np.any(np.diff(t_s) <= 0):
        raise InputError("t_s must increase strictly", source=source, key="column 't_s'")
    return from_columns({"t_s": t_s, **columns}, events=parse_events(list(d.get("events", ())), source=source),
                        source=source, warnings=tuple(str(w) for w in d.get("warnings", ())),
                        inputs=tuple(_input_file(r, "database inputs") for r in d.get("inputs", ())))


def design_from_inputs(inputs: dict):
    """The project, its database and its design with the gain edits applied (what the app's
    recompute chain computes for the same inputs): ``(project, table, DesignResult)``."""
    from .design.gains import apply_gain_edits, gain_edit
    from .pipeline import design

    project = project_from_inputs(inputs)
    table = table_from_inputs(inputs)
    edits = tuple(gain_edit(*e) for e in inputs.get("gain_edits", ()))
    result = design(project, table)
    return project, table, replace(result, gains=apply_gain_edits(result.gains, edits))
