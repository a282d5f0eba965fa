"""``make serve`` warms the server up before it accepts the first session (issue 16): the
``panel serve --setup app/serve_setup.py`` script compiles or loads the numba kernels and imports
the app in the server process before the server binds its port."""

from __future__ import annotations

import subprocess
import sys
import time
import urllib.request
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from server_helpers import REPO_ROOT as ROOT, free_port, port_open, serve_command, stop  # noqa: E402

START_TIMEOUT_S = 300.0  # an empty numba cache compiles the kernels before the port opens
FIRST_PAGE_TIMEOUT_S = 180.0  # one patient GET: each GET /app builds a whole session


def test_make_serve_runs_the_warm_up_setup():
    cmd = serve_command(5006)
    assert cmd[cmd.index("--setup") + 1] == "app/serve_setup.py"
    assert (ROOT / "app" / "serve_setup.py").is_file()


def test_the_port_opens_only_after_the_warm_up(tmp_path):
    port = free_port()
    log = tmp_path / "serve.log"
    with open(log, "wb") as fh:
        proc = subprocess.Popen(serve_command(port), cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not port_open(port):
            assert proc.poll() is None, f"panel serve exited:\n{log.read_text()[-3000:]}"
            assert time.monotonic() < deadline, f"the port did not open:\n{log.read_text()[-3000:]}"
            time.sleep(0.1)
        at_open = log.read_text()
        assert "GCS Studio: numba kernels ready in" in at_open and "app modules imported" in at_open, at_open
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/app", timeout=FIRST_PAGE_TIMEOUT_S) as r:
            assert r.status == 200
    finally:
        stop(proc)
