"""The criteria of one trial: measured value, limit, and pass/fail by colour and by symbol."""

from __future__ import annotations

import math

from rich.text import Text
from textual.widgets import DataTable

from lim.core.usertext import clean


def value_text(value: float, unit: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.3g} {unit}".strip()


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
            mark = Text("✔", style="bold green") if c.passed else Text("✘", style="bold red")
            name = Text(clean(c.name), style="" if c.passed else "red")
            self.add_row(mark, name, Text(value_text(c.value, clean(c.unit))),
                         Text(clean(c.limit)))
