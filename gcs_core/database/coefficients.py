"""The coefficient table: one row per flight instant, SI units, radians.

Sign convention (``docs/conventions.md``): the paper's Eq. 5,
θ̈ = M_alpha·θ − M_beta·β, so ``M_beta < 0`` for a nozzle aft of the centre of mass
and ``M_alpha > 0`` for an aerodynamically unstable airframe.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Mapping

import numpy as np

from ..errors import InputError
from ..tables import check_rows, interp_columns, read_csv_table, read_text_input
from .events import Event

__all__ = ["CoefficientTable", "load_coefficient_table", "COEFFICIENT_COLUMNS", "BENDING_FIELDS"]

#: Columns of a coefficient table with their units (documentation and validation).
COEFFICIENT_COLUMNS: dict[str, str] = {
    "t_s": "s, flight time, strictly increasing",
    "M_alpha": "1/s², aerodynamic moment per rad of angle of attack (> 0 unstable)",
    "M_beta": "1/s², control moment per rad of nozzle deflection (< 0 for a nozzle aft of the c.g.)",
    "M_q": "1/s, pitch damping (θ̈ contains −M_q·θ̇)",
    "Z_alpha": "m/s², normal acceleration per rad of angle of attack (aerodynamic + axial thrust − drag)",
    "Z_alpha_aero": "m/s², aerodynamic part q·S·CNα/m of Z_alpha, the only part the wind acts through "
                    "(optional; without it a wind scenario assumes 0, see docs/coefficients.md)",
    "Z_beta": "m/s², normal acceleration per rad of nozzle deflection",
    "U": "m/s, velocity along the body x axis",
    "q_dyn": "Pa, dynamic pressure",
    "alpha_deg": "deg, angle of attack of the nominal (design-wind) trajectory",
    "altitude_m": "m, geometric altitude of the trajectory (reads the wind profile)",
    "gamma_deg": "deg, flight-path angle above the local horizontal (a horizontal wind in the pitch "
                 "plane has the normal component V_w·sin γ)",
    "q_alpha": "Pa·rad, aerodynamic load Qα = q·α (Eq. 8)",
    "notch_omega": "rad/s, notch frequency (tracks over flight when present)",
    "notch_zeta_zero": "notch numerator damping",
    "notch_zeta_pole": "notch denominator damping",
    "thrust_n": "N, thrust of the steering (vectored) engines, the thrust of M_beta (disturbance torques)",
    "inertia_kgm2": "kg·m², moment of inertia about the c.g., axis of the plane (disturbance torques)",
    "thrust_axial_n": "N, all the thrust along the body axis, vectored and fixed engines (c.g.-offset torque; "
                      "defaults to thrust_n)",
}
REQUIRED = ("t_s", "M_alpha", "M_beta")
#: Per-mode bending columns ``bendN_<field>`` with units; ``slope_att`` is optional.
BENDING_FIELDS: dict[str, str] = {
    "omega": "rad/s, modal frequency",
    "zeta": "modal damping ratio",
    "gain": "m/s² per rad of nozzle (η̈ + 2ζωη̇ + ω²η = gain·β, η in m)",
    "slope_gyro": "rad/m, mode slope at the rate gyro",
    "slope_att": "rad/m, mode slope at the attitude sensor (defaults to slope_gyro)",
}
_BEND_RE = re.compile(r"bend(\d+)_(omega|zeta|gain|slope_gyro|slope_att)\Z")
# Event-flag columns allowed in a coefficient CSV: 0/1 marks where the event happens.
_EVENT_COLUMN_KINDS = {"liftoff": "liftoff", "burnout": "burnout", "separation": "separation",
                       "ignition": "ignition", "end_of_control": "end_of_control"}


@dataclass(frozen=True)
class CoefficientTable:
    """Time-varying launcher coefficients.

    Attributes
    ----------
    t_s : flight times [s], strictly increasing.
    columns : name → array over ``t_s`` (SI units, see :data:`COEFFICIENT_COLUMNS`).
    events : flight events from the database.
    source : where the data came from (file or folder name), used in errors.
    inputs : the files read to build the table, with the SHA-256 of the bytes read
        (:class:`~gcs_core.io_utils.InputFile`; empty for a table built in memory).
    """

    t_s: np.ndarray
    columns: Mapping[str, np.ndarray]
    events: tuple[Event, ...] = ()
    source: str = "database"
    warnings: tuple[str, ...] = field(default=())
    inputs: tuple = field(default=())

    # -- access -----------------------------------------------------------------
    def __contains__(self, name: str) -> bool:
        return name in self.columns

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise InputError("column not in the database", source=self.source,
                             key=f"column '{name}'") from None

    def get(self, name: str, default: float | None = None) -> np.ndarray | None:
        """Column ``name``, or a constant array of ``default`` (``None`` when no default)."""
        if name in self.columns:
            return self.columns[name]
        if default is None:
            return None
        return np.full(self.t_s.shape, float(default))

    @property
    def n_instants(self) -> int:
        return int(self.t_s.size)

    @property
    def n_bending(self) -> int:
        """Number of bending modes N (columns ``bend1_*`` … ``bendN_*``)."""
        modes = {int(m.group(1)) for c in self.columns if (m := _BEND_RE.match(c))}
        return max(modes) if modes else 0

    def bending(self, i: int) -> dict[str, np.ndarray]:
        """Arrays ``omega, zeta, gain, slope_gyro, slope_att`` of mode ``i`` (1-based)."""
        c = self.columns
        out = {f: c[f"bend{i}_{f}"] for f in ("omega", "zeta", "gain", "slope_gyro")}
        out["slope_att"] = c.get(f"bend{i}_slope_att", out["slope_gyro"])
        return out

    @property
    def q_alpha(self) -> np.ndarray | None:
        """Aerodynamic load Qα = q·α [Pa·rad] (Eq. 8), from ``q_alpha`` or ``q_dyn``·``alpha_deg``."""
        if "q_alpha" in self.columns:
            return self.columns["q_alpha"]
        if "q_dyn" in self.columns and "alpha_deg" in self.columns:
            return self.columns["q_dyn"] * np.deg2rad(self.columns["alpha_deg"])
        return None

    def max_qalpha_time(self, window: tuple[float, float] | None = None) -> float | None:
        """Time [s] of the row of maximum |Qα| (the first one on a tie), among the rows inside
        ``window`` = (t0, t1) [s] (inclusive, 1e-9 s tolerance) or all rows; ``None`` when the
        table has no Qα (:attr:`q_alpha`)."""
        qa = self.q_alpha
        if qa is None:
            return None
        if window is None:
            return float(self.t_s[int(np.argmax(np.abs(qa)))])
        t0, t1 = window
        idx = np.nonzero((self.t_s >= t0 - 1e-9) & (self.t_s <= t1 + 1e-9))[0]
        if idx.size == 0:
            raise InputError(f"no database row inside [{t0:g}, {t1:g}] s to find the max-Qα instant in",
                             source=self.source)
        return float(self.t_s[idx[np.argmax(np.abs(qa[idx]))]])

    # -- transformations ----------------------------------------------------------
    def at(self, t_s) -> "CoefficientTable":
        """The table linearly interpolated at times ``t_s`` (must lie in the table range)."""
        t_new = np.atleast_1d(np.asarray(t_s, dtype=float))
        cols = interp_columns(self.t_s, self.columns, t_new, source=self.source)
        return replace(self, t_s=t_new, columns=cols)

    def scaled(self, **factors: float) -> "CoefficientTable":
        """A copy with columns multiplied by factors, e.g. ``scaled(M_alpha=1.2)``."""
        cols = dict(self.columns)
        for k, f in factors.items():
            cols[k] = self[k] * float(f)
        return replace(self, columns=cols)

    def with_columns(self, **cols) -> "CoefficientTable":
        new = dict(self.columns)
        new.update({k: np.asarray(v, dtype=float) for k, v in cols.items()})
        return replace(self, columns=new)

    def to_pandas(self):
        """A ``pandas.DataFrame`` with ``t_s`` first, plus ``q_alpha`` when derivable."""
        import pandas as pd

        data = {"t_s": self.t_s}
        data.update(self.columns)
        if "q_alpha" not in data and self.q_alpha is not None:
            data["q_alpha"] = self.q_alpha
        return pd.DataFrame(data)

    def write_csv(self, path) -> None:
        """Write the table as a coefficient CSV that :func:`load_coefficient_table` reads back."""
        from ..io_utils import atomic_write_text

        atomic_write_text(path, self.to_pandas().to_csv(index=False, float_format="%.10g"))


def _check_z_alpha_aero(table: CoefficientTable) -> list[str]:
    """Errors for a ``Z_alpha_aero`` column that cannot be the aerodynamic part of ``Z_alpha``
    (not finite, no ``Z_alpha``, the other sign); the warning where it exceeds ``Z_alpha``
    (legal: the drag exceeds the axial thrust there, Zα − Zα_aero = (T − D)/m < 0)."""
    src, t, c = table.source, table.t_s, table.columns
    if "Z_alpha_aero" not in c:
        return []
    zaa = c["Z_alpha_aero"]
    check_rows(~np.isfinite(zaa), "must be a finite number", source=src, column="Z_alpha_aero", t_s=t)
    if "Z_alpha" not in c:
        raise InputError("needs the column 'Z_alpha' (Z_alpha_aero is its aerodynamic part)", source=src,
                         key="column 'Z_alpha_aero'")
    za = c["Z_alpha"]
    bad = np.sign(zaa) * np.sign(za) < 0
    if np.any(bad):
        i = int(np.argmax(bad))
        raise InputError(f"Z_alpha_aero = {zaa[i]:g} m/s² has the other sign than Z_alpha = {za[i]:g} m/s² "
                         "(it is the aerodynamic part q·S·CNα/m of Z_alpha)", source=src,
                         key="column 'Z_alpha_aero'", row=i + 1, time_s=t[i])
    # differences below a millionth of the table's largest |Z_alpha| are rounding (e.g. a coast
    # in near vacuum, where T = 0 and the drag is ~1e-11 m/s²)
    above = np.abs(zaa) - np.abs(za) > 1e-6 * float(np.max(np.abs(za)))
    if not np.any(above):
        return []
    ts = t[above]
    where = f"at {ts[0]:g} s" if ts.size == 1 else f"at {ts.size} instants between {ts[0]:g} and {ts[-1]:g} s"
    return [f"Z_alpha_aero exceeds Z_alpha {where}: the drag exceeds the axial thrust there (legal; the "
            "wind then acts on α through more than the whole Z_alpha)"]


def _validate(table: CoefficientTable) -> list[str]:
    """Raise an :class:`InputError` on the first bad value; return the table's warnings."""
    src = table.source
    t = table.t_s
    for name, v in {"t_s": t, **table.columns}.items():  # computed columns too (physical data)
        check_rows(~np.isfinite(v), "must be a finite number (got NaN or Inf)", source=src, column=name,
                   t_s=None if name == "t_s" else t)
    if "U" in table.columns:
        check_rows(table.columns["U"] < 0, "velocity must be ≥ 0", source=src, column="U", t_s=t)
    if "q_dyn" in table.columns:
        check_rows(table.columns["q_dyn"] < 0, "dynamic pressure must be ≥ 0", source=src, column="q_dyn",
                   t_s=t)
    for n in range(1, table.n_bending + 1):
        for f in ("omega", "zeta", "gain", "slope_gyro"):
            if f"bend{n}_{f}" not in table.columns:
                raise InputError(
                    f"bending mode {n} is incomplete: column 'bend{n}_{f}' is missing "
                    "(each mode needs omega, zeta, gain and slope_gyro)", source=src)
        om = table.columns[f"bend{n}_omega"]
        ze = table.columns[f"bend{n}_zeta"]
        check_rows(om <= 0, "must be > 0", source=src, column=f"bend{n}_omega", t_s=t)
        check_rows((ze < 0) | (ze >= 1), "must be in [0, 1)", source=src, column=f"bend{n}_zeta", t_s=t)
    # any subset of the notch_* columns: each overrides its constant of the project's notch
    # (gcs_core.model.filters.filter_chain, which also checks zeta_zero < zeta_pole instant by instant)
    if "notch_omega" in table.columns:
        check_rows(table.columns["notch_omega"] <= 0, "must be > 0", source=src, column="notch_omega", t_s=t)
    for col in ("notch_zeta_zero", "notch_zeta_pole"):
        if col in table.columns:
            check_rows(table.columns[col] < 0, "must be ≥ 0", source=src, column=col, t_s=t)
    if "gamma_deg" in table.columns:
        check_rows(np.abs(table.columns["gamma_deg"]) > 90.0, "must be in [−90, 90] degrees", source=src,
                   column="gamma_deg", t_s=t)
    for c in ("thrust_n", "thrust_axial_n"):
        if c in table.columns:
            check_rows(table.columns[c] < 0, "must be ≥ 0", source=src, column=c, t_s=t)
    if "inertia_kgm2" in table.columns:
        check_rows(table.columns["inertia_kgm2"] <= 0, "must be > 0", source=src, column="inertia_kgm2", t_s=t)
    return _check_z_alpha_aero(table)


