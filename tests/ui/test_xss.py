"""Stored XSS, in Debian's Chromium: a project whose name, description, scenario and event names,
and the names of the uploaded files, carry script payloads (``<script>``, ``<img onerror>``,
``"><svg onload>``, a ``javascript:`` link, a Markdown ``[x](javascript:…)`` link and image).

Every place the app shows that text is visited: the header, the browser tab's title, the Project
tab's Markdown and its confirm box, notifications (success and error, quoting a file name), the
Database tab's Markdown, the MultiChoice and Select options (scenarios, events), the Performance
indexes table and the plot's hover tooltip, the Monte Carlo replay Markdown and worst-runs table.
No dialog opens, the page-side sentinel ``window.__pwned`` stays undefined, no element of the page
carries an event handler or a ``javascript:`` URL from the payloads, no request goes to the
payload's image, and each payload is visible as literal text."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from playwright.sync_api import expect

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import app_driver as drv  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
SET = "window.__pwned=1"
NAME = f'<script>{SET}</script><img src=x onerror="{SET};alert(1)">'
DESCRIPTION = (f'"><svg onload="{SET};alert(2)"> and <a href="javascript:{SET};alert(3)">link</a>\n'
               f"[x](javascript:{SET}) ![p](x)")
SC_STEP = f"<img src=x onerror={SET};alert(4)> step"
SC_FLIGHT = f'"><svg onload={SET};alert(5)> flight'
EVENT = f"<b onmouseover={SET}>burnout</b>"
PROJECT_FILE = f"<script>{SET}</script>.json"
DB_FILE = f"<img src=x onerror={SET};alert(6)>.csv"
BAD_FILE = f'"><svg onload={SET};alert(7)>.csv'

#: Elements that could only come from a payload rendered as HTML.
DANGEROUS = ["img[onerror]", "img[src=x]", "[onload]", "[onmouseover]", 'a[href^="javascript"]',
             "script:text('__pwned')"]

JS_LINE_POINT = """
([srcName]) => {
  const doc = Bokeh.documents[0];
  const src = doc.get_model_by_name(srcName);
  const r = [...doc.all_models].find(m => m.data_source === src && m.glyph != null);
  const rv = Bokeh.index.find_one(r);
  const pv = rv.parent;
  const col = (k) => src.data instanceof Map ? src.data.get(k) : src.data[k];
  const xs = col("xs")[0], ys = col("ys")[0];
  const i = Math.floor(xs.length * 0.6);
  const rect = pv.canvas_view.el.getBoundingClientRect();
  return [rect.left + pv.frame.x_scale.compute(xs[i]), rect.top + pv.frame.y_scale.compute(ys[i])];
}
"""


def payload_project() -> bytes:
    data = json.loads((REPO / "sample_projects" / "vls_pitch.json").read_text())
    data["name"] = NAME
    data["description"] = DESCRIPTION
    data["scenarios"][0]["name"] = SC_STEP
    data["scenarios"][3]["name"] = SC_FLIGHT
    data["events"] = [{"name": EVENT, "t_s": 57.0, "kind": "burnout"}]
    return json.dumps(data).encode()


def sample_csv() -> bytes:
    from app.state import ProjectState

    s = ProjectState(want_stability=False)
    s.load_default()
    return s.database_csv().encode()


def upload(page, css, name, data, mime):
    page.locator(f".{css} input[type=file]").set_input_files(files=[{"name": name, "mimeType": mime, "buffer": data}])


def toast(page, text):
    return page.locator(".notyf__toast", has_text=text).first


@pytest.fixture
def watched_page(page, app_url):
    """A fresh session; records dialogs (dismissed), page errors and requests to the payload's image."""
    seen = {"dialogs": [], "errors": [], "x_requests": []}
    page.on("dialog", lambda d: (seen["dialogs"].append(d.message), d.dismiss()))
    page.on("pageerror", lambda e: seen["errors"].append(str(e)))
    page.on("request", lambda r: seen["x_requests"].append(r.url) if r.url.rstrip("/").endswith("/x") else None)
    drv.open_app(page, app_url)
    yield page, seen


def assert_nothing_ran(page, seen):
    assert page.evaluate("() => typeof window.__pwned") == "undefined"
    assert seen["dialogs"] == [] and seen["errors"] == [] and seen["x_requests"] == [], seen
    for css in DANGEROUS:
        assert page.locator(css).count() == 0, css


