"""Plot data shared by the HTML and PDF renderers: results → :class:`~.model.Figure` data.

No plotting library is imported here.  Each function turns a result object into display
units (degrees, dB) once, so both renderers draw exactly the same numbers.
"""

from __future__ import annotations

import numpy as np

from ..design.gains import gain_hold_windows, integrator_windows
from .model import Band, Figure, RefLine, Series, Table, fmt, fmt_time

__all__ = ["integrator_off_windows", "gain_held_windows", "event_lines", "gain_figures", "event_gain_table", "gain_units"]

#: Units of the gains in the Eq. 3/7 convention.
gain_units = {"KP": "rad/rad", "KI": "1/s", "KD": "s"}


def integrator_off_windows(design_result) -> tuple[tuple[float, float], ...]:
    """The integrator-off windows of the project, clipped to the schedule [s]."""
    return _clipped(design_result, integrator_windows(design_result))


def gain_held_windows(design_result) -> tuple[tuple[float, float], ...]:
    """The gain-hold windows of the project (``schedule.gain_hold``), clipped to the schedule [s]."""
    return _clipped(design_result, gain_hold_windows(design_result))


def _clipped(design_result, windows) -> tuple[tuple[float, float], ...]:
    t = design_result.gains.t_s
    out = []
    for t0, t1 in windows:
        a, b = max(float(t0), float(t[0])), min(float(t1), float(t[-1]))
        if b >= a:
            out.append((a, b))
    return tuple(out)


def event_lines(design_result) -> tuple[RefLine, ...]:
    """A vertical line per flight event inside the schedule."""
    t = design_result.gains.t_s
    return tuple(RefLine("x", float(e.t_s), e.name) for e in design_result.events if t[0] <= e.t_s <= t[-1])


def time_context(design_result) -> tuple[tuple[Band, ...], tuple[RefLine, ...]]:
    """Bands (integrator off, gains held) and lines (events, design instant) of every plot against time."""
    bands = tuple(Band("x", a, b, "integrator off") for a, b in integrator_off_windows(design_result))
    bands += tuple(Band("x", a, b, "gains held", kind="hold") for a, b in gain_held_windows(design_result))
    lines = event_lines(design_result) + (RefLine("x", float(design_result.lq.t_design_s), "design instant"),)
    return bands, lines


def gain_figures(design_result) -> tuple[Figure, ...]:
    """KP, KI, KD against time, integrator-off windows shaded, events and design instant marked;
    with a given gain table, the LQ design's Eq. 7 gains beside it (dashed, for comparison)."""
    g = design_result.gains
    bands, lines = time_context(design_result)
    held = "; blue: gains held" if any(b.kind == "hold" for b in bands) else ""
    figs = []
    for name in ("KP", "KI", "KD"):
        label = f"{name} (table used)" if design_result.gains_from_table else name
        series = [Series(label, g.t_s, getattr(g, name))]
        if name in ("KP", "KD") and np.any(g.capped):
            series.append(Series(f"{name} before the fault-tolerance cap", g.t_s,
                                 getattr(g, f"{name}_uncapped"), dashed=True))
        if design_result.gains_from_table:
            lq = design_result.lq_gain_table
            series.append(Series(f"{name} of the LQ design (Eq. 7, comparison)", lq.t_s, getattr(lq, name),
                                 dashed=True))
        figs.append(Figure(
            id=f"gain_{name}", title=f"{name} [{gain_units[name]}] against flight time",
            x_label="flight time [s]", y_label=f"{name} [{gain_units[name]}]", series=tuple(series),
            bands=bands, lines=lines, height=0.28,
            caption=(f"Grey: integrator off (KI = 0){held}. Vertical lines: flight events and the design "
                     "instant." if name == "KP" else ""),
        ))
    return tuple(figs)


def event_instants(design_result) -> list[tuple[str, float]]:
    """(label, time) of the design instant and of the flight events inside the schedule."""
    t = design_result.gains.t_s
    items = [("design instant", float(design_result.lq.t_design_s))]
    items += [(e.name, float(e.t_s)) for e in design_result.events if t[0] <= e.t_s <= t[-1]]
    return sorted(items, key=lambda x: x[1])


def event_gain_table(design_result) -> Table:
    """Gains (interpolated on the schedule) at the design instant and at every flight event."""
    rows = []
    items = event_instants(design_result)
    times = np.array([t for _, t in items])
    KP, KI, KD, on = design_result.gains.at(times) if items else ((), (), (), ())
    for i, (label, t) in enumerate(items):
        rows.append((label, fmt_time(t), fmt(KP[i]), fmt(KI[i]), fmt(KD[i]), "on" if on[i] else "off"))
    return Table("Gains at the flight events",
                 ("event", "t", "KP [rad/rad]", "KI [1/s]", "KD [s]", "integrator"), tuple(rows),
                 note="Linear interpolation of the gain table; integrator flag of the instant at or "
                      "before the event.")


