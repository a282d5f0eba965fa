"""Scheduled gain table (paper Eq. 7).

With ζ, ωd and p0 fixed by the LQ design, at every instant::

    KP = −(Mα + 2ζ·ωd·p0 + ωd²)/Mβ
    KI = −p0·ωd²/Mβ
    KD = −(p0 + 2ζ·ωd)/Mβ

so the simplified closed loop keeps the LQ poles through the whole flight where the
integrator is on.  Inside integrator-off windows KI = 0.  A user may overwrite single values of
the table (:func:`apply_gain_edits`).

Integrator-off windows (``schedule.integrator_off``) are closed intervals [t0, t1] of flight time,
given as ``[t0, t1]`` or relative to a flight event, ``{"event": NAME, "before_s": b, "after_s":
a}`` = [t_event − b, t_event + a]; :func:`resolve_integrator_off` turns them into absolute
windows against the events of the database and the project (exact names).

Gain-hold windows (``schedule.gain_hold``, same two forms, :func:`resolve_gain_hold`): the flight
software stops following the schedule at t0 and keeps KP, KI and KD at their Eq. 7 values at t0
(linear in the schedule grid) over (t0, t1]; KI stays 0 where an integrator-off window says so.
This is the usual treatment of a staging transient, where Mβ collapses for a second or two (a
hot-staging overlap, a tail-off) and Eq. 7 would raise the gains, and with them the loop gain of
the bending modes, by the same factor (``docs/project-format.md`` § gain-hold windows).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import DesignError, InputError
from ..tables import did_you_mean

__all__ = ["GainTable", "eq7_gains", "gain_table", "integrator_mask", "GAIN_COLUMNS", "gain_edit",
           "apply_gain_edits", "resolve_integrator_off", "integrator_windows", "format_integrator_off",
           "resolve_gain_hold", "gain_hold_windows", "hold_gains"]

#: The gains of the table, the columns a user may edit: KP [rad/rad], KI [1/s], KD [s].
GAIN_COLUMNS = ("KP", "KI", "KD")


@dataclass(frozen=True)
class GainTable:
    """Gains on the schedule grid.

    Attributes
    ----------
    t_s : schedule times [s].
    KP [rad/rad], KI [1/s], KD [s] : gains (Eq. 7 convention), KI = 0 where the integrator is off.
    integrator_on : bool per instant.
    KP_uncapped, KD_uncapped : the Eq. 7 values before any sensor-fault cap.
    capped : bool per instant, True where a fault-tolerance cap lowered KP or KD.
    """

    t_s: np.ndarray
    KP: np.ndarray
    KI: np.ndarray
    KD: np.ndarray
    integrator_on: np.ndarray
    KP_uncapped: np.ndarray
    KD_uncapped: np.ndarray
    capped: np.ndarray

    def at(self, t_s):
        """(KP, KI, KD, integrator_on) linearly interpolated at ``t_s`` (integrator flag: nearest-left)."""
        t = np.asarray(t_s, dtype=float)
        idx = np.clip(np.searchsorted(self.t_s, t, side="right") - 1, 0, self.t_s.size - 1)
        return (np.interp(t, self.t_s, self.KP), np.interp(t, self.t_s, self.KI),
                np.interp(t, self.t_s, self.KD), self.integrator_on[idx])

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame({
            "t_s": self.t_s, "KP": self.KP, "KI": self.KI, "KD": self.KD,
            "integrator_on": self.integrator_on.astype(int),
            "KP_uncapped": self.KP_uncapped, "KD_uncapped": self.KD_uncapped,
            "capped": self.capped.astype(int),
        })


def eq7_gains(M_alpha, M_beta, zeta, omega_d, p0):
    """KP, KI, KD of Eq. 7 (vectorised over instants)."""
    M_alpha = np.asarray(M_alpha, dtype=float)
    M_beta = np.asarray(M_beta, dtype=float)
    KP = -(M_alpha + 2.0 * zeta * omega_d * p0 + omega_d**2) / M_beta
    KI = -(p0 * omega_d**2) / M_beta
    KD = -(p0 + 2.0 * zeta * omega_d) / M_beta
    return KP, KI, KD


def integrator_mask(t_s, windows) -> np.ndarray:
    """True where the integrator is on: outside every closed window [t0, t1] (absolute windows,
    see :func:`resolve_integrator_off` for the event-relative form)."""
    t = np.asarray(t_s, dtype=float)
    on = np.ones(t.shape, dtype=bool)
    for w in windows or ():
        if isinstance(w, dict):
            raise TypeError("integrator_mask takes absolute windows [t0, t1]: resolve the event-relative "
                            "entries first (resolve_integrator_off)")
        t0, t1 = w
        on &= ~((t >= t0) & (t <= t1))
    return on


def resolve_integrator_off(entries, events=(), source="project") -> tuple[tuple[float, float], ...]:
    """Absolute integrator-off windows ((t0, t1), …) [s] from the ``schedule.integrator_off``
    entries: ``[t0, t1]`` as given, ``{"event": NAME, "before_s": b, "after_s": a}`` (b, a ≥ 0,
    default 0) as [t_e − b, t_e + a], t_e the time of the event named exactly NAME among
    ``events`` (:class:`~gcs_core.database.Event`, the database's and the project's).

    An unknown name, or a name given to events at two different times, is an :class:`InputError`
    naming the key ``schedule.integrator_off[i].event`` (with a "did you mean" hint and the known
    events).
    """
    return _resolve_windows(entries, events, source, "schedule.integrator_off")


def resolve_gain_hold(entries, events=(), source="project") -> tuple[tuple[float, float], ...]:
    """Absolute gain-hold windows ((t0, t1), …) [s] from the ``schedule.gain_hold`` entries (the
    forms and errors of :func:`resolve_integrator_off`, keys ``schedule.gain_hold[i]``)."""
    return _resolve_windows(entries, events, source, "schedule.gain_hold")


def _resolve_windows(entries, events, source, what) -> tuple[tuple[float, float], ...]:
    times: dict[str, set] = {}
    for e in events:
        times.setdefault(e.name, set()).add(float(e.t_s))
    out = []
    for i, w in enumerate(entries or ()):
        if not isinstance(w, dict):
            t0, t1 = w
            out.append((float(t0), float(t1)))
            continue
        key = f"key '{what}[{i}].event'"
        name = w["event"]
        if name not in times:
            known = ", ".join(f"'{n}'" for n in sorted(times, key=lambda n: min(times[n]))) or "none"
            raise InputError(f"unknown event '{name}'{did_you_mean(name, times)}; the known events are "
                             f"{known}", source=source, key=key)
        if len(times[name]) > 1:
            raise InputError(f"event '{name}' is at several times ("
                             + ", ".join(f"{t:g} s" for t in sorted(times[name])) + "): give the window "
                             "as [t0, t1]", source=source, key=key)
        t_e = next(iter(times[name]))
        out.append((t_e - float(w.get("before_s", 0.0)), t_e + float(w.get("after_s", 0.0))))
    return tuple(out)


def hold_gains(t_s, gains, windows):
    """The gains ``(KP, KI, KD)`` (each (n,) on the grid ``t_s`` [s]) with every hold window
    (t0, t1) applied: over the instants t0 < t ≤ t1 each gain takes its value at t0, linear in the
    grid (held at the first instant when t0 is before it).  Later windows see the earlier ones'
    result.  Returns new arrays."""
    t = np.asarray(t_s, dtype=float)
    out = [np.array(g, dtype=float) for g in gains]
    for t0, t1 in windows or ():
        inside = (t > t0) & (t <= t1)
        if not np.any(inside):
            continue
        for g in out:
            g[inside] = np.interp(t0, t, g)
    return tuple(out)


def integrator_windows(design_result) -> tuple[tuple[float, float], ...]:
    """The absolute integrator-off windows of a :class:`~gcs_core.pipeline.DesignResult` (its
    project's ``schedule.integrator_off`` resolved against its events) [s]."""
    project = design_result.project
    return resolve_integrator_off(project.data["schedule"].get("integrator_off", []), design_result.events,
                                  source=project.source)


def gain_hold_windows(design_result) -> tuple[tuple[float, float], ...]:
    """The absolute gain-hold windows of a :class:`~gcs_core.pipeline.DesignResult` (its project's
    ``schedule.gain_hold`` resolved against its events) [s]."""
    project = design_result.project
    return resolve_gain_hold(project.data["schedule"].get("gain_hold", []), design_result.events,
                             source=project.source)


def format_integrator_off(entries) -> str:
    """The ``schedule.integrator_off`` entries as text for summaries: ``"[0, 6] s, Stage 2 burnout
    −2/+2 s"``, or ``"never"``."""
    parts = []
    for w in entries or ():
        if isinstance(w, dict):
            parts.append(f"{w['event']} −{float(w.get('before_s', 0.0)):g}/+{float(w.get('after_s', 0.0)):g} s")
        else:
            parts.append(f"[{float(w[0]):g}, {float(w[1]):g}] s")
    return ", ".join(parts) or "never"


def check_m_beta(t_s, M_beta, source="database") -> None:
    """Raise a :class:`DesignError` at the first instant where Mβ is 0 or changes sign."""
    M_beta = np.asarray(M_beta, dtype=float)
    zero = M_beta == 0.0
    if np.any(zero):
        i = int(np.argmax(zero))
        raise DesignError("M_beta is 0: the nozzle has no control authority, the gains of Eq. 7 are "
                          "undefined", source=source, key="column 'M_beta'", time_s=t_s[i])
    flip = np.sign(M_beta) != np.sign(M_beta[0])
    if np.any(flip):
        i = int(np.argmax(flip))
        raise DesignError(f"M_beta changes sign (from {M_beta[0]:+.3g} at t = {t_s[0]:g} s to "
                          f"{M_beta[i]:+.3g})", source=source, key="column 'M_beta'", time_s=t_s[i])


def gain_table(t_s, M_alpha, M_beta, zeta, omega_d, p0, integrator_off=(), source="database",
               gain_hold=()) -> GainTable:
    """Eq. 7 gains at every instant, held over the (absolute) ``gain_hold`` windows
    (:func:`hold_gains`), with KI = 0 inside the (absolute) integrator-off windows."""
    t = np.asarray(t_s, dtype=float)
    check_m_beta(t, M_beta, source)
    KP, KI, KD = hold_gains(t, eq7_gains(M_alpha, M_beta, zeta, omega_d, p0), gain_hold)
    on = integrator_mask(t, integrator_off)
    KI = np.where(on, KI, 0.0)
    return GainTable(t, KP, KI, KD, on, KP.copy(), KD.copy(), np.zeros(t.shape, dtype=bool))


def gain_edit(column: str, t_s: float, value: float) -> tuple[str, float, float]:
    """A checked user edit ``(column, t_s, value)`` of the gain table: ``column`` one of
    :data:`GAIN_COLUMNS`, ``value`` finite (InputError naming the column and the time)."""
    if column not in GAIN_COLUMNS:
        raise InputError(f"only {', '.join(GAIN_COLUMNS)} can be edited", key=f"column '{column}'")
    value = float(value)
    if not np.isfinite(value):
        raise InputError("must be a finite number", key=f"column '{column}'", time_s=t_s)
    return column, float(t_s), value


def apply_gain_edits(gains: GainTable, edits) -> GainTable:
    """The table with the user's edits ``((column, t_s, value), …)`` applied: each value replaces
    the gain at the schedule instant equal to ``t_s`` (within 1e-9 relative); an edit at a time
    that is not a schedule instant changes nothing.  The uncapped gains and flags are kept."""
    if not edits:
        return gains
    arrays = {c: np.array(getattr(gains, c), dtype=float) for c in GAIN_COLUMNS}
    for column, t, value in (gain_edit(*e) for e in edits):
        idx = int(np.argmin(np.abs(gains.t_s - t)))
        if abs(gains.t_s[idx] - t) <= 1e-9 * max(1.0, abs(t)):
            arrays[column][idx] = value
    return replace(gains, **arrays)
