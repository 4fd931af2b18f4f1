"""The report's figures, drawn with matplotlib and returned as PNG bytes.

Each ``NAME_figure`` function returns the :class:`~matplotlib.figure.Figure` (what a test
inspects: its texts, their sizes and extents), its namesake ``NAME`` the PNG at :data:`DPI`.
Text is at least :data:`TEXT_PT`, figures at most :data:`MAX_WIDTH_IN` wide (a printed page)
and laid out by matplotlib's constrained layout, which keeps labels and titles inside.

Figures are :class:`matplotlib.figure.Figure` objects rendered by the Agg canvas directly
(``FigureCanvasAgg``): headless, no display and no pyplot, so no global figure state and
no backend to select; a TUI worker thread can build a report while the app runs. Each
function takes the plain data of :mod:`lim.core.report.gather`.
"""

from __future__ import annotations

import io
import math

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from matplotlib.ticker import FuncFormatter, MaxNLocator, NullLocator

DPI = 150
"""Pixels per inch of the PNGs: print resolution (the page shows them at their size in inches,
:func:`lim.core.report.html.img`)."""
TEXT_PT = 9.0
"""The smallest text of any figure [pt], at the figure's own size."""
TITLE_PT = 10.0
MAX_WIDTH_IN = 7.0
"""Widest figure [in]: fits an A4 or Letter page with its margins, so printed at 100 % its
text keeps its size."""
ACCEPTED = "#2a9d3f"
REJECTED = "#c62828"
PLANT = "#1f4e9c"
MODEL = "#e07b00"
LIMIT = "#c62828"
MINIMUM = "#8e5cc2"
QUIET = "#7a7a7a"
LIMIT_SCALE = 4.0
"""A limit further than this many times the signal's peak is listed, not drawn (it would
flatten the signal)."""


def _text(s) -> str:
    """Text for matplotlib: a ``$`` would start mathematics."""
    return str(s).replace("$", r"\$")


def _label(name: str, unit: str) -> str:
    return _text(f"{name} [{unit}]" if unit else name)