# -- stability --------------------------------------------------------------------------------
#: Gain window of the Nichols charts [dB]; points outside are not drawn (the integrator and the
#: roll-off send |L| to ±∞ at the ends of the frequency grid).
NICHOLS_GAIN_RANGE_DB = (-40.0, 40.0)
#: Margin plots: requirement name → (StabilityResult attribute, title, axis label).
MARGIN_PLOTS = (
    ("gm_low_db", "gm_low_db", "Low-frequency (aerodynamic) gain margin", "gm_low [dB]"),
    ("gm_high_db", "gm_high_db", "High (rigid-body) gain margin", "gm_high [dB]"),
    ("pm_deg", "pm_deg", "Phase margin (smallest |PM| over the 0 dB crossings)", "|PM| [deg]"),
    ("delay_margin_s", "delay_margin_s", "Delay margin", "delay margin [ms]"),
)


def _finite_or_nan(v) -> np.ndarray:
    v = np.asarray(v, dtype=float).copy()
    v[~np.isfinite(v)] = np.nan
    return v


def margin_figures(design_result, stab) -> tuple[Figure, ...]:
    """Margins against time with the requirement band shaded (red: below the requirement)."""
    bands, lines = time_context(design_result)
    figs = []
    for req_key, attr, title, ylabel in MARGIN_PLOTS:
        v = np.asarray(getattr(stab, attr), float)
        if attr == "pm_deg":
            v = np.abs(v)
        scale = 1e3 if attr == "delay_margin_s" else 1.0
        y = _finite_or_nan(v) * scale
        req = stab.requirements.get(req_key)
        fig_bands = bands
        fig_lines = lines
        if req is not None:
            fig_bands = bands + (Band("y", None, req * scale, "below the requirement", kind="forbidden"),)
            fig_lines = lines + (RefLine("y", req * scale, f"required ≥ {fmt(req * scale)}"),)
        series = [Series(ylabel.split(" [")[0], stab.t_s, y)]
        unstable = ~np.asarray(stab.stable, bool)
        if np.any(unstable):
            series.append(Series("unstable instant", stab.t_s[unstable], y[unstable], kind="marker", marker="x"))
        n_inf = int(np.sum(~np.isfinite(v)))
        caption = (f"{n_inf} instant(s) have no crossing bounding this margin (infinite margin, not drawn)."
                   if n_inf else "")
        figs.append(Figure(id=f"margin_{attr}", title=f"{title} against flight time", x_label="flight time [s]",
                           y_label=ylabel, series=tuple(series), bands=fig_bands, lines=fig_lines,
                           caption=caption, height=0.3))
    return tuple(figs)


#: Lowest flex peak drawn [dB] (a mode far below the requirement is out of the plot).
FLEX_FLOOR_DB = -60.0


def flex_figure(design_result, stab) -> Figure:
    """The flex-mode figures against time: each mode's peak |L| [dB] (``bendN_peak_db``), shaded up to
    its worst case over the box of ``analysis.mode_dispersions`` where the project gives one, with the
    gain-stabilisation level; circles where the worst case fails."""
    bands, lines = time_context(design_result)
    req = stab.requirements.get("flex_gain_db")
    if req is not None:
        lines = lines + (RefLine("y", req, f"gain-stabilised ≤ {fmt(req)} dB"),)
    mw = stab.mode_worst
    series, values = [], []
    for j in range(stab.n_modes):
        y = _finite_or_nan(stab.bend_peak_db[:, j])
        series.append(Series(f"mode {j + 1}", stab.t_s, y, color_index=j))
        values.append(y)
        if mw is not None and j < mw.n_modes and mw.dispersed[j]:
            w = _finite_or_nan(mw.peak_db[:, j])
            series.append(Series(f"mode {j + 1}: worst case over its box", stab.t_s, y, kind="band", y2=w,
                                 color_index=j))
            bad = ~np.asarray(stab.passes.get(f"bend{j + 1}_worst", np.ones(stab.n, bool)), bool)
            if np.any(bad):
                series.append(Series(f"mode {j + 1}: worst case fails", stab.t_s[bad], w[bad], kind="marker",
                                     marker="o", color_index=j))
            values.append(w)
    v = np.concatenate(values) if values else np.array([])
    v = v[np.isfinite(v)]
    y_range = None
    if v.size:
        lo = max(min(float(v.min()), req if req is not None else 0.0) - 5.0, FLEX_FLOOR_DB)
        y_range = (lo, max(float(v.max()), req if req is not None else 0.0) + 5.0)
    caption = ("Peak open-loop gain of each bending mode in its band (the interior resonance peak, or |L(jωᵢ)| "
               "where the mode is attenuated).")
    if mw is not None:
        caption += ("  Shaded: from the nominal peak up to the highest peak over the mode's box of "
                    "analysis.mode_dispersions (its vertices, face centres, centre and 7 interior points); "
                    "circles: instants where the worst case over the box is neither gain- nor phase-stabilised.")
    return Figure(id="flex_peaks", title="Bending modes: peak open-loop gain against flight time",
                  x_label="flight time [s]", y_label="peak |L| [dB]", series=tuple(series), bands=bands,
                  lines=lines, caption=caption, height=0.32, y_range=y_range)


