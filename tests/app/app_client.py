"""Protocol-level clients of the served app (``bokeh.client``, no browser), and the scenarios
``tests/app/test_server_sessions.py`` runs with them (:func:`role`).

Run as a script (``python tests/app/app_client.py SCENARIO URL …``; it prints JSON lines): it
imports Panel (to know the app's models), which must stay out of the pytest process, and each
session of a test gets its own process, so that one client's work (encoding a 10 MB upload) never
delays another's measurement.

A client does what the browser does: it pulls the session's document, sends ``DocumentReady``
(Panel dispatches the events it held until the page was ready), then changes widget values and
clicks buttons by sending the same document patches and events as BokehJS.
"""

from __future__ import annotations

import asyncio
import base64
import json
import re
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import panel  # noqa: E402,F401  (registers Panel's Bokeh models)
import panel.models.tabulator  # noqa: E402,F401  (an extension's model, loaded on demand)
from bokeh.client import pull_session  # noqa: E402
from bokeh.events import ButtonClick, DocumentReady  # noqa: E402

from app.layout import TAB_NAMES  # noqa: E402  (and the app's own models)

_APPLIED = re.compile(r"change → applied (\d+) ms")


class AppClient:
    """One browser-less session of the app.

    After the initial pull, one reader task takes in the server's messages (document patches) for
    the life of the client; :meth:`wait` runs the client's loop until a condition holds.
    """

    def __init__(self, url: str, timeout_s: float = 300.0):
        self.session = pull_session(url=url)
        self.doc = self.session.document
        self._conn = self.session._connection
        self._conn.io_loop.add_callback(self._read)
        self.doc.callbacks.send_event(DocumentReady())
        if not self.wait(lambda: self.find("gcs-entry-r") is not None, timeout_s):
            raise RuntimeError("the session did not start")

    async def _read(self) -> None:
        while True:
            message = await self._conn._pop_message()
            if message is None:  # closed
                return
            if message.msgtype == "PATCH-DOC":
                self.session._handle_patch(message)

    def find(self, css_class: str):
        """The model carrying ``css_class`` (None when the tab showing it was never shown)."""
        for m in list(self.doc.models):
            if css_class in (getattr(m, "css_classes", None) or []):
                return m
        return None

    def source(self, name: str):
        return next((m for m in list(self.doc.models) if getattr(m, "name", None) == name and hasattr(m, "data")),
                    None)

    def wait(self, predicate, timeout_s: float) -> bool:
        """Run the client (send what is queued, apply the server's patches) until ``predicate()``
        holds or ``timeout_s`` passes; whether it holds."""

        async def poll():
            t_end = time.monotonic() + timeout_s
            while not predicate():
                if time.monotonic() > t_end:
                    return False
                await asyncio.sleep(0.002)
            return True

        return bool(self._conn.io_loop.run_sync(poll))

    def pump(self, seconds: float) -> None:
        """Send what is queued and take in the server's messages for ``seconds``."""
        t_end = time.monotonic() + seconds
        self.wait(lambda: time.monotonic() > t_end, seconds + 1.0)

    def show_tab(self, name: str) -> None:
        tabs = next(m for m in list(self.doc.models) if type(m).__name__ == "Tabs")
        tabs.active = TAB_NAMES.index(name)

    def click(self, model) -> None:
        self.doc.callbacks.send_event(ButtonClick(model))

    def upload(self, css_class: str, filename: str, data: bytes, mime: str) -> None:
        """What the browser's file input sends: name, type, then the base64 content."""
        model = self.find(css_class)
        for attr, value in (("filename", filename), ("mime_type", mime),
                            ("value", base64.b64encode(data).decode("ascii"))):
            model.set_from_json(attr, value)  # read-only in Python, set by the browser

    def status(self) -> str:
        m = self.find("gcs-status")
        return m.text if m is not None else ""

    def close(self) -> None:
        self.session.close()
        self.pump(0.2)  # let the close frame go out


def _kp(client: AppClient):
    src = client.source("gains_KP")
    return None if src is None or "y" not in src.data else list(src.data["y"])


