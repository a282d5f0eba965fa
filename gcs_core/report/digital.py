"""The report's section on the digital (sampled) controller: its rate and discretisation, the
sampled-data margins beside the continuous ones, and the bending modes folded by aliasing.

Present only when the project has ``controller.sample_s`` (``StabilityResult.discrete``, from
:mod:`gcs_core.stability.discrete`).  Display units here: ms, Hz, dB and degrees.
"""

from __future__ import annotations

import numpy as np

from .figures import MARGIN_PLOTS, _finite_or_nan, time_context
from .model import STATUS_FAIL, STATUS_PASS, Band, Check, Figure, RefLine, Section, Series, Table, fmt, fmt_time

__all__ = ["digital_section"]

#: Margins compared in the section: (requirement key, attribute, label, display unit, scale).
_MARGINS = (("gm_low_db", "gm_low_db", "gm_low", "dB", 1.0), ("gm_high_db", "gm_high_db", "gm_high", "dB", 1.0),
            ("pm_deg", "pm_deg", "|PM|", "°", 1.0), ("delay_margin_s", "delay_margin_s", "delay margin", "ms", 1e3))


def _smallest(values, t_s) -> tuple[float, float]:
    v = np.asarray(values, float)
    finite = np.isfinite(v)
    if not np.any(finite):
        return float("inf"), float("nan")
    i = int(np.argmin(np.where(finite, v, np.inf)))
    return float(v[i]), float(t_s[i])


def _controller_table(spec) -> Table:
    T = spec.sample_s
    methods = ", ".join(f"{block}: {m}" for block, m in spec.methods.items())
    prewarp = ", ".join(f"{block}: " + ("at its own centre frequency" if p == "centre" else
                                        "none" if p is None else f"{fmt(p)} rad/s")
                        for block, p in spec.prewarp.items())
    aa = ", ".join(f"{sensor}: ω = {fmt(a.omega_rad_s)} rad/s" + ("" if a.zeta is None else f", ζ = {fmt(a.zeta)}")
                   for sensor, a in spec.anti_alias.items()) or "none"
    rows = (("sample period T", f"{fmt(T * 1e3)} ms ({fmt(1.0 / T)} Hz)"),
            ("Nyquist frequency π/T", f"{fmt(spec.nyquist_rad_s)} rad/s"),
            ("discretisation", methods),
            ("Tustin prewarping", prewarp),
            ("integrator", spec.integrator.replace("_", " ")),
            ("computation delay", f"{fmt(spec.compute_delay_s * 1e3)} ms ({fmt(spec.compute_delay_s / T)} samples)"),
            ("anti-alias filters", aa))
    return Table("Flight-computer controller (project key 'controller')", ("item", "value"), rows)


def _margins_table(stab, d) -> tuple[Table, list[Check]]:
    req = stab.requirements
    rows, hl, checks = [], [], []
    for key, attr, label, unit, scale in _MARGINS:
        vc, tc = _smallest(np.abs(getattr(stab, attr)) if attr == "pm_deg" else getattr(stab, attr), stab.t_s)
        vd, td = _smallest(np.abs(getattr(d, attr)) if attr == "pm_deg" else getattr(d, attr), d.t_s)
        r = req.get(key)
        ok = d.passes.get(key)
        status = "–" if ok is None else (STATUS_PASS if np.all(ok) else STATUS_FAIL)
        if status == STATUS_FAIL:
            hl.append(len(rows))
        extra = f" ({fmt(vd / d.sample_s)} samples)" if attr == "delay_margin_s" and np.isfinite(vd) else ""
        rows.append((label, f"{fmt(vc * scale)} {unit} at {fmt_time(tc)}", f"{fmt(vd * scale)} {unit}{extra} at "
                     f"{fmt_time(td)}", f"{fmt((vd - vc) * scale)} {unit}" if np.isfinite(vd - vc) else "–",
                     "–" if r is None else f"≥ {fmt(r * scale)} {unit}", status))
        if ok is not None:
            failing = int(np.sum(~np.asarray(ok, bool)))
            checks.append(Check(f"stability, sampled at T = {fmt(d.sample_s * 1e3)} ms: {key}", status,
                                f"min {fmt(vd * scale)} {unit} at {fmt_time(td)}"
                                + (f"; fails at {failing} instant(s)" if failing else ""),
                                f"≥ {fmt(r * scale)} {unit}"))
    stable = np.asarray(d.stable, bool)
    checks.insert(0, Check(f"stability, sampled at T = {fmt(d.sample_s * 1e3)} ms: closed loop stable",
                           STATUS_PASS if np.all(stable) else STATUS_FAIL,
                           f"|z| < 1 at {int(np.sum(stable))} of {stable.size} instants",
                           "every closed-loop pole inside the unit circle"))
    for j in range(d.flex.cls.shape[1]):
        ok = d.passes.get(f"bend{j + 1}")
        if ok is not None:
            failing = int(np.sum(~np.asarray(ok, bool)))
            checks.append(Check(f"stability, sampled at T = {fmt(d.sample_s * 1e3)} ms: bending mode {j + 1} "
                                "stabilised", STATUS_PASS if failing == 0 else STATUS_FAIL,
                                f"fails at {failing} instant(s)" if failing else "at every instant",
                                "gain or phase stabilised (the continuous rule, at the folded frequency)"))
    table = Table("Smallest margins over the flight: continuous and sampled-data", (
        "margin", "continuous", "sampled", "sampled − continuous", "requirement", "status (sampled)"),
        tuple(rows), highlight=tuple(hl),
        note="The sampled-data loop is the exact discretisation of plant, actuator and delay behind a zero-order "
             "hold, with the discrete controller (docs/stability.md, sampled-data analysis).")
    return table, checks


