"""A campaign report: one self-contained HTML file (``lim-core report``, the TUI's key).

Two steps, so any front end can run them (in a worker thread too):

* :func:`gather_report` reads everything shown from an open store (duck-typed; lim.core
  never imports lim.data) into plain data;
* :func:`build_report` draws the figures (matplotlib, headless Agg canvas) and writes the
  page, figures embedded as base64 PNG, nothing referred to outside the file.

:func:`write_report` does both (checking the target path first with :func:`check_output`, so a
bad one costs no work): ``write_report(store, "report.html", progress=...)``.
"""

from lim.core.report.build import build_report, check_output, write_report
from lim.core.report.gather import gather_report

__all__ = ["build_report", "check_output", "gather_report", "write_report"]
