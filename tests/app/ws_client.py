"""A light protocol-level client of the served app: Bokeh's websocket protocol spoken directly,
no browser and no Python ``Document`` (so no Panel import, and many sessions fit in one process
on one asyncio loop).  Used by ``tests/app/test_many_sessions.py`` and
``benchmarks/bench_app_sessions.py``.

A session does what a browser does: GET the page (``/app``; the page carries the session's
token), open the websocket with that token, pull the document, send ``document_ready``, then
send the same ``PATCH-DOC`` messages as BokehJS when a user moves a slider or picks a tab.  The
client keeps an index of the models it has seen (type, attributes; id → model) and applies the
server's patches to the attributes it reads: the data of the named ``ColumnDataSource``\\ s (the
gains plot ``gains_KP``), the text of the status line, the children of layouts (a tab built on
its first show arrives as new models).
"""

from __future__ import annotations

import asyncio
import base64
import re
import time

import numpy as np
from bokeh.client.websocket import WebSocketClientConnectionWrapper
from bokeh.protocol import Protocol
from bokeh.protocol.messages.patch_doc import patch_doc
from bokeh.protocol.receiver import Receiver
from bokeh.util.token import generate_jwt_token, generate_session_id
from tornado.httpclient import AsyncHTTPClient
from tornado.websocket import websocket_connect

__all__ = ["WsSession", "STATUS_R"]

#: The R of the last applied update, in the sidebar's status line.
STATUS_R = re.compile(r"· R = ([0-9.eE+-]+) ·")
_TOKEN = re.compile(r'"token"\s*:\s*"([^"]+)"')
MAX_MESSAGE_BYTES = 64 * 1024 * 1024


def _plain(value, buffers: dict):
    """A serialized Bokeh value as plain Python: maps → dict, ndarrays → numpy arrays."""
    if isinstance(value, list):
        return [_plain(v, buffers) for v in value]
    if not isinstance(value, dict):
        return value
    kind = value.get("type")
    if kind == "map":
        return {k: _plain(v, buffers) for k, v in value.get("entries", [])}
    if kind == "ndarray":
        raw = value["array"]
        if isinstance(raw, dict) and raw.get("type") == "bytes":
            data = raw["data"]
            data = buffers[data["id"]] if isinstance(data, dict) else base64.b64decode(data)
            dtype = np.dtype(value["dtype"]).newbyteorder("<" if value.get("order") == "little" else ">")
            return np.frombuffer(bytes(data), dtype=dtype).reshape(value["shape"])
        return np.asarray(_plain(raw, buffers))
    if kind == "object" and "id" in value:
        return {"id": value["id"]}  # a reference: the model itself is in the index
    return {k: _plain(v, buffers) for k, v in value.items()}


