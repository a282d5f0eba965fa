"""Every requirement of a project as a signed slack, and the total violation the tuner minimises
(``docs/tuning.md`` § objective).

A requirement's **slack** is in its own unit (dB, deg, s, %) and is ≥ 0 exactly where the verdict
of ``gcs run`` says it is met.  Its **normalised slack** divides it by a scale so that the
requirements can be added: the required value itself for the margins and the performance indexes
(a 6 dB gain margin at 4.5 dB is −0.25), ``|flex_gain_db|`` (at least 1 dB) for a peak gain.  The
stability figures are per instant: the row of a requirement is its worst instant.

* ``gm_low_db``, ``gm_high_db``, ``pm_deg`` (|PM|), ``delay_margin_s``: value − required.
* ``bendN`` (nominal) and ``bendN_worst`` (worst case over the mode's box of
  ``analysis.mode_dispersions``): a mode passes when it is gain-stabilised (peak ≤ ``flex_gain_db``)
  **or** phase-stabilised (phase distance ≥ ``flex_pm_deg``), so its normalised slack is the larger
  of the two normalised slacks, and the row names the figure that gives it (``bendN_worst_peak_db``
  or ``bendN_worst_pm_deg``).  The worst case holds the highest peak and the smallest distance over
  the box samples, which may come from two samples: where that pessimistic figure fails while
  every sample's class passes, the slack is 0 (met, no margin); a class ``unstable`` is −1 at most.
  A failing mode adds ``FAIL_GAIN_WEIGHT`` × its normalised peak shortfall: where the phase crosses
  −180° inside the region the distance is 0 whatever the design, and the peak still tells the
  search how far the mode is from gain stabilisation.
* ``d_…``: the same margins of the sampled-data analysis (``controller.sample_s``).
* Performance (each scenario's verdict in ``performance.json``): ``overshoot_pct``,
  ``settling_time_s``, ``nozzle_max_deg``, ``max_attitude_error_deg``: required − value;
  ``rise_time_s`` in (lo, hi): the distance to the nearer bound.
* An unstable instant (or a diverged simulation) has normalised slack −1 on ``stable`` and on
  every margin there.

The **violation** is Σ over requirements of max(0, m − s_min) + mean over instants of max(0, m − s)
(s normalised, each shortfall capped at ``MAX_GAP``; the second term rewards fewer failing
instants), with m the search's safety margin
(0 for the verdict).  It is 0 exactly when every requirement is met with that margin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BoundingRequirement", "RequirementSlack", "stability_slacks", "performance_slacks", "violation",
           "bounding_rows", "UNSTABLE_SLACK"]

#: Normalised slack of an unstable instant, a diverged run or a failed boolean requirement.
UNSTABLE_SLACK = -1.0
#: The largest shortfall one instant or scenario adds to the violation (a missing figure is −∞).
MAX_GAP = 10.0
#: Weight of the peak's shortfall in the slack of a failing flex mode (module doc).
FAIL_GAIN_WEIGHT = 0.1


@dataclass(frozen=True)
class BoundingRequirement:
    """One row of the "bounded by" table: ``name`` (a requirement, e.g. ``gm_high_db``,
    ``bend1_worst_peak_db``, ``<scenario>: overshoot_pct``), its ``value`` at the limiting instant
    or scenario, the ``required`` bound, the ``slack`` in the requirement's unit (≥ 0 when met),
    ``sense`` (``">="`` value must be at least required, ``"<="`` at most), ``where`` (``t = 38.5 s`` or
    the scenario) and ``normalized`` (the slack over its scale, module doc)."""

    name: str
    value: float
    required: float
    slack: float
    sense: str = ">="
    where: str = ""
    normalized: float = 0.0

    @property
    def met(self) -> bool:
        return bool(self.slack >= 0)

    def row(self) -> dict:
        return {"name": self.name, "value": self.value, "required": self.required, "sense": self.sense,
                "slack": self.slack, "normalized_slack": self.normalized, "where": self.where,
                "met": self.met}


@dataclass(frozen=True)
class RequirementSlack:
    """A requirement over the instants it is evaluated at: ``normalized`` (m,) slacks and, per
    instant, the row that describes it (built lazily for the worst instant only by ``row``)."""

    key: str
    normalized: np.ndarray
    row_at: object  # callable: index into ``normalized`` -> BoundingRequirement

    def worst(self) -> BoundingRequirement:
        return self.row_at(int(np.argmin(self.normalized)))


def _margin(key, value, required, stable, t_s, scale=None) -> RequirementSlack:
    value = np.asarray(value, float)
    scale = abs(required) if scale is None else scale
    with np.errstate(invalid="ignore"):
        s = np.where(np.isposinf(value), np.inf, (value - required) / scale)
    s = np.where(np.isnan(s), UNSTABLE_SLACK, s)
    s = np.where(stable, s, np.minimum(s, UNSTABLE_SLACK))

    def row(i):
        return BoundingRequirement(key, float(value[i]), float(required), float(value[i] - required), ">=",
                                   f"t = {t_s[i]:g} s", float(s[i]))
    return RequirementSlack(key, s, row)


def _flex(key, peak_db, pm_deg, cls, stable, t_s, gain_db, pm_req) -> RequirementSlack:
    """A mode's requirement (module doc): gain- or phase-stabilised at every instant."""
    gscale = max(abs(gain_db), 1.0)
    with np.errstate(invalid="ignore"):
        sg = np.where(np.isnan(peak_db), -np.inf, (gain_db - peak_db) / gscale)
        sp = np.where(np.isnan(pm_deg), -np.inf, (pm_deg - pm_req) / pm_req)
    s = np.maximum(sg, sp)
    ok = np.isin(cls, ("gain", "phase")) & stable
    bad = (cls == "unstable") | ~stable
    # a failing mode also counts FAIL_GAIN_WEIGHT of its gain shortfall: the phase distance is 0
    # wherever the phase crosses -180 deg inside the region, flat, and the peak still says how far
    # the mode is from being gain-stabilised
    fail = np.where(bad, np.minimum(s, UNSTABLE_SLACK), np.minimum(s, -1e-9))
    fail = fail + FAIL_GAIN_WEIGHT * np.clip(np.minimum(sg, 0.0), -MAX_GAP, 0.0)
    s = np.where(ok, np.maximum(s, 0.0), fail)

    def row(i):
        if sg[i] >= sp[i]:
            return BoundingRequirement(f"{key}_peak_db", float(peak_db[i]), float(gain_db),
                                       float(gain_db - peak_db[i]), "<=", f"t = {t_s[i]:g} s", float(s[i]))
        return BoundingRequirement(f"{key}_pm_deg", float(pm_deg[i]), float(pm_req), float(pm_deg[i] - pm_req),
                                   ">=", f"t = {t_s[i]:g} s", float(s[i]))
    return RequirementSlack(key, s, row)


