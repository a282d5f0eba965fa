"""User text on its way to the browser: escaping for HTML and Markdown, messages without server
paths, and safe download names.

Everything a user typed or uploaded is untrusted when it reaches a browser: the project name and
description, scenario and event names, file names, the column names and values an error message
quotes.  Where each kind of text goes and what guards it:

* **HTML** — the header, every notification (Notyf inserts its message as HTML) and the labels
  of a ``MultiChoice`` (Choices.js renders them as HTML): :func:`html_text`.
* **Markdown panes** — :func:`md_text` backslash-escapes every ASCII punctuation character, so
  ``<``, ``&lt;``, ``*``, ``|``, ``[x](javascript:…)`` all show literally; :func:`md_code` is
  an inline code span the text cannot close.  The panes themselves render no raw HTML, no
  linkified URLs and no math (``app.views.base.markdown``): text missed here still cannot run.
* **Messages** (notifications, error lines in panes) — :func:`public_message` replaces every
  absolute path of the server (the samples folder, the virtual environment, temporary folders)
  by its file name and folds the message onto one line.
* **Downloads** — :func:`download_name` makes a file name of a project name.

Bokeh needs nothing here: it draws titles, axis labels, legends and label sets on a canvas,
escapes ``@field`` values in hover tooltips (``replace_placeholders_html`` in Bokeh 3), and
renders ``Select`` options and Tabulator ``StringFormatter`` cells as text nodes.
"""

from __future__ import annotations

import html
import re
from pathlib import PurePosixPath

__all__ = ["html_text", "md_text", "md_code", "public_message", "download_name"]

#: Every ASCII punctuation character: CommonMark lets a backslash escape each of them.
_MD_PUNCTUATION = re.compile(r"([!-/:-@\[-`{-~])")
#: An absolute POSIX path of at least two components, not inside a word, a URL or a relative path.
_ABS_PATH = re.compile(r"(?<![\w.~:/-])/(?:[^\s/'\"`:;,()\[\]{}<>|*?]+/)+[^\s/'\"`:;,()\[\]{}<>|*?]*")


def html_text(value) -> str:
    """``value`` as HTML text: ``<``, ``>``, ``&`` and both quotes escaped."""
    return html.escape(str(value), quote=True)


def _md_line(line: str) -> str:
    return _MD_PUNCTUATION.sub(r"\\\1", " ".join(line.split()))


def md_text(value, *, multiline: bool = False) -> str:
    """``value`` as literal Markdown text.

    Whitespace runs become one space (a leading indent cannot start a code block).  With
    ``multiline`` the lines are kept as hard line breaks and blank lines as paragraph breaks;
    otherwise the text is one line (safe inside a table cell: ``|`` is escaped too).
    """
    text = str(value)
    if not multiline:
        return _md_line(text)
    paragraphs = re.split(r"\n\s*\n", text.replace("\r\n", "\n").replace("\r", "\n"))
    out = []
    for para in paragraphs:
        lines = [_md_line(ln) for ln in para.split("\n") if ln.strip()]
        if lines:
            out.append("\\\n".join(lines))
    return "\n\n".join(out)


def md_code(value) -> str:
    """``value`` on one line as an inline Markdown code span (not for table cells): the fence is
    one backtick longer than the longest run of backticks in the text, so the text cannot close it."""
    text = " ".join(str(value).split())
    longest = max((len(m) for m in re.findall(r"`+", text)), default=0)
    fence = "`" * (longest + 1)
    pad = " " if text.startswith("`") or text.endswith("`") or not text.strip() else ""
    return f"{fence}{pad}{text}{pad}{fence}"


def public_message(message) -> str:
    """A message fit for the browser: one line, each absolute server path replaced by its last
    component (``/srv/gcs/.venv/lib/x/db.csv`` → ``db.csv``); relative paths, units (``rad/s``)
    and URLs are left alone."""
    text = " ".join(str(message).split())
    text = re.sub(r"\bfile://(?=/)", "", text)
    return _ABS_PATH.sub(lambda m: PurePosixPath(m.group(0)).name or "/", text)


def download_name(name: str, suffix: str) -> str:
    """A file name for a download from a project ``name`` (letters, digits, ``._-`` kept, the rest
    ``_``; never empty, never hidden) ending in ``suffix`` (e.g. ``".json"``)."""
    stem = re.sub(r"[^\w.-]+", "_", str(name), flags=re.ASCII).strip("._") or "project"
    return stem[:120] + suffix