def png(fig: Figure | None) -> bytes | None:
    """The figure as PNG bytes at :data:`DPI` (``None`` for no figure)."""
    if fig is None:
        return None
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def _figure(width_in: float, height_in: float) -> Figure:
    """A figure at most :data:`MAX_WIDTH_IN` wide, laid out by matplotlib's constrained
    layout so that no label, tick or title is cut at its edges."""
    fig = Figure(figsize=(min(width_in, MAX_WIDTH_IN), height_in), dpi=DPI,
                 layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _sparse_ticks(ax, size: float = 9.0) -> None:
    """Few ticks: drawing tick objects is most of a figure's time, and small panels need
    no more than four or five."""
    ax.yaxis.set_major_locator(MaxNLocator(4))
    ax.xaxis.set_major_locator(MaxNLocator(6))
    ax.tick_params(labelsize=size)


# ----------------------------------------------------------------- acceptance map

def acceptance_map_figure(channel: dict) -> Figure | None:
    """Heat map of the share of trials that passed screening per (std, period) cell, each
    annotated with the share, its Wilson 95 % interval and the counts; ``None`` when the
    channel has no designed cells."""
    cells = channel["cells"]
    if not cells:
        return None
    stds = sorted({c["std"] for c in cells})
    periods = sorted({c["period_s"] for c in cells})
    share = np.full((len(stds), len(periods)), np.nan)
    fig = _figure(max(4.0, 1.4 + 1.15 * len(periods)), 1.3 + 0.7 * len(stds))
    ax = fig.add_subplot()
    for c in cells:
        share[stds.index(c["std"]), periods.index(c["period_s"])] = c["share"]
    ax.imshow(share, cmap="RdYlGn", norm=Normalize(0.0, 1.0), aspect="auto",
              origin="lower")
    for c in cells:
        i, j = stds.index(c["std"]), periods.index(c["period_s"])
        ax.text(j, i, f"{100 * c['share']:.0f} % ({c['accepted']}/{c['trials']})\n"
                      f"[{100 * c['ci_low']:.0f}, {100 * c['ci_high']:.0f}] %",
                ha="center", va="center", fontsize=TEXT_PT,
                color="white" if not 0.15 <= c["share"] <= 0.9 else "black")  # dark ends
    ax.set_xticks(range(len(periods)), [f"{p:g}" for p in periods])
    ax.set_yticks(range(len(stds)), [f"{s:g}" for s in stds])
    ax.set_xlabel("change period [s]")
    ax.set_ylabel(_label("std", channel["std_unit"]))
    ax.set_title(_text(f"channel {channel['name']}: passed screening\n"
                       "(share, trials passed/run, Wilson 95 % interval)"),
                 fontsize=TITLE_PT)
    return fig


# ----------------------------------------------------------------- example trials

def _draw_limits(ax, values: np.ndarray, limits: list[dict]) -> tuple[list, list[str]]:
    """Draw +- each limit on ``ax``; returns the lines drawn and the limits left off the
    scale."""
    finite = values[np.isfinite(values)]
    peak = float(np.max(np.abs(finite))) if finite.size else 0.0
    drawn, off = [], []
    style = {"max": (LIMIT, "--"), "circulation": (LIMIT, "-."), "min": (MINIMUM, ":"),
             "quiet": (QUIET, ":")}
    for lim in limits:
        v = lim["value"]
        if peak > 0 and v > LIMIT_SCALE * peak:
            off.append(f"{lim['kind']} {v:g}")
            continue
        colour, ls = style.get(lim["kind"], (LIMIT, "--"))
        drawn += [ax.axhline(sign * v, color=colour, ls=ls, lw=1.0) for sign in (1, -1)]
    return drawn, off


TICK_ROOM = 6
"""Characters of tick label a trial figure's layout leaves room for (``-0.06``, ``-1500``)."""


def _widest(axis) -> int:
    """Characters of the widest tick label ``axis`` shows now."""
    labels = axis.get_major_formatter().format_ticks(axis.get_majorticklocs())
    return max((len(t) for t in labels), default=0)


class TrialFigures:
    """The example-trial figure: inputs and output deviations over time with the criterion
    limits (+- lines), and the trajectory against its reference (the paper's Figures 12-20
    in one).

    One figure per layout (number of inputs and outputs) is built and redrawn for every
    trial with new data: its axes and ticks are reused, which halves the drawing time of a
    report's examples. Call the object with an example of :mod:`lim.core.report.gather`.
    """

    def __init__(self) -> None:
        self._layouts: dict[tuple[int, int], dict] = {}

    def __call__(self, ex: dict) -> bytes | None:
        return png(self.figure(ex))

    def figure(self, ex: dict) -> Figure:
        """The layout's figure redrawn with ``ex`` (valid until the next call)."""
        key = (len(ex["inputs"]), len(ex["outputs"]))
        if key not in self._layouts:
            self._layouts[key] = self._layout(*key)
        lay = self._layouts[key]
        for artist in lay["extras"]:
            artist.remove()
        lay["extras"] = []
        colour = ACCEPTED if ex["passed"] else REJECTED
        t = ex["t_s"]
        for ax, (cmd, ach), inp in zip(lay["input_axes"], lay["input_lines"], ex["inputs"],
                                       strict=True):
            cmd.set_data(t, inp["values"])
            has = inp.get("achieved") is not None
            ach.set_visible(has)
            ach.set_data(t, inp["achieved"] if has else np.zeros_like(t))
            ax.set_ylabel(_label(inp["name"], inp["unit"]), fontsize=TEXT_PT)
        for ax, line, out in zip(lay["output_axes"], lay["output_lines"], ex["outputs"],
                                 strict=True):
            values = np.asarray(out["values"], dtype=float)
            line.set_data(t, values)
            line.set_color(colour)
            drawn, off = _draw_limits(ax, values, out["limits"])
            lay["extras"] += drawn
            if off:
                lay["extras"].append(ax.text(
                    0.99, 0.95, "off scale: ±" + ", ±".join(off),
                    transform=ax.transAxes, ha="right", va="top", fontsize=TEXT_PT, color=QUIET,
                    bbox={"facecolor": "white", "alpha": 0.8, "linewidth": 0}))  # over a line
            ax.set_ylabel(_label(out["name"], out["unit"]), fontsize=TEXT_PT)
        # two names fit above the signals at 10 pt; the criteria table lists them all
        more = len(ex["failed"]) - 2
        verdict = "passed" if ex["passed"] else "failed: " + ", ".join(ex["failed"][:2]) + (
            f" and {more} more" if more > 0 else "")
        lay["axes"][0].set_title(_text(f"trial {ex['trial_id']} ({verdict})"), fontsize=TITLE_PT,
                                 loc="left")
        tr = ex["trajectory"]
        unit = ex["outputs"][0]["unit"] if ex["outputs"] else ""  # the plant's position unit
        lay["track_axes"].set_xlabel(_label("y (east)", unit), fontsize=TEXT_PT)
        lay["track_axes"].set_ylabel(_label("x (north)", unit), fontsize=TEXT_PT)
        ref, ship = lay["track_lines"]
        ref.set_data(tr["y_ref_m"], tr["x_ref_m"])
        ship.set_data(tr["y_m"], tr["x_m"])
        ship.set_color(colour)
        lay["track_legend"].legend_handles[1].set_color(colour)
        for ax in (*lay["axes"], lay["track_axes"]):
            ax.relim()
            ax.autoscale_view()
        self._lay_out(lay)
        return lay["fig"]

    @staticmethod
    def _lay_out(lay: dict) -> None:
        """Lay the figure out (constrained layout) with room for tick labels of at least
        :data:`TICK_ROOM` characters, and keep that layout for the next trials while their
        axis labels are the same and their tick labels fit: the layout is most of a trial
        figure's drawing time."""
        fig = lay["fig"]
        need = [(ax.get_xlabel(), ax.get_ylabel(), _widest(ax.xaxis), _widest(ax.yaxis))
                for ax in fig.axes]
        laid = lay.get("room")
        if laid is not None and all(a[:2] == b[:2] and a[2] <= b[2] and a[3] <= b[3]
                                    for a, b in zip(need, laid, strict=True)):
            return
        room = [(x, y, max(wx, TICK_ROOM), max(wy, TICK_ROOM)) for x, y, wx, wy in need]
        kept = [(ax.xaxis.get_major_formatter(), ax.yaxis.get_major_formatter())
                for ax in fig.axes]
        for ax, (_, _, wx, wy) in zip(fig.axes, room, strict=True):  # stand-ins that wide
            ax.xaxis.set_major_formatter(FuncFormatter(lambda v, pos, w=wx: "0" * w))
            ax.yaxis.set_major_formatter(FuncFormatter(lambda v, pos, w=wy: "0" * w))
        fig.set_layout_engine("constrained")
        fig.draw_without_rendering()
        fig.set_layout_engine("none")  # the axes stay where the layout put them
        for ax, (fx, fy) in zip(fig.axes, kept, strict=True):
            ax.xaxis.set_major_formatter(fx)
            ax.yaxis.set_major_formatter(fy)
        lay["room"] = room


    @staticmethod
    def _layout(n_inputs: int, n_outputs: int) -> dict:
        rows = n_inputs + n_outputs
        fig = _figure(7.0, 1.1 * rows + 0.9)
        gs = fig.add_gridspec(rows, 2, width_ratios=(2.3, 1.0))
        axes: list[Axes] = []
        for i in range(rows):
            axes.append(fig.add_subplot(gs[i, 0], sharex=axes[0] if axes else None))
        lines_in = [(ax.plot([], [], color="#444444", lw=0.9)[0],
                     ax.plot([], [], color=PLANT, lw=0.8, alpha=0.7)[0])
                    for ax in axes[:n_inputs]]
        lines_out = []
        for ax in axes[n_inputs:]:
            lines_out.append(ax.plot([], [], lw=1.0)[0])
            ax.axhline(0.0, color="#bbbbbb", lw=0.6)
        for ax in axes[:-1]:
            ax.tick_params(labelbottom=False)
        for ax in axes:
            _sparse_ticks(ax)
        axes[-1].set_xlabel("time [s]", fontsize=TEXT_PT)
        track = fig.add_subplot(gs[:, 1])
        ref = track.plot([], [], color="#999999", lw=1.0, ls="--", label="reference")[0]
        ship = track.plot([], [], lw=1.2, label="plant")[0]
        _sparse_ticks(track)
        track.xaxis.set_major_locator(MaxNLocator(3))  # a narrow panel: 3 ticks stay apart
        track.set_title("trajectory", fontsize=TITLE_PT)
        legend = track.legend(fontsize=TEXT_PT, loc="lower left")
        return {"fig": fig, "axes": axes, "input_axes": axes[:n_inputs],
                "output_axes": axes[n_inputs:], "input_lines": lines_in,
                "output_lines": lines_out, "track_axes": track, "track_lines": (ref, ship),
                "track_legend": legend, "extras": []}


# ----------------------------------------------------------------- models

_POLE_STYLE = {"integrator": ("x", PLANT), "stable": ("o", ACCEPTED),
               "unstable": ("s", REJECTED)}


def pole_map_figure(poles: dict) -> Figure:
    """The poles in the z-plane with the unit circle, and a close-up around z = 1."""
    fig = _figure(7.0, 3.4)
    re, im = np.asarray(poles["real"]), np.asarray(poles["imag"])
    classes = poles["classes"]
    for k, ax in enumerate((fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2))):
        ax.add_patch(Circle((0, 0), 1.0, fill=False, color="#888888", lw=0.8))
        ax.axhline(0, color="#cccccc", lw=0.5)
        ax.axvline(0, color="#cccccc", lw=0.5)
        for cls, (marker, colour) in _POLE_STYLE.items():
            sel = [i for i, c in enumerate(classes) if c == cls]
            if sel:
                ax.scatter(re[sel], im[sel], marker=marker, color=colour, s=36,
                           label=f"{cls} ({len(sel)})", zorder=3,
                           facecolors="none" if marker == "o" else colour)
        if k == 0:
            ax.set_xlim(-1.15, 1.15)
            ax.set_ylim(-1.15, 1.15)
            ax.set_aspect("equal")
            ax.set_title("poles and the unit circle", fontsize=TITLE_PT)
            ax.legend(fontsize=TEXT_PT, loc="lower left")
        else:
            lo = min(float(re.min()) if re.size else 0.9, 0.9)
            half = max(1.02 - lo, float(np.max(np.abs(im))) if im.size else 0.0, 0.02) * 1.1
            ax.set_xlim(1.0 - half, 1.0 + 0.25 * half)
            ax.set_ylim(-0.6 * half, 0.6 * half)
            ax.set_title(f"near z = 1 (spectral radius {poles['spectral_radius']:.4f})",
                         fontsize=TITLE_PT)
        ax.xaxis.set_major_locator(MaxNLocator(5))  # 9-pt labels of 0.975 and the like apart
        ax.set_xlabel("Re z", fontsize=TEXT_PT)
        ax.set_ylabel("Im z", fontsize=TEXT_PT)
        ax.tick_params(labelsize=TEXT_PT)
    return fig


