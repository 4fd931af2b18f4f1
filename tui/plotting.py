"""Terminal plots of trials: downsampling, scales, ticks, and drawing on plotext figures.

A 600-s trial at 0.1 s has 6,001 samples; a terminal plot is at most a few hundred
characters wide, so each signal is reduced to a min/max envelope of about 4 points per
character column before plotting. That keeps a trial's redraw well under 100 ms and loses
no peak (the criteria are about peaks).

Scales: a signal is drawn on its data's scale (``"data"``, symmetric about 0 so the sign
reads at a glance) or on its limits' scale (``"limits"``: every limit line in view). Limit
lines are drawn whenever they fall inside the scale; on the data scale the title names the
limits that are off it. Tick labels are chosen here ("nice" steps, never ``-0.00``).
"""

from __future__ import annotations

import math

import numpy as np

MAX_POINTS = 800
"""Points per plotted line at most: 4 per character of a 200-column plot."""

SCALES = ("data", "limits")
"""The y scales of the review plots."""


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


# -- ticks ---------------------------------------------------------------------------------

def nice_step(span: float, n: int = 5) -> float:
    """A step of 1, 2 or 5 times a power of ten giving about ``n`` ticks over ``span``."""
    if not np.isfinite(span) or span <= 0:
        return 1.0
    raw = span / max(1, n)
    power = 10.0 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 5.0, 10.0):
        if raw <= m * power * (1 + 1e-9):
            return m * power
    return 10.0 * power


def tick_label(value: float, step: float) -> str:
    """``value`` with the decimals ``step`` needs; zero is ``0``, never ``-0.00``."""
    decimals = max(0, -math.floor(math.log10(step) + 1e-9)) if step > 0 else 0
    if abs(value) < step * 1e-6:
        return "0"
    text = f"{value:.{decimals}f}"
    if abs(value) >= 1e5 or (value != 0 and abs(value) < 1e-4 and decimals > 6):
        text = f"{value:.2g}"
    return text


def nice_ticks(lo: float, hi: float, n: int = 5) -> tuple[list[float], list[str]]:
    """Ticks at multiples of a nice step inside ``[lo, hi]`` and their labels."""
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
        return [], []
    step = nice_step(hi - lo, n)
    for _ in range(4):  # at least 3 ticks: a smaller nice step (10 -> 5 -> 2 -> 1) if needed
        first = math.ceil(lo / step - 1e-9)
        last = math.floor(hi / step + 1e-9)
        if last - first >= 2:
            break
        mantissa = round(step / 10.0 ** math.floor(math.log10(step) + 1e-9))
        step *= 0.5 if mantissa in (1, 10) else (0.4 if mantissa == 5 else 0.5)
    ticks = [k * step for k in range(first, last + 1)]
    return ticks, [tick_label(v, step) for v in ticks]


