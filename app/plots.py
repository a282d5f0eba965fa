"""Bokeh figure builders of the app (no Panel, no state): every axis has its unit.

Views create their figures here once and then only replace ``ColumnDataSource.data``.
Sources carry a ``name`` (e.g. ``"gains_KP"``) so the browser tests can find them in
``window.Bokeh.documents[0]``.
"""

from __future__ import annotations

import numpy as np
from bokeh.models import ColumnDataSource, HoverTool, LabelSet, Span
from bokeh.plotting import figure

from . import palette

__all__ = [
    "T_LABEL", "same_column", "set_data", "nice_ceil", "time_figure", "line", "add_events", "add_windows", "add_hbands", "events_data",
    "windows_data", "source", "nichols_grid", "nichols_exclusion_zones",
]

#: x-axis label of every plot against flight time.
T_LABEL = "flight time t [s]"
TOOLS = "pan,wheel_zoom,box_zoom,reset,save"


def source(src_name: str, **columns) -> ColumnDataSource:
    """A named ColumnDataSource (names are unique per session document)."""
    return ColumnDataSource(data={k: list(v) if not isinstance(v, np.ndarray) else v for k, v in columns.items()},
                            name=src_name)


def same_column(a, b) -> bool:
    """Whether two source columns hold the same values (NaN equal to NaN; a list equal to the
    array of its values; a list of arrays, a ``multi_line`` column, array by array).  Any doubt
    (incomparable values) is "not the same"."""
    if a is b:
        return True
    try:
        if len(a) != len(b):
            return False
        if not isinstance(a, np.ndarray) and not isinstance(b, np.ndarray):
            try:
                return bool(a == b)
            except ValueError:  # a list of arrays: the truth of an array comparison is ambiguous
                return all(same_column(x, y) for x, y in zip(a, b))
        x, y = np.asarray(a), np.asarray(b)
        if x.shape != y.shape or x.dtype.kind == "O" or y.dtype.kind == "O":
            return False
        if x.dtype.kind in "fc" or y.dtype.kind in "fc":
            return x.dtype.kind in "fcib" and y.dtype.kind in "fcib" and bool(np.array_equal(x, y, equal_nan=True))
        return x.dtype.kind == y.dtype.kind and bool(np.array_equal(x, y))
    except (TypeError, ValueError):
        return False


def set_data(src: ColumnDataSource, data: dict) -> bool:
    """Show ``data`` in ``src``, sending the browser only what changed.

    Setting ``ColumnDataSource.data`` always sends the whole data (one ``PATCH-DOC`` message, whose
    serialisation costs in proportion to the models of the document, ≈ 0.2 ms on the Stability
    tab, even for an empty column): here nothing is sent when every column equals the shown one,
    only the changed columns when the columns and their length stay the same (a Q/R change moves
    the y values of a plot, not its time grid), and the whole data otherwise.  Returns whether
    anything was sent."""
    old = src.data
    if old.keys() != data.keys():
        src.data = data
        return True
    changed = {k: v for k, v in data.items() if not same_column(old[k], v)}
    if not changed:
        return False
    n_old = {len(v) for v in old.values()}
    if len(changed) < len(data) and n_old == {len(v) for v in data.values()} and len(n_old) == 1:
        src.data.update(changed)
    else:
        src.data = data
    return True


#: Mantissas of :func:`nice_ceil` (a 1-1.25-1.5-2-2.5-3-4-5-6-8 series: steps of at most 25 %).
NICE_STEPS = (1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0)


def nice_ceil(x: float) -> float:
    """The smallest ``m·10^k ≥ x`` with ``m`` in :data:`NICE_STEPS` (``x`` > 0): a figure framed
    on it keeps its axes while a slider moves the data a little (no range sent, no axis jump).
    Zero, a negative or a non-finite ``x`` comes back as it is."""
    if not (x > 0 and np.isfinite(x)):
        return float(x)
    k = np.floor(np.log10(x))
    m = x / 10.0 ** k
    return float(next(v for v in NICE_STEPS if v >= m * (1 - 1e-12)) * 10.0 ** k)


def time_figure(title: str, y_label: str, *, x_range=None, height: int = 210, x_label: str = T_LABEL,
                tools: str = TOOLS, **kw):
    """A figure against flight time, stretching to the container width."""
    if x_range is not None:
        kw["x_range"] = x_range
    fig = figure(title=title, height=height, sizing_mode="stretch_width", tools=tools,
                 toolbar_location="right", x_axis_label=x_label, y_axis_label=y_label, **kw)
    _style(fig)
    return fig


