"""One palette for every tab: a quantity has the same colour wherever it is plotted.

Okabe–Ito based (colour-blind safe).  Import the names, never hard-code a colour in a view.
"""

from __future__ import annotations

#: Quantity → colour.
COLORS: dict[str, str] = {
    # gains
    "KP": "#0072B2",
    "KI": "#009E73",
    "KD": "#D55E00",
    # database
    "M_alpha": "#0072B2",
    "M_beta": "#D55E00",
    "q_dyn": "#009E73",
    "q_alpha": "#CC79A7",
    "U": "#56B4E9",
    "bend1": "#E69F00",
    "bend2": "#8C564B",
    "bend3": "#7F7F7F",
    # margins
    "gm_low": "#0072B2",
    "gm_high": "#D55E00",
    "pm": "#009E73",
    "flex": "#E69F00",
    "delay_margin": "#CC79A7",
    # responses
    "theta": "#0072B2",
    "reference": "#000000",
    "nozzle": "#D55E00",
    "alpha": "#009E73",
    "wind": "#56B4E9",
}
#: Failing instants / violated requirements.
FAIL = "#D62728"
#: Shaded requirement exclusion zones and bands.
REQUIREMENT = "#D62728"
REQUIREMENT_ALPHA = 0.10
#: Flight events (vertical lines) and the max-Qα instant.
EVENT = "#555555"
MAX_QALPHA = "#CC79A7"
#: Integrator-off windows.
INTEGRATOR_OFF = "#999999"
INTEGRATOR_OFF_ALPHA = 0.18
#: Gain-hold windows (``schedule.gain_hold``): the report's blue (``gcs_core.report.model.BAND_COLORS``).
GAINS_HELD = "#1f77b4"
GAINS_HELD_ALPHA = 0.15
#: The pinned design on the Compare tab (drawn dashed in the same quantity colour) and the
#: selected instant marker.
PINNED_DASH = "dashed"
SELECTED = "#000000"
#: Colour map of instants (pole–zero map, overlays by time).
TIME_PALETTE = "Viridis256"
#: Nichols grid.
GRID = "#B0B0B0"
#: Bending-mode colour by 1-based index.


def bend_color(i: int) -> str:
    return COLORS.get(f"bend{i}", COLORS["bend3"])


#: The whole filter chain on the Bode plot (its sections take the SERIES colours, in order).
FILTER_CHAIN = "#000000"
#: Colours of several scenario / instant curves in one plot, in order.
SERIES = ["#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#8C564B", "#000000"]
