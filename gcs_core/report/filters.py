"""The filter chain in the report: one table row per section and a Bode figure of the chain with
the bending-mode bands (``docs/reports.md`` § filter chain).

The table describes each section as the project gives it (constant, tunable, time table, tracking
a bending mode, or a database column ``<name>_<param>`` overriding it) and its centre frequency
over the schedule; the figures draw |F(jω)| and arg F(jω) of the whole chain at the design
instant, shaded from its lowest to its highest value over the schedule when the chain is
scheduled, with each bending mode's frequency range over the schedule (widened by its
``analysis.mode_dispersions`` frequency range) as a band.
"""

from __future__ import annotations

import numpy as np

from ..model import loop_model_from_design
from ..stability.flex_dispersion import mode_frequency_ranges
from .model import Band, Figure, Section, Series, Table, fmt, fmt_time

__all__ = ["filters_section", "filter_table", "filter_bode_figures", "describe_parameter", "H_TEXT",
           "N_FREQUENCIES"]

#: The transfer function of each section type, as the table shows it.
H_TEXT = {"notch": "(s² + 2ζz·ω·s + ω²)/(s² + 2ζp·ω·s + ω²)", "lowpass": "ω²/(s² + 2ζ·ω·s + ω²)",
          "lead_lag": "(1 + s/ωz)/(1 + s/ωp)", "biquad": "(b2·s² + b1·s + b0)/(a2·s² + a1·s + a0)"}
#: Frequencies of the Bode figures (linearly spaced, with the sections' centre frequencies).
N_FREQUENCIES = 600
_COLUMN_NAMES = {"omega_rad_s": "omega", "zeta_zero": "zeta_zero", "zeta_pole": "zeta_pole", "zeta": "zeta",
                 "omega_zero_rad_s": "omega_zero", "omega_pole_rad_s": "omega_pole"}


def describe_parameter(value) -> str:
    """A section parameter of the project file in words: ``27`` / ``27 (tuned in 20–35)`` /
    ``time table, 3 points, 27–33`` / ``1 × ω₁(t) (fallback 27)`` / ``[1, 0.5, 400]``."""
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, (int, float)):
        return fmt(value)
    if isinstance(value, list):
        return "[" + ", ".join(describe_parameter(v) for v in value) + "]"
    if isinstance(value, dict):
        if "track_mode" in value:
            txt = f"{describe_parameter(value.get('ratio', 1.0))} × ω{value['track_mode']}(t) of the nominal database"
            if value.get("fallback_rad_s") is not None:
                txt += f" (fallback {fmt(value['fallback_rad_s'])})"
            return txt
        if "table" in value:
            vals = np.asarray((value["table"] or {}).get("values", []), float)
            return (f"time table, {vals.size} points, {fmt(vals.min())}–{fmt(vals.max())}" if vals.size
                    else "time table")
        if "value" in value:
            tune = value.get("tune")
            txt = describe_parameter(value["value"])
            if isinstance(tune, dict):
                txt += f" (tuned in {fmt(tune.get('min'))}–{fmt(tune.get('max'))})"
            return txt
    return str(value)


def _section_entries(design_result, chain):
    """(name, type, parameter text) of each section: from the project file where it lists the
    section, else the chain's own name and type."""
    raw = design_result.project.data.get("filters") or []
    db = design_result.database
    out = []
    for k, (name, typ) in enumerate(zip(chain.names, chain.types)):
        entry = raw[k] if k < len(raw) and isinstance(raw[k], dict) else {}
        parts = []
        for key, v in entry.items():
            if key in ("type", "name"):
                continue
            col = f"{name}_{_COLUMN_NAMES.get(key, key)}"
            text = f"database column {col}" if col in db else describe_parameter(v)
            parts.append(f"{key} = {text}")
        out.append((name, typ, "; ".join(parts) or "–"))
    return out