def from_columns(columns: Mapping[str, np.ndarray], *, events=(), source="database",
                 warnings=(), inputs=()) -> CoefficientTable:
    """Build and validate a :class:`CoefficientTable` from ``t_s`` plus columns."""
    cols = {k: np.asarray(v, dtype=float) for k, v in columns.items() if k != "t_s"}
    table = CoefficientTable(np.asarray(columns["t_s"], dtype=float), cols, tuple(events), source,
                             tuple(warnings), tuple(inputs))
    found = _validate(table)
    return replace(table, warnings=tuple(dict.fromkeys(table.warnings + tuple(found)))) if found else table


def load_coefficient_table(path_or_text, source: str | None = None) -> CoefficientTable:
    """Read a coefficient CSV.

    Required columns ``t_s``, ``M_alpha``, ``M_beta``; the optional ones are listed in
    :data:`COEFFICIENT_COLUMNS` and :data:`BENDING_FIELDS`, plus 0/1 event-flag columns
    ``liftoff``, ``burnout``, ``separation``, ``ignition``, ``end_of_control``.
    ``path_or_text`` may be ``(text or bytes, name)`` for uploaded data; the table's ``inputs``
    hold the SHA-256 of the bytes parsed.
    """
    optional = [c for c in COEFFICIENT_COLUMNS if c not in REQUIRED] + list(_EVENT_COLUMN_KINDS)
    text, record = read_text_input(path_or_text, source=source)
    raw = read_csv_table(
        (text, record.name),
        required=REQUIRED,
        optional=optional,
        patterns=[r"bend\d+_(omega|zeta|gain|slope_gyro|slope_att)"],
        index="t_s",
        source=source,
    )
    src = source or (path_or_text[1] if isinstance(path_or_text, tuple) else Path(path_or_text).name)
    if "alpha_deg" in raw and "q_alpha" in raw and "q_dyn" in raw:
        derived = raw["q_dyn"] * np.deg2rad(raw["alpha_deg"])
        bad = np.abs(raw["q_alpha"] - derived) > 1e-6 * np.maximum(1.0, np.abs(derived))
        if np.any(bad):
            i = int(np.argmax(bad))
            raise InputError(f"q_alpha = {raw['q_alpha'][i]:g} disagrees with q_dyn·alpha = {derived[i]:g}; "
                             "give one of them, or consistent values", source=src,
                             key="column 'q_alpha'", row=i + 1, time_s=raw["t_s"][i])
    events = []
    for col, kind in _EVENT_COLUMN_KINDS.items():
        if col in raw:
            flags = raw.pop(col)
            for i in np.nonzero(flags != 0)[0]:
                events.append(Event(f"{col.replace('_', ' ')} at {raw['t_s'][i]:g} s",
                                    float(raw["t_s"][i]), kind))
    return from_columns(raw, events=sorted(events, key=lambda e: e.t_s), source=src, inputs=(record,))