def _style(fig) -> None:
    fig.title.text_font_size = "10pt"
    fig.axis.axis_label_text_font_size = "9pt"
    fig.axis.axis_label_text_font_style = "normal"
    fig.axis.major_label_text_font_size = "8pt"
    fig.toolbar.logo = None
    fig.min_border_left = 50


def line(fig, src, x: str, y: str, key: str, label: str | None = None, *, width: float = 2.0,
         dash: str = "solid", color: str | None = None, **kw):
    """A line in the palette colour of quantity ``key`` (same colour on every tab)."""
    r = fig.line(x, y, source=src, line_color=color or palette.COLORS.get(key, "#333333"), line_width=width,
                 line_dash=dash, **({"legend_label": label} if label else {}), **kw)
    return r


def finish_legend(fig, location: str = "top_left") -> None:
    if fig.legend:
        fig.legend.location = location
        fig.legend.click_policy = "hide"
        fig.legend.label_text_font_size = "8pt"
        fig.legend.background_fill_alpha = 0.7
        fig.legend.padding = 2
        fig.legend.spacing = 0


# ----------------------------------------------------------------------------- events / bands
#: Events closer than this [s] share one label (hot staging puts burnout, separation and ignition
#: within a second or two).
EVENT_CLUSTER_S = 4.0


def events_data(events) -> dict:
    """Columns of the event marks: ``x`` [s], ``name``, ``kind``, and ``label`` (the names of a
    cluster of close events on its first event, empty on the others)."""
    evs = sorted(events, key=lambda e: e.t_s)
    labels, start = [], None
    for e in evs:
        if start is not None and e.t_s - evs[start].t_s <= EVENT_CLUSTER_S:
            labels[start] += f" / {e.name}"
            labels.append("")
        else:
            start = len(labels)
            labels.append(e.name)
    return {"x": [e.t_s for e in evs], "name": [e.name for e in evs], "kind": [e.kind for e in evs],
            "label": labels}


def add_events(fig, events_src: ColumnDataSource, qalpha_src: ColumnDataSource | None = None,
               labels: bool = True) -> None:
    """Flight events as dotted vertical lines with their names; max-Qα as a thick band."""
    if qalpha_src is not None:
        fig.vspan(x="x", source=qalpha_src, line_color=palette.MAX_QALPHA, line_width=6, line_alpha=0.35)
        if labels:
            fig.add_layout(LabelSet(x="x", y=6, y_units="screen", text="name", source=qalpha_src, angle=np.pi / 2,
                                    text_font_size="8pt", text_color=palette.MAX_QALPHA, x_offset=-4,
                                    text_font_style="bold", text_align="left", text_baseline="bottom"))
    fig.vspan(x="x", source=events_src, line_color=palette.EVENT, line_dash="dotted", line_width=1)
    if labels:
        fig.add_layout(LabelSet(x="x", y=6, y_units="screen", text="label", source=events_src, angle=np.pi / 2,
                                text_font_size="7pt", text_color=palette.EVENT, x_offset=-2, text_baseline="bottom",
                                text_align="left"))


def windows_data(windows) -> dict:
    w = list(windows or [])
    return {"x0": [float(a) for a, _ in w], "x1": [float(b) for _, b in w]}


def add_windows(fig, src: ColumnDataSource, color: str = palette.INTEGRATOR_OFF, alpha: float = palette.INTEGRATOR_OFF_ALPHA,
                label: str | None = "integrator off"):
    """Shaded time windows (``x0``, ``x1`` columns)."""
    kw = {"legend_label": label} if label else {}
    return fig.vstrip(x0="x0", x1="x1", source=src, fill_color=color, fill_alpha=alpha, line_alpha=0, **kw)


def add_hbands(fig, src: ColumnDataSource, label: str | None = "requirement"):
    """Shaded forbidden bands (``y0``, ``y1`` columns) of a requirement."""
    kw = {"legend_label": label} if label else {}
    return fig.hstrip(y0="y0", y1="y1", source=src, fill_color=palette.REQUIREMENT, fill_alpha=palette.REQUIREMENT_ALPHA,
                      line_alpha=0, **kw)


def hover(fig, renderers, tooltips) -> None:
    fig.add_tools(HoverTool(renderers=list(renderers), tooltips=tooltips, mode="mouse"))


# ----------------------------------------------------------------------------- histograms
def histogram_columns(edges, counts) -> dict:
    """Quad columns ``left``, ``right``, ``count`` of a histogram (``edges`` (bins + 1,))."""
    edges = np.asarray(edges, dtype=float)
    counts = np.asarray(counts)
    if counts.size == 0:
        return {"left": [], "right": [], "count": []}
    return {"left": edges[:-1], "right": edges[1:], "count": counts.astype(float)}


