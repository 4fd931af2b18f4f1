"""A pole map: the unit circle, every pole marked by its class, at equal axis scales.

Poles come from :func:`lim.core.ident.checks.pole_report` (complex poles and their classes
``integrator`` / ``stable`` / ``unstable``). The axes keep equal scales in the terminal: a
braille dot is about as wide as it is high (a character cell is 2 x 4 dots and about twice as
high as wide), so the span of each axis follows the plot's size in dots.
"""

from __future__ import annotations

import numpy as np

from lim.tui.widgets.titles import TitledPlot

CIRCLE_POINTS = 181
"""Points of the drawn unit circle."""

STYLE = {"stable": ("x", "cyan"), "integrator": ("+", "yellow"), "unstable": ("X", "red")}
"""Marker and colour per pole class."""


def equal_limits(poles: np.ndarray, width_chars: int, height_chars: int,
                 margin: float = 1.15) -> tuple[tuple[float, float], tuple[float, float]]:
    """x and y limits that show the unit circle and every pole at equal scales.

    Parameters
    ----------
    poles : ndarray of complex
    width_chars, height_chars : int
        The plot's size in characters (axes and title included; about 8 columns and 4 rows
        go to them).
    margin : float
        Around the largest of 1 and the poles' moduli.

    Returns
    -------
    (x_lo, x_hi), (y_lo, y_hi)
    """
    poles = np.asarray(poles, dtype=complex).reshape(-1)
    reach = margin * max(1.0, float(np.max(np.abs(poles))) if poles.size else 1.0)
    dots_w = max(2.0, 2.0 * (width_chars - 8))
    dots_h = max(4.0, 4.0 * (height_chars - 4))
    per_dot = max(2 * reach / dots_w, 2 * reach / dots_h)
    half_w, half_h = per_dot * dots_w / 2, per_dot * dots_h / 2
    return (-half_w, half_w), (-half_h, half_h)


class PoleMap(TitledPlot):
    """Poles in the complex plane with the unit circle; redrawn at equal scales on resize."""

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self._poles: np.ndarray | None = None
        self._pole_classes: list[str] = []
        self._title: tuple = ()
        self._message = "poles: computing…"

    def show(self, poles, classes, *title) -> None:
        """Draw ``poles`` (complex) of ``classes`` under ``title`` (its parts, most important
        first: :func:`lim.tui.widgets.titles.fit_title`)."""
        self._poles = np.asarray(poles, dtype=complex).reshape(-1)
        self._pole_classes = list(classes)
        self._title = title
        self._draw()

    def show_message(self, message: str) -> None:
        self._poles = None
        self._message = message
        self._draw()

    def on_resize(self) -> None:
        self._draw()

    def _draw(self) -> None:
        plt = self.plt
        plt.clear_figure()
        if self._poles is None:
            self.set_title(self._message)
            return
        self.set_title(*self._title)
        theta = np.linspace(0.0, 2 * np.pi, CIRCLE_POINTS)
        plt.plot(np.cos(theta).tolist(), np.sin(theta).tolist(), color="gray",
                 marker="braille", label="unit circle")
        for cls, (marker, color) in STYLE.items():
            sel = [z for z, c in zip(self._poles, self._pole_classes, strict=True) if c == cls]
            if not sel:
                continue
            label = {"stable": "stable", "integrator": "integrator (z = 1)",
                     "unstable": "UNSTABLE"}[cls]
            plt.scatter([z.real for z in sel], [z.imag for z in sel], marker=marker,
                        color=color, label=f"{len(sel)} {label}")
        (x0, x1), (y0, y1) = equal_limits(self._poles, self.size.width, self.size.height)
        plt.xlim(x0, x1)
        plt.ylim(y0, y1)
