"""Sessions of one real ``panel serve app`` (a subprocess), driven at the protocol level by
``tests/app/app_client.py`` (``bokeh.client``, in its own process: it imports Panel).

* While session A uploads a 10 MB coefficient CSV and session B runs a Monte Carlo, session C's
  R changes still return in under a second of server time: the CSV parsing, the design and the
  Monte Carlo run in the server's worker pool, not on the event loop every session shares.
* A session that closes while its Monte Carlo runs has it cancelled: the server process falls
  idle within a bounded time instead of running the remaining thousands of runs.

The server runs with ``max_upload_bytes`` and ``max_database_bytes`` raised to 16 MiB (the issue's
10 MB CSV; the defaults are 8 MiB) and a short unused-session lifetime (a closed tab's session is
destroyed within a second instead of Bokeh's 15 s default).
"""

from __future__ import annotations

import json
import select
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from server_helpers import free_port, panel_serve_command, process_cpu_s, serve

CLIENT = Path(__file__).with_name("app_client.py")
#: Server CPU [cores] below which nothing runs (Bokeh's housekeeping is far below it).
IDLE_CORES = 0.15


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    from gcs_core.warmup import warm_up

    warm_up()  # the numba kernels land in the on-disk cache: the server's warm-up only loads them
    port = free_port()
    cmd = panel_serve_command(port, "--unused-session-lifetime", "500", "--check-unused-sessions", "250")
    env = {"GCS_MAX_UPLOAD_BYTES": "16MiB", "GCS_MAX_DATABASE_BYTES": "16MiB"}
    with serve(tmp_path_factory.mktemp("sessions") / "panel-serve.log", cmd=cmd, port=port, env=env) as served:
        yield served


class Role:
    """One session of the concurrency test in its own client process (``app_client.py role``)."""

    def __init__(self, url: str, *args):
        self.proc = subprocess.Popen([sys.executable, str(CLIENT), "role", url, *map(str, args)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, bufsize=1)

    def read(self, timeout_s: float = 600.0) -> dict:
        """The client's next JSON line."""
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout_s)
        line = self.proc.stdout.readline() if ready else ""
        if not line:
            self.proc.kill()
            raise AssertionError(f"the client said nothing in {timeout_s:g} s:\n{self.proc.stderr.read()[-4000:]}")
        return json.loads(line)

    def tell(self, line: str) -> None:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def finish(self) -> None:
        try:
            self.proc.stdin.close()
            self.proc.wait(timeout=60)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()


def cpu_cores(pid: int, window_s: float = 1.0) -> float:
    """The process's CPU use over the next ``window_s`` [cores]."""
    c0, t0 = process_cpu_s(pid), time.monotonic()
    time.sleep(window_s)
    return (process_cpu_s(pid) - c0) / (time.monotonic() - t0)


def wait_idle(pid: int, timeout_s: float) -> float:
    """Seconds until the process's CPU use stays below :data:`IDLE_CORES` over a second."""
    t0 = time.monotonic()
    while cpu_cores(pid) >= IDLE_CORES:
        assert time.monotonic() - t0 < timeout_s, f"the server still works {timeout_s:g} s later"
    return time.monotonic() - t0


def big_csv(path: Path, n_bytes: float = 10e6) -> Path:
    """The sample's coefficient table resampled on a fine time grid: a valid ``n_bytes`` CSV."""
    from app.state import ProjectState

    s = ProjectState(want_stability=False)
    s.load_default()
    df = s.database.to_pandas().drop(columns=["q_alpha"])  # derived from q_dyn and alpha_deg
    t = df["t_s"].to_numpy()

    def resampled(n: int) -> pd.DataFrame:
        tn = np.linspace(t[0], t[-1], n)
        return pd.DataFrame({c: np.interp(tn, t, df[c].to_numpy(float)) for c in df.columns})

    probe = resampled(10 * len(df)).to_csv(index=False, float_format="%.10g")  # bytes per row as written
    resampled(int(10 * len(df) * n_bytes / len(probe))).to_csv(path, index=False, float_format="%.10g")
    return path


def test_a_qr_change_returns_within_a_second_while_others_upload_and_run_monte_carlo(server, tmp_path):
    """B starts a 400-run Monte Carlo (minutes of work); 1.5 s later A uploads the CSV; 0.5 s after
    that C changes R eight times, 0.3 s apart.  Each session is a client process of its own."""
    csv = big_csv(tmp_path / "big.csv")
    mc, up, qr = (Role(server.app_url, "montecarlo", 400), Role(server.app_url, "upload", csv, 1.5),
                  Role(server.app_url, "changes", 8, 2.0))
    roles = (mc, up, qr)
    try:
        for r in roles:
            assert r.read() == {"ready": True}
        for r in roles:
            r.tell("go")
        b = mc.read()
        changes = qr.read()["changes"]
        a = up.read()
        for r in roles:
            r.tell("stop")
        b.update(mc.read())
    finally:
        for r in roles:
            r.finish()
    server_ms = [c["server_ms"] for c in changes]
    print(f"\nCSV {a['bytes'] / 1e6:.1f} MB uploaded in {a['upload_done'] - a['upload_sent']:.1f} s; per R change: "
          f"server ms {server_ms}, value sent → gains received ms {[round(c['client_ms']) for c in changes]}")
    assert all(c["received"] is not None and c["server_ms"] is not None for c in changes), changes
    # the other two sessions were at work while C's changes ran
    first = changes[0]["sent"]
    assert b["mc_running"] is not None and b["mc_running"] < first and b["mc_still_running"]
    assert a["upload_done"] is not None and a["upload_sent"] < first < a["upload_done"]
    during_upload = [c for c in changes if c["sent"] < a["upload_done"]]
    assert statistics.median(server_ms) < 1000.0, server_ms
    assert max(c["server_ms"] for c in during_upload) < 1000.0, during_upload
    assert statistics.median(c["client_ms"] for c in changes) < 1000.0, changes


def test_a_closed_sessions_monte_carlo_is_cancelled_and_the_server_falls_idle(server):
    """A 5000-run Monte Carlo (many minutes of work) runs; its tab closes; the server process falls
    idle within a bounded time."""
    pid = server.proc.pid
    wait_idle(pid, 120)  # nothing left of the previous test's sessions
    mc = Role(server.app_url, "montecarlo", 5000)
    try:
        assert mc.read() == {"ready": True}
        mc.tell("go")
        assert mc.read()["mc_running"] is not None
        busy = cpu_cores(pid, 2.0)
        mc.tell("stop")
        assert mc.read() == {"mc_still_running": True}
    finally:
        mc.finish()  # the client has closed its session
    t_closed = time.monotonic()
    idle_after = wait_idle(pid, 60) + (time.monotonic() - t_closed)
    print(f"\nserver CPU while the Monte Carlo ran: {busy:.2f} cores; idle {idle_after:.1f} s after the tab closed")
    assert busy > 2 * IDLE_CORES
    assert idle_after < 60