def nichols_figure(stab, label: str, t_s: float) -> Figure:
    """Nichols chart (phase [deg] → gain [dB]) of the instant nearest ``t_s``, critical points marked."""
    nd = stab.nichols()
    i = int(np.argmin(np.abs(stab.t_s - t_s)))
    w, g, ph = nd.at(t_s)
    lo, hi = NICHOLS_GAIN_RANGE_DB
    keep = np.isfinite(g) & (g >= lo) & (g <= hi)
    g_plot = np.where(keep, g, np.nan)
    series = [Series(f"L(jω) at {fmt_time(stab.t_s[i])}", ph, g_plot)]
    if np.any(keep):
        p_lo, p_hi = np.nanmin(ph[keep]), np.nanmax(ph[keep])
        k = np.arange(np.floor((p_lo + 180.0) / 360.0), np.ceil((p_hi + 180.0) / 360.0) + 1)
        crit = -180.0 + 360.0 * k
        crit = crit[(crit >= p_lo - 30) & (crit <= p_hi + 30)]
        if crit.size:
            series.append(Series("critical point (−180° + k·360°, 0 dB)", crit, np.zeros(crit.size),
                                 kind="marker", marker="+"))
    return Figure(id=f"nichols_{i}", title=f"Nichols chart at {label} ({fmt_time(stab.t_s[i])})",
                  x_label="open-loop phase [deg]", y_label="open-loop gain [dB]", series=tuple(series),
                  lines=(RefLine("y", 0.0, "0 dB"),), height=0.45,
                  caption=f"Loop broken at the actuator input; gains outside {fmt(lo)}…{fmt(hi)} dB not drawn.")


def pole_zero_figure(stab, label: str, t_s: float) -> Figure:
    """Closed-loop poles (x) and loop zeros (o) of the instant nearest ``t_s``, within a radius
    that shows the rigid-body and bending dynamics (the count left out is in the caption)."""
    i = int(np.argmin(np.abs(stab.t_s - t_s)))
    poles = stab.poles[i][~stab.poles_hidden[i]]
    zeros = np.array([], complex)
    if stab.zeros is not None:
        zeros = stab.zeros[i][stab.zeros_valid[i]]
    bw = stab.model.bend_omega[i] if stab.model.n_modes else np.array([])
    radius = max(10.0, 1.5 * float(np.max(bw)) if bw.size else 10.0)
    pin, zin = np.abs(poles) <= radius, np.abs(zeros) <= radius
    out = int(np.sum(~pin) + np.sum(~zin))
    series = (Series("closed-loop poles", poles[pin].real, poles[pin].imag, kind="marker", marker="x"),
              Series("zeros of L", zeros[zin].real, zeros[zin].imag, kind="marker", marker="o"))
    shown = np.concatenate([poles[pin], zeros[zin]])
    x_span = float(np.max(np.abs(shown.real))) if shown.size else 1.0
    y_half = 1.1 * max(float(np.max(np.abs(shown.imag))) if shown.size else 0.0, 0.3 * x_span, 1e-3)
    caption = f"Shown: |s| ≤ {fmt(radius)} rad/s" + (f"; {out} pole(s)/zero(s) farther out (actuator, "
                                                   "delay, sensor) not shown." if out else ".")
    return Figure(id=f"pz_{i}", title=f"Pole–zero map at {label} ({fmt_time(stab.t_s[i])})",
                  x_label="real [1/s]", y_label="imaginary [rad/s]", series=series,
                  lines=(RefLine("x", 0.0, ""),), height=0.45, caption=caption, y_range=(-y_half, y_half))


# -- performance ------------------------------------------------------------------------------
def scenario_figures(sim, k: int) -> tuple[Figure, ...]:
    """Attitude (θref, θ, θ measured) and nozzle (command, deflection, limits) of run 0 [deg]."""
    sc = sim.scenario
    t = sim.t_s
    x_label = ("time since the start of the frozen-time run [s]" if sc.frozen
               else "flight time [s]")
    deg = np.rad2deg
    att = Figure(
        id=f"scenario_{k}_attitude", title=f"Attitude response: {sc.name}", x_label=x_label,
        y_label="attitude [deg]",
        series=(Series("θref", t, deg(sim["theta_ref"][0]), dashed=True), Series("θ", t, deg(sim["theta"][0])),
                Series("θ measured", t, deg(sim["theta_meas"][0]), dashed=True)), height=0.3)
    lim = float(np.rad2deg(sim.nozzle_limit))
    noz = Figure(
        id=f"scenario_{k}_nozzle", title=f"Nozzle deflection: {sc.name}", x_label=x_label,
        y_label="nozzle [deg]",
        series=(Series("β (nozzle)", t, deg(sim["nozzle"][0])), Series("command u_c", t, deg(sim["command"][0]),
                                                                      dashed=True)),
        bands=(Band("y", lim, None, "beyond the position limit", kind="forbidden"),
               Band("y", None, -lim, "", kind="forbidden")),
        lines=(RefLine("y", lim, f"+{fmt(lim)}° limit"), RefLine("y", -lim, f"−{fmt(lim)}° limit")), height=0.3)
    return att, noz
