"""Start and stop a real ``panel serve`` for tests: the one place the test suite does it
(``tests/ui/conftest.py``, ``tests/app/test_serving.py``, ``tests/app/test_server_sessions.py``,
``tests/app/test_serve_warmup.py``, ``benchmarks/bench_startup.py``).

Readiness is checked without loading the server: poll the port (a TCP connect costs it nothing),
then make ONE patient request of ``ready_path``.  Never retry ``GET /app`` on a short timeout:
every ``GET /app`` builds a whole session, and piled-up retries starve the server.
"""

from __future__ import annotations

import contextlib
import os
import shlex
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
#: ``panel serve app`` serves the directory app ``app/main.py`` under its directory's name.
APP_PATH = "/app"
SERVER_START_TIMEOUT_S = 60.0
#: One patient first request: it builds a whole session (and may wait for the warm-up).
FIRST_PAGE_TIMEOUT_S = 180.0


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def port_open(port: int) -> bool:
    """True once something accepts TCP connections on 127.0.0.1:port."""
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=1.0):
            return True
    except OSError:
        return False


def get_status(url: str, timeout_s: float) -> int:
    """One GET with a patient timeout; the HTTP status code (an HTTPError is a status too)."""
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as response:
            return response.status
    except urllib.error.HTTPError as exc:
        return exc.code


def panel_serve_command(port: int, *extra: str) -> list[str]:
    """``panel serve app`` on 127.0.0.1:``port`` (this interpreter's Panel)."""
    return [sys.executable, "-m", "panel", "serve", "app", "--address", "127.0.0.1", "--port", str(port),
            f"--allow-websocket-origin=127.0.0.1:{port}", *extra]


def serve_command(port: int, tree: Path = REPO_ROOT) -> list[str]:
    """The ``panel serve`` command line of ``tree``'s ``make serve`` (a dry run of its Makefile),
    run by this interpreter's panel."""
    out = subprocess.run(["make", "-n", "-W", "pyproject.toml", "serve", f"PORT={port}"], cwd=tree,
                         capture_output=True, text=True, check=True).stdout
    lines = [ln for ln in out.replace("\\\n", " ").splitlines() if "panel serve" in ln]
    assert lines, f"no 'panel serve' in the serve recipe:\n{out}"
    cmd = shlex.split(lines[-1])
    return [sys.executable, "-m", "panel", *cmd[cmd.index("serve"):]]


def stop(proc: subprocess.Popen, timeout_s: float = 20.0) -> None:
    """Terminate a server process; kill it if it has not ended within ``timeout_s``."""
    proc.terminate()
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=timeout_s)


@dataclass
class Served:
    """A running server: its base URL, port, process and log file."""

    base_url: str
    port: int
    proc: subprocess.Popen
    log_path: Path

    @property
    def app_url(self) -> str:
        return self.base_url + APP_PATH

    def log_tail(self, n: int = 4000) -> str:
        return self.log_path.read_text(errors="replace")[-n:]


@contextlib.contextmanager
def serve(log_path: Path, *, cmd: list[str] | None = None, port: int | None = None, ready_path: str = APP_PATH,
          env: dict | None = None, start_timeout_s: float = SERVER_START_TIMEOUT_S,
          first_page_timeout_s: float = FIRST_PAGE_TIMEOUT_S):
    """Run ``cmd`` (default: :func:`panel_serve_command`) from the repository root, wait until it
    answers ``GET ready_path`` with 200, yield a :class:`Served`; terminate it afterwards.
    ``env`` adds to this process's environment (e.g. operator limits)."""
    port = port or free_port()
    cmd = cmd or panel_serve_command(port)
    log_path = Path(log_path)
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(cmd, cwd=REPO_ROOT, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env={**os.environ, **(env or {})})
    served = Served(f"http://127.0.0.1:{port}", port, proc, log_path)
    try:
        deadline = time.monotonic() + start_timeout_s
        while not port_open(port):
            if proc.poll() is not None:
                raise RuntimeError(f"{cmd[2:4]} exited with {proc.returncode}:\n{served.log_tail()}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"127.0.0.1:{port} did not accept connections within {start_timeout_s:.0f} s:\n"
                                   f"{served.log_tail()}")
            time.sleep(0.1)
        url = served.base_url + ready_path
        try:
            status = get_status(url, first_page_timeout_s)
        except OSError as exc:
            raise RuntimeError(f"GET {url} failed ({exc}) within {first_page_timeout_s:.0f} s:\n"
                               f"{served.log_tail()}") from exc
        if status != 200:
            raise RuntimeError(f"GET {url} answered {status}:\n{served.log_tail()}")
        yield served
    finally:
        stop(proc)


def process_cpu_s(pid: int) -> float:
    """CPU time (user + system) a process has used so far [s], from ``/proc/PID/stat``."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
