"""Rows of the trials table: one trial as the cells the analyst scans."""

from __future__ import annotations

from rich.text import Text

from lim.core.base.usertext import clean

TRIAL_COLUMNS = [
    ("id", "id", None),
    ("channel", "channel", 7),
    ("std", "std", 5),
    ("period_s", "period s", 8),
    ("seed", "seed", None),
    ("passed", "auto", 6),
    ("failed", "failed criteria", 22),
    ("decision", "decision", 9),
    ("reviewer", "reviewer", 10),
]
"""(row key, header, width) of each column; the keys are the store's trial columns.

Width ``None``: the column grows to its widest cell, so ids and seeds are never cut (seed
1000015 is 7 digits); the other columns have fixed widths."""

HIDDEN = "hidden"
"""A four-eyes trial's first decision as a second reviewer sees it before deciding."""

DECISION_STYLE = {"approved": "bold green", "rejected": "bold red", "pending": "yellow",
                  HIDDEN: "dim"}
DECISION_WORDS = {"approve": "approved", "reject": "rejected", None: "pending",
                  HIDDEN: HIDDEN}
"""The store's decision values (approve/reject/None) as the analyst reads them."""


def verdict_text(passed) -> Text:
    """The automatic verdict by symbol and colour (readable without colour too)."""
    if passed is None:
        return Text("-", style="dim")
    return Text("✔ pass", style="green") if passed else Text("✘ fail", style="red")


def _num(v, fmt: str = "{:g}") -> str:
    return "-" if v is None else fmt.format(v)


def failed_text(names) -> str:
    """Failed criteria names, comma-separated."""
    return ", ".join(names or ())


def trial_row(r: dict, reviewer: str | None = None) -> tuple:
    """The cells of one trial row of the store; a four-eyes trial awaiting ``reviewer``'s
    second decision shows neither the first decision nor who made it."""
    if reviewer is not None and r.get("review") == "awaiting" and r.get("reviewer") != reviewer:
        r = {**r, "decision": HIDDEN, "reviewer": None}
    decision = DECISION_WORDS.get(r.get("decision"), str(r.get("decision")))
    return (
        str(r["id"]),
        Text(clean(r.get("channel") or "")),
        _num(r.get("std")),
        _num(r.get("period_s")),
        _num(r.get("seed"), "{}"),
        verdict_text(None if r.get("passed") is None else bool(r.get("passed"))),
        Text(clean(failed_text(r.get("failed")))),
        Text(decision, style=DECISION_STYLE.get(decision, "")),
        Text(clean(r.get("reviewer") or "")),
    )