def _stable(key, stable, t_s) -> RequirementSlack:
    stable = np.asarray(stable, bool)
    s = np.where(stable, np.inf, UNSTABLE_SLACK)

    def row(i):
        return BoundingRequirement(key, float(stable[i]), 1.0, 0.0 if stable[i] else -1.0, ">=",
                                   f"t = {t_s[i]:g} s", float(s[i]))
    return RequirementSlack(key, s, row)


def stability_slacks(st, mode_worst=None, instants=None) -> list[RequirementSlack]:
    """The stability requirements of a :class:`~gcs_core.stability.StabilityResult` (the ones its
    ``passes`` holds, module doc).  ``mode_worst`` (a ``ModeWorstCase``) at ``instants`` (indices
    of ``st``'s instants it was computed at) replaces ``st.mode_worst`` (all instants)."""
    req, t = st.requirements, st.t_s
    out = [_stable("stable", st.stable, t)]
    for k in ("gm_low_db", "gm_high_db", "pm_deg", "delay_margin_s"):
        if k in st.passes:
            v = np.abs(st.pm_deg) if k == "pm_deg" else getattr(st, k)
            out.append(_margin(k, v, req[k], st.stable, t))
    g, p = req["flex_gain_db"], req["flex_pm_deg"]
    for j in range(st.n_modes):
        out.append(_flex(f"bend{j + 1}", st.bend_peak_db[:, j], st.bend_pm_deg[:, j], st.bend_class[:, j],
                         st.stable, t, g, p))
    mw = st.mode_worst if mode_worst is None else mode_worst
    idx = np.arange(st.n) if mode_worst is None else np.asarray(instants, int)
    if mw is not None:
        for j in np.flatnonzero(mw.dispersed):
            out.append(_flex(f"bend{j + 1}_worst", mw.peak_db[:, j], mw.pm_deg[:, j], mw.cls[:, j],
                             st.stable[idx], t[idx], g, p))
    d = st.discrete
    if d is not None:
        out.append(_stable("d_stable", d.stable, t))
        for k in ("gm_low_db", "gm_high_db", "pm_deg", "delay_margin_s"):
            if k in d.passes:
                v = np.abs(d.pm_deg) if k == "pm_deg" else getattr(d, k)
                out.append(_margin(f"d_{k}", v, req[k], d.stable, t))
        for k, ok in d.passes.items():
            if k not in ("all", "stable", "gm_low_db", "gm_high_db", "pm_deg", "delay_margin_s"):
                out.append(_stable(f"d_{k}", ok, t))
    return out


