"""Helpers to drive the served GCS Studio app from Playwright (UI tests and benchmarks/bench_app_latency.py).

Plot data are read from the browser's Bokeh document: every ColumnDataSource of the app has a
``name`` (``gains_KP``, ``stab_nichols``, …), see ``app/plots.py``.
"""

from __future__ import annotations

from playwright.sync_api import expect

JS_LENGTHS = """
(names) => {
  const doc = window.Bokeh && window.Bokeh.documents[0];
  const out = {};
  for (const n of names) {
    const m = doc ? doc.get_model_by_name(n) : null;
    if (!m) { out[n] = -1; continue; }
    const d = m.data;
    const vals = d instanceof Map ? [...d.values()] : Object.values(d);
    out[n] = vals.length ? vals[0].length : 0;
  }
  return out;
}
"""

JS_COLUMN = """
([name, col]) => {
  const doc = window.Bokeh.documents[0];
  const m = doc.get_model_by_name(name);
  if (!m) return null;
  const d = m.data;
  const v = d instanceof Map ? d.get(col) : d[col];
  return v ? Array.from(v) : null;
}
"""

#: ``[name, col, values, same]``: with ``same`` false, true once the column differs from ``values``;
#: with ``same`` true, true once it equals them (relative 1e-9; NaN equals NaN).
JS_COMPARE = """
([name, col, values, same]) => {
  const doc = window.Bokeh && window.Bokeh.documents[0];
  const m = doc && doc.get_model_by_name(name);
  if (!m) return false;
  const d = m.data;
  const v = d instanceof Map ? d.get(col) : d[col];
  if (!v || v.length !== values.length) return same ? false : !!v;
  const tol = same ? 1e-9 : 1e-12;
  for (let i = 0; i < v.length; i++) {
    const a = v[i], b = values[i];
    const equal = (Number.isNaN(a) && Number.isNaN(b)) || Math.abs(a - b) <= tol * (1 + Math.abs(b));
    if (!equal) return !same;
  }
  return same;
}
"""


JS_LOG_SLIDER_SYNCED = """
([key]) => {
  const doc = window.Bokeh && window.Bokeh.documents[0];
  if (!doc) return false;
  let slider = null, entry = null;
  for (const m of doc.all_models) {
    const cls = m.css_classes || [];
    if (cls.includes(`gcs-slider-${key}`)) slider = m;
    if (cls.includes(`gcs-entry-${key}`)) entry = m;
  }
  if (!slider || !entry || entry.value == null) return false;
  const want = Math.pow(10, slider.value);
  return Math.abs(entry.value - want) <= 1e-3 * Math.abs(want);
}
"""


def open_app(page, url, timeout_ms=60_000):
    page.goto(url)
    page.wait_for_selector(".bk-tab", timeout=timeout_ms)
    page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0", timeout=timeout_ms)


def click_tab(page, name):
    page.locator(".bk-tab", has_text=name).first.click()


def lengths(page, names):
    return page.evaluate(JS_LENGTHS, list(names))


def wait_data(page, names, timeout_ms=30_000):
    """Wait until every named source exists and holds data; return their lengths."""
    page.wait_for_function(f"(names) => Object.values(({JS_LENGTHS})(names)).every(n => n > 0)", arg=list(names),
                           timeout=timeout_ms)
    return lengths(page, names)


def wait_run_done(page, timeout_ms=120_000):
    """Wait until the Performance tab's run has finished (its button reads "Run simulations" again:
    the responses, the indexes table and the verdicts are then all shown).  A loaded machine runs a
    full flight in tens of seconds, so a test waits for this before it looks at the results (if the
    click has not reached the server yet, this returns at once and the next wait still applies)."""
    expect(page.locator(".gcs-perf-run button")).to_have_text("Run simulations", timeout=timeout_ms)


def column(page, name, col):
    return page.evaluate(JS_COLUMN, [name, col])


def wait_changed(page, name, col, before, timeout_ms=10_000):
    page.wait_for_function(JS_COMPARE, arg=[name, col, list(before), False], timeout=timeout_ms)


def wait_equal(page, name, col, values, timeout_ms=10_000):
    """Wait until the column equals ``values`` (relative 1e-9)."""
    page.wait_for_function(JS_COMPARE, arg=[name, col, list(values), True], timeout=timeout_ms)


def drag_slider(page, css_class, dx, steps=12):
    """Drag the handle of the slider whose host has class ``css_class`` by ``dx`` pixels."""
    handle = page.locator(f".{css_class} .noUi-handle").first
    box = handle.bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + dx, y, steps=steps)
    page.mouse.up()


def wait_log_slider_synced(page, key, timeout_ms=30_000):
    """Wait until the typed entry of the log slider ``key`` (``gcs-slider-<key>``/``gcs-entry-<key>``)
    shows the slider's position: the server has handled every value of a drag (each one rewrites the
    entry), so a value typed now is not overwritten by the echo of a late drag message."""
    page.wait_for_function(JS_LOG_SLIDER_SYNCED, arg=[key], timeout=timeout_ms)


def type_entry(page, css_class, value):
    """Type a value into the numeric entry whose host has class ``css_class`` and commit it."""
    box = page.locator(f".{css_class} input").first
    box.fill(str(value))
    box.press("Enter")


def close_choices(page, timeout_ms=10_000):
    """Close every open MultiChoice dropdown and wait until none is visible.

    Escape alone is not enough: Choices.js handles it only while its own input has focus, and an open
    list (in a widget's shadow tree, so Playwright reports its ``bk-Row`` host) covers the widgets below
    it. A click on the app's title is outside every widget and closes any list."""
    shown = page.locator(".choices__list--dropdown:visible")
    page.keyboard.press("Escape")
    try:
        expect(shown).to_have_count(0, timeout=1_000)
    except AssertionError:
        page.locator(".gcs-title").first.click()
        expect(shown).to_have_count(0, timeout=timeout_ms)


def status_text(page):
    return page.locator(".gcs-status p").first.inner_text()