def filter_table(design_result, chain) -> Table:
    """One row per section: order in the chain, name, type, H(s), parameters, centre frequency
    and smallest damping over the schedule."""
    centre = chain.centre_rad_s()
    zeta = chain.min_zeta()
    rows = []
    for k, (name, typ, params) in enumerate(_section_entries(design_result, chain)):
        c = centre[:, k]
        c_txt = fmt(c[0]) if np.ptp(c) == 0 else f"{fmt(c.min())}–{fmt(c.max())}"
        rows.append((str(k + 1), name, typ, H_TEXT.get(typ, "–"), params, c_txt, fmt(float(np.min(zeta[:, k])))))
    return Table("Filter chain (after the PI + rate law, in this order)",
                 ("#", "name", "type", "H(s)", "parameters", "centre ω over the schedule [rad/s]",
                  "smallest ζ"), tuple(rows),
                 note="Centre: √(a0/a2) of a second-order section, |a0/a1| of a first-order one; ζ the smallest "
                      "damping of the section's zeros and poles.  Parameters tracking a bending mode follow the "
                      "nominal database (the flight software knows no dispersion).")


def _mode_bands(design_result, model) -> tuple[Band, ...]:
    """Each bending mode's frequency range over the schedule [rad/s], widened by its
    ``analysis.mode_dispersions`` frequency factors (:func:`~gcs_core.stability.flex_dispersion.mode_frequency_ranges`)."""
    ranges = mode_frequency_ranges(model.bend_omega, design_result.project.analysis.mode_dispersions)
    return tuple(Band("x", r.lo, r.hi, f"mode {r.mode}" + (" with its dispersion" if r.dispersed else ""))
                 for r in ranges)


def filter_bode_figures(design_result, model) -> tuple[Figure, ...]:
    """|F(jω)| [dB] and arg F(jω) [deg] of the chain at the design instant (shaded over the
    schedule when it changes), the bending-mode bands drawn over them."""
    chain = model.filters
    bands = _mode_bands(design_result, model)
    top = max([2.0 * float(np.max(chain.centre_rad_s()))] + [1.3 * (b.hi or 0.0) for b in bands])
    i = int(np.argmin(np.abs(model.t_s - design_result.lq.t_design_s)))
    # a log grid over three decades below the top (a Bode plot), plus the sections' centres at
    # the design instant (a notch's null is on the grid)
    w = np.unique(np.concatenate([np.geomspace(top * 1e-3, top, N_FREQUENCIES), chain.centre_rad_s()[i]]))
    H = chain.response(1j * w)  # (n, m)
    with np.errstate(divide="ignore"):
        mag = 20.0 * np.log10(np.abs(H))
    ph = np.rad2deg(np.unwrap(np.angle(H), axis=1))
    scheduled = bool(np.any(np.ptp(chain.num, axis=0) > 0) or np.any(np.ptp(chain.den, axis=0) > 0))
    figs = []
    for fid, title, y_label, y in (("filters_gain", "Filter chain: gain", "|F(jω)| [dB]", mag),
                                   ("filters_phase", "Filter chain: phase", "arg F(jω) [deg]", ph)):
        y = np.where(np.isfinite(y), y, np.nan)
        series = [Series(f"at the design instant ({fmt_time(model.t_s[i])})", w, y[i], color_index=0)]
        if scheduled:
            series.append(Series("range over the schedule", w, np.nanmin(y, axis=0), kind="band",
                                 y2=np.nanmax(y, axis=0), color_index=0))
        figs.append(Figure(id=fid, title=title, x_label="frequency [rad/s]", y_label=y_label,
                           series=tuple(series), bands=bands, height=0.3, x_log=True,
                           caption=("Grey: each bending mode's frequency range over the schedule (with its "
                                    "analysis.mode_dispersions frequency range)." if fid == "filters_gain" else "")))
    return tuple(figs)


def filters_section(design_result) -> Section | None:
    """The "Filter chain" section, or None when the project has no filters."""
    model = loop_model_from_design(design_result)
    chain = model.filters
    if chain is None or chain.K == 0:
        return None
    para = (f"{chain.K} section(s) after the PI + rate law, applied in the order of the table to the controller "
            "output, in the analysis, the simulator and the exports alike.")
    return Section("filters", "Filter chain", paragraphs=(para,), tables=(filter_table(design_result, chain),),
                   figures=filter_bode_figures(design_result, model))