def held_steps_figure(steps: list[dict]) -> Figure | None:
    """Held steps (+- the typical deviation) of each channel: plant solid, model dashed,
    per output the channel drives."""
    if not steps:
        return None
    cols = max(len(s["outputs"]) for s in steps)
    fig = _figure(2.4 * cols + 0.4, 2.2 * len(steps) + 0.3)
    for i, s in enumerate(steps):
        for j, (o, unit) in enumerate(zip(s["outputs"], s["output_units"], strict=True)):
            ax = fig.add_subplot(len(steps), cols, i * cols + j + 1)
            for r in s["responses"]:
                sign = "+" if r["amplitude"] > 0 else "-"
                ax.plot(r["t_plant_s"], r["plant"][:, j], color=PLANT, lw=1.1,
                        ls="-" if sign == "+" else "-.", label=f"plant {sign}")
                ax.plot(r["t_model_s"], r["model"][:, j], color=MODEL, lw=1.1, ls="--",
                        label=f"model {sign}")
            amp = abs(s["responses"][0]["amplitude"])
            step_unit = "" if s["unit"] in ("", "-") else f" {s['unit']}"
            ax.set_title(_text(f"step of {s['channel']} ±{amp:g}{step_unit}: {o}"),
                         fontsize=TEXT_PT)
            ax.set_ylabel(_label(o, unit), fontsize=TEXT_PT)
            ax.set_xlabel("time [s]", fontsize=TEXT_PT)
            _sparse_ticks(ax)
            if i == 0 and j == 0:
                ax.legend(fontsize=TEXT_PT, loc="best")
    return fig


