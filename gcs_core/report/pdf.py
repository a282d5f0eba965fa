"""PDF report: reportlab platypus for the text, tables, table of contents and page numbers;
matplotlib for the figures, as vector PDF stamped into the pages with pypdf.

Why this design (``docs/reports.md``): reportlab and pypdf are already dependencies, need
no system service or browser, and platypus gives flowing layout, a two-pass table of
contents and "page X of Y".  reportlab cannot embed a vector figure from another file
(svglib/pdfrw are not available), so each figure is laid out as an empty box of the exact
size; once the layout is final, the matplotlib PDF of the figure (same size, fonts
embedded as TrueType) is merged onto its box with :meth:`pypdf.PageObject.merge_transformed_page`.
The figures stay vector and their text stays extractable.

User text goes into reportlab Paragraphs XML-escaped (:func:`xml.sax.saxutils.escape`) and
into matplotlib with ``$`` escaped (no mathtext from user text).
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from xml.sax.saxutils import escape as _xml_escape

from .model import BAND_COLORS, STATUS_FAIL, STATUS_NOT_COMPUTED, STATUS_PASS, Figure, Report, Section, Table

__all__ = ["render_pdf", "figure_to_pdf"]

_FONT = "GCSSans"
_FONT_BOLD = "GCSSans-Bold"
_FONT_MONO = "GCSMono"
_STATUS_COLORS = {STATUS_PASS: "#155724", STATUS_FAIL: "#b00020", STATUS_NOT_COMPUTED: "#555555"}
_PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")


def _x(text) -> str:
    """XML-escape user text for a reportlab Paragraph."""
    return _xml_escape(str(text))


def _mpl(text) -> str:
    """Plain text for matplotlib: no mathtext from user text."""
    return str(text).replace("$", r"\$")


def _register_fonts():
    """DejaVu (shipped with matplotlib) for θ, ζ, ω, ², … in the PDF text."""
    from reportlab.lib.fonts import addMapping
    from reportlab.pdfbase import pdfmetrics
    from reportlab.pdfbase.ttfonts import TTFont
    import matplotlib

    if _FONT in pdfmetrics.getRegisteredFontNames():
        return
    ttf = Path(matplotlib.get_data_path()) / "fonts" / "ttf"
    pdfmetrics.registerFont(TTFont(_FONT, str(ttf / "DejaVuSans.ttf")))
    pdfmetrics.registerFont(TTFont(_FONT_BOLD, str(ttf / "DejaVuSans-Bold.ttf")))
    pdfmetrics.registerFont(TTFont(_FONT_MONO, str(ttf / "DejaVuSansMono.ttf")))
    addMapping(_FONT, 0, 0, _FONT)
    addMapping(_FONT, 1, 0, _FONT_BOLD)
    addMapping(_FONT, 0, 1, _FONT)
    addMapping(_FONT, 1, 1, _FONT_BOLD)


# -- figures ----------------------------------------------------------------------------------
def _draw(ax, fig: Figure):
    handles = False
    for i, s in enumerate(fig.series):
        if s.x.size == 0:
            continue
        color = _PALETTE[(i if s.color_index is None else s.color_index) % len(_PALETTE)]
        label = _mpl(s.label)
        if s.kind == "band":
            ax.fill_between(s.x, s.y, s.y2, color=color, alpha=0.2, linewidth=0, label=label)
        elif s.kind == "marker":
            m = {"x": "x", "o": "o", "+": "+"}.get(s.marker, "o")
            size = 9 if m == "+" else (5 if s.x.size <= 40 else 3)
            ax.plot(s.x, s.y, linestyle="none", marker=m, markersize=size, color=color, label=label,
                    markerfacecolor="none" if m == "o" else color, markeredgewidth=1.5 if m == "+" else 1.0)
        elif s.kind == "bar":
            ax.bar(s.x, s.y, width=s.width, color=color, alpha=0.6, edgecolor="white", linewidth=0.5,
                   label=label)
        elif s.kind == "step":
            ax.step(s.x, s.y, where="post", color=color, linewidth=1.3, label=label)
        else:
            ax.plot(s.x, s.y, color=color, linewidth=1.3, linestyle="--" if s.dashed else "-", label=label)
        handles = True
    return handles


def figure_to_pdf(fig: Figure, width_pt: float, height_pt: float) -> bytes:
    """A one-page vector PDF of ``fig`` of exactly ``width_pt`` × ``height_pt`` points."""
    import matplotlib
    from matplotlib.figure import Figure as MplFigure

    rc = {"pdf.fonttype": 42, "font.family": "DejaVu Sans", "font.size": 7.5, "axes.titlesize": 8,
          "axes.labelsize": 7.5, "xtick.labelsize": 7, "ytick.labelsize": 7, "legend.fontsize": 6.5,
          "axes.grid": True, "grid.alpha": 0.3, "grid.linewidth": 0.5, "axes.linewidth": 0.6}
    with matplotlib.rc_context(rc):
        mf = MplFigure(figsize=(width_pt / 72.0, height_pt / 72.0), layout="constrained")
        ax = mf.add_subplot()
        has_series = _draw(ax, fig)
        if fig.x_log:
            ax.set_xscale("log")
        if fig.equal_aspect:
            ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        x0, x1 = fig.x_range if fig.x_range is not None else ax.get_xlim()
        y0, y1 = fig.y_range if fig.y_range is not None else ax.get_ylim()
        for ln in fig.lines:  # reference lines (requirements) are always in view
            if ln.axis == "y" and math.isfinite(ln.value) and not (y0 <= ln.value <= y1):
                pad = 0.08 * max(y1 - y0, abs(ln.value) * 0.1, 1e-9)
                y0, y1 = min(y0, ln.value - pad), max(y1, ln.value + pad)
        labelled = set()
        for b in fig.bands:
            color = BAND_COLORS.get(b.kind, BAND_COLORS["info"])
            label = _mpl(b.label) if b.label and b.label not in labelled else None
            labelled.add(b.label)
            if b.axis == "x":
                lo = x0 if b.lo is None or not math.isfinite(b.lo) else b.lo
                hi = x1 if b.hi is None or not math.isfinite(b.hi) else b.hi
                ax.axvspan(lo, hi, color=color, alpha=0.15, linewidth=0, label=label)
            else:
                lo = y0 if b.lo is None or not math.isfinite(b.lo) else b.lo
                hi = y1 if b.hi is None or not math.isfinite(b.hi) else b.hi
                ax.axhspan(lo, hi, color=color, alpha=0.12, linewidth=0, label=label)
        for ln in fig.lines:
            if ln.axis == "x":
                ax.axvline(ln.value, color="#555555", linestyle="--", linewidth=0.7)
                if ln.label:
                    ax.annotate(_mpl(ln.label), (ln.value, 1.0), xycoords=("data", "axes fraction"),
                                xytext=(-2, -3), textcoords="offset points", rotation=90, ha="right",
                                va="top", fontsize=6, color="#333333")
            else:
                ax.axhline(ln.value, color="#555555", linestyle="--", linewidth=0.7)
                if ln.label:
                    ax.annotate(_mpl(ln.label), (0.0, ln.value), xycoords=("axes fraction", "data"),
                                xytext=(3, 2), textcoords="offset points", fontsize=6, color="#333333")
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        if any(s.kind == "bar" for s in fig.series):  # counts: integer ticks
            from matplotlib.ticker import MaxNLocator

            ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel(_mpl(fig.x_label))
        ax.set_ylabel(_mpl(fig.y_label))
        if has_series and (len(fig.series) > 1 or fig.bands):
            # Outside the axes, on the right: it never hides data (constrained layout makes room).
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, frameon=False)
        buf = io.BytesIO()
        mf.savefig(buf, format="pdf", metadata={"Creator": None, "Producer": None, "CreationDate": None})
    return buf.getvalue()


# -- document ----------------------------------------------------------------------------------
def _styles():
    from reportlab.lib import colors
    from reportlab.lib.styles import ParagraphStyle, getSampleStyleSheet

    base = getSampleStyleSheet()
    st = {
        "body": ParagraphStyle("body", parent=base["BodyText"], fontName=_FONT, fontSize=9, leading=12),
        "small": ParagraphStyle("small", parent=base["BodyText"], fontName=_FONT, fontSize=7.5, leading=9.5,
                                textColor=colors.HexColor("#444444")),
        "cell": ParagraphStyle("cell", fontName=_FONT, fontSize=7.5, leading=9),
        "cellhead": ParagraphStyle("cellhead", fontName=_FONT_BOLD, fontSize=7.5, leading=9),
        "mono": ParagraphStyle("mono", fontName=_FONT_MONO, fontSize=6.2, leading=8),
        "title": ParagraphStyle("title", parent=base["Title"], fontName=_FONT_BOLD, fontSize=17, leading=21,
                                alignment=0, textColor=colors.HexColor("#1f4e79")),
        "h1": ParagraphStyle("h1", parent=base["Heading1"], fontName=_FONT_BOLD, fontSize=13, leading=16,
                             textColor=colors.HexColor("#1f4e79"), spaceBefore=10, spaceAfter=5, keepWithNext=1),
        "h2": ParagraphStyle("h2", parent=base["Heading2"], fontName=_FONT_BOLD, fontSize=10.5, leading=13,
                             textColor=colors.HexColor("#1f4e79"), spaceBefore=8, spaceAfter=4, keepWithNext=1),
        "figtitle": ParagraphStyle("figtitle", fontName=_FONT_BOLD, fontSize=8.5, leading=11, spaceBefore=4,
                                   keepWithNext=1),
        "notcomputed": ParagraphStyle("notcomputed", fontName=_FONT, fontSize=9, leading=12,
                                      backColor=colors.HexColor("#eeeeee"), borderPadding=5, spaceBefore=4,
                                      spaceAfter=8, leftIndent=5, rightIndent=5),
        "warning": ParagraphStyle("warning", fontName=_FONT, fontSize=8.5, leading=11,
                                  textColor=colors.HexColor("#7a5a00"), leftIndent=8, bulletIndent=0),
        "toc1": ParagraphStyle("toc1", fontName=_FONT_BOLD, fontSize=9.5, leading=13, leftIndent=10,
                               firstLineIndent=-10),
        "toc2": ParagraphStyle("toc2", fontName=_FONT, fontSize=8.5, leading=11, leftIndent=24,
                               firstLineIndent=-10),
        "toc3": ParagraphStyle("toc3", fontName=_FONT, fontSize=8, leading=10, leftIndent=38,
                               firstLineIndent=-10),
    }
    return st


def _status_markup(status):
    return f'<font name="{_FONT_BOLD}" color="{_STATUS_COLORS.get(status, "#000000")}">{_x(status)}</font>'


def _col_widths(t: Table, total: float, font_size: float = 7.5):
    """Column widths: every column at least as wide as its longest word (no word is broken),
    the rest of the width shared in proportion to how much more each column would like."""
    from reportlab.pdfbase.pdfmetrics import stringWidth

    pad = 14.0  # 6 + 6 pt cell padding, plus slack
    mins, prefs = [], []
    for j, c in enumerate(t.columns):
        font, size = (_FONT_MONO, 6.2) if c == "SHA-256" else (_FONT, font_size)
        cells = [c] + [r[j] for r in t.rows]
        words = [w for text in cells for w in str(text).split()] or [""]
        mins.append(max(stringWidth(w, _FONT_BOLD, size) for w in words) + pad)
        prefs.append(max(stringWidth(str(text), _FONT_BOLD if i == 0 else font, size)
                         for i, text in enumerate(cells)) + pad)
    if sum(prefs) <= total:
        return [total * p / sum(prefs) for p in prefs]
    if sum(mins) >= total:
        return [total * m / sum(mins) for m in mins]
    extra = [p - m for p, m in zip(prefs, mins)]
    room = total - sum(mins)
    return [m + room * e / sum(extra) for m, e in zip(mins, extra)]


def _table(t: Table, width: float, st):
    from reportlab.lib import colors
    from reportlab.platypus import Paragraph, Table as RLTable, TableStyle

    def cell(text, j):
        if text in (STATUS_PASS, STATUS_FAIL, STATUS_NOT_COMPUTED):
            return Paragraph(_status_markup(text), st["cell"])
        style = st["mono"] if t.columns[j] == "SHA-256" else st["cell"]
        return Paragraph(_x(text), style)

    data = [[Paragraph(_x(c), st["cellhead"]) for c in t.columns]]
    data += [[cell(c, j) for j, c in enumerate(r)] for r in t.rows]
    tbl = RLTable(data, colWidths=_col_widths(t, width), repeatRows=1, hAlign="LEFT")
    style = [("GRID", (0, 0), (-1, -1), 0.4, colors.HexColor("#aaaaaa")),
             ("BACKGROUND", (0, 0), (-1, 0), colors.HexColor("#e8eef5")),
             ("VALIGN", (0, 0), (-1, -1), "TOP"),
             ("TOPPADDING", (0, 0), (-1, -1), 2), ("BOTTOMPADDING", (0, 0), (-1, -1), 2)]
    for i in t.highlight:
        style.append(("BACKGROUND", (0, i + 1), (-1, i + 1), colors.HexColor("#fde2e2")))
    tbl.setStyle(TableStyle(style))
    return tbl


def render_pdf(report: Report) -> bytes:
    """The report as PDF bytes: A4, table of contents, "page X of Y", vector figures."""
    from pypdf import PdfReader, PdfWriter, Transformation
    from reportlab.lib import colors
    from reportlab.lib.pagesizes import A4
    from reportlab.lib.units import mm
    from reportlab.pdfgen import canvas as rl_canvas
    from reportlab.platypus import (BaseDocTemplate, CondPageBreak, Flowable, Frame, KeepTogether,
                                    PageBreak, PageTemplate, Paragraph, Spacer)
    from reportlab.platypus.tableofcontents import TableOfContents

    _register_fonts()
    st = _styles()
    page_w, page_h = A4
    margin = 18 * mm
    frame_w = page_w - 2 * margin
    placements: dict[str, tuple[int, float, float, float, float]] = {}
    header_text = report.title if len(report.title) <= 90 else report.title[:87] + "…"
    footer_left = f"GCS Studio {report.version} · {report.date}"

    class NumberedCanvas(rl_canvas.Canvas):
        """Defers the pages so the footer can say "page X of Y"."""

        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            self._pages = []

        def showPage(self):
            self._pages.append(dict(self.__dict__))
            self._startPage()

        def save(self):
            n = len(self._pages)
            for state in self._pages:
                self.__dict__.update(state)
                self.setFont(_FONT, 7.5)
                self.setFillColor(colors.HexColor("#555555"))
                self.drawRightString(page_w - margin, 10 * mm, f"page {self._pageNumber} of {n}")
                self.drawString(margin, 10 * mm, footer_left)
                self.drawString(margin, page_h - 11 * mm, header_text)
                self.setStrokeColor(colors.HexColor("#bbbbbb"))
                self.setLineWidth(0.4)
                self.line(margin, page_h - 12.5 * mm, page_w - margin, page_h - 12.5 * mm)
                super().showPage()
            super().save()

    class FigureBox(Flowable):
        """An empty box of the figure's size; remembers where it was drawn (last pass wins)."""

        def __init__(self, fig_id, w, h):
            super().__init__()
            self.fig_id, self.width, self.height = fig_id, w, h

        def wrap(self, aw, ah):
            return self.width, self.height

        def draw(self):
            x, y = self.canv.absolutePosition(0, 0)
            placements[self.fig_id] = (self.canv.getPageNumber(), x, y, self.width, self.height)

    class Doc(BaseDocTemplate):
        def __init__(self, buf):
            super().__init__(buf, pagesize=A4, leftMargin=margin, rightMargin=margin, topMargin=margin,
                             bottomMargin=margin, title=report.title, author="GCS Studio",
                             subject=f"GCS design report of {report.project_name}",
                             creator=f"GCS Studio {report.version}")
            frame = Frame(margin, margin, frame_w, page_h - 2 * margin, id="body")
            self.addPageTemplates([PageTemplate(id="page", frames=[frame])])
            self._n_heading = 0

        def afterFlowable(self, flowable):
            level = getattr(flowable, "_toc_level", None)
            if level is None:
                return
            key = getattr(flowable, "_toc_key")
            self.canv.bookmarkPage(key)
            self.canv.addOutlineEntry(flowable._toc_plain, key, level=level, closed=level > 0)
            self.notify("TOCEntry", (level, _x(flowable._toc_plain), self.page, key))

    def heading(text, level, key):
        p = Paragraph(_x(text), st["h1" if level == 0 else "h2"])
        p._toc_level, p._toc_key, p._toc_plain = level, key, text
        return p

    story = [Paragraph(_x(report.title), st["title"]),
             Paragraph(_x(f"Project: {report.project_name} · GCS Studio {report.version} · generated "
                          f"{report.date}"), st["small"]),
             Spacer(1, 6)]
    story.append(heading("Summary", 0, "summary"))
    story.append(Paragraph(f"Overall: {_status_markup(report.overall)}", st["body"]))
    summary = Table("Pass/fail summary", ("check", "status", "value", "requirement"),
                    tuple((c.name, c.status, c.value, c.requirement) for c in report.summary))
    story += [Spacer(1, 3), _table(summary, frame_w, st), Spacer(1, 8)]
    toc = TableOfContents(levelStyles=[st["toc1"], st["toc2"], st["toc3"]], dotsMinLevel=0)
    story += [Paragraph("Contents", st["h1"]), toc, PageBreak()]
    story.append(heading("Warnings", 0, "warnings"))
    if report.warnings:
        story += [Paragraph(_x(w), st["warning"], bulletText="•") for w in report.warnings]
    else:
        story.append(Paragraph("No warnings.", st["body"]))

    counter = [0]

    def add_section(sec: Section, level: int):
        counter[0] += 1
        # Never leave a heading alone at the foot of a page: room for it and what follows.
        need = 60 * mm if level == 0 else 30 * mm
        if sec.figures and not sec.paragraphs and not sec.tables:
            need = max(need, frame_w * sec.figures[0].height + 40)
        story.append(CondPageBreak(need))
        story.append(heading(sec.title, min(level, 2), f"sec{counter[0]}-{sec.id}"))
        for para in sec.paragraphs:
            story.append(Paragraph(_x(para), st["body" if sec.computed else "notcomputed"]))
        for t in sec.tables:
            story.extend([Spacer(1, 3), Paragraph(_x(t.title), st["figtitle"]), _table(t, frame_w, st)])
            if t.note:
                story.append(Paragraph(_x(t.note), st["small"]))
            story.append(Spacer(1, 5))
        for f in sec.figures:
            h = frame_w * f.height
            block = [Paragraph(_x(f.title), st["figtitle"]), FigureBox(f.id, frame_w, h)]
            if f.caption:
                block.append(Paragraph(_x(f.caption), st["small"]))
            story.append(KeepTogether(block + [Spacer(1, 4)]))
        for sub in sec.subsections:
            add_section(sub, level + 1)

    for sec in report.sections:
        add_section(sec, 0)

    buf = io.BytesIO()
    Doc(buf).multiBuild(story, canvasmaker=NumberedCanvas)

    figs = {f.id: f for f in report.figures()}
    writer = PdfWriter(clone_from=PdfReader(io.BytesIO(buf.getvalue())))
    for fig_id, (page_no, x, y, w, h) in placements.items():
        fig_page = PdfReader(io.BytesIO(figure_to_pdf(figs[fig_id], w, h))).pages[0]
        writer.pages[page_no - 1].merge_transformed_page(fig_page, Transformation().translate(x, y))
    writer.add_metadata({"/Title": report.title, "/Creator": f"GCS Studio {report.version}"})
    out = io.BytesIO()
    writer.write(out)
    return out.getvalue()
