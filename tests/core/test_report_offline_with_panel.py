"""A report built in a process where Panel is imported (the app) must stay self-contained."""

import re
import subprocess
import sys
import textwrap


def test_html_report_has_no_external_script_when_panel_is_imported(synthetic_project, tmp_path):
    path = synthetic_project({"analysis": {"plant": "detailed", "bending_modes": False}})
    code = textwrap.dedent(f"""
        import panel  # registers Panel's Bokeh extensions, as in the app
        from panel.models.tabulator import DataTabulator  # noqa: F401 (the app's tables: a CDN stylesheet)
        from gcs_core import design, load_project
        from gcs_core.report import write_reports
        write_reports(design(load_project(r"{path}")), r"{tmp_path}", formats=("html",), compute=False)
    """)
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    html = (tmp_path / "report.html").read_text(encoding="utf-8")
    assert "Bokeh" in html
    assert re.findall(r"<script\b[^>]*\bsrc=", html, re.IGNORECASE) == []
    assert "static/extensions" not in html
    assert re.findall(r"<link\b", html, re.IGNORECASE) == []  # no stylesheet from a CDN either