def _notified(client: AppClient, text: str) -> bool:
    return any(text in (n.message or "") for n in list(client.doc.models) if type(n).__name__ == "Notification")


def _say(**fields) -> None:
    print(json.dumps(fields), flush=True)


def _stdin_lines():
    """Lines the test writes to this client (``go``, ``stop``), from a reader thread."""
    import queue

    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(ln.strip()) for ln in sys.stdin], daemon=True).start()
    return lines


def _wait_line(client: AppClient, lines, want: str, timeout_s: float = 900.0) -> float:
    """Run the client until the test writes ``want``; the time it came."""
    got = []
    client.wait(lambda: (not lines.empty() and got.append(lines.get()) is None and got[-1] == want), timeout_s)
    return time.monotonic()


def role(kind: str, url: str, *args) -> None:
    """One of the three sessions of the concurrency test, in its own process.  It prints
    ``{"ready": true}`` once its session is open, acts when the test writes ``go`` (after the
    role's delay), prints its times, and leaves when the test writes ``stop``.

    * ``upload CSV DELAY_S`` — uploads CSV as ``big.csv``; times sent and loaded (its notification).
    * ``montecarlo RUNS`` — starts a Monte Carlo of RUNS runs; when it ran, whether it still runs at ``stop``.
    * ``changes N DELAY_S`` — N changes of R: for each the time from "value sent" to "gains
      received" [ms] and the server's own "change → applied" [ms] from the status line.
    """
    lines = _stdin_lines()
    c = AppClient(url)
    if kind == "upload":
        data, delay_s = Path(args[0]).read_bytes(), float(args[1])
        c.show_tab("Database")
        c.wait(lambda: c.find("gcs-db-upload") is not None, 120)
    elif kind == "montecarlo":
        c.show_tab("Monte Carlo")
        c.wait(lambda: c.find("gcs-mc-run") is not None, 120)
        c.find("gcs-mc-runs").value = int(args[0])
        c.pump(0.5)
    elif kind == "changes":
        n, delay_s = int(args[0]), float(args[1])
        c.show_tab("Gain tables")
        c.wait(lambda: _kp(c), 120)
    _say(ready=True)
    t_go = _wait_line(c, lines, "go")
    if kind == "upload":
        c.pump(max(0.0, t_go + delay_s - time.monotonic()))
        sent = time.monotonic()
        c.upload("gcs-db-upload", "big.csv", data, "text/csv")
        ok = c.wait(lambda: _notified(c, "database big.csv loaded"), 600)
        _say(upload_sent=sent, upload_done=time.monotonic() if ok else None, bytes=len(data))
    elif kind == "montecarlo":
        clicked = time.monotonic()
        c.click(c.find("gcs-mc-run"))
        running = c.wait(lambda: bool(c.find("gcs-mc-progress").visible), 120)
        _say(mc_clicked=clicked, mc_running=time.monotonic() if running else None)
    elif kind == "changes":
        c.pump(max(0.0, t_go + delay_s - time.monotonic()))
        changes, r = [], 0.4
        for k in range(n):
            r = round(r * (1.35 if k % 2 == 0 else 0.8), 6)
            before = _kp(c)
            entry = c.find("gcs-entry-r")
            t0 = time.monotonic()
            entry.value = r
            got = c.wait(lambda: f"R = {r:.10g} " in c.status() and _kp(c) != before, 120)
            t1 = time.monotonic()
            m = _APPLIED.search(c.status())
            changes.append({"R": r, "sent": t0, "received": t1 if got else None,
                            "client_ms": (t1 - t0) * 1e3 if got else None,
                            "server_ms": float(m.group(1)) if (got and m) else None})
            c.pump(0.3)
        _say(changes=changes)
    _wait_line(c, lines, "stop")
    if kind == "montecarlo":
        _say(mc_still_running=bool(c.find("gcs-mc-progress").visible))
    c.close()


if __name__ == "__main__":
    scenario, url, *args = sys.argv[1:]
    if scenario == "role":
        role(args[0], url, *args[1:])
    else:
        raise SystemExit(f"unknown scenario {scenario!r}")