def performance_slacks(perf: dict) -> list[RequirementSlack]:
    """One requirement per scenario and verdict entry of ``performance.json`` (module doc)."""
    out = []
    for e in perf["scenarios"]:
        for name, ver in e["verdict"].items():
            key = f"{e['scenario']}: {name}"
            val, r, ok = ver["value"], ver["required"], bool(ver["pass"])
            if name == "stable" or val is None:
                row = BoundingRequirement(key, float(bool(val)) if name == "stable" else float("nan"),
                                          1.0 if name == "stable" else float("nan"), 0.0 if ok else -1.0, ">=",
                                          e["scenario"], np.inf if ok else UNSTABLE_SLACK)
            elif name == "rise_time_s":
                lo, hi = (float(x) for x in r)
                if val - lo <= hi - val:
                    row = BoundingRequirement(key, float(val), lo, float(val - lo), ">=", e["scenario"],
                                              float((val - lo) / lo))
                else:
                    row = BoundingRequirement(key, float(val), hi, float(hi - val), "<=", e["scenario"],
                                              float((hi - val) / hi))
            else:
                sl = float(r) - float(val)
                row = BoundingRequirement(key, float(val), float(r), sl, "<=", e["scenario"],
                                          sl / max(abs(float(r)), 1e-9))
            if not ok and row.normalized >= 0:  # failed by a rule beyond the value (saturation, divergence)
                row = BoundingRequirement(row.name, row.value, row.required, min(row.slack, -1e-9), row.sense,
                                          row.where, UNSTABLE_SLACK)
            if ok and row.normalized < 0:  # met on a bound the verdict includes
                row = BoundingRequirement(row.name, row.value, row.required, 0.0, row.sense, row.where, 0.0)
            out.append(RequirementSlack(key, np.array([row.normalized]), lambda i, _r=row: _r))
    return out


def violation(slacks, margin: float = 0.0) -> float:
    """Σ max(0, m − min s) + mean max(0, m − s) over the requirements (module doc)."""
    total = 0.0
    for r in slacks:
        s = np.asarray(r.normalized, float)
        if s.size == 0:
            continue
        gap = np.clip(margin - s, 0.0, MAX_GAP)
        total += float(np.max(gap) + np.mean(gap))
    return total


def bounding_rows(slacks) -> tuple[BoundingRequirement, ...]:
    """The worst row of every requirement, the most limiting (smallest normalised slack) first."""
    rows = [r.worst() for r in slacks if np.asarray(r.normalized).size]
    return tuple(sorted(rows, key=lambda b: (b.normalized, b.name)))