def histogram_figure(title: str, x_label: str, height: int = 220):
    """A figure of run counts against a quantity (``x_label`` carries the unit)."""
    fig = time_figure(title, "runs [count]", x_label=x_label, height=height)
    fig.y_range.start = 0
    return fig


def add_histogram(fig, src: ColumnDataSource, key: str, label: str | None = None, alpha: float = 0.6):
    """The quads of a histogram source, in the palette colour of quantity ``key``."""
    color = palette.COLORS.get(key, "#333333")
    kw = {"legend_label": label} if label else {}
    r = fig.quad(left="left", right="right", bottom=0, top="count", source=src, fill_color=color,
                 fill_alpha=alpha, line_color=color, **kw)
    hover(fig, [r], [("range", "@left{0.[000]} … @right{0.[000]}"), ("runs", "@count")])
    return r


def add_limits(fig, src: ColumnDataSource, label: str | None = "requirement"):
    """Vertical requirement / limit lines (``x`` column), dashed in the requirement colour; they
    take part in the auto range, so a limit far from the runs stays in view."""
    kw = {"legend_label": label} if label else {}
    return fig.vspan(x="x", source=src, line_color=palette.REQUIREMENT, line_dash="dashed", line_width=2, **kw)


# ----------------------------------------------------------------------------- Nichols
def nichols_grid(phase_range=(-1080.0, 360.0), m_db=(6, 3, 1, 0.5, 0.25, 0, -1, -3, -6, -12, -20, -40),
                 n_deg=(-1, -5, -10, -20, -30, -45, -60, -90, -120, -150, -180, -210, -240, -270, -300, -330,
                        -359)) -> dict:
    """The standard Nichols grid: closed-loop constant-gain M [dB] and constant-phase N [deg]
    contours, from L = T/(1 − T) with T = M·e^(jψ).  Returns ``{"xs", "ys", "kind", "label"}``
    (multi_line columns), repeated over every 360° of ``phase_range``."""
    xs, ys, kind, label = [], [], [], []
    lo, hi = phase_range
    ks = range(int(np.floor(lo / 360.0)), int(np.ceil(hi / 360.0)) + 1)

    def add(L, k, tag, lab):
        ph = np.rad2deg(np.angle(L))
        ph = np.where(ph > 0, ph - 360.0, ph)  # (−360, 0]
        with np.errstate(divide="ignore"):
            g = 20 * np.log10(np.abs(L))
        jump = np.abs(np.diff(ph)) > 180
        ph = ph.astype(float).copy()
        g = g.astype(float).copy()
        ph = np.insert(ph, np.nonzero(jump)[0] + 1, np.nan)
        g = np.insert(g, np.nonzero(jump)[0] + 1, np.nan)
        ph = ph + 360.0 * k
        ok = (ph >= lo - 1) & (ph <= hi + 1) | np.isnan(ph)
        g = np.where(ok & (g > -60) & (g < 60), g, np.nan)
        xs.append(ph)
        ys.append(g)
        kind.append(tag)
        label.append(lab)

    psi = np.linspace(-np.pi, np.pi, 721)[1:-1]
    for m in m_db:
        T = 10 ** (m / 20.0) * np.exp(1j * psi)
        with np.errstate(divide="ignore", invalid="ignore"):
            L = T / (1 - T)
        for k in ks:
            add(L, k, "M", f"{m:g} dB")
    mag = np.logspace(-3, 3, 600)
    for n in n_deg:
        T = mag * np.exp(1j * np.deg2rad(n))
        L = T / (1 - T)
        for k in ks:
            add(L, k, "N", f"{n:g}°")
    return {"xs": xs, "ys": ys, "kind": kind, "label": label}


def nichols_exclusion_zones(req, phase_range=(-1080.0, 360.0)) -> dict:
    """Rectangles around every critical point (−180° + k·360°, 0 dB) that a Nichols curve must
    avoid: phase within ±pm of the critical phase, gain between −gm_high and +gm_low [dB].
    Returns quad columns ``left, right, bottom, top``."""
    pm = req.pm_deg or 0.0
    gl = req.gm_low_db or 0.0
    gh = req.gm_high_db or 0.0
    out = {"left": [], "right": [], "bottom": [], "top": []}
    if not (pm or gl or gh):
        return out
    lo, hi = phase_range
    for k in range(int(np.floor(lo / 360.0)) - 1, int(np.ceil(hi / 360.0)) + 1):
        c = -180.0 + 360.0 * k
        if c + pm < lo or c - pm > hi:
            continue
        out["left"].append(c - pm)
        out["right"].append(c + pm)
        out["bottom"].append(-gh)
        out["top"].append(gl)
    return out


__all__ += ["finish_legend", "hover", "Span", "histogram_columns", "histogram_figure",
            "add_histogram", "add_limits"]
