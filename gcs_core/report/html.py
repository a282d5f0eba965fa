"""Self-contained HTML report with interactive Bokeh plots.

Bokeh's JavaScript and CSS are inlined (``bokeh.resources.INLINE``): the file works offline
and loads nothing from the network.  Every piece of user text is escaped with
:func:`html.escape`; plot labels are drawn on the canvas by BokehJS (never as HTML) and the
plot data travel as escaped JSON.  A Content-Security-Policy with a per-file nonce lets only
the report's own scripts run, as a second line of defence.

Bokeh is imported inside :func:`render_html` only (the core never imports it at import time).
"""

from __future__ import annotations

import html
import math
import re
import secrets

from .model import BAND_COLORS, STATUS_FAIL, STATUS_NOT_COMPUTED, STATUS_PASS, Figure, Report, Section, Table

__all__ = ["render_html"]

_PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")
_MARKERS = {"x": "x", "o": "circle", "+": "cross"}

_CSS = """
body { font-family: "DejaVu Sans", Helvetica, Arial, sans-serif; margin: 0 auto; max-width: 1100px;
       padding: 1em 2em; color: #222; line-height: 1.4; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; overflow-wrap: anywhere; }
h2 { border-bottom: 2px solid #1f4e79; color: #1f4e79; margin-top: 1.6em; }
h3 { color: #1f4e79; margin-bottom: 0.3em; }
.meta { color: #555; font-size: 0.9em; }
table { border-collapse: collapse; margin: 0.6em 0 1em; font-size: 0.9em; }
caption { text-align: left; font-weight: bold; padding: 0.2em 0; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #e8eef5; }
tr.fail td { background: #fde2e2; }
td.mono { font-family: "DejaVu Sans Mono", monospace; font-size: 0.85em; overflow-wrap: anywhere; }
.status { font-weight: bold; padding: 0.1em 0.5em; border-radius: 3px; white-space: nowrap; }
.status-PASS { background: #d4edda; color: #155724; }
.status-FAIL { background: #f8d7da; color: #721c24; }
.status-NOT-COMPUTED { background: #e2e3e5; color: #383d41; }
.overall { font-size: 1.2em; margin: 0.5em 0; }
.notcomputed { background: #f3f3f3; border-left: 4px solid #999; padding: 0.5em 1em; }
.warnings li { color: #856404; }
.figure { margin: 0.5em 0 1.2em; }
.caption { color: #555; font-size: 0.85em; }
nav ol { columns: 2; }
"""


def _e(text) -> str:
    return html.escape(str(text), quote=True)


def _status(status: str) -> str:
    cls = "status-" + status.replace(" ", "-")
    return f'<span class="status {cls}">{_e(status)}</span>'


def _table(t: Table) -> str:
    head = "".join(f"<th>{_e(c)}</th>" for c in t.columns)
    body = []
    mono = {i for i, c in enumerate(t.columns) if c == "SHA-256"}
    for i, row in enumerate(t.rows):
        cls = ' class="fail"' if i in t.highlight else ""
        cells = "".join(
            (f"<td>{_status(c)}</td>" if c in (STATUS_PASS, STATUS_FAIL, STATUS_NOT_COMPUTED)
             else f'<td class="mono">{_e(c)}</td>' if j in mono else f"<td>{_e(c)}</td>")
            for j, c in enumerate(row))
        body.append(f"<tr{cls}>{cells}</tr>")
    note = f'<p class="caption">{_e(t.note)}</p>' if t.note else ""
    return (f"<table><caption>{_e(t.title)}</caption><thead><tr>{head}</tr></thead>"
            f"<tbody>{''.join(body)}</tbody></table>{note}")


def _finite(v):
    return v is not None and math.isfinite(v)


