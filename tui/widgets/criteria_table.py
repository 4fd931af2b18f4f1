"""The criteria of one trial: measured value, limit, pass/fail, and which bound failed.

Limits are shown from the criteria's numbers (``low``, ``high``), and the failed bound
(below the lower limit, above the upper one) from :attr:`CriterionResult.failed_bound`:
a signal too small and a signal too large must never look alike.
"""

from __future__ import annotations

import math

from rich.cells import cell_len
from rich.text import Text
from textual.containers import VerticalScroll
from textual.widget import Widget

from lim.core.base.usertext import clean


def value_text(value: float, unit: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.3g} {unit}".strip()


def limit_text(c) -> str:
    """The limit from its numbers: ``0.5..7``, ``<= 0.1``, ``>= 2`` (the stored text if
    neither bound is set)."""
    low = c.low if c.low is not None and math.isfinite(c.low) and c.low > 0 else None
    high = c.high if c.high is not None and math.isfinite(c.high) else None
    if low is not None and high is not None:
        return f"{low:g}..{high:g}"
    if high is not None:
        return f"<= {high:g}"
    if low is not None:
        return f">= {low:g}"
    return clean(c.limit)


def bound_text(c) -> str:
    """``below 0.5`` / ``above 7`` for a failed criterion (``""`` when passed or unmeasured)."""
    bound = c.failed_bound
    if bound == "below":
        return f"below {c.low:g}"
    if bound == "above":
        return f"above {c.high:g}"
    return "" if c.passed else "not measured"


class CriteriaTable(VerticalScroll):
    """One line per criterion of a :class:`lim.core.base.verdict.Verdict`: result, name, value,
    limit, in aligned columns under a header; scrolls when there are more than fit.

    Drawn as one text, not a :class:`~textual.widgets.DataTable`: a DataTable renders each
    cell through its own padding and style pass, a third of the review's redraw from trial
    to trial; this table has nothing to select, only to read.
    """

    DEFAULT_CSS = """
    CriteriaTable {
        /* marked like the tables when focused (the bar reserved when blurred) */
        border-left: outer $background 0%;
    }

    CriteriaTable:focus {
        border-left: outer $accent;
    }
    """

    HEADER = ("", "criterion", "value", "limit")

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.rows: list[tuple[str, str, str, str]] = []
        """The lines shown, as plain text (result, criterion, value, limit)."""

    def compose(self):
        yield CriteriaLines(id=f"{self.id or 'criteria'}-body")

    @property
    def row_count(self) -> int:
        return len(self.rows)

    _verdict = None

    def on_resize(self) -> None:
        if self._verdict is not None:  # the names are cut to the new width
            self.show_verdict(self._verdict)

    def show_verdict(self, verdict) -> None:
        self._verdict = verdict
        rows: list[tuple[tuple[str, str, str, str], str]] = []
        if verdict.failure:
            rows.append((("✘", "not screened", "-", clean(verdict.failure)), "red"))
        for c in verdict.criteria:
            mark = "✔" if c.passed else "✘ " + (c.failed_bound or "?")
            rows.append(((mark, clean(c.name), value_text(c.value, clean(c.unit)),
                          limit_text(c)), "" if c.passed else "red"))
        self.rows = [r for r, _ in rows]
        widths = [max([cell_len(h)] + [cell_len(r[k]) for r in self.rows])
                  for k, h in enumerate(self.HEADER)]
        # wider than the panel: the names give way (cut with an ellipsis), never the value
        # and limit at the right, the point of a failing trial's row
        excess = _text_width(widths) - self.scrollable_content_region.width
        if excess > 0 and self.scrollable_content_region.width:
            widths[1] = max(MIN_NAME, widths[1] - excess)
            rows = [((c[0], _cut(c[1], widths[1]), c[2], c[3]), style) for c, style in rows]
        text = Text(no_wrap=True, overflow="ellipsis")
        header = [_cut(h, w) for h, w in zip(self.HEADER[1:], widths[1:], strict=True)]
        text.append(" " + " " * widths[0] + " " + _line(header, widths[1:], lead=""),
                    style="bold")
        for cells, style in rows:
            text.append("\n")
            mark_style = "bold green" if cells[0] == "✔" else "bold red"
            text.append(" " + cells[0].ljust(widths[0]) + " ", style=mark_style)
            text.append(_line(cells[1:], widths[1:], lead=""), style=style)
        width = max(cell_len(line) for line in text.plain.split("\n"))
        self.query_one(CriteriaLines).show(text, len(rows) + 1, width)
        if self.scroll_offset != (0, 0):  # a new trial starts at its first criterion
            self.scroll_home(animate=False)


WIDTH_STEP = 16
"""Wider than its panel, the text's width is rounded up to this many columns, so a trial
whose values are a few characters wider does not re-lay the screen out."""


class CriteriaLines(Widget):
    """The criteria's text. A new trial repaints it; the screen is laid out again only
    when the number of lines or the (rounded) width changes (``Static.update`` re-lays the
    whole review out, plots included, on every trial). Wider than its panel (80 columns),
    the panel scrolls it sideways (left/right)."""

    DEFAULT_CSS = """
    CriteriaLines {
        width: auto;
        height: auto;
        /* at 80 columns the limit is out of view (right arrow), never wrapped under the row */
        text-wrap: nowrap;
        text-overflow: clip;
    }
    """

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self._text = Text()
        self._lines = 0
        self._width = 0

    def show(self, text: Text, lines: int, width: int) -> None:
        self._text = text
        # as wide as the panel while the text fits (a width that never changes), else the
        # text's width in steps: the panel then scrolls sideways
        panel = self.parent.scrollable_content_region.width if self.parent else 0
        width = max(panel, -(-width // WIDTH_STEP) * WIDTH_STEP)
        relayout = (lines, width) != (self._lines, self._width)
        self._lines, self._width = lines, width
        self.refresh(layout=relayout)

    def render(self) -> Text:
        return self._text

    def get_content_width(self, container, viewport) -> int:
        return self._width

    def get_content_height(self, container, viewport, width: int) -> int:
        return self._lines


MIN_NAME = 6
"""Columns a criterion's name keeps at least when the panel is narrow."""


def _text_width(widths: list[int]) -> int:
    """Width of a row of cells of these column widths (as :func:`_line` lays them out)."""
    return 2 + widths[0] + sum(widths[1:]) + 2 * len(widths[1:]) - 1


def _cut(text: str, width: int) -> str:
    """``text`` cut in the middle to ``width`` (``max…s_dx``: the names' ends tell
    ``max_abs_dx`` from ``max_abs_dy``)."""
    if cell_len(text) <= width:
        return text
    head = (width - 1) // 2
    return text[:head] + "…" + text[len(text) - (width - 1 - head):]


def _line(cells, widths, lead: str = " ") -> str:
    """Cells padded to their column's width, one space either side (as a table's)."""
    return lead + " ".join(" " + c + " " * (w - cell_len(c)) for c, w in zip(
        cells, widths, strict=True)).rstrip()
