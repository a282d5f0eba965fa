"""The report model: one frozen description of a design report, rendered to HTML and PDF.

Everything a renderer shows is data here: sections with paragraphs, tables (cells are
already formatted strings), figures (series as arrays, shaded bands, event lines), the
pass/fail summary, the warnings, the software version, the date and the SHA-256 hashes
of the inputs.  Renderers only lay it out; they compute nothing and format no number,
so the HTML and the PDF show the same values (``docs/reports.md``).

User text (project name, event names, file names, warnings) is stored raw; each
renderer escapes it for its own markup.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "BAND_COLORS",
    "fmt",
    "fmt_time",
    "Series",
    "Band",
    "RefLine",
    "Figure",
    "Table",
    "Check",
    "Section",
    "Report",
    "STATUS_PASS",
    "STATUS_FAIL",
    "STATUS_NOT_COMPUTED",
]

STATUS_PASS = "PASS"
STATUS_FAIL = "FAIL"
STATUS_NOT_COMPUTED = "NOT COMPUTED"


def fmt(x, digits: int = 4) -> str:
    """The one number format of the reports: ``digits`` significant digits, ``"–"`` for None/NaN.

    >>> fmt(2.7014275), fmt(57.0), fmt(float("inf"))
    ('2.701', '57', 'inf')
    """
    if x is None:
        return "–"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    x = float(x)
    if math.isnan(x):
        return "–"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    text = f"{x:.{digits}g}"
    return "0" if text == "-0" else text


def fmt_time(t_s) -> str:
    """A flight time: ``"57 s"``."""
    return f"{fmt(t_s, 6)} s"


def _ro(a) -> np.ndarray:
    arr = np.array(a, dtype=float).reshape(-1)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Series:
    """One plotted series: ``x`` and ``y`` arrays (already in display units).

    ``kind`` is ``"line"``, ``"step"`` (held value, e.g. flags), ``"marker"``, ``"bar"``
    (a histogram: ``x`` the bin centres, ``y`` the counts, ``width`` the bin width in x units) or
    ``"band"`` (shaded between ``y`` and ``y2``);
    ``marker`` is ``"x"``, ``"o"`` or ``"+"`` for marker series (``"x"`` poles, ``"o"`` zeros).
    ``color_index`` picks the palette colour (default: the series' position), so that a band can
    share the colour of its line.
    """

    label: str
    x: np.ndarray
    y: np.ndarray
    kind: str = "line"
    marker: str = "o"
    dashed: bool = False
    width: float = 0.0  # bar width (kind "bar") in x units
    y2: np.ndarray | None = None  # the other edge of a band (kind "band")
    color_index: int | None = None

    def __post_init__(self):
        object.__setattr__(self, "x", _ro(self.x))
        object.__setattr__(self, "y", _ro(self.y))
        if self.x.shape != self.y.shape:
            raise ValueError(f"series '{self.label}': x and y differ in length "
                             f"({self.x.size} and {self.y.size})")
        if self.kind == "band":
            if self.y2 is None or np.shape(self.y2) != self.y.shape:
                raise ValueError(f"series '{self.label}': a band needs y2 of the length of y")
            object.__setattr__(self, "y2", _ro(self.y2))


#: Colour of a band of each ``Band.kind`` (both renderers).
BAND_COLORS = {"info": "#7f7f7f", "hold": "#1f77b4", "forbidden": "#d62728"}


@dataclass(frozen=True)
class Band:
    """A shaded band: ``axis="x"`` spans x in [lo, hi] (an integrator-off or gain-hold window),
    ``axis="y"`` spans y in [lo, hi] (a requirement's forbidden zone).  ``None`` is an open end."""

    axis: str
    lo: float | None
    hi: float | None
    label: str = ""
    kind: str = "info"  # "info" (neutral grey), "hold" (blue: gains held) or "forbidden" (red)


@dataclass(frozen=True)
class RefLine:
    """A reference line: ``axis="x"`` is vertical at x = value (a flight event), ``"y"`` horizontal."""

    axis: str
    value: float
    label: str = ""


@dataclass(frozen=True)
class Figure:
    """One plot (one axes).  Units are in the axis labels."""

    id: str
    title: str
    x_label: str
    y_label: str
    series: tuple[Series, ...]
    bands: tuple[Band, ...] = ()
    lines: tuple[RefLine, ...] = ()
    caption: str = ""
    equal_aspect: bool = False
    height: float = 0.32  # height / width of the figure
    y_range: tuple[float, float] | None = None  # fixed y limits (None: automatic)
    x_range: tuple[float, float] | None = None  # fixed x limits (None: automatic)
    x_log: bool = False  # a logarithmic x axis (frequency plots, as a Bode plot)

    @property
    def empty(self) -> bool:
        return all(s.x.size == 0 for s in self.series)


@dataclass(frozen=True)
class Table:
    """A table of already formatted cells; ``highlight`` marks rows (e.g. failing ones)."""

    title: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    note: str = ""
    highlight: tuple[int, ...] = ()

    def __post_init__(self):
        for i, r in enumerate(self.rows):
            if len(r) != len(self.columns):
                raise ValueError(f"table '{self.title}': row {i} has {len(r)} cells, "
                                 f"expected {len(self.columns)}")


@dataclass(frozen=True)
class Check:
    """One line of the pass/fail summary: ``status`` is PASS, FAIL or NOT COMPUTED."""

    name: str
    status: str
    value: str = ""
    requirement: str = ""


@dataclass(frozen=True)
class Section:
    """A report section.  ``computed=False`` sections carry the reason in ``paragraphs``."""

    id: str
    title: str
    paragraphs: tuple[str, ...] = ()
    tables: tuple[Table, ...] = ()
    figures: tuple[Figure, ...] = ()
    computed: bool = True
    subsections: tuple["Section", ...] = ()


@dataclass(frozen=True)
class Report:
    """A whole design report.

    Attributes
    ----------
    title : report title (contains the project name).
    project_name : raw project name (user text).
    version : ``gcs_core.__version__``.
    date : ISO 8601 date and time of generation (UTC).
    summary : the pass/fail checks shown at the top.
    warnings : database, model and report warnings (user-facing text).
    hashes : (label, file name, SHA-256 hex) of the project and database files.
    sections : the body.
    """

    title: str
    project_name: str
    version: str
    date: str
    summary: tuple[Check, ...]
    warnings: tuple[str, ...]
    hashes: tuple[tuple[str, str, str], ...]
    sections: tuple[Section, ...] = field(default=())

    @property
    def overall(self) -> str:
        """FAIL if any check fails, NOT COMPUTED if some are not computed, else PASS."""
        st = {c.status for c in self.summary}
        if STATUS_FAIL in st:
            return STATUS_FAIL
        if STATUS_NOT_COMPUTED in st or not st:
            return STATUS_NOT_COMPUTED
        return STATUS_PASS

    def all_sections(self):
        """Sections and subsections, depth first, with their level (1, 2, …)."""
        def walk(secs, level):
            for s in secs:
                yield level, s
                yield from walk(s.subsections, level + 1)
        return list(walk(self.sections, 1))

    def figures(self) -> list[Figure]:
        return [f for _, s in self.all_sections() for f in s.figures]
