"""Report tab: build the HTML and PDF design report (``gcs_core.report.job``) in a worker thread,
or on the Dask cluster of ``app/cluster.py`` when one is named, then download them."""

from __future__ import annotations

import io

import panel as pn

from ..usertext import download_name
from .base import TabView, guarded, markdown


class ReportView(TabView):
    def __init__(self, **params):
        super().__init__(**params)
        s = self.state
        self.build = pn.widgets.Button(name="Build the report (HTML + PDF)", button_type="primary", width=260,
                                       css_classes=["gcs-report-build"])
        self.build.on_click(guarded(s, "report")(lambda e: s.build_report()))
        self.progress = pn.indicators.Progress(value=0, max=100, width=200, visible=False, margin=(15, 5))
        self.html = pn.widgets.FileDownload(callback=guarded(s, "report")(lambda: self._file("html")),
                                            filename="report.html", label="Download HTML", disabled=True,
                                            width=170, css_classes=["gcs-report-html"])
        self.pdf = pn.widgets.FileDownload(callback=guarded(s, "report")(lambda: self._file("pdf")),
                                           filename="report.pdf", label="Download PDF", disabled=True, width=170,
                                           css_classes=["gcs-report-pdf"])
        self.info = markdown("", sizing_mode="stretch_width", name="report-info")
        self.watch(self._update, ["report_files", "report_running", "report_progress", "design_result"])
        self._update()
        self._layout = pn.Column(
            markdown("### Design report\nThe report holds the inputs, the LQ design, the gain table, the "
                             "stability analysis of the current design and the performance runs done on the "
                             "Performance tab (run them first to include them)."),
            pn.Row(self.build, self.progress, self.html, self.pdf),
            self.info,
            sizing_mode="stretch_width",
        )

    def _file(self, fmt):
        files = self.state.report_files
        if not files or fmt not in files:
            raise ValueError("build the report first")
        (self.html if fmt == "html" else self.pdf).filename = download_name(self.state.project.name, f"-report.{fmt}")
        return io.BytesIO(files[fmt])

    def _update(self, *_):
        s = self.state
        files = s.report_files or {}
        self.progress.visible = bool(s.report_running)
        self.progress.value = int(round(100 * s.report_progress))
        self.build.disabled = bool(s.report_running)
        self.html.disabled = "html" not in files
        self.pdf.disabled = "pdf" not in files
        if s.report_running:
            self.info.object = "Building the report…"
        elif files:
            stale = s.report_design_result is not s.design_result
            self.info.object = (f"Report built: HTML {len(files.get('html', b'')) / 1024:.0f} kB, PDF "
                                f"{len(files.get('pdf', b'')) / 1024:.0f} kB."
                                + (" **The design changed since: build again for the current design.**"
                                   if stale else ""))
        else:
            self.info.object = "No report built yet."
