"""GCS steps 1–2 end to end: database → LQ design → gain table.

>>> from gcs_core import load_project, design
>>> result = design(load_project("sample_projects/vls_pitch.json"))
>>> result.lq.KP, result.gains.to_pandas().head()

A project with ``gains: {table: PATH}`` uses that table (heritage gains, a PD schedule from
another tool) instead of the Eq. 7 schedule: ``result.gains`` is the table used, the LQ design
and its Eq. 7 table (``result.lq``, ``result.lq_gain_table``) stay for comparison.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .database import CoefficientTable, Event, load_coefficient_table, load_physical_database, parse_events
from .database.matfile import load_mat_database
from .design import (
    FaultInspection,
    FaultToleranceSpec,
    GainTable,
    LQDesign,
    gain_table,
    inspect_fault_tolerance,
    lq_design,
)
from .design.gains import resolve_gain_hold, resolve_integrator_off
from .design.heritage import load_heritage_gains
from .design.weights import MAX_QALPHA
from .errors import InputError
from .io_utils import InputFile, sha256_bytes
from .limits import check_database_file, check_schedule
from .project import Project
from .tables import time_grid

__all__ = ["DesignResult", "design", "load_database", "design_instant", "schedule_grid", "schedule_window",
           "flight_events"]


@dataclass(frozen=True)
class DesignResult:
    """Everything GCS steps 1–2 produce.

    Attributes
    ----------
    project : the project designed.
    database : the full-resolution coefficient table.
    coefficients : the coefficient table on the schedule grid.
    lq : the LQ design at the design instant.
    gains : the gain table used on the schedule grid — analysed, simulated, exported and reported —
        (capped when the project asks for it): the Eq. 7 schedule of ``lq``, or the project's
        ``gains.table`` resampled onto the grid.
    fault_inspection : the sensor-fault-tolerance inspection of ``gains``, or ``None`` when not
        configured.
    events : flight events (database and project), sorted by time.
    lq_gains : with a given gain table, the Eq. 7 schedule of the LQ design (same grid, same
        fault-tolerance treatment), for comparison; ``None`` when ``gains`` is that schedule.
    gain_source : ``"lq"`` (Eq. 7 of the LQ design) or ``"table: PATH"`` (``gains.table``).
    gain_input : the given gain table's :class:`~gcs_core.io_utils.InputFile` (``None`` for LQ gains).
    """

    project: Project
    database: CoefficientTable
    coefficients: CoefficientTable
    lq: LQDesign
    gains: GainTable
    fault_inspection: FaultInspection | None
    events: tuple[Event, ...]
    lq_gains: GainTable | None = None
    gain_source: str = "lq"
    gain_input: InputFile | None = None

    @property
    def t_s(self) -> np.ndarray:
        return self.gains.t_s

    @property
    def gains_from_table(self) -> bool:
        """True when ``gains`` is the project's ``gains.table``, not the LQ design's Eq. 7 schedule."""
        return self.gain_source != "lq"

    @property
    def lq_gain_table(self) -> GainTable:
        """The Eq. 7 gain table of the LQ design (``gains`` itself when those are the gains used)."""
        return self.lq_gains if self.lq_gains is not None else self.gains

    @property
    def gains_used(self) -> str:
        """One phrase saying which gains were used, for the CLI and the report."""
        if self.gains_from_table:
            return f"the gain table {self.gain_source.removeprefix('table: ')} (project key 'gains.table')"
        return "the LQ design's Eq. 7 schedule"

    @property
    def input_files(self) -> tuple[InputFile, ...]:
        """Every input of the design with the SHA-256 of the bytes that were parsed: the project
        (:meth:`Project.input_files`, a modified project marked so), each database file, the
        given gain table.  A database built in memory is hashed from its values."""
        db = self.database
        files = tuple(db.inputs)
        if not files:
            h = sha256_bytes(b"".join([np.ascontiguousarray(db.t_s, float).tobytes()]
                                      + [k.encode() + np.ascontiguousarray(v, float).tobytes()
                                         for k, v in sorted(db.columns.items())]))
            files = (InputFile(f"{db.source} (a table in memory: SHA-256 of its values)", h, 0, "database"),)
        return self.project.input_files() + files + ((self.gain_input,) if self.gain_input else ())

    @property
    def input_hashes(self) -> tuple[tuple[str, str, str], ...]:
        """(role, name, SHA-256) of :attr:`input_files`: the report's provenance table."""
        return tuple(f.row() for f in self.input_files)

    def gain_table_frame(self):
        """``gain_table.csv`` content: t_s, KP, KI, KD, integrator_on, … plus fault flags."""
        df = self.gains.to_pandas()
        if self.fault_inspection is not None:
            fi = self.fault_inspection.to_pandas().drop(columns=["t_s", "capped"])
            df = df.join(fi)
        return df


