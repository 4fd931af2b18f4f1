"""Counts per channel: trials, passed screening, approved, rejected, pending."""

from __future__ import annotations

from rich.table import Table
from textual.widgets import Static

COUNT_KEYS = ("trials", "passed", "approved", "rejected", "pending")


class ChannelCounts(Static):
    """A one-row-per-channel summary of the database."""

    DEFAULT_CSS = """
    ChannelCounts {
        height: auto;
        padding: 0 1;
        border-bottom: solid $primary-darken-2;
    }
    """

    def update_counts(self, counts: dict[str, dict[str, int]]) -> None:
        """``counts``: channel -> {trials, passed, approved, rejected, pending}."""
        self.counts = counts
        """The counts shown."""
        table = Table(box=None, padding=(0, 2), expand=False, show_edge=False)
        table.add_column("channel", style="bold")
        for key in COUNT_KEYS:
            table.add_column(key, justify="right")
        if not counts:
            table.add_row("(no trials yet: s to design and run a sweep)", *[""] * 5)
        for channel, c in counts.items():
            table.add_row(channel, str(c.get("trials", 0)), f"[green]{c.get('passed', 0)}[/]",
                          f"[green]{c.get('approved', 0)}[/]", f"[red]{c.get('rejected', 0)}[/]",
                          f"[yellow]{c.get('pending', 0)}[/]")
        self.update(table)
