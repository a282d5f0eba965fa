"""The Filters tab in Debian's Chromium: typing a notch ζ pole changes the Bode plot of the chain
and the margins (on the tab and on the Stability tab), and Undo brings both back exactly (the
button, then the keyboard's redo and undo).

Every wait is on the browser's data (named Bokeh sources), never a fixed sleep: on a loaded
2-core machine an update can take seconds."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import app_driver as drv  # noqa: E402


@pytest.fixture
def app_page(page, app_url):
    errors: list[str] = []
    page.on("console", lambda m: errors.append(f"console.error: {m.text}") if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(f"pageerror: {e}"))
    drv.open_app(page, app_url)
    yield page
    assert errors == [], errors


def wait_value(locator, want, timeout_s=30.0):
    """Poll an input's shown value until it is ``want`` (the entry lives in a shadow root, which
    ``wait_for_function``'s document queries do not reach; Playwright's locators do)."""
    t0 = time.monotonic()
    while True:
        got = locator.input_value()
        try:
            if abs(float(got) - want) < 1e-9:
                return
        except ValueError:
            pass
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"the entry shows {got!r}, not {want:g}")
        locator.page.wait_for_timeout(100)


def test_typed_notch_zeta_changes_bode_and_margins_and_undo_restores(app_page):
    page = app_page
    drv.click_tab(page, "Stability")
    drv.wait_data(page, ["stab_margins"], 120_000)
    stab_before = drv.column(page, "stab_margins", "gm_high")
    drv.click_tab(page, "Filters")
    drv.wait_data(page, ["flt_bode", "flt_margins", "flt_mode_bands"], 120_000)
    w = np.array(drv.column(page, "flt_bode", "w"))
    mag0 = drv.column(page, "flt_bode", "mag_db")
    gm0 = drv.column(page, "flt_margins", "gm_high")
    bands = drv.column(page, "flt_mode_bands", "x0")
    assert len(bands) >= 1 and w.size > 100
    entry = page.locator(".gcs-entry-f0-zeta_pole input").first
    zeta0 = float(entry.input_value())
    drv.type_entry(page, "gcs-entry-f0-zeta_pole", f"{zeta0 / 2:g}")
    drv.wait_changed(page, "flt_bode", "mag_db", mag0, 60_000)
    drv.wait_changed(page, "flt_margins", "gm_high", gm0, 60_000)
    mag1 = np.array(drv.column(page, "flt_bode", "mag_db"))
    # |H| of a notch decreases with ζ pole at every ω: half of it attenuates less everywhere
    assert np.all(mag1 >= np.array(mag0) - 1e-9) and np.sum(mag1 > np.array(mag0) + 1e-3) > 10
    # the Stability tab shows the same analysis
    drv.click_tab(page, "Stability")
    drv.wait_changed(page, "stab_margins", "gm_high", stab_before, 60_000)
    drv.click_tab(page, "Filters")
    drv.wait_equal(page, "flt_margins", "gm_high", drv.column(page, "stab_margins", "gm_high"), 60_000)
    # the tab shown again has re-synchronised its editor (its entry shows the typed value) before Undo
    wait_value(entry, zeta0 / 2)
    # undo: the design, the Bode plot and the margins come back exactly
    page.locator(".gcs-undo button").first.click()
    drv.wait_equal(page, "flt_bode", "mag_db", mag0, 60_000)
    drv.wait_equal(page, "flt_margins", "gm_high", gm0, 60_000)
    wait_value(entry, zeta0)
    # the keyboard: Ctrl+Shift+Z redoes, Ctrl+Z undoes (the focus is on the Undo button, not a text field)
    page.keyboard.press("Control+Shift+Z")
    drv.wait_equal(page, "flt_bode", "mag_db", mag1.tolist(), 60_000)
    wait_value(entry, zeta0 / 2)
    page.keyboard.press("Control+z")
    drv.wait_equal(page, "flt_bode", "mag_db", mag0, 60_000)
    drv.click_tab(page, "Stability")
    drv.wait_equal(page, "stab_margins", "gm_high", stab_before, 60_000)
