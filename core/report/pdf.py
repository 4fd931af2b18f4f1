"""The report printed to PDF from its own HTML by a headless Chromium (``--print-to-pdf``).

The page's print stylesheet (:data:`lim.core.report.html.CSS`, ``@media print``) lays it out
on A4: no navigation, each section on a new page, figures and tables kept whole, figures at
their size in inches so their text keeps its 9 pt. The PDF is written beside its target and
renamed into place, as the HTML is, so a failed print leaves no half file.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from lim.core.base import output_file
from lim.core.base.errors import LimError

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
"""Names a Chromium is found under on the ``PATH``, in this order."""


def find_browser() -> str | None:
    """The first Chromium on the ``PATH`` (:data:`BROWSERS`), or None."""
    for name in BROWSERS:
        if path := shutil.which(name):
            return path
    return None


def print_pdf(html_path, pdf_path, *, overwrite: bool = False, protected=(),
              browser: str | None = None, timeout_s: float = 180.0) -> dict:
    """Print the HTML file ``html_path`` to ``pdf_path`` with a headless Chromium.

    Parameters
    ----------
    html_path : path-like
        The report (self-contained: the browser loads nothing else).
    pdf_path : path-like
        The PDF, checked as every output is (:func:`lim.core.base.output_file.check_output`).
    overwrite : bool
        Replace an existing file.
    protected : iterable of paths
        Databases never to write over.
    browser : str, optional
        The Chromium binary (default :func:`find_browser`).
    timeout_s : float
        How long the browser may take [s].

    Returns
    -------
    dict
        ``path`` and ``bytes`` of the PDF.

    Raises
    ------
    BadInput
        ``pdf_path`` is refused.
    LimError
        No Chromium found, or it failed or wrote no PDF.
    """
    target = output_file.check_output(pdf_path, overwrite=overwrite, protected=protected,
                                      param="pdf_path")
    exe = browser or find_browser()
    if exe is None:
        raise LimError("no Chromium to print the PDF with (looked for "
                       + ", ".join(BROWSERS) + " on the PATH)")
    page = Path(html_path).resolve()
    with tempfile.TemporaryDirectory(prefix="lim-pdf-") as tmp:
        printed = Path(tmp) / "report.pdf"
        # --no-sandbox: Chromium refuses to start as root with its sandbox (containers,
        # CI); the page is lim's own file, without scripts or anything loaded from outside
        argv = [exe, "--headless=new", "--disable-gpu", "--no-sandbox",
                "--disable-dev-shm-usage", f"--user-data-dir={Path(tmp) / 'profile'}",
                "--no-pdf-header-footer", "--virtual-time-budget=5000",
                f"--print-to-pdf={printed}", page.as_uri()]
        try:
            proc = subprocess.run(argv, capture_output=True, text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise LimError(f"{exe} did not print {page.name} within {timeout_s:g} s") from None
        if not printed.is_file() or printed.read_bytes()[:5] != b"%PDF-":
            tail = (proc.stderr or "").strip().splitlines()[-1:] or ["no message"]
            raise LimError(f"{exe} wrote no PDF (exit {proc.returncode}): {tail[0]}")
        data = printed.read_bytes()
    output_file.write_atomic(target, lambda f: f.write(data))
    return {"path": str(target), "bytes": os.path.getsize(target)}