def load_database(project: Project) -> CoefficientTable:
    """Load the project's database (coefficient CSV, physical folder or MATLAB ``.mat`` file),
    within the operator limits (``docs/limits.md``); the table's ``inputs`` hold the SHA-256 of
    every file read."""
    db = project.data["database"]
    if "coefficients" in db:
        path = project.resolve(db["coefficients"], "database.coefficients")
        if path.is_dir():
            raise InputError("is a folder, not a coefficient CSV file (a folder of physical data goes in "
                             "'database.physical')", source=project.source,
                             key=f"key 'database.coefficients' = '{db['coefficients']}'")
        return load_coefficient_table(path, source=db["coefficients"])
    if "mat" in db:
        entry = db["mat"]
        path = project.resolve(entry["file"], "database.mat.file")
        if path.is_dir():
            raise InputError("is a folder, not a .mat file", source=project.source,
                             key=f"key 'database.mat.file' = '{entry['file']}'")
        return load_mat_database(path, entry.get("mapping"), source=entry["file"], mapping_source=project.source)
    folder = project.resolve(db["physical"], "database.physical")
    if not folder.is_dir():
        why = "is a file, not a folder of physical data" if folder.exists() else "physical database folder not found"
        raise InputError(why, source=project.source, key=f"key 'database.physical' = '{db['physical']}'")
    try:
        check_database_file(folder, source=db["physical"])
    except OSError as exc:
        from .io_utils import read_error

        raise read_error(exc, db["physical"]) from None
    return load_physical_database(folder, source=db["physical"])


def schedule_grid(project: Project, database: CoefficientTable) -> np.ndarray:
    """The schedule grid, checked against the operator limits (``max_instants``,
    ``min_schedule_step_s``) before it is built, and to lie inside the database time range."""
    s = project.data["schedule"]
    check_schedule(s["t_start_s"], s["t_end_s"], s["step_s"], source=project.source)
    t = time_grid(float(s["t_start_s"]), float(s["t_end_s"]), float(s["step_s"]))
    lo, hi = database.t_s[0], database.t_s[-1]
    if t[0] < lo - 1e-9 or t[-1] > hi + 1e-9:
        raise InputError(f"the schedule [{t[0]:g}, {t[-1]:g}] s is outside the database time range "
                         f"[{lo:g}, {hi:g}] s", source=project.source, key="key 'schedule'")
    return t


def schedule_window(project: Project) -> tuple[float, float]:
    """(t_start_s, t_end_s) of the project's schedule [s]."""
    s = project.data["schedule"]
    return float(s["t_start_s"]), float(s["t_end_s"])


