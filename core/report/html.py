"""The report's HTML: one self-contained page (inline CSS, figures as ``data:`` PNG URIs).

Nothing on the page refers to anything outside it: no script, no stylesheet, font or image
by address. Every text that came from the store or a user (reviewer names, comments, plant
and campaign names, labels, warnings, the database path) goes through :func:`esc`.
"""

from __future__ import annotations

import base64
import html
import math
import struct

from lim.core.base.usertext import clean

CSS = """
body { font: 14px/1.45 system-ui, -apple-system, "Segoe UI", sans-serif; margin: 0 auto;
       max-width: 1100px; padding: 0 1.2em 3em; color: #1d1d1d; }
h1 { margin-bottom: 0.1em; } h2 { border-bottom: 2px solid #ddd; margin-top: 2em; }
h3 { margin-top: 1.6em; } h4 { margin: 1.2em 0 0.3em; }
table { border-collapse: collapse; margin: 0.5em 0 1em; font-size: 13px; }
th, td { border: 1px solid #d5d5d5; padding: 2px 8px; text-align: right; }
th { background: #f3f3f3; } td.l, th.l { text-align: left; }
.pass { color: #1b7a2e; } .fail { color: #b71c1c; font-weight: 600; }
.muted { color: #777; } .warn { color: #9a5b00; }
img { max-width: 100%; height: auto; display: block; margin: 0.4em 0; }
nav ol { columns: 2; } code { background: #f4f4f4; padding: 0 3px; }
table.cm td, table.cm th { min-width: 4.5em; }
.legend { font-size: 13px; color: #444; margin-top: -0.4em; }
@media print {
  @page { size: A4; margin: 14mm 12mm; }
  body { font-size: 10pt; max-width: none; padding: 0; }
  nav, details > summary { display: none; }
  details > * { display: block; }
  h2 { break-before: page; } section:first-of-type h2 { break-before: auto; }
  h2, h3, h4 { break-after: avoid; }
  img, table, tr, .warn, .keep { break-inside: avoid; }
  img { max-width: 100%; }
  table { font-size: 8.5pt; } th, td { padding: 1px 4px; }
  a { color: inherit; text-decoration: none; }
}
"""


def esc(text) -> str:
    """Stored or user text for HTML: control characters removed, ``<>&"'`` escaped."""
    return html.escape(clean(text), quote=True)


def num(v, nd: int = 1, unit: str = "") -> str:
    """A number for a table cell; ``-`` for missing or not finite."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v:,}{unit}"
    return f"{v:,.{nd}f}{unit}"


def short(v) -> str:
    """A design value as given (``0.8``, ``20``, ``1000000``); ``-`` when missing."""
    return "-" if v is None else f"{v:g}" if isinstance(v, float) else str(v)


def pct(v, nd: int = 1) -> str:
    return num(None if v is None else 100.0 * v, nd, " %")


CSS_PX_PER_IN = 96


def img(png: bytes | None, alt: str, dpi: float) -> str:
    """An embedded PNG drawn at ``dpi``, shown at its size in inches (CSS pixels of 1/96 in,
    on screen and on paper), so its text keeps the size it was drawn at."""
    if png is None:
        return ""
    width_px, height_px = struct.unpack(">II", png[16:24])  # the IHDR chunk
    w, h = (round(v * CSS_PX_PER_IN / dpi) for v in (width_px, height_px))
    data = base64.b64encode(png).decode("ascii")
    return (f'<img src="data:image/png;base64,{data}" width="{w}" height="{h}" '
            f'alt="{esc(alt)}">')


def table(header: list[str], rows: list[list[str]], left: int = 1, cls: str = "") -> str:
    """A table of already escaped cells; the first ``left`` columns align left."""
    def cell(tag, i, v):
        return f'<{tag}{" class=l" if i < left else ""}>{v}</{tag}>'

    head = "".join(cell("th", i, h) for i, h in enumerate(header))
    body = "".join("<tr>" + "".join(cell("td", i, v) for i, v in enumerate(r)) + "</tr>"
                   for r in rows)
    return f'<table{f" class={cls}" if cls else ""}><tr>{head}</tr>{body}</table>'


def page(title: str, sections: list[tuple[str, str, str]], header: str) -> str:
    """The whole document: ``sections`` are (anchor, heading, body HTML)."""
    nav = "".join(f'<li><a href="#{a}">{esc(h)}</a></li>' for a, h, _ in sections)
    body = "".join(f'<section id="{a}"><h2>{esc(h)}</h2>{b}</section>'
                   for a, h, b in sections)
    return (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
            f'<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{esc(title)}</title><style>{CSS}</style></head><body>"
            f"<h1>{esc(title)}</h1>{header}<nav><ol>{nav}</ol></nav>{body}"
            f'<p class="muted" id="end">End of report.</p></body></html>\n')
