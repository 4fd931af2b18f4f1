"""The review screen's plots, and their pictures built ahead in a thread.

Redraw speed: the review reads the neighbours of the trial shown ahead and builds their
pictures in a worker thread (:func:`build_picture`: plotext's figure built and converted to
Textual's Content there, not on the key press); :class:`ReviewPlot` renders such a picture as
is while its size and theme are those it was built for.
"""

from __future__ import annotations

from rich.text import Text
from textual.content import Content
from textual.message import Message
from textual_plotext import Plot, PlotextPlot


def build_picture(draw, width: int, height: int, plotext_theme: str, console
                  ) -> tuple[Content, float | None] | None:
    """What a :class:`ReviewPlot` of ``width`` x ``height`` characters renders once ``draw``
    (a function drawing on a plotext figure, returning the y span it drew) has drawn on it,
    built anywhere (a worker thread): ``(picture, span)``.

    ``None`` when plotext will not size a figure so (wider or taller than the terminal it
    measured: only in a test or a benchmark without a terminal); the widget draws that one
    itself when it is shown.
    """
    plot = Plot()
    span = draw(plot)
    if plot.plotsize(width, height) != (width, height):
        return None
    plot.theme(plotext_theme)
    return Content.from_rich_text(Text.from_ansi(plot.build()), console), span


class ReviewPlot(PlotextPlot):
    """A plot of the review: a new size redraws it (ticks and points follow its width).

    A picture built ahead (:func:`build_picture`) is rendered as is, while the plot's size
    and theme are those it was built for; the figure gets the same data (``draw``) only when
    another render needs it, so any other render draws the same.
    """

    class Resized(Message):
        """The plot has a new size: its screen draws it again (once for all its plots)."""

    _prebuilt: tuple | None = None
    _pending_draw = None

    def plotext_theme(self) -> str:
        """The plotext theme the plot renders with: textual-plotext's theme made from the
        app's (``theme`` "auto"), else the plotext theme it names. Checked against a render
        by tests/test_tui_review_fixes.py (the pictures built ahead are the plot's)."""
        return f"textual-auto-{self.app.theme}" if self.theme == "auto" else self.theme

    def use_prebuilt(self, built: tuple | None, draw=None) -> None:
        """``built`` = ((width, height), theme, Content) from the read-ahead, with ``draw``
        (what sets the figure's data), or ``None`` once the figure has its data."""
        self._prebuilt = built
        self._pending_draw = draw if built is not None else None

    def render(self):
        built = self._prebuilt
        if built is not None:
            size, theme, picture = built
            if size == (self.size.width, self.size.height) and theme == self.app.theme:
                return picture
            self._prebuilt = None
        if self._pending_draw is not None:
            draw, self._pending_draw = self._pending_draw, None
            draw(self.plt)
        return super().render()

    def on_resize(self) -> None:
        self.post_message(self.Resized())
