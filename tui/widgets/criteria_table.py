"""The criteria of one trial: measured value, limit, pass/fail, and which bound failed.

Limits are shown from the criteria's numbers (``low``, ``high``), and the failed bound
(below the lower limit, above the upper one) from :attr:`CriterionResult.failed_bound`:
a signal too small and a signal too large must never look alike.
"""

from __future__ import annotations

import math

from rich.text import Text
from textual.widgets import DataTable

from lim.core.usertext import clean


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


class CriteriaTable(DataTable):
    """One row per criterion of a :class:`lim.core.verdict.Verdict`."""

    def on_mount(self) -> None:
        self.cursor_type = "row"
        self.zebra_stripes = True
        # the result first: at 80 columns the limit text may be cut, never pass/fail
        self.add_column("", key="result")
        self.add_column("criterion", key="name")
        self.add_column("value", key="value")
        self.add_column("limit", key="limit")

    def show_verdict(self, verdict) -> None:
        self.clear()
        if verdict.failure:
            self.add_row(Text("✘", style="bold red"), "not screened", "-",
                         Text(clean(verdict.failure), style="red"))
        for c in verdict.criteria:
            if c.passed:
                mark = Text("✔", style="bold green")
            else:
                mark = Text("✘ " + (c.failed_bound or "?"), style="bold red")
            name = Text(clean(c.name), style="" if c.passed else "red")
            self.add_row(mark, name, Text(value_text(c.value, clean(c.unit))),
                         Text(limit_text(c)))
