"""The criteria of one trial: measured value, limit, and pass/fail by colour and by symbol."""

from __future__ import annotations

import math

from rich.text import Text
from textual.widgets import DataTable


def value_text(value: float, unit: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.3g} {unit}".strip()


class CriteriaTable(DataTable):
    """One row per criterion of a :class:`lim.core.verdict.Verdict`."""

    def on_mount(self) -> None:
        self.cursor_type = "row"
        self.zebra_stripes = True
        self.add_column("criterion", key="name")
        self.add_column("value", key="value")
        self.add_column("limit", key="limit")
        self.add_column("", key="result")

    def show_verdict(self, verdict) -> None:
        self.clear()
        if verdict.failure:
            self.add_row(Text("not screened", style="red"), "-", "-",
                         Text("✘ " + verdict.failure, style="bold red"))
        for c in verdict.criteria:
            mark = Text("✔ pass", style="bold green") if c.passed else Text("✘ FAIL",
                                                                             style="bold red")
            self.add_row(c.name, value_text(c.value, c.unit), c.limit, mark)