def design_instant(project: Project, database: CoefficientTable) -> float:
    """The design time [s]: the database row of maximum |Qα| inside the schedule window
    (``design_time: "max_qalpha"``, the default) or the time the user gives."""
    choice = project.data["lq"].get("design_time", MAX_QALPHA)
    if choice == MAX_QALPHA:
        t = database.max_qalpha_time(window=schedule_window(project))
        if t is None:
            raise InputError("design_time 'max_qalpha' needs the column 'q_alpha', or 'q_dyn' and "
                             "'alpha_deg', in the database; give a design time in seconds instead",
                             source=project.source, key="key 'lq.design_time'")
        return t
    t = float(choice)
    if not (database.t_s[0] <= t <= database.t_s[-1]):
        raise InputError(f"design time {t:g} s is outside the database time range "
                         f"[{database.t_s[0]:g}, {database.t_s[-1]:g}] s", source=project.source,
                         key="key 'lq.design_time'")
    return t


def flight_events(project: Project, database: CoefficientTable) -> tuple[Event, ...]:
    """Database events merged with the project's ``events`` (duplicates removed), by time."""
    events = {(e.name, round(e.t_s, 9)): e for e in database.events}
    for e in parse_events(project.data.get("events", []), source=project.source):
        events[(e.name, round(e.t_s, 9))] = e
    return tuple(sorted(events.values(), key=lambda e: e.t_s))


def fault_spec(project: Project) -> FaultToleranceSpec | None:
    ft = project.data.get("fault_tolerance")
    if not ft:
        return None
    g = ft.get("rate_gyro", {})
    a = ft.get("attitude", {})
    return FaultToleranceSpec(
        rate_gyro_error_rad_s=float(np.deg2rad(abs(g.get("bias_deg_s", 0.0)) + g.get("noise_deg_s", 0.0))),
        attitude_error_rad=float(np.deg2rad(abs(a.get("bias_deg", 0.0)) + a.get("noise_deg", 0.0))),
        max_fraction=float(ft.get("max_fraction", 0.2)),
        max_deflection_rad=project.max_deflection_rad,
        cap=bool(ft.get("cap", False)),
    )


def design(project: Project, database: CoefficientTable | None = None) -> DesignResult:
    """GCS steps 1–2: LQ design at the design instant, then Eq. 7 at every schedule instant.

    With ``gains: {table: PATH}`` in the project, that table resampled onto the schedule is the
    gain table used (``DesignResult.gains``); the LQ design and its Eq. 7 table are still
    computed, for comparison (``lq``, ``lq_gains``).  The sensor-fault inspection applies to the
    gains used (and to the comparison table alike)."""
    db = database if database is not None else load_database(project)
    t_grid = schedule_grid(project, db)
    t_d = design_instant(project, db)
    at_d = db.at([t_d])
    lq = lq_design(float(at_d["M_alpha"][0]), float(at_d["M_beta"][0]), project.data["lq"]["Q"],
                   project.data["lq"]["R"], t_design_s=t_d, source=project.source)
    coeffs = db.at(t_grid)
    events = flight_events(project, db)
    off = resolve_integrator_off(project.data["schedule"].get("integrator_off", []), events, source=project.source)
    hold = resolve_gain_hold(project.data["schedule"].get("gain_hold", []), events, source=project.source)
    eq7 = gain_table(t_grid, coeffs["M_alpha"], coeffs["M_beta"], lq.zeta, lq.omega_d, lq.p0, off, source=db.source,
                     gain_hold=hold)
    given = None
    if project.data.get("gains"):
        given = load_heritage_gains(project.data["gains"], t_grid, resolve=project.resolve, source=project.source,
                                    M_beta=coeffs["M_beta"], integrator_off=off)
    gains = eq7 if given is None else given.gains
    spec = fault_spec(project)
    inspection = None
    if spec is not None:
        gains, inspection = inspect_fault_tolerance(gains, spec)
        if given is not None:
            eq7 = inspect_fault_tolerance(eq7, spec)[0]
    if given is None:
        return DesignResult(project, db, coeffs, lq, gains, inspection, events)
    return DesignResult(project, db, coeffs, lq, gains, inspection, events, lq_gains=eq7,
                        gain_source=f"table: {given.table}", gain_input=given.input)