def bode_magnitude_figure(bode: dict, input_names, output_names, excited) -> Figure:
    """Magnitude of the frequency response per input-output pair [dB] against frequency
    [rad/s] up to the Nyquist frequency."""
    p, m = len(output_names), len(input_names)
    fig = _figure(2.5 * m + 0.9, 1.6 * p + 0.6)
    w = bode["omega_rad_s"]
    db = np.asarray(bode["magnitude_db"])
    for i in range(p):
        for j in range(m):
            ax = fig.add_subplot(p, m, i * m + j + 1)
            y = db[i, j]
            if excited[i] and np.any(np.isfinite(y)):
                ax.semilogx(w, np.where(np.isfinite(y), y, np.nan), color=PLANT, lw=1.0)
                ax.xaxis.set_minor_locator(NullLocator())
                ax.yaxis.set_major_locator(MaxNLocator(4))
                ax.grid(True, lw=0.3, color="#dddddd")
                ax.tick_params(labelsize=TEXT_PT)
            else:  # no path from this input to this output
                ax.set_xticks([])
                ax.set_yticks([])
                ax.text(0.5, 0.5, "not excited" if not excited[i] else "no response",
                        transform=ax.transAxes, ha="center", va="center", fontsize=TEXT_PT,
                        color=QUIET)
            if i == 0:
                ax.set_title(_text(f"from {input_names[j]}"), fontsize=TEXT_PT)
            if j == 0:
                ax.set_ylabel(_text(f"{output_names[i]} [dB]"), fontsize=TEXT_PT)
            if i == p - 1:
                ax.set_xlabel("frequency [rad/s]", fontsize=TEXT_PT)
    return fig


