"""Real-browser tests: pytest-playwright driving Debian's Chromium against a served app.

No browser is ever downloaded: Playwright launches /usr/bin/chromium (installed
by .ci/run with apt-get).  Without it every UI test skips, which fails the run
under CI=true (tests/conftest.py).

``panel serve app`` serves the directory app ``app/main.py`` under the name of
its directory, so the app lives at ``<base URL>/app`` (``APP_PATH``).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

UI_DIR = Path(__file__).resolve().parent
sys.path.insert(0, str(UI_DIR.parent))
from server_helpers import APP_PATH, serve  # noqa: E402

CHROMIUM = "/usr/bin/chromium"


def pytest_collection_modifyitems(config, items):
    for item in items:
        if UI_DIR in Path(item.fspath).resolve().parents:
            item.add_marker(pytest.mark.ui)
            item.add_marker(pytest.mark.xdist_group("ui"))


@pytest.fixture(scope="session")
def browser_type_launch_args(browser_type_launch_args):
    """Launch Debian's Chromium headless (overrides pytest-playwright's fixture)."""
    if not os.path.exists(CHROMIUM):
        pytest.skip(f"{CHROMIUM} not found: install Debian's chromium (apt-get install chromium; .ci/run does)")
    return {
        **browser_type_launch_args,
        "executable_path": CHROMIUM,
        "headless": True,
        "args": [
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
        ],
    }


@pytest.fixture(scope="session")
def app_server(tmp_path_factory):
    """Serve the app with `panel serve app` on a free localhost port (``tests/server_helpers.serve``);
    yield the base URL.

    The numba kernels are compiled here first (they land in numba's on-disk cache), so that on a
    fresh clone the server's own warm-up loads them instead of compiling them while a test waits."""
    from gcs_core.warmup import warm_up

    warm_up()
    with serve(tmp_path_factory.mktemp("app_server") / "panel-serve.log") as served:
        yield served.base_url


@pytest.fixture(scope="session")
def app_url(app_server) -> str:
    """The URL of the served app page."""
    return app_server + APP_PATH


@pytest.fixture(scope="session")
def base_url(app_server) -> str:
    """Base URL of every Playwright page (overrides pytest-playwright's): `page.goto("/app")` works."""
    return app_server


@pytest.fixture(scope="session")
def browser_context_args(browser_context_args):
    """Every page at 1280×800 (the layout target of the app), downloads allowed."""
    return {**browser_context_args, "viewport": {"width": 1280, "height": 800}, "accept_downloads": True}