def _bokeh_figure(fig: Figure):
    from bokeh.models import BoxAnnotation, HoverTool, Label, Span
    from bokeh.plotting import figure

    width = 1000
    kw = {"y_range": tuple(fig.y_range)} if fig.y_range is not None else {}
    if fig.x_range is not None:
        kw["x_range"] = tuple(fig.x_range)
    if fig.x_log:
        kw["x_axis_type"] = "log"
    p = figure(width=width, height=max(240, int(width * fig.height)), sizing_mode="stretch_width", **kw,
               x_axis_label=fig.x_label, y_axis_label=fig.y_label,
               tools="pan,wheel_zoom,box_zoom,reset,save", match_aspect=fig.equal_aspect,
               toolbar_location="right")
    p.add_tools(HoverTool(tooltips=[("x", "$x{0.0000}"), ("y", "$y{0.0000}")]))
    for b in fig.bands:
        color = BAND_COLORS.get(b.kind, BAND_COLORS["info"])
        kw = {}
        if b.axis == "x":
            if _finite(b.lo):
                kw["left"] = b.lo
            if _finite(b.hi):
                kw["right"] = b.hi
        else:
            if _finite(b.lo):
                kw["bottom"] = b.lo
            if _finite(b.hi):
                kw["top"] = b.hi
        p.add_layout(BoxAnnotation(fill_color=color, fill_alpha=0.15, line_alpha=0, **kw))
    xs = [v for s in fig.series if s.x.size for v in (s.x.min(), s.x.max()) if math.isfinite(v)]
    for ln in fig.lines:
        if ln.axis == "y" and xs:
            # A glyph, not a Span: the requirement line takes part in the auto-range (always in view).
            p.line([min(xs), max(xs)], [ln.value, ln.value], line_color="#555555", line_dash="dashed",
                   line_width=1)
        else:
            dim = "height" if ln.axis == "x" else "width"
            p.add_layout(Span(location=ln.value, dimension=dim, line_color="#555555", line_dash="dashed",
                              line_width=1))
        if ln.label:
            if ln.axis == "x":
                lab = Label(x=ln.value, y=4, y_units="screen", text=ln.label, angle=math.pi / 2,
                            text_font_size="9pt", text_color="#444444", x_offset=-3)
            else:
                lab = Label(x=4, x_units="screen", y=ln.value, text=ln.label, text_font_size="9pt",
                            text_color="#444444", y_offset=2)
            p.add_layout(lab)
    for i, s in enumerate(fig.series):
        if s.x.size == 0:
            continue
        color = _PALETTE[(i if s.color_index is None else s.color_index) % len(_PALETTE)]
        common = dict(color=color, legend_label=s.label)
        if s.kind == "band":
            p.varea(x=s.x, y1=s.y, y2=s.y2, fill_color=color, fill_alpha=0.2, legend_label=s.label)
        elif s.kind == "marker":
            p.scatter(s.x, s.y, marker=_MARKERS.get(s.marker, "circle"), size=9,
                      fill_alpha=0 if s.marker == "o" else 1, line_width=1.5, **common)
        elif s.kind == "bar":
            p.vbar(x=s.x, top=s.y, width=s.width, fill_alpha=0.6, line_color="white", **common)
        elif s.kind == "step":
            p.step(s.x, s.y, mode="after", line_width=2, **common)
        else:
            p.line(s.x, s.y, line_width=2, line_dash="dashed" if s.dashed else "solid", **common)
    if any(s.kind == "bar" for s in fig.series):  # counts: integer ticks
        p.yaxis.ticker.min_interval = 1
    if p.legend:
        p.legend.location = "top_right"
        p.legend.click_policy = "hide"
        p.legend.label_text_font_size = "9pt"
        p.legend.background_fill_alpha = 0.7
    return p


def _section(sec: Section, level: int, plots: dict) -> str:
    h = min(level + 1, 4)
    parts = [f'<section id="{_e(sec.id)}"><h{h}>{_e(sec.title)}</h{h}>']
    for para in sec.paragraphs:
        cls = ' class="notcomputed"' if not sec.computed else ""
        parts.append(f"<p{cls}>{_e(para)}</p>")
    for t in sec.tables:
        parts.append(_table(t))
    for f in sec.figures:
        parts.append(f'<div class="figure" id="fig-{_e(f.id)}"><h{min(h + 1, 5)}>{_e(f.title)}</h{min(h + 1, 5)}>')
        parts.append(plots[f.id] if f.id in plots else '<p class="caption">(no data)</p>')
        if f.caption:
            parts.append(f'<p class="caption">{_e(f.caption)}</p>')
        parts.append("</div>")
    for sub in sec.subsections:
        parts.append(_section(sub, level + 1, plots))
    parts.append("</section>")
    return "\n".join(parts)