def _aliasing_table(d) -> Table:
    rows = [(f"mode {m.mode}", f"{fmt_time(m.t_first_s)} – {fmt_time(m.t_last_s)} ({m.n_instants} instants)",
             f"{fmt(m.folded_min_rad_s)} – {fmt(m.folded_max_rad_s)} rad/s", f"{fmt(m.max_gain_db)} dB",
             ", ".join(f"{c}: {k}" for c, k in m.classes)) for m in d.aliased_modes()]
    note = (f"Modes above the Nyquist frequency {fmt(d.nyquist_rad_s)} rad/s fold to ω_a in (0, π/T]; the loop gain "
            "there is |L(e^(jω_a T))|." if rows else
            f"No bending mode is above the Nyquist frequency {fmt(d.nyquist_rad_s)} rad/s at any instant.")
    return Table("Aliasing: bending modes above the Nyquist frequency",
                 ("mode", "when", "folded frequency", "largest loop gain there", "classes"), tuple(rows), note=note)


def _overlay_figures(design_result, stab, d) -> tuple[Figure, ...]:
    bands, lines = time_context(design_result)
    figs = []
    for req_key, attr, title, ylabel in MARGIN_PLOTS:
        scale = 1e3 if attr == "delay_margin_s" else 1.0
        yc = _finite_or_nan(np.abs(getattr(stab, attr)) if attr == "pm_deg" else getattr(stab, attr)) * scale
        yd = _finite_or_nan(np.abs(getattr(d, attr)) if attr == "pm_deg" else getattr(d, attr)) * scale
        req = stab.requirements.get(req_key)
        fb, fl = bands, lines
        if req is not None:
            fb = bands + (Band("y", None, req * scale, "below the requirement", kind="forbidden"),)
            fl = lines + (RefLine("y", req * scale, f"required ≥ {fmt(req * scale)}"),)
        name = ylabel.split(" [")[0]
        figs.append(Figure(id=f"digital_{attr}", title=f"{title}: continuous and sampled", x_label="flight time [s]",
                           y_label=ylabel, series=(Series(f"{name} continuous", stab.t_s, yc, dashed=True),
                                                   Series(f"{name} sampled", d.t_s, yd)),
                           bands=fb, lines=fl, height=0.28))
    return tuple(figs)


def digital_section(design_result, stab) -> tuple[Section, list[Check]]:
    """(section, checks) of the sampled-data analysis ``stab.discrete``."""
    d = stab.discrete
    spec = design_result.project.digital_controller
    margins, checks = _margins_table(stab, d)
    section = Section("stability-digital", f"Digital controller (T = {fmt(d.sample_s * 1e3)} ms)", paragraphs=(
        "The attitude controller as the flight computer runs it: sampled at T, discretised block by block, its "
        "command held by a zero-order hold after the computation delay.  The sampled-data margins are computed "
        "on the unit circle up to the Nyquist frequency at every instant.",),
        tables=(_controller_table(spec), margins, _aliasing_table(d)), figures=_overlay_figures(design_result, stab, d))
    return section, checks