class WsSession:
    """One session of the app over Bokeh's websocket protocol (see the module docstring)."""

    def __init__(self):
        self.models: dict[str, dict] = {}  # id → {"type": …, "attributes": {…}}
        self.session_id = ""
        self._ws = None
        self._conn = None
        self._protocol = Protocol()
        self._changed = asyncio.Event()
        self._reader: asyncio.Task | None = None
        self.patches = 0
        self.closed = False
        #: (time.monotonic(), source name, first y value) of every data update of a watched source
        self.data_log: list[tuple[float, str, float]] = []
        self._watched: dict[str, str] = {}  # source id → name

    # ------------------------------------------------------------------------------ connecting
    @classmethod
    async def open(cls, base_url: str, app_path: str = "/app", via_page: bool = True,
                   timeout_s: float = 120.0) -> "WsSession":
        """GET the page (its token names the session it created) and connect to that session;
        ``via_page=False`` makes up a session id instead (the websocket creates the session)."""
        self = cls()
        if via_page:
            response = await AsyncHTTPClient().fetch(base_url + app_path, request_timeout=timeout_s)
            token = _TOKEN.search(response.body.decode()).group(1)
        else:
            token = generate_jwt_token(generate_session_id())
        ws_url = base_url.replace("http://", "ws://") + app_path + "/ws"
        self._ws = await websocket_connect(ws_url, subprotocols=["bokeh", token],
                                           max_message_size=MAX_MESSAGE_BYTES, connect_timeout=timeout_s)
        self._conn = WebSocketClientConnectionWrapper(self._ws)
        receiver = Receiver(self._protocol)
        self._receiver = receiver
        ack = await self._next_message(timeout_s)
        assert ack.msgtype == "ACK", ack.msgtype
        await self._send(self._protocol.create("PULL-DOC-REQ"))
        early = []  # patches the server sent before its reply (changes made while we connected)
        while (reply := await self._next_message(timeout_s)).msgtype != "PULL-DOC-REPLY":
            early.append(reply)
        doc = reply.content["doc"]
        self._index(doc.get("roots", []), self._buffers(reply))
        for message in early:
            if message.msgtype == "PATCH-DOC":
                self._apply(message.content.get("events", []), self._buffers(message))
        self._reader = asyncio.ensure_future(self._read())
        await self.send_events([{"kind": "MessageSent", "msg_type": "bokeh_event",
                                 "msg_data": {"type": "event", "name": "document_ready", "values": {"type": "map"}}}])
        return self

    async def close(self) -> None:
        self.closed = True
        if self._ws is not None:
            self._ws.close()
        if self._reader is not None:
            self._reader.cancel()

    async def _send(self, message) -> None:
        await message.send(self._conn)

    async def send_events(self, events: list[dict]) -> None:
        """One PATCH-DOC message carrying ``events`` (as BokehJS sends them)."""
        await self._send(patch_doc(patch_doc.create_header(), {}, {"events": events}))

    async def _next_message(self, timeout_s: float):
        deadline = time.monotonic() + timeout_s
        while True:
            fragment = await asyncio.wait_for(self._ws.read_message(), max(0.01, deadline - time.monotonic()))
            if fragment is None:
                raise ConnectionError("the server closed the websocket")
            message = await self._receiver.consume(fragment)
            if message is not None:
                return message

    @staticmethod
    def _buffers(message) -> dict:
        return {b.id: b.data for b in getattr(message, "buffers", [])}

    async def _read(self) -> None:
        try:
            while True:
                message = await self._next_message(1e9)
                if message.msgtype == "PATCH-DOC":
                    self._apply(message.content.get("events", []), self._buffers(message))
                    self.patches += 1
                    self._changed.set()
        except (ConnectionError, asyncio.CancelledError):
            self.closed = True

    # ------------------------------------------------------------------------------ the index
    def _index(self, value, buffers) -> None:
        """Add every model serialized inside ``value`` to the index."""
        if isinstance(value, list):
            for v in value:
                self._index(v, buffers)
        elif isinstance(value, dict):
            if value.get("type") == "object" and "id" in value and "name" in value:
                attrs = value.get("attributes", {})
                self.models[value["id"]] = model = {"type": value["name"], "attributes": attrs}
                if "data" in attrs and value["name"].endswith("ColumnDataSource"):
                    model["_data"] = _plain(attrs["data"], buffers)  # its buffers come with this message
                for v in attrs.values():
                    self._index(v, buffers)
            else:
                for v in value.values():
                    self._index(v, buffers)

    def _apply(self, events: list[dict], buffers: dict) -> None:
        now = time.monotonic()
        for ev in events:
            kind = ev.get("kind")
            model = self.models.get((ev.get("model") or {}).get("id", ""))
            if kind == "ModelChanged":
                self._index(ev.get("new"), buffers)
                if model is not None:
                    model["attributes"][ev["attr"]] = ev.get("new")
                    if ev["attr"] == "data":
                        self._data_changed(now, ev["model"]["id"], _plain(ev.get("new"), buffers))
            elif kind == "ColumnDataChanged" and model is not None:
                self._data_changed(now, ev["model"]["id"], _plain(ev.get("data") or ev.get("new"), buffers))
            elif kind == "RootAdded":
                self._index(ev.get("model"), buffers)

    def _data_changed(self, now: float, source_id: str, data: dict) -> None:
        model = self.models[source_id]
        current = model.setdefault("_data", {})
        current.update(data or {})
        name = self._watched.get(source_id)
        if name is not None and "y" in current and len(current["y"]):
            self.data_log.append((now, name, float(np.asarray(current["y"])[0])))

    # ------------------------------------------------------------------------------ reading
    def find(self, css_class: str) -> str | None:
        """The id of the model carrying ``css_class``, or None."""
        for mid, m in list(self.models.items()):
            if css_class in (m["attributes"].get("css_classes") or []):
                return mid
        return None

    def of_type(self, type_name: str) -> str | None:
        """The id of a model whose type is ``type_name`` (``Tabs`` matches ``panel.models.tabs.Tabs``)."""
        return next((mid for mid, m in self.models.items()
                     if m["type"] == type_name or m["type"].endswith("." + type_name)), None)

    def source_id(self, name: str) -> str | None:
        return next((mid for mid, m in self.models.items()
                     if m["type"] == "ColumnDataSource" and m["attributes"].get("name") == name), None)

    def column(self, name: str, col: str):
        """The column ``col`` of the source named ``name`` (as last received), or None."""
        sid = self.source_id(name)
        if sid is None:
            return None
        v = self.models[sid].get("_data", {}).get(col)
        return None if v is None else np.asarray(v, dtype=float)

    def watch_source(self, name: str) -> None:
        """Record every later data update of the source ``name`` in :attr:`data_log`."""
        sid = self.source_id(name)
        if sid is None:
            raise KeyError(name)
        self._watched[sid] = name

    def status(self) -> str:
        mid = self.find("gcs-status")
        return str(self.models[mid]["attributes"].get("text", "")) if mid else ""

    # ------------------------------------------------------------------------------ acting
    async def wait(self, predicate, timeout_s: float) -> bool:
        """Until ``predicate()`` holds (checked after each patch) or ``timeout_s`` passes."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            left = deadline - time.monotonic()
            if left <= 0 or self.closed:
                return bool(predicate())
            self._changed.clear()
            try:
                await asyncio.wait_for(self._changed.wait(), min(left, 0.5))
            except asyncio.TimeoutError:
                pass
        return True

    async def set_value(self, model_id: str, attr: str, value) -> None:
        """What BokehJS sends when a user changes a widget: a ``ModelChanged`` of ``attr``."""
        self.models[model_id]["attributes"][attr] = value
        await self.send_events([{"kind": "ModelChanged", "model": {"id": model_id}, "attr": attr, "new": value}])

    async def show_tab(self, index: int) -> None:
        await self.set_value(self.of_type("Tabs"), "active", index)