def _set_ticks(plt, xlo: float, xhi: float, ylo: float, yhi: float, width: int,
               height: int) -> int:
    """Set nice ticks on both axes; returns the width of the widest y label."""
    xt, xl = nice_ticks(xlo, xhi, max(2, min(6, width // 12)))
    yt, yl = nice_ticks(ylo, yhi, max(2, min(5, height // 3)))
    # one label per two canvas rows at most (title, frame and x labels take 4 rows): two
    # labels on one row would leave plotext to pick one, differently from run to run
    most = max(1, (height - 4 + 1) // 2)
    if len(yt) > most:
        keep = ([0, len(yt) // 2, len(yt) - 1] if most >= 3 else [len(yt) // 2])
        if most < 3 and 0.0 in yt:
            keep = [yt.index(0.0)]
        yt, yl = [yt[i] for i in keep], [yl[i] for i in keep]
    label_width = max((len(v) for v in yl), default=4)
    # likewise on the x axis: labels closer than their own width (a narrow plot, e.g. three
    # to a row) would overlap and plotext would pick which to draw; the ends stay
    canvas = width - label_width - 2
    if len(xt) > 2 and canvas / (len(xt) - 1) <= max(len(v) for v in xl) + 1:
        xt, xl = [xt[0], xt[-1]], [xl[0], xl[-1]]
    if xt:
        plt.xticks(xt, xl)
    if yt:
        plt.yticks(yt, yl)
    return label_width


def fit_title(options, width: int, label_width: int = 4) -> str:
    """The first of ``options`` plotext can show in a plot ``width`` wide (it drops a
    title longer than the canvas: the width less the y labels and the frame)."""
    room = width - label_width - 2
    for text in options:
        if len(text) <= room:
            return text
    return options[-1][:max(1, room)]


# -- scales --------------------------------------------------------------------------------

def y_span(y: np.ndarray, levels=(), scale: str = "data") -> float:
    """Half height of a symmetric y scale (the plot spans ``-span..span``).

    ``"data"``: 1.1 times the data's peak ``|y|``; ``"limits"``: 1.1 times the larger of the
    peak and the outer limit. Never 0: a flat zero signal is drawn on its limits' scale,
    else on ``-1..1``.
    """
    if scale not in SCALES:
        raise ValueError(f"scale: expected one of {SCALES}, got {scale!r}")
    finite = np.asarray(y, dtype=float)
    finite = finite[np.isfinite(finite)]
    peak = float(np.max(np.abs(finite))) if finite.size else 0.0
    if len(levels) and (scale == "limits" or peak == 0):
        peak = max(peak, max(levels))  # a flat zero signal: on the limits' scale
    return 1.1 * peak if peak > 0 else 1.0


def window_slice(t: np.ndarray, window: tuple[float, float] | None) -> slice:
    """The samples of ``t`` (ascending) inside ``window = (t0_s, t1_s)``, ends included."""
    if window is None:
        return slice(None)
    i0 = int(np.searchsorted(t, window[0], side="left"))
    i1 = int(np.searchsorted(t, window[1], side="right"))
    i0 = max(0, min(i0, len(t) - 2)) if len(t) > 1 else 0
    return slice(i0, max(i0 + 2, i1))


# -- drawing -------------------------------------------------------------------------------

def draw_signal(plt, t: np.ndarray, y: np.ndarray, title: str, levels=(),
                color: str = "cyan", width: int = 100, height: int = 12,
                scale: str = "data", window: tuple[float, float] | None = None) -> float:
    """Draw one downsampled signal on a plotext figure, with +-levels as limit lines.

    Parameters
    ----------
    t, y : ndarray, shape (K,)
        Time [s] and the signal (in the unit its title states).
    levels : sequence of float
        Limit levels, drawn at +-level (in ``y``'s unit).
    width, height : int
        The plot's size in characters (sets how far the signal is reduced, and the ticks).
    scale : ``"data"`` or ``"limits"``
        See :func:`y_span`; on the data scale, levels off the scale are named in the title.
    window : (t0_s, t1_s) or None
        Draw only this time window (the zoom).

    Returns
    -------
    float
        The half height of the y scale used.
    """
    plt.clear_figure()
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    part = window_slice(t, window)
    t, y = t[part], y[part]
    span = y_span(y, levels, scale)
    off = [v for v in levels if v > span]
    ts, ys = downsample(t, y, points_for_width(width))
    plt.plot(ts.tolist(), ys.tolist(), color=color, marker="braille")
    for level in levels:
        if level <= span:
            plt.hline(level, "red")
            plt.hline(-level, "red")
    x0, x1 = (float(t[0]), float(t[-1])) if len(t) else (0.0, 1.0)
    if x1 <= x0:
        x1 = x0 + 1.0
    plt.xlim(x0, x1)
    plt.ylim(-span, span)
    label_width = _set_ticks(plt, x0, x1, -span, span, width, height)
    options = [title]
    if off:
        levels_text = "±" + ", ±".join(f"{v:g}" for v in off)
        options = [f"{title}  (limit {levels_text} off scale)", f"{title} ({levels_text} off)",
                   f"{title} ({levels_text}↕)", title]
    plt.title(fit_title(options, width, label_width))
    return span


def track(x: np.ndarray, y: np.ndarray, pose0: tuple[float, float, float]
          ) -> tuple[np.ndarray, np.ndarray]:
    """Along-track distance [m] and lateral deviation [m, positive to starboard] of a path.

    ``x`` north and ``y`` east [m] are projected on the reference line through ``pose0 =
    (x0_m, y0_m, psi0_deg)``: along its heading, and across it.
    """
    psi = math.radians(pose0[2])
    c, s = math.cos(psi), math.sin(psi)
    ex, ey = np.asarray(x, dtype=float) - pose0[0], np.asarray(y, dtype=float) - pose0[1]
    return c * ex + s * ey, -s * ex + c * ey


def draw_track(plt, along_m: np.ndarray, lateral_m: np.ndarray, width: int = 100,
               height: int = 12) -> None:
    """The ship's lateral deviation against along-track distance, the reference at 0.

    The two axes have different scales on purpose (metres across, hundreds of metres
    along); the title says so with the ratio.
    """
    plt.clear_figure()
    along = np.asarray(along_m, dtype=float)
    lateral = np.asarray(lateral_m, dtype=float)
    span = y_span(lateral)
    a0, a1 = (float(np.min(along)), float(np.max(along))) if along.size else (0.0, 1.0)
    if a1 <= a0:
        a1 = a0 + 1.0
    ratio = (a1 - a0) / (2 * span) * (height * 2) / max(1, width)
    plt.plot([a0, a1], [0.0, 0.0], color="gray", marker="braille")
    a, lat = downsample(along, lateral, points_for_width(width))
    plt.plot(a.tolist(), lat.tolist(), color="cyan", marker="braille")
    plt.xlim(a0, a1)
    plt.ylim(-span, span)
    label_width = _set_ticks(plt, a0, a1, -span, span, width, height)
    flat = not np.any(np.abs(lateral) > 0)
    stretch = f" ×{ratio:.0f} across" if ratio >= 2 and not flat else ""
    plt.title(fit_title([f"track: lateral vs along-track [m]{stretch}",
                         f"lateral vs along [m]{stretch}", "lateral vs along [m]",
                         "track [m]"], width, label_width))


def draw_message(plt, title: str, message: str) -> None:
    """An empty figure that says why there is nothing to plot."""
    plt.clear_figure()
    plt.title(f"{title}: {message}")
