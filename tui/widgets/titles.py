"""Plot titles that fit: plotext drops a title wider than its plot, so a title is built from
its most important part first and the others are added while they fit."""

from __future__ import annotations

from textual_plotext import PlotextPlot

from lim.core.base.usertext import clean

AXIS_COLUMNS = 10
"""Columns of a plot that are not canvas: the y tick labels (up to 8, ``-25123.8``), the axis
and the frame. plotext drops a title wider than the canvas."""


def fit_title(parts, width: int, sep: str = ", ") -> str:
    """``parts[0]``, then each further part (joined by ``sep``) while the title fits over the
    canvas (``width`` less :data:`AXIS_COLUMNS` for the y-axis labels); the first part is cut
    with an ellipsis when even it does not fit. Text is cleaned of control characters (names
    come from plant declarations)."""
    parts = [clean(p) for p in parts if p]
    if not parts:
        return ""
    room = max(8, int(width) - AXIS_COLUMNS)
    title = parts[0]
    for part in parts[1:]:
        if len(title) + len(sep) + len(part) > room:
            break
        title += sep + part
    return title if len(title) <= room else title[:room - 1] + "…"


class TitledPlot(PlotextPlot):
    """A plotext plot whose title is fitted to its width at every render (after layout and
    on resize): set it with :meth:`set_title` after drawing, not with ``plt.title``."""

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.title_parts: tuple = ()

    def set_title(self, *parts) -> None:
        self.title_parts = tuple(p for p in parts if p)
        self.refresh()

    def render(self):
        if self.title_parts:
            self.plt.title(fit_title(self.title_parts, self.size.width))
        return super().render()