def test_payloads_are_shown_literally_and_never_run(watched_page, tmp_path):
    page, seen = watched_page
    # --- open the project (a JSON upload whose file name is a payload too)
    upload(page, "gcs-project-upload", PROJECT_FILE, payload_project(), "application/json")
    expect(page.locator(".gcs-title")).to_contain_text(NAME, timeout=30_000)
    expect(toast(page, f"project {PROJECT_FILE} opened")).to_be_visible(timeout=10_000)
    page.wait_for_function("([want]) => document.title === want", arg=[f"GCS Studio — {NAME}"], timeout=10_000)
    summary = page.locator(".markdown", has_text="(saved)").first
    for text in (NAME, '"><svg onload=', f'<a href="javascript:{SET};alert(3)">link</a>', f"[x](javascript:{SET})",
                 "![p](x)"):
        expect(summary).to_contain_text(text)
    assert_nothing_ran(page, seen)
    # --- the confirm box quotes the file name
    drv.type_entry(page, "gcs-entry-r", 0.7)
    expect(page.locator(".gcs-title")).to_contain_text("modified", timeout=10_000)
    page.wait_for_function("() => document.title.endsWith('• modified')", timeout=10_000)
    upload(page, "gcs-project-upload", PROJECT_FILE, payload_project() + b"\n", "application/json")  # new bytes
    expect(page.locator(".markdown", has_text="Unsaved changes").first).to_contain_text(
        f"Discard them and open {PROJECT_FILE}?", timeout=10_000)
    page.locator(".gcs-confirm").get_by_role("button", name="Cancel").click()
    # --- a database whose file name is a payload: success and error notifications, the tab's Markdown
    drv.click_tab(page, "Database")
    upload(page, "gcs-db-upload", DB_FILE, sample_csv(), "text/csv")
    expect(toast(page, f"database {DB_FILE} loaded")).to_be_visible(timeout=30_000)
    expect(page.locator(".markdown", has_text="instants, t =").first).to_contain_text(DB_FILE, timeout=10_000)
    upload(page, "gcs-db-upload", BAD_FILE, b"t_s,M_alpha,M_beta\n0,1,-3\n1,x,-3\n", "text/csv")
    expect(toast(page, BAD_FILE)).to_contain_text("row 2", timeout=10_000)
    drv.click_tab(page, "Project")
    expect(page.locator(".markdown", has_text="(saved)").first.or_(
        page.locator(".markdown", has_text="modified").first)).to_contain_text(f"coefficients: {DB_FILE}")
    assert_nothing_ran(page, seen)
    # --- Stability: the event name in the jump list
    drv.click_tab(page, "Stability")
    option = page.locator(".gcs-stab-jump select option", has_text="burnout").first
    expect(option).to_have_text(f"{EVENT} (t = 57 s)", timeout=60_000)
    # --- Performance: MultiChoice options (events, scenarios), the indexes table, the hover tooltip
    drv.click_tab(page, "Performance")
    instants = page.locator(".gcs-perf-instants input").first
    instants.click()
    expect(page.locator(".gcs-perf-instants .choices__list--dropdown .choices__item", has_text="burnout")
           .first).to_have_text(f"{EVENT} 57 s", timeout=10_000)
    drv.close_choices(page)
    choice = page.locator(".gcs-perf-scenarios input").first
    choice.click()
    item = page.locator(".gcs-perf-scenarios .choices__list--dropdown .choices__item", has_text="step").first
    expect(item).to_have_text(SC_STEP, timeout=10_000)
    expect(page.locator(".gcs-perf-scenarios .choices__list--dropdown .choices__item", has_text="flight").first
           ).to_have_text(SC_FLIGHT)
    item.click()
    drv.close_choices(page)
    page.locator(".gcs-perf-instants .choices__button").first.click()  # the scenario only
    page.locator(".gcs-perf-run button").click()
    drv.wait_run_done(page)
    drv.wait_data(page, ["perf_theta"], 90_000)
    expect(page.locator(".tabulator-row", has_text="step").first).to_contain_text(SC_STEP, timeout=120_000)
    page.locator(".gcs-perf-run button").scroll_into_view_if_needed()
    x, y = page.evaluate(JS_LINE_POINT, ["perf_theta"])
    page.mouse.move(x - 3, y)
    page.mouse.move(x, y)
    expect(page.locator(".bk-tooltip-content", has_text="step").first).to_contain_text(SC_STEP, timeout=10_000)
    assert_nothing_ran(page, seen)
    # --- Monte Carlo of the payload scenario: the Select option, the replay Markdown, the worst-runs table
    drv.click_tab(page, "Monte Carlo")
    page.locator(".gcs-mc-scenario select").select_option(label=SC_STEP)
    drv.type_entry(page, "gcs-mc-runs", 4)
    drv.type_entry(page, "gcs-mc-chunk", 4)
    page.locator(".gcs-mc-run button").click()
    drv.wait_data(page, ["mc_scatter"], 90_000)
    expect(page.locator(".markdown", has_text="Replay a run").first).to_contain_text(f"Scenario: {SC_STEP}",
                                                                                     timeout=30_000)
    expect(page.locator(".tabulator-row", has_text="--replay").first).to_contain_text(SC_STEP, timeout=10_000)
    page.screenshot(path=str(tmp_path / "xss_montecarlo.png"), full_page=True)
    assert_nothing_ran(page, seen)
