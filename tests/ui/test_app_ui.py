"""The served app in Debian's Chromium: every tab has data, the R slider drives the gains, a bad
upload is refused with a notification, save → reload is identical, no JavaScript errors."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from playwright.sync_api import expect

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import app_driver as drv  # noqa: E402

TAB_SOURCES = {
    "Database": ["db_coefficients", "db_bending", "db_events", "db_max_qalpha"],
    "LQ design": ["lq_coefficients", "lq_poles", "lq_design_time"],
    "Gain tables": ["gains_KP", "gains_KI", "gains_KD", "gains_events"],
    "Stability": ["stab_poles", "stab_zeros", "stab_nichols", "stab_nichols_grid", "stab_nichols_zones",
                  "stab_margins", "stab_flex", "stab_root_locus", "stab_selected_poles"],
    "Compare": ["cmp_KP_current", "cmp_KI_current", "cmp_margins_current"],
}


@pytest.fixture
def app_page(page, app_url):
    """A fresh session of the app; fails the test on any console error or page error."""
    errors: list[str] = []
    page.on("console", lambda m: errors.append(f"console.error: {m.text}") if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(f"pageerror: {e}"))
    page.on("requestfailed", lambda r: errors.append(f"request failed: {r.url[:200]} ({r.failure})"))
    drv.open_app(page, app_url)
    yield page
    assert errors == [], errors


def expected_default_state():
    from app.state import ProjectState

    s = ProjectState()
    s.load_default()
    return s


def test_every_tab_has_plot_data(app_page):
    page = app_page
    for tab, names in TAB_SOURCES.items():
        drv.click_tab(page, tab)
        got = drv.wait_data(page, names)
        assert all(n > 0 for n in got.values()), (tab, got)
    # Performance: a run shows a progress bar, then responses and an indexes table with pass/fail
    drv.click_tab(page, "Performance")
    page.locator(".gcs-perf-run button").click()
    drv.wait_run_done(page)
    got = drv.wait_data(page, ["perf_theta", "perf_nozzle", "perf_theta_ref", "perf_nozzle_band"], 60_000)
    assert got["perf_theta"] >= 1
    expect(page.locator(".tabulator-row").first).to_be_visible(timeout=10_000)
    # Compare: pin, then the pinned curves exist
    drv.click_tab(page, "Compare")
    page.locator(".gcs-pin button").click()
    drv.wait_data(page, ["cmp_KP_pinned", "cmp_responses_pinned", "cmp_margins_pinned"])
    # Report: build, then download the HTML and the PDF
    drv.click_tab(page, "Report")
    page.locator(".gcs-report-build button").click()
    expect(page.locator(".gcs-report-html button")).to_be_enabled(timeout=90_000)
    for cls, head in (("gcs-report-html", b"<!DOCTYPE html"), ("gcs-report-pdf", b"%PDF")):
        with page.expect_download() as dl:
            page.locator(f".{cls} button").click()
        data = Path(dl.value.path()).read_bytes()
        assert data[:20].lower().startswith(head.lower()), data[:40]


def test_r_slider_and_entry_change_the_kp_plot(app_page):
    page = app_page
    drv.click_tab(page, "Gain tables")
    drv.wait_data(page, ["gains_KP"])
    before = drv.column(page, "gains_KP", "y")
    drv.drag_slider(page, "gcs-slider-r", 60)
    drv.wait_changed(page, "gains_KP", "y", before)
    drv.wait_log_slider_synced(page, "r")
    after_drag = drv.column(page, "gains_KP", "y")
    assert np.all(np.asarray(after_drag) < np.asarray(before)), "a larger R gives smaller gains"
    # typed entry: the plot shows exactly the gains of the core for that R (independent of the slider)
    drv.type_entry(page, "gcs-entry-r", 0.25)
    drv.wait_changed(page, "gains_KP", "y", after_drag)
    ref = expected_default_state()
    ref.set_R(0.25)
    page.wait_for_function(
        "([want]) => { const m = Bokeh.documents[0].get_model_by_name('gains_KP');"
        " const y = m.data instanceof Map ? m.data.get('y') : m.data.y;"
        " return Math.abs(y[0] - want) < 1e-9 * Math.abs(want); }", arg=[float(ref.design_result.gains.KP[0])])
    np.testing.assert_allclose(drv.column(page, "gains_KP", "y"), ref.design_result.gains.KP, rtol=1e-12)
    expect(page.locator(".gcs-title")).to_contain_text("modified")


def test_bad_csv_upload_notifies_and_keeps_the_database(app_page):
    page = app_page
    drv.click_tab(page, "Database")
    drv.wait_data(page, ["db_coefficients"])
    before = drv.column(page, "db_coefficients", "M_alpha")
    page.locator(".gcs-db-upload input[type=file]").set_input_files(files=[{
        "name": "bad.csv", "mimeType": "text/csv",
        "buffer": b"t_s,M_alpha,M_beta\n0,1,-3\n1,not-a-number,-3\n2,1,-3\n"}])
    toast = page.locator(".notyf__toast").first
    expect(toast).to_be_visible(timeout=10_000)
    expect(toast).to_contain_text("bad.csv")
    expect(toast).to_contain_text("row 2")
    expect(toast).to_contain_text("M_alpha")
    assert drv.column(page, "db_coefficients", "M_alpha") == before
    expect(page.locator(".gcs-title")).not_to_contain_text("modified")


def test_save_reload_is_identical(app_page):
    page = app_page
    drv.type_entry(page, "gcs-entry-r", 0.7)
    expect(page.locator(".gcs-title")).to_contain_text("modified")
    drv.click_tab(page, "Project")
    with page.expect_download() as dl:
        page.locator(".gcs-project-save button").click()
    saved = Path(dl.value.path()).read_text()
    expect(page.locator(".gcs-title")).not_to_contain_text("modified")
    assert '"R": 0.7' in saved
    # change again, then open the saved file: the app asks before discarding
    drv.type_entry(page, "gcs-entry-r", 2.0)
    expect(page.locator(".gcs-title")).to_contain_text("modified")
    page.locator(".gcs-project-upload input[type=file]").set_input_files(files=[{
        "name": "saved.json", "mimeType": "application/json", "buffer": saved.encode()}])
    confirm = page.locator(".gcs-confirm")
    expect(confirm).to_be_visible(timeout=10_000)
    confirm.get_by_role("button", name="Discard changes").click()
    expect(confirm).to_be_hidden(timeout=10_000)
    expect(page.locator(".gcs-title")).not_to_contain_text("modified", timeout=10_000)
    expect(page.locator(".gcs-entry-r input")).to_have_value("0.7")
    with page.expect_download() as dl2:
        page.locator(".gcs-project-save button").click()
    assert Path(dl2.value.path()).read_text() == saved


def test_full_flight_scenario_runs(app_page):
    """A project scenario (full flight, jet-stream wind and gust) runs from the Performance tab (in a
    worker thread, with a progress bar while it runs); the flight plots and the indexes fill."""
    page = app_page
    drv.click_tab(page, "Performance")
    choice = page.locator(".gcs-perf-scenarios input").first
    choice.click()
    choice.fill("jet-stream")
    page.locator(".gcs-perf-scenarios .choices__list--dropdown .choices__item", has_text="jet-stream").first.click()
    expect(page.locator(".gcs-perf-scenarios .choices__list--multiple .choices__item").first).to_contain_text(
        "jet-stream")
    page.locator(".gcs-perf-instants .choices__button").first.click()  # only the flight this time
    drv.close_choices(page)
    page.locator(".gcs-perf-run button").click()
    drv.wait_run_done(page)
    got = drv.wait_data(page, ["perf_flight_error", "perf_flight_nozzle"], 90_000)
    assert got["perf_flight_nozzle"] == 1
    assert drv.lengths(page, ["perf_theta"])["perf_theta"] == 0
    expect(page.locator("progress.gcs-perf-progress")).to_be_hidden(timeout=10_000)
    expect(page.locator(".tabulator-row", has_text="jet-stream").first).to_be_visible(timeout=10_000)
    # a design change flags the results as stale
    drv.type_entry(page, "gcs-entry-r", 0.9)
    expect(page.get_by_text("computed for an earlier design")).to_be_visible(timeout=10_000)


def test_monte_carlo_tab_runs_and_plots(app_page, tmp_path):
    """A small Monte Carlo (8 runs of a 10 s frozen-time scenario) from its tab, with the suggested
    dispersions added to the project: the histograms, the scatter (x: the drawn Mα factor, within
    ±10 %) and the tables fill, the nozzle histogram has the limit line."""
    import os

    page = app_page
    drv.click_tab(page, "Monte Carlo")
    expect(page.get_by_text("No dispersions").first).to_be_visible(timeout=10_000)
    page.locator(".gcs-mc-add-dispersions button").click()
    expect(page.locator(".gcs-title")).to_contain_text("modified", timeout=10_000)
    expect(page.locator(".gcs-mc-add-dispersions button")).to_be_hidden(timeout=10_000)
    drv.type_entry(page, "gcs-mc-runs", 8)
    drv.type_entry(page, "gcs-mc-chunk", 4)
    page.locator(".gcs-mc-scenario select").select_option(label="Step 1 deg at max Q-alpha (frozen)")
    page.locator(".gcs-mc-run button").click()
    names = ["mc_hist_max_nozzle_deg", "mc_hist_max_attitude_error_deg", "mc_hist_min_gm_low_db",
             "mc_hist_min_pm_deg", "mc_scatter", "mc_limit_nozzle"]
    got = drv.wait_data(page, names, 60_000)
    assert got["mc_scatter"] == 8 and got["mc_limit_nozzle"] == 1
    assert sum(drv.column(page, "mc_hist_max_nozzle_deg", "count")) == 8
    x = np.asarray(drv.column(page, "mc_scatter", "x"))
    assert np.all(np.abs(x - 1.0) <= 0.1 + 1e-12) and np.ptp(x) > 0  # Mα factor: σ 5 %, truncated at ±2σ
    assert drv.column(page, "mc_limit_nozzle", "x") == [expected_default_state().project.requirements.nozzle_max_deg]
    expect(page.locator(".tabulator-row", has_text="all requirements").first).to_be_visible(timeout=10_000)
    expect(page.locator(".tabulator-row", has_text="--replay").first).to_be_visible(timeout=10_000)
    expect(page.locator("progress.gcs-mc-progress")).to_be_hidden(timeout=10_000)
    shot = os.environ.get("GCS_UI_SCREENSHOT_DIR")
    for full in (False, True):
        page.screenshot(path=str(Path(shot or tmp_path) / f"montecarlo_tab{'_full' if full else ''}.png"),
                        full_page=full)