_EXTERNAL_SCRIPT = re.compile(r"<script\b[^>]*\bsrc=[^>]*>\s*</script>", re.IGNORECASE)
_LINK = re.compile(r"<link\b[^>]*>", re.IGNORECASE)


def _inline_only(resources_html: str) -> str:
    """Drop any ``<script src=…>`` and ``<link …>`` from rendered Bokeh resources.  Inline mode
    has none of its own, but an imported Panel registers its extension files (a relative
    ``static/extensions/…`` script and CDN stylesheets such as Tabulator's, which do not load
    offline, e.g. in a report built by the app)."""
    return _LINK.sub("", _EXTERNAL_SCRIPT.sub("", resources_html))


def _with_nonce(markup: str, nonce: str) -> str:
    """Give every executable ``<script>`` of trusted markup (Bokeh's) the CSP nonce."""
    return re.sub(r"<script(?![^>]*application/json)", f'<script nonce="{nonce}"', markup)


def render_html(report: Report) -> str:
    """The report as one self-contained HTML document (str)."""
    from bokeh.embed import components
    from bokeh.resources import Resources

    figs = [f for f in report.figures() if not f.empty]
    if figs:
        script, divs = components({f.id: _bokeh_figure(f) for f in figs})
    else:
        script, divs = "", {}
    nonce = secrets.token_urlsafe(16)
    csp = (f"default-src 'none'; script-src 'nonce-{nonce}'; style-src 'unsafe-inline'; "
           "img-src data: blob:; font-src data:; connect-src 'none'")
    # Only BokehJS proper (plots): no widgets, tables, WebGL or MathJax bundles (1.3 MB, not 4 MB).
    resources = _with_nonce(_inline_only(Resources(mode="inline", components=["bokeh"]).render()),
                            nonce) if figs else ""

    summary_rows = "".join(
        f"<tr><td>{_e(c.name)}</td><td>{_status(c.status)}</td><td>{_e(c.value)}</td>"
        f"<td>{_e(c.requirement)}</td></tr>" for c in report.summary)
    summary = (f'<section id="summary"><h2>Summary</h2>'
               f'<p class="overall">Overall: {_status(report.overall)}</p>'
               "<table><thead><tr><th>check</th><th>status</th><th>value</th><th>requirement</th></tr>"
               f"</thead><tbody>{summary_rows}</tbody></table></section>")
    if report.warnings:
        items = "".join(f"<li>{_e(w)}</li>" for w in report.warnings)
        warnings = f'<section id="warnings"><h2>Warnings</h2><ul class="warnings">{items}</ul></section>'
    else:
        warnings = '<section id="warnings"><h2>Warnings</h2><p>No warnings.</p></section>'
    toc_items = ['<li><a href="#summary">Summary</a></li>', '<li><a href="#warnings">Warnings</a></li>']
    toc_items += [f'<li><a href="#{_e(s.id)}">{_e(s.title)}</a></li>' for s in report.sections]
    body = "\n".join(_section(s, 1, divs) for s in report.sections)
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="{_e(csp)}">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="GCS Studio {_e(report.version)}">
<title>{_e(report.title)}</title>
<style>{_CSS}</style>
{resources}
</head>
<body>
<header>
<h1 id="title">{_e(report.title)}</h1>
<p class="meta">Project: <span id="project-name">{_e(report.project_name)}</span> ·
GCS Studio {_e(report.version)} · generated {_e(report.date)}</p>
</header>
<nav><h2>Contents</h2><ol>{''.join(toc_items)}</ol></nav>
{summary}
{warnings}
{body}
{_with_nonce(script, nonce)}
</body>
</html>
"""
