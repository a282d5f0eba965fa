"""Serving for a team: ``make serve`` binds to localhost only, and with ``--basic-auth`` an
unauthenticated request is refused (redirected to the login page)."""

from __future__ import annotations

import http.client
import json
import shlex
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from server_helpers import free_port, serve

ROOT = Path(__file__).resolve().parents[2]


def _get(port, path):
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        conn.request("GET", path)
        r = conn.getresponse()
        return r.status, dict(r.getheaders())
    finally:
        conn.close()


def _listen_addresses(port: int) -> set[str]:
    """Local addresses listening on ``port`` (from /proc/net/tcp and tcp6)."""
    out = set()
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(name).read_text().splitlines()[1:]
        except OSError:
            continue
        for ln in lines:
            parts = ln.split()
            local, state = parts[1], parts[3]
            addr, p = local.rsplit(":", 1)
            if state == "0A" and int(p, 16) == port:  # LISTEN
                if len(addr) == 8:
                    out.add(socket.inet_ntop(socket.AF_INET, bytes.fromhex(addr)[::-1]))
                else:
                    b = bytes.fromhex(addr)
                    out.add(socket.inet_ntop(socket.AF_INET6, b"".join(b[i:i + 4][::-1] for i in range(0, 16, 4))))
    return out


def make_serve_command(port: int) -> list[str]:
    """The `panel serve` command line of `make serve` (dry run of the Makefile)."""
    out = subprocess.run(["make", "-n", "-W", "pyproject.toml", "serve", f"PORT={port}"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    lines = [ln for ln in out.replace("\\\n", " ").splitlines() if "panel serve" in ln]
    assert lines, f"no 'panel serve' in the serve recipe:\n{out}"
    return shlex.split(lines[-1])


@pytest.fixture(scope="module")
def auth_server(tmp_path_factory):
    folder = tmp_path_factory.mktemp("auth")
    port = free_port()
    creds = folder / "credentials.json"
    creds.write_text(json.dumps({"alice": "correct horse battery staple"}))
    cmd = make_serve_command(port)
    cmd[0] = str(Path(sys.executable).with_name("panel"))
    cmd += ["--basic-auth", str(creds), "--cookie-secret", "x" * 32]
    with serve(folder / "panel-serve.log", cmd=cmd, port=port, ready_path="/login"):
        yield port, cmd


def test_make_serve_binds_to_localhost_only(auth_server):
    port, cmd = auth_server
    assert cmd[cmd.index("--address") + 1] == "127.0.0.1"
    assert _listen_addresses(port) == {"127.0.0.1"}


@pytest.mark.parametrize("path", ["/app", "/"])
def test_unauthenticated_request_is_refused(auth_server, path):
    port, _ = auth_server
    status, headers = _get(port, path)
    assert status in (301, 302, 303, 307, 401, 403)
    if status in (301, 302, 303, 307):
        loc = headers.get("Location", "")
        assert loc.lstrip("./").startswith("login"), loc
