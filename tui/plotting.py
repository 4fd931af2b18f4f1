"""Terminal plots of trials: downsampling and drawing on textual-plotext figures.

A 600-s trial at 0.1 s has 6,001 samples; a terminal plot is at most a few hundred
characters wide, so each signal is reduced to a min/max envelope of ``max_points``
points before plotting. That keeps a trial's redraw well under 100 ms and loses no
peak (the criteria are about peaks).
"""

from __future__ import annotations

import numpy as np

MAX_POINTS = 400
"""Points per plotted line: twice the width of a wide terminal, more would be wasted."""


def downsample(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS
               ) -> tuple[np.ndarray, np.ndarray]:
    """Min/max envelope of ``y`` against ``t`` in at most ``max_points`` points.

    Parameters
    ----------
    t, y : ndarray, shape (K,)
    max_points : int
        At least 2; buckets are ``max_points // 2`` and each keeps its minimum and
        maximum in time order, so no peak is lost.

    Returns
    -------
    t_out, y_out : ndarray, shape (M,), M <= max(K, max_points)
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1:
        raise ValueError(f"t and y must be 1-D of one length, got {t.shape} and {y.shape}")
    if max_points < 2:
        raise ValueError(f"max_points must be >= 2, got {max_points}")
    k = t.size
    if k <= max_points:
        return t, y
    buckets = max_points // 2
    size = -(-k // buckets)
    # pad with the last sample so the buckets reshape evenly; padded indices clip to k-1
    padded = np.concatenate([y, np.full(buckets * size - k, y[-1])]).reshape(buckets, size)
    base = np.arange(buckets) * size
    argmin = np.minimum(base + np.argmin(padded, axis=1), k - 1)
    argmax = np.minimum(base + np.argmax(padded, axis=1), k - 1)
    order = np.empty(2 * buckets, dtype=int)
    order[0::2] = np.minimum(argmin, argmax)
    order[1::2] = np.maximum(argmin, argmax)
    return t[order], y[order]


def output_limits(criteria, output: str) -> list[float]:
    """Levels of the ``max |output|`` criteria of a verdict, for drawing at +-level.

    Read from the criteria's numbers (``low``, ``high``), never from their text.
    """
    levels: list[float] = []
    for c in criteria:
        if c.name == f"max_abs_{output}":
            levels += [v for v in (c.low, c.high) if v > 0 and np.isfinite(v)]
    return sorted(set(levels))


def points_for_width(width: int) -> int:
    """Points worth plotting in a braille plot ``width`` characters wide.

    A braille character holds 2 dot columns, and the min/max envelope needs 2 points per
    column: 4 per character. More points only cost drawing time.
    """
    return int(min(MAX_POINTS, max(40, 4 * width)))


def draw_signal(plt, t: np.ndarray, y: np.ndarray, title: str, levels=(),
                color: str = "cyan", width: int = 100) -> None:
    """Draw one downsampled signal on a plotext figure, with +-levels as limit lines.

    ``width`` is the plot's width in characters (it sets how far the signal is reduced).
    """
    plt.clear_figure()
    plt.title(title)
    ts, ys = downsample(t, y, points_for_width(width))
    plt.plot(ts.tolist(), ys.tolist(), color=color, marker="braille")
    for level in levels:
        plt.hline(level, "red")
        plt.hline(-level, "red")
    if len(t):
        plt.xlim(float(t[0]), float(t[-1]))
    if levels:
        span = max(max(levels), float(np.max(np.abs(ys))) if len(ys) else 0.0) * 1.1
        plt.ylim(-span, span)


def draw_xy(plt, x: np.ndarray, y: np.ndarray, x_ref: np.ndarray, y_ref: np.ndarray,
            width: int = 100) -> None:
    """Trajectory (east y on the horizontal axis, north x up) against its reference."""
    plt.clear_figure()
    plt.title("trajectory: x north [m] vs y east [m]")
    n = min(len(x), points_for_width(width))
    idx = np.unique(np.linspace(0, len(x) - 1, n).astype(int))
    plt.plot(y_ref[idx].tolist(), x_ref[idx].tolist(), color="gray", marker="braille",
             label="reference")
    plt.plot(y[idx].tolist(), x[idx].tolist(), color="cyan", marker="braille", label="ship")


def draw_message(plt, title: str, message: str) -> None:
    """An empty figure that says why there is nothing to plot."""
    plt.clear_figure()
    plt.title(f"{title}: {message}")
