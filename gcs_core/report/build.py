"""Build the :class:`~.model.Report` of a design (and of its stability and performance results).

The stability and performance sections come from the given results, or are computed with
``gcs_core.stability.analyze`` and ``gcs_core.simulation.simulate`` when asked to; otherwise the
section says it was not computed — it is never filled with made-up content.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..design.gains import gain_hold_windows, integrator_windows
from ..model import loop_model_from_design
from ..model.loop import format_instants
from ..simulation import scenario_performance, simulate
from ..stability import StabilityResult, analyze

from .filters import filters_section
from .figures import (event_gain_table, event_instants, flex_figure, gain_figures, margin_figures,
                      nichols_figure, pole_zero_figure)
from .model import (
    STATUS_FAIL,
    STATUS_NOT_COMPUTED,
    STATUS_PASS,
    Check,
    Report,
    Section,
    Table,
    fmt,
    fmt_time,
)

if TYPE_CHECKING:
    from ..pipeline import DesignResult

__all__ = ["ResultBundle", "as_bundle", "build_report", "input_hashes"]


@dataclass(frozen=True)
class ResultBundle:
    """What a report is made of: the design, plus the stability and simulation results when
    they were computed (``None`` otherwise), and a Monte Carlo result (a ``MonteCarloResult``,
    a :class:`~.statistical.MonteCarloData` or a ``gcs montecarlo --out`` folder) when one was run.
    ``simulation`` is a ``PerformanceResult``, a ``(sims, performance)`` pair or a list of
    ``SimulationResult`` (:func:`as_simulation`)."""

    design_result: DesignResult
    stability: StabilityResult | None = None
    simulation: object | None = None
    montecarlo: object | None = None


def as_bundle(obj) -> ResultBundle:
    """A :class:`ResultBundle` from a bundle, a ``DesignResult``, a mapping with the keys
    ``design_result``/``stability``/``simulation``/``montecarlo`` or any object with those
    attributes (``design_result`` holding the DesignResult, as ``TuneResult`` has)."""
    if isinstance(obj, ResultBundle):
        return obj
    if isinstance(obj, dict):
        return ResultBundle(obj["design_result"], obj.get("stability"), obj.get("simulation"), obj.get("montecarlo"))
    if hasattr(obj, "design_result") and hasattr(obj.design_result, "gains"):
        return ResultBundle(obj.design_result, getattr(obj, "stability", None), getattr(obj, "simulation", None),
                            getattr(obj, "montecarlo", None))
    if hasattr(obj, "gains") and hasattr(obj, "lq"):
        return ResultBundle(obj)
    raise TypeError(f"cannot make a report of a {type(obj).__name__}: pass a DesignResult or a "
                    "ResultBundle(design_result, stability, simulation)")


# -- hashes -------------------------------------------------------------------------------
def input_hashes(design_result) -> tuple[tuple[str, str, str], ...]:
    """(role, file, SHA-256) of every input, from the bytes that were parsed when the project,
    the database and the gain table were loaded (``DesignResult.input_hashes``) — an upload is
    hashed as uploaded, a file as it was read, never by reading it again.  A project changed
    since it was read is hashed as the canonical JSON used, marked modified, beside the file's
    hash as read."""
    return design_result.input_hashes


# -- sections -------------------------------------------------------------------------------
def _kv(title, items, note="") -> Table:
    return Table(title, ("item", "value"), tuple((k, v) for k, v in items), note=note)


def _hold_intervals(windows) -> str:
    """Gain-hold windows as text: ``(100, 102.5] s, …`` (open at the start: the start's gains are held)."""
    return ", ".join(f"({fmt(a)}, {fmt(b)}] s" for a, b in windows)


def inputs_section(design_result, hashes) -> Section:
    p = design_result.project
    d = p.data
    s = d["schedule"]
    project_file = p.path.name if p.path is not None else "(not saved)"
    if p.modified:
        project_file += " (modified since it was read: the hashes below are of the project as used)"
    items = [("project name", p.name), ("plane", p.plane), ("project file", project_file)]
    db = d["database"]
    items.append(("database", f"coefficients CSV {db['coefficients']}" if "coefficients" in db
                  else f"MATLAB file {db['mat']['file']}" if "mat" in db else f"physical folder {db['physical']}"))
    items.append(("gains used", design_result.gains_used))
    db_table = design_result.database
    items.append(("database range", f"{fmt_time(db_table.t_s[0])} – {fmt_time(db_table.t_s[-1])}, "
                  f"{db_table.n_instants} rows, {db_table.n_bending} bending mode(s)"))
    items.append(("schedule", f"{fmt_time(s['t_start_s'])} – {fmt_time(s['t_end_s'])}, step {fmt_time(s['step_s'])}"
                  f" ({design_result.gains.t_s.size} instants)"))
    off = integrator_windows(design_result)
    items.append(("integrator off", ", ".join(f"[{fmt(a)}, {fmt(b)}] s" for a, b in off) or "never"))
    held = gain_hold_windows(design_result)
    if held:
        items.append(("gains held",
                      _hold_intervals(held) + " (KP, KI, KD keep their Eq. 7 values at the window start)"))
    items.append(("design time", str(d["lq"].get("design_time", "max_qalpha"))))
    act = p.actuator
    if act is not None:
        items.append(("actuator", f"ω = {fmt(act.omega)} rad/s, ζ = {fmt(act.zeta)}, delay = "
                      f"{fmt(act.delay * 1e3)} ms, max deflection = {fmt(np.rad2deg(act.max_deflection))} deg, "
                      f"max rate = {fmt(np.rad2deg(act.max_rate))} deg/s"))
    else:
        items.append(("actuator", "ideal"))
    g = p.rate_gyro
    items.append(("rate gyro", f"ω = {fmt(g.omega)} rad/s, ζ = {fmt(g.zeta)}" if g is not None else "ideal"))
    secs = p.filters
    items.append(("filters", ", ".join(f"{s.name} ({s.type})" for s in secs) + " (section Filter chain)"
                  if secs else "none"))
    an = p.analysis
    items.append(("analysis", f"{an.plant} plant, bending modes {'on' if an.bending_modes else 'off'}, "
                  f"Padé order {an.pade_order}"))
    req = d.get("requirements") or {}
    items.append(("requirements", ", ".join(f"{k} = {v}" for k, v in req.items()) or "none"))
    items.append(("scenarios", ", ".join(sc["name"] for sc in d.get("scenarios", [])) or "none"))
    items.append(("flight events", ", ".join(f"{e.name} ({fmt_time(e.t_s)})" for e in design_result.events) or "none"))
    hash_table = Table("SHA-256 of the inputs", ("input", "file", "SHA-256"), tuple(hashes))
    return Section("inputs", "Project and inputs", tables=(_kv("Inputs", items), hash_table))


def lq_section(design_result) -> Section:
    lq = design_result.lq
    Q = np.asarray(lq.Q, float)
    names = ("dθ/dt", "θ", "∫(θref − θ)")
    q_table = Table("State weight Q (state z = [dθ/dt, θ, ∫(θref − θ)])", ("",) + names,
                    tuple((names[i],) + tuple(fmt(v) for v in Q[i]) for i in range(3)))
    K = np.asarray(lq.K_lqr, float)
    items = [
        ("design instant", fmt_time(lq.t_design_s)),
        ("M_alpha at the design instant", f"{fmt(lq.M_alpha)} 1/s²"),
        ("M_beta at the design instant", f"{fmt(lq.M_beta)} 1/s²"),
        ("R", fmt(lq.R)),
        ("K (lqr, β = −K·z)", "[" + ", ".join(fmt(k) for k in K) + "]"),
        ("KP", f"{fmt(lq.KP)} rad/rad"),
        ("KI", f"{fmt(lq.KI)} 1/s"),
        ("KD", f"{fmt(lq.KD)} s"),
        ("ζ", fmt(lq.zeta)),
        ("ωd", f"{fmt(lq.omega_d)} rad/s"),
        ("p0", f"{fmt(lq.p0)} 1/s"),
    ]
    poles = np.asarray(lq.closed_loop_poles, complex)
    pole_table = Table("Closed-loop poles of the simplified model (LQ design)", ("pole", "real [1/s]", "imag [rad/s]"),
                       tuple((str(i + 1), fmt(p.real), fmt(p.imag)) for i, p in enumerate(poles)))
    para = ("LQ design on the simplified model (Eq. 4–6, 9, 10) at the design instant; the gains follow the "
            "convention β = KP·e + KI·∫e − KD·ω_m.  The closed-loop polynomial is "
            "(s + p0)(s² + 2ζ·ωd·s + ωd²)" + ("; the three poles are real" if lq.all_real else "") + ".")
    if design_result.gains_from_table:
        para += (f"  This design is shown for comparison: the gains used are {design_result.gains_used} "
                 "(section Gain tables).")
    return Section("lq", "LQ design", paragraphs=(para,),
                   tables=(_kv("LQ design", items), q_table, pole_table))


def gains_section(design_result) -> Section:
    if design_result.gains_from_table:
        para = (f"The gains used are {design_result.gains_used}, interpolated linearly onto the schedule "
                "instants, not the LQ design: they are the ones analysed, simulated and exported.  KI = 0 "
                "inside the integrator-off windows and where the table's integrator is off.  The LQ design's "
                "Eq. 7 gains are drawn dashed for comparison only.")
    else:
        para = ("Gains of Eq. 7 at every schedule instant, ζ, ωd and p0 held at their LQ values; KI = 0 "
                "inside the integrator-off windows.")
        held = gain_hold_windows(design_result)
        if held:
            para += (f" Over the gain-hold windows {_hold_intervals(held)} the gains keep their Eq. 7 values at "
                     "the window start (schedule.gain_hold).")
    capped = design_result.gains.capped
    if design_result.fault_inspection is not None and np.any(capped):
        para += f" The sensor-fault-tolerance cap lowered KP or KD at {int(np.sum(capped))} instants."
    return Section("gains", "Gain tables", paragraphs=(para,), figures=gain_figures(design_result),
                   tables=(event_gain_table(design_result),))


def not_computed(section_id, title, reason) -> Section:
    return Section(section_id, title, paragraphs=(f"This section was not computed: {reason}.",), computed=False)


def design_checks(design_result) -> list[Check]:
    poles = np.asarray(design_result.lq.closed_loop_poles, complex)
    worst = float(np.max(poles.real))
    return [Check("LQ closed loop (simplified model) stable", STATUS_PASS if worst < 0 else STATUS_FAIL,
                  f"max Re(pole) = {fmt(worst)} 1/s", "< 0")]


def _later_step(given, compute, run, sid, title, check_name, what, design_result, make):
    """(section, checks, warnings) of a later GCS step: from the ``given`` result, else
    ``run(design_result)`` when ``compute``, else a "not computed" section."""
    if given is None and not compute:
        reason = f"no {what} result was given"
        return not_computed(sid, title, reason), [Check(check_name, STATUS_NOT_COMPUTED, reason)], []
    return make(design_result, given if given is not None else run(design_result))


def _stability(bundle, compute):
    return _later_step(bundle.stability, compute, analyze, "stability", "Stability", "stability analysis",
                       "stability", bundle.design_result, stability_section)


def _performance(bundle, compute):
    return _later_step(bundle.simulation, compute, simulate, "performance", "Performance",
                       "performance simulation", "simulation", bundle.design_result, performance_section)


def build_report(bundle, *, compute: bool = True, date: str | None = None) -> Report:
    """The :class:`Report` of a design.

    ``bundle`` is a ``DesignResult`` or a :class:`ResultBundle`.  With ``compute`` (the
    default) a missing stability or simulation result is computed; otherwise that section is
    marked "not computed".  A Monte Carlo section is added only when the bundle carries a Monte
    Carlo result (it is never computed here: it is expensive).  ``date`` defaults to now (UTC).
    """
    b = as_bundle(bundle)
    design_result = b.design_result
    from .. import __version__

    hashes = input_hashes(design_result)
    warnings = list(design_result.database.warnings) + list(design_result.coefficients.warnings)
    warnings += list(loop_model_from_design(design_result).warnings)
    stab_sec, stab_checks, stab_warn = _stability(b, compute)
    perf_sec, perf_checks, perf_warn = _performance(b, compute)
    warnings += list(stab_warn) + list(perf_warn)
    checks = design_checks(design_result) + list(stab_checks) + list(perf_checks)
    filt_sec = filters_section(design_result)
    sections = (inputs_section(design_result, hashes),) + ((filt_sec,) if filt_sec is not None else ()) \
        + (lq_section(design_result), gains_section(design_result), stab_sec, perf_sec)
    if b.montecarlo is not None:
        from .statistical import montecarlo_section

        mc_sec, mc_checks = montecarlo_section(b.montecarlo, design_result.project)
        sections += (mc_sec,)
        checks += mc_checks
    if date is None:
        date = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    return Report(
        title=f"GCS design report: {design_result.project.name}",
        project_name=design_result.project.name,
        version=__version__,
        date=date,
        summary=tuple(checks),
        warnings=tuple(dict.fromkeys(warnings)),
        hashes=hashes,
        sections=sections,
    )


_MARGIN_UNITS = {"gm_low_db": (" dB", 1.0), "gm_high_db": (" dB", 1.0), "pm_deg": ("°", 1.0),
                 "delay_margin_s": (" ms", 1e3)}


def _margin_text(key, value):
    unit, scale = _MARGIN_UNITS[key]
    return f"{fmt(value * scale)}{unit}"


def stability_checks(stab) -> list[Check]:
    """One summary line per requirement of the stability analysis."""
    checks = []
    mins = stab.minima()
    req = stab.requirements
    for key, ok in stab.passes.items():
        if key == "all":
            continue
        ok = np.asarray(ok, bool)
        status = STATUS_PASS if np.all(ok) else STATUS_FAIL
        failing = "" if np.all(ok) else f"; fails at {format_instants(stab.t_s[~ok])}"
        if key == "stable":
            n_un = int(np.sum(~np.asarray(stab.stable, bool)))
            value = (f"stable at all {stab.n} instants" if n_un == 0 else f"unstable at {n_un}/{stab.n} instants")
            checks.append(Check("stability: closed loop (detailed model) stable", status, value + failing,
                                "every closed-loop pole in the left half-plane"))
        elif key in _MARGIN_UNITS:
            v, t = mins[key]
            checks.append(Check(f"stability: {key}", status, f"min {_margin_text(key, v)} at {fmt_time(t)}" + failing,
                                f"≥ {_margin_text(key, req[key])}"))
        elif key.startswith("bend"):
            worst = key.endswith("_worst")
            j = int(key[4:].removesuffix("_worst")) - 1
            classes = stab.mode_worst.cls if worst else stab.bend_class
            cls, counts = np.unique(np.asarray(classes)[:, j], return_counts=True)
            value = ", ".join(f"{c}: {k}" for c, k in zip(cls, counts)) + " instants"
            name = (f"stability: bending mode {j + 1} stabilised over its box (analysis.mode_dispersions)" if worst
                    else f"stability: bending mode {j + 1} stabilised")
            checks.append(Check(name, status, value + failing,
                                f"gain (|L| ≤ {fmt(req['flex_gain_db'])} dB near the mode) or phase (phase ≥ "
                                f"{fmt(req['flex_pm_deg'])}° from −180° wherever |L| > "
                                f"{fmt(req['flex_gain_db'])} dB) stabilised"))
        else:
            checks.append(Check(f"stability: {key}", status, failing.lstrip("; ")))
    return checks


def _class_counts(classes) -> str:
    cls, counts = np.unique(np.asarray(classes), return_counts=True)
    return ", ".join(f"{c} {k}" for c, k in zip(cls, counts))


def flex_section(design_result, stab) -> Section:
    """The bending modes: the peak figure against time (with the worst case over each mode's box of
    ``analysis.mode_dispersions`` as a band) and a table of the nominal and worst-case classes."""
    from ..stability.flex_dispersion import describe_box

    mw = stab.mode_worst
    boxes = {s.mode: s for s in design_result.project.analysis.mode_dispersions}
    rows, hl = [], []
    for j in range(stab.n_modes):
        nom_fail = int(np.sum(~np.asarray(stab.passes.get(f"bend{j + 1}", np.ones(stab.n, bool)))))
        row = [f"{j + 1}", _class_counts(stab.bend_class[:, j]), str(nom_fail)]
        if mw is not None and j < mw.n_modes and mw.dispersed[j]:
            w_fail = int(np.sum(~np.asarray(stab.passes[f"bend{j + 1}_worst"])))
            i = int(np.argmax(mw.peak_db[:, j]))
            row += [describe_box(boxes[j + 1]), _class_counts(mw.cls[:, j]), str(w_fail),
                    f"{fmt(mw.peak_db[i, j])} dB at {fmt_time(stab.t_s[i])} ({mw.peak_corner[i, j]})"]
            failing = nom_fail or w_fail
        else:
            row += ["–", "–", "–", "–"]
            failing = nom_fail
        if failing:
            hl.append(len(rows))
        rows.append(tuple(row))
    table = Table("Bending modes: nominal classes and the worst case over each mode's box",
                  ("mode", "nominal classes [instants]", "failing", "box (analysis.mode_dispersions)",
                   "worst-case classes [instants]", "failing", "highest worst-case peak"),
                  tuple(rows), highlight=tuple(hl),
                  note="Class gain: peak ≤ flex_gain_db; phase: the region above it keeps the phase flex_pm_deg "
                       "from −180°; the worst case of an instant is its most severe class over the box's samples "
                       "(docs/stability.md § mode dispersions).")
    text = ("Each mode's box is sampled at its vertices, face centres, centre, 7 interior points and the nominal "
            "point, the other modes nominal; the flight software (gains, filter chain) stays nominal."
            if mw is not None else "The project gives no analysis.mode_dispersions: nominal figures only.")
    return Section("stability-flex", "Bending modes", paragraphs=(text,), tables=(table,),
                   figures=(flex_figure(design_result, stab),))


def stability_section(design_result, stab):
    """(section, checks, warnings) from a :class:`gcs_core.stability.StabilityResult`."""
    checks = stability_checks(stab)
    mins = stab.minima()
    rows, hl = [], []
    for key in _MARGIN_UNITS:
        v, t = mins[key]
        r = stab.requirements.get(key)
        ok = stab.passes.get(key)
        st = (STATUS_PASS if np.all(ok) else STATUS_FAIL) if ok is not None else "–"
        if st == STATUS_FAIL:
            hl.append(len(rows))
        rows.append((key, _margin_text(key, v), fmt_time(t), "–" if r is None else f"≥ {_margin_text(key, r)}", st))
    minima = Table("Smallest margins over the flight", ("margin", "smallest", "at", "requirement", "status"),
                   tuple(rows), highlight=tuple(hl),
                   note="|PM| is the smallest phase margin over every 0 dB crossing; gain margins are the "
                        "stability interval of the loop-gain multiplier around 1 (docs/conventions.md).")
    ev_rows, ev_hl = [], []
    subsections = []
    all_ok = np.asarray(stab.passes["all"], bool)
    for label, t in event_instants(design_result):
        i = int(np.argmin(np.abs(stab.t_s - t)))
        if not all_ok[i]:
            ev_hl.append(len(ev_rows))
        ev_rows.append((label, fmt_time(stab.t_s[i]), "yes" if stab.stable[i] else "no",
                        _margin_text("gm_low_db", stab.gm_low_db[i]), _margin_text("gm_high_db", stab.gm_high_db[i]),
                        _margin_text("pm_deg", abs(stab.pm_deg[i])), _margin_text("delay_margin_s", stab.delay_margin_s[i]),
                        STATUS_PASS if all_ok[i] else STATUS_FAIL))
        subsections.append(Section(f"stability-event-{i}", f"At {label} ({fmt_time(stab.t_s[i])})",
                                   figures=(nichols_figure(stab, label, t), pole_zero_figure(stab, label, t))))
    events = Table("Stability at the flight events (nearest schedule instant)",
                   ("event", "t", "stable", "gm_low", "gm_high", "|PM|", "delay margin", "requirements"),
                   tuple(ev_rows), highlight=tuple(ev_hl))
    tables = [minima, events]
    if stab.limit_cycles:
        lc = stab.limit_cycles
        at_events = {float(stab.t_s[int(np.argmin(np.abs(stab.t_s - t)))]) for _, t in event_instants(design_result)}
        shown = [c for c in lc if float(c.t_s) in at_events]
        tables.append(Table("Predicted limit cycles at the flight events (describing functions)",
                            ("t", "nonlinearity", "amplitude [deg]", "ω [rad/s]", "limit cycle"),
                            tuple((fmt_time(c.t_s), c.nonlinearity, fmt(np.rad2deg(c.amplitude)), fmt(c.omega),
                                   "stable" if c.stable else "unstable") for c in shown),
                            note=f"{len(shown)} of the {len(lc)} limit cycles predicted over the flight "
                                 "(those at the event instants)."))
    if stab.n_modes:
        subsections.insert(0, flex_section(design_result, stab))
    if stab.discrete is not None:
        from .digital import digital_section

        digital, digital_checks = digital_section(design_result, stab)
        subsections.insert(0, digital)
        checks = checks + digital_checks
    section = Section("stability", "Stability", paragraphs=(
        "Detailed loop (paper Fig. 1) at every schedule instant, delay as Padé for the poles and exact for "
        "the frequency response.  " + stab.summary() + ".",), tables=tuple(tables),
        figures=margin_figures(design_result, stab), subsections=tuple(subsections))
    return section, checks, list(stab.warnings)


def _perf_value(name, v):
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(_perf_value(name, x) for x in v) + ")"
    unit = {"rise_time_s": " s", "settling_time_s": " s", "overshoot_pct": " %", "nozzle_max_deg": "°",
            "max_attitude_error_deg": "°"}.get(name, "")
    return f"{fmt(v)}{unit}"


def _required_text(name, req):
    if name == "rise_time_s" and isinstance(req, (list, tuple)):
        return f"{fmt(req[0])} s < t_R < {fmt(req[1])} s"
    if name == "stable":
        return "no divergence"
    return f"≤ {_perf_value(name, req)}"


def as_simulation(design_result, sim):
    """(sims, performance dict) from a ``gcs_core.simulation.PerformanceResult`` (``.sims``,
    ``.performance``), a ``(sims, performance)`` pair, or a list of SimulationResult (the
    indexes are then computed with ``scenario_performance``)."""
    if hasattr(sim, "sims") and hasattr(sim, "performance"):
        return list(sim.sims), sim.performance
    if isinstance(sim, tuple) and len(sim) == 2 and isinstance(sim[1], dict):
        return list(sim[0]), sim[1]
    sims = list(sim)
    return sims, scenario_performance(sims, design_result.project.requirements)


def performance_section(design_result, sim):
    """(section, checks, warnings) from ``gcs_core.simulation.run_scenarios`` output."""
    from .figures import scenario_figures

    sims, perf = as_simulation(design_result, sim)
    if not sims:
        reason = "the project defines no scenario"
        return not_computed("performance", "Performance", reason), [
            Check("performance simulation", STATUS_NOT_COMPUTED, reason)], []
    entries = perf["scenarios"]
    idx_rows, idx_hl, ver_rows, ver_hl, checks, subs, warnings = [], [], [], [], [], [], []
    for k, (s, e) in enumerate(zip(sims, entries)):
        ok = bool(e["pass"])
        if not ok:
            idx_hl.append(len(idx_rows))
        when = (f"frozen at {fmt_time(e['frozen_time_s'])}" if e.get("frozen_time_s") is not None
                else f"{fmt_time(e['t_start_s'])} – {fmt_time(e['t_end_s'])}")
        idx_rows.append((e["scenario"], f"{e['reference']}, {when}", _perf_value("rise_time_s", e.get("rise_time_s")),
                         _perf_value("overshoot_pct", e.get("overshoot_pct")),
                         _perf_value("settling_time_s", e.get("settling_time_s")),
                         _perf_value("max_attitude_error_deg", e.get("max_attitude_error_deg")),
                         _perf_value("nozzle_max_deg", e.get("max_nozzle_deg")),
                         ("diverged" if e.get("diverged") else "saturated" if e.get("saturated") else "no"),
                         STATUS_PASS if ok else STATUS_FAIL))
        failed = []
        for name, v in e["verdict"].items():
            if not v["pass"]:
                ver_hl.append(len(ver_rows))
                failed.append(name)
            ver_rows.append((e["scenario"], name, _perf_value(name, v["value"]), _required_text(name, v["required"]),
                             STATUS_PASS if v["pass"] else STATUS_FAIL))
        checks.append(Check(f"performance: scenario {e['scenario']}", STATUS_PASS if ok else STATUS_FAIL,
                            "all indexes within the requirements" if ok else "fails: " + ", ".join(failed),
                            "requirements.* of the project"))
        subs.append(Section(f"performance-scenario-{k}", f"Scenario {e['scenario']}",
                            figures=scenario_figures(s, k)))
        warnings += list(s.warnings)
    tables = (
        Table("Performance indexes (nominal run of each scenario)",
              ("scenario", "reference, time", "rise time", "overshoot", "settling", "attitude error",
               "max nozzle", "saturated", "status"), tuple(idx_rows), highlight=tuple(idx_hl),
              note="Rise time 10–90 %, settling ±2 % (step references); attitude error from the end of the rise."),
        Table("Verdicts", ("scenario", "requirement", "value", "required", "status"), tuple(ver_rows),
              highlight=tuple(ver_hl)),
    )
    para = ("Detailed loop simulated in the time domain for each scenario of the project (paper section 3.4): "
            f"{len(sims)} scenario(s), overall {'PASS' if perf.get('pass') else 'FAIL'}.")
    return Section("performance", "Performance", paragraphs=(para,), tables=tables,
                   subsections=tuple(subs)), checks, warnings