# ----------------------------------------------------------------- MPC

def _at_least(ax, which: str, half: float) -> None:
    """Show at least +- ``half`` on an axis: a quiet signal is not blown up to its rounding
    noise."""
    lo, hi = ax.get_ylim() if which == "y" else ax.get_xlim()
    lim = (min(lo, -half), max(hi, half))
    ax.set_ylim(*lim) if which == "y" else ax.set_xlim(*lim)


def mpc_run_figure(run: dict) -> Figure:
    """One closed-loop run: the plant's track and the reference point's (in the ship's
    UNREP scenarios the supply ship's), the plant seen from the station point, tracking
    errors with the settling band, the commands with their limits, and the QP solve
    times."""
    s = run["series"]
    outs = run["outputs"]
    lims = run["limits"]
    rows = max(len(outs), len(lims) + 1) + 1
    fig = _figure(7.0, 1.3 * rows + 0.6)
    gs = fig.add_gridspec(rows, 2)
    t = s["t_s"]
    dev, ref = np.asarray(s["deviations"]), np.asarray(s["reference"])
    ax = fig.add_subplot(gs[0, 0])
    ax.plot(s["supply_x_m"], np.zeros_like(s["supply_x_m"]), color="#999999", lw=1.0,
            ls="--", label="station point (the reference)")
    ax.plot(s["ship_x_m"], s["ship_y_m"], color=PLANT, lw=1.0, label="plant")
    ax.set_xlabel(_text(f"along the reference's track [{outs[0]['unit']}]"),
                  fontsize=TEXT_PT)
    ax.set_ylabel(_text(f"across [{outs[1]['unit'] if len(outs) > 1 else ''}]"),
                  fontsize=TEXT_PT)
    ax.set_title("tracks (not to scale)", fontsize=TEXT_PT)
    _at_least(ax, "y", 0.5)
    ax.legend(fontsize=TEXT_PT, loc="best")
    ax = fig.add_subplot(gs[0, 1])
    ax.plot(dev[:, 1], dev[:, 0], color=PLANT, lw=0.9, label="plant")
    ax.scatter(ref[:, 1], ref[:, 0], color=MODEL, marker="+", s=40, label="reference",
               zorder=3)
    ax.set_xlabel(_label(outs[1]["name"], outs[1]["unit"]) if len(outs) > 1 else "",
                  fontsize=TEXT_PT)
    ax.set_ylabel(_label(outs[0]["name"], outs[0]["unit"]), fontsize=TEXT_PT)
    ax.set_title("seen from the station point", fontsize=TEXT_PT)
    _at_least(ax, "x", 0.5)
    _at_least(ax, "y", 0.5)
    ax.legend(fontsize=TEXT_PT, loc="best")
    shade = [(e, min(e + run["transient_s"], run["duration_s"])) for e in run["events_s"]]
    for i, o in enumerate(outs):
        ax = fig.add_subplot(gs[1 + i, 0])
        err = dev[:, i] - ref[:, i]
        for a, b in shade:
            ax.axvspan(a, b, color="#eeeeee", lw=0)
        tol = run["tolerance"][o["unit"]]
        ax.axhline(tol, color=LIMIT, ls=":", lw=0.8)
        ax.axhline(-tol, color=LIMIT, ls=":", lw=0.8)
        ax.plot(t, err, color=PLANT, lw=0.9)
        ax.set_ylabel(_text(f"{o['name']} error [{o['unit']}]"), fontsize=TEXT_PT)
        _sparse_ticks(ax)
        if i == len(outs) - 1:
            ax.set_xlabel("time [s] (grey: transients left out of RMS)", fontsize=TEXT_PT)
    tm = s["t_mpc_s"]
    cmd = np.asarray(s["commands"])
    for k, lim in enumerate(lims):
        ax = fig.add_subplot(gs[1 + k, 1])
        ax.step(tm, cmd[:, k], where="post", color=PLANT, lw=0.9)
        for v, colour, ls in ((lim["lower"], LIMIT, "--"), (lim["upper"], LIMIT, "--")):
            ax.axhline(v, color=colour, ls=ls, lw=0.8)
        for v in (lim["actuator_lower"], lim["actuator_upper"]):
            if v not in (lim["lower"], lim["upper"]) and math.isfinite(v):
                ax.axhline(v, color=QUIET, ls=":", lw=0.8)
        ax.set_ylabel(_label(lim["name"], lim["unit"]), fontsize=TEXT_PT)
        _sparse_ticks(ax)
    ax = fig.add_subplot(gs[1 + len(lims), 1])
    ax.plot(tm, s["solve_ms"], color="#555555", lw=0.6)
    ax.set_ylabel("QP [ms]", fontsize=TEXT_PT)
    ax.set_xlabel("time [s]", fontsize=TEXT_PT)
    _sparse_ticks(ax)
    return fig


def acceptance_map(channel: dict) -> bytes | None:
    """:func:`acceptance_map_figure` as PNG."""
    return png(acceptance_map_figure(channel))


def pole_map(poles: dict) -> bytes | None:
    """:func:`pole_map_figure` as PNG."""
    return png(pole_map_figure(poles))


def held_steps(steps: list[dict]) -> bytes | None:
    """:func:`held_steps_figure` as PNG."""
    return png(held_steps_figure(steps))


def bode_magnitude(bode: dict, input_names, output_names, excited) -> bytes | None:
    """:func:`bode_magnitude_figure` as PNG."""
    return png(bode_magnitude_figure(bode, input_names, output_names, excited))


def mpc_run(run: dict) -> bytes | None:
    """:func:`mpc_run_figure` as PNG."""
    return png(mpc_run_figure(run))
