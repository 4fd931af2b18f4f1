"""Measured trials (sea trials, tank tests) read from CSV.

File format
-----------
A header row of column names, then one row per sample; several trials may share a file,
told apart by the ``trial`` column (a trial's rows must be contiguous). Column names are
matched case-insensitively, extra columns are ignored, blank lines and lines starting with
``#`` are skipped. Decimal point ``.``, comma separated.

Absolute signals (the default):

========  ======  =====================================================
column    unit    meaning
========  ======  =====================================================
trial     text    trial label
t         s       time; strictly increasing with a uniform step per trial
n         \\-      azipod set point (both azipods, coupled)
delta     deg     azipod angle
x, y      m       earth-frame position (x north, y east)
psi       deg     heading from x towards y (wrapped or not)
channel   text    optional: ``n``, ``delta`` or ``both``
========  ======  =====================================================

Deviations (``deviations=True``, ``lim-core import --deviations``): ``trial``, ``t`` [s],
``dn`` [-], ``ddelta`` [deg], ``dx``, ``dy`` [m], ``dpsi`` [deg], optional ``channel``.
For a plant with other inputs the input columns are the plant's input names (or ``d`` + name),
in the plant's units.

Deviations from absolute signals are computed by :func:`lim.core.deviations.deviations`, as
for simulated trials: the reference starts at the trial's first sample and advances at the
operating speed ``u0`` along the initial heading; input deviations subtract the operating
point (default plant: ``n0 = 7``, ``delta0 = 0 deg``). Times are shifted to start at 0.

Channel of a trial: the ``channel`` column when present, else inferred from which input
deviations are ever nonzero (a held step counts): only ``dn`` -> ``n``, only ``ddelta`` ->
``delta``, both -> ``both`` (a trial that never leaves the operating point is an error).

Validation (every error is a :class:`~lim.core.errors.BadInput` naming
``FILE:LINE:COLUMN`` where it applies, and nothing from the file is returned):

* every required column present; every value a finite number;
* at least ``min_samples`` samples per trial; time strictly increasing, every step within
  ``dt_tolerance`` (relative) of the trial's median step;
* inputs within the plant's actuator limits (a ``delta`` column in degrees of the default
  plant lies within +-35: values beyond it are a wrong unit, or a wrong plant);
* heading plausibility, against the track: yaw rate ``|dpsi/dt|`` at most
  ``max_yaw_rate_deg_s`` (default 20 deg/s; a heading in a unit larger than degrees, or
  radians multiplied wrongly, moves implausibly fast), and the heading must agree with the
  course over ground ``chi`` of the track (direction of the displacement over 5 s, where
  the ship makes way at >= 0.3 u0): the median of ``|psi - chi|`` (wrapped, psi averaged
  over the same 5 s) at most 45 deg, and when the course turns by more than 5 deg in a
  trial (5th to 95th percentile range) the heading must turn by between 1/5 and 5 times
  as much. A heading in radians read as degrees fails both (it is about 57
  times too small) unless the ship keeps a course near 0 and never turns, where the
  mistake cannot be seen and also hardly matters. In deviation files the track is rebuilt
  from ``dx, dy`` and the reference, and ``dpsi`` is checked the same way.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lim.core.deviations import deviations as compute_deviations
from lim.core.errors import BadInput
from lim.core.plant import OperatingPoint, Plant, load_plant
from lim.core.trial import CHANNELS, TrialResult

MAX_YAW_RATE_DEG_S = 20.0
"""Fastest plausible heading change of a ship [deg/s]."""

COURSE_MISMATCH_DEG = 45.0
"""Largest plausible median difference between heading and course over ground [deg]."""

TURN_RATIO = 5.0
"""Heading and course turns may differ by at most this factor either way."""

MIN_TURN_DEG = 5.0
"""Course turns smaller than this [deg] are not used to check the heading's unit."""

COURSE_WINDOW_S = 5.0
"""The course over ground is taken from displacements over this time [s]."""

MIN_MAKING_WAY = 0.3
"""Course over ground is used only where the speed over ground is at least this times u0."""


@dataclass
class _Column:
    name: str
    index: int  # 0-based position in the header
    values: list[str]


def read_measured_csv(path: str | Path, plant: Plant | None = None, deviations: bool = False,
                      operating_point: OperatingPoint | None = None, min_samples: int = 50,
                      dt_tolerance: float = 0.01,
                      max_yaw_rate_deg_s: float = MAX_YAW_RATE_DEG_S) -> list[TrialResult]:
    """Read, validate and convert measured trials.

    Parameters
    ----------
    path : str or Path
        The CSV file (format in the module docstring).
    plant : Plant, optional
        Gives the input names, actuator limits and operating point (default plant if omitted).
    deviations : bool
        The file holds deviations (``dn, ddelta, dx, dy, dpsi``) instead of absolute signals.
    operating_point : OperatingPoint, optional
        Overrides the plant's operating point (inputs and speed ``u0`` [m/s]).
    min_samples : int
        Fewest samples a trial may have.
    dt_tolerance : float
        Largest relative difference of a time step from the trial's median step.
    max_yaw_rate_deg_s : float
        Fastest plausible heading change [deg/s].

    Returns
    -------
    list of TrialResult
        In file order; ``source="measured"``, ``spec=None``, ``meta`` with ``file``,
        ``trial`` (label), ``channel``, ``line`` (first data line) and ``operating_point``.

    Raises
    ------
    BadInput
        Anything wrong in the file, as ``FILE:LINE:COLUMN: message``.
    """
    plant = plant or load_plant(None)
    op = operating_point or plant.operating_point
    name = str(path)
    header, rows, lines = _read_rows(path)
    inputs = [("d" + n) if deviations else n for n in plant.input_names]
    outputs = ["dx", "dy", "dpsi"] if deviations else ["x", "y", "psi"]
    cols = _columns(name, header, rows, ["trial", "t", *inputs, *outputs])
    channel_col = _optional_column(header, rows, "channel")
    results = []
    for label, start, stop in list(_trial_blocks(name, cols["trial"], lines)):
        sl = slice(start, stop)
        num = {c: _numbers(name, cols[c], lines, sl) for c in ["t", *inputs, *outputs]}
        results.append(_trial(name, label, lines[sl], num, inputs, outputs, deviations,
                              plant, op, channel_col, sl, min_samples, dt_tolerance,
                              max_yaw_rate_deg_s, header))
    if not results:
        raise BadInput(f"{name}: no data rows")
    return results


def _read_rows(path) -> tuple[list[str], list[list[str]], list[int]]:
    name = str(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = None
            rows, lines = [], []
            for row in reader:
                if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
                    continue
                if header is None:
                    header = [h.strip().lower() for h in row]
                    continue
                if len(row) != len(header):
                    raise BadInput(f"{name}:{reader.line_num}: {len(row)} fields, the header "
                                   f"has {len(header)}")
                rows.append(row)
                lines.append(reader.line_num)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise BadInput(f"{name}: cannot read CSV: {exc}") from None
    if header is None:
        raise BadInput(f"{name}: empty file, expected a header row")
    return header, rows, lines


def _columns(name: str, header: list[str], rows: list[list[str]], required: list[str]
             ) -> dict[str, _Column]:
    out = {}
    for col in required:
        if col not in header:
            raise BadInput(f"{name}:1: missing column {col!r} (header: {', '.join(header)})")
        i = header.index(col)
        out[col] = _Column(col, i, [r[i].strip() for r in rows])
    return out


def _optional_column(header: list[str], rows: list[list[str]], col: str) -> _Column | None:
    if col not in header:
        return None
    i = header.index(col)
    return _Column(col, i, [r[i].strip() for r in rows])


def _trial_blocks(name: str, trial: _Column, lines: list[int]):
    """(label, start, stop) of each trial's contiguous rows."""
    seen: set[str] = set()
    start = 0
    labels = trial.values
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[start]:
            label = labels[start]
            if label == "":
                raise BadInput(f"{name}:{lines[start]}:{trial.index + 1}: empty trial label")
            if label in seen:
                raise BadInput(f"{name}:{lines[start]}:{trial.index + 1}: rows of trial "
                               f"{label!r} are not contiguous")
            seen.add(label)
            yield label, start, i
            start = i


def _numbers(name: str, col: _Column, lines: list[int], sl: slice) -> np.ndarray:
    texts = col.values[sl]
    try:
        values = np.array(texts, dtype=float)
    except ValueError:
        values = None
    if values is not None and np.all(np.isfinite(values)):
        return values
    for k, text in enumerate(texts):
        try:
            ok = math.isfinite(float(text))
        except ValueError:
            ok = False
        if not ok:
            line = lines[sl][k]
            raise BadInput(f"{name}:{line}:{col.index + 1}: {col.name}: not a finite number: "
                           f"{text!r}")
    raise AssertionError("unreachable")  # pragma: no cover


def _trial(name, label, lines, num, inputs, outputs, deviations, plant, op, channel_col, sl,
           min_samples, dt_tolerance, max_yaw_rate, header) -> TrialResult:
    col = {c: header.index(c) + 1 for c in num}
    t = num["t"]
    where = f"{name}:{lines[0]}"
    if len(t) < min_samples:
        raise BadInput(f"{where}:{col['t']}: trial {label!r} has {len(t)} samples, at least "
                       f"{min_samples} needed")
    dt_s = _check_time(name, label, t, lines, col["t"], dt_tolerance)
    u_op = np.array([op.inputs[n] for n in plant.input_names], float)
    values = np.column_stack([num[c] for c in inputs])
    absolute_inputs = values + u_op if deviations else values
    _check_limits(name, label, absolute_inputs, plant, inputs, lines, col)
    du = absolute_inputs - u_op
    ts = t - t[0]
    if deviations:
        dev = np.column_stack([num[c] for c in outputs])
        pose0 = (0.0, 0.0, 0.0)
        x, y, psi_deg = _track_from_deviations(ts, dev, op.speed_mps)
    else:
        x, y, psi_deg = num["x"], num["y"], _unwrap_deg(num["psi"])
        dev = compute_deviations(ts, x, y, np.radians(psi_deg), op.speed_mps)
        pose0 = (float(x[0]), float(y[0]), float(num["psi"][0]))
    _check_heading(where, col[outputs[2]], outputs[2], label, ts, x, y, psi_deg, dt_s,
                   op.speed_mps, max_yaw_rate)
    channel = _channel(name, label, du, plant, channel_col, sl, lines, where)
    return TrialResult(t_s=ts, du=du, dy=dev, pose0=pose0, spec=None, source="measured",
                       meta={"file": name, "trial": label, "channel": channel,
                             "line": lines[0], "dt_s": dt_s,
                             "operating_point": dict(op.inputs, u=op.speed_mps)})


def _check_time(name, label, t, lines, column, tol) -> float:
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        k = bad[0] + 1
        raise BadInput(f"{name}:{lines[k]}:{column}: t: time does not increase in trial "
                       f"{label!r} ({t[k - 1]:g} then {t[k]:g})")
    dt = float(np.median(steps))
    off = np.flatnonzero(np.abs(steps - dt) > tol * dt)
    if off.size:
        k = off[0] + 1
        raise BadInput(f"{name}:{lines[k]}:{column}: t: step {steps[k - 1]:g} s differs from "
                       f"the trial's step {dt:g} s by more than {tol:.0%} (trial {label!r})")
    return dt


def _check_limits(name, label, absolute, plant, inputs, lines, col) -> None:
    for i, c in enumerate(inputs):
        lo, hi = float(plant.input_lower[i]), float(plant.input_upper[i])
        slack = 1e-6 * max(1.0, hi - lo)
        bad = np.flatnonzero((absolute[:, i] < lo - slack) | (absolute[:, i] > hi + slack))
        if bad.size:
            k = bad[0]
            unit = plant.inputs[i].unit
            raise BadInput(f"{name}:{lines[k]}:{col[c]}: {c}: value {absolute[k, i]:g} is "
                           f"outside the actuator range {lo:g}..{hi:g} {unit} of plant "
                           f"{plant.name!r} (wrong unit?) in trial {label!r}")


def _unwrap_deg(psi_deg: np.ndarray) -> np.ndarray:
    return np.degrees(np.unwrap(np.radians(psi_deg)))


def _track_from_deviations(ts, dev, u0):
    """Track and heading in the reference frame, from deviations (initial pose at 0)."""
    return u0 * ts + dev[:, 0], dev[:, 1], dev[:, 2]


def _check_heading(where, column, cname, label, ts, x, y, psi_deg, dt_s, u0, max_rate) -> None:
    rate = np.abs(np.diff(psi_deg)) / dt_s
    if rate.size and rate.max() > max_rate:
        raise BadInput(f"{where}:{column}: {cname}: heading changes at {rate.max():.3g} deg/s "
                       f"(plausible at most {max_rate:g} deg/s): is it in degrees? "
                       f"(trial {label!r})")
    # course over ground from displacements over COURSE_WINDOW_S: position noise averages out
    w = max(1, int(round(COURSE_WINDOW_S / dt_s)))
    if len(ts) <= w:
        return
    ex, ey = x[w:] - x[:-w], y[w:] - y[:-w]
    way = np.hypot(ex, ey) >= MIN_MAKING_WAY * u0 * (ts[w:] - ts[:-w])
    if way.sum() < 2:
        return
    chi = np.degrees(np.unwrap(np.arctan2(ey[way], ex[way])))
    psi = 0.5 * (psi_deg[w:] + psi_deg[:-w])[way]
    gap = np.abs((psi - chi + 180.0) % 360.0 - 180.0)
    if np.median(gap) > COURSE_MISMATCH_DEG:
        raise BadInput(f"{where}:{column}: {cname}: heading differs from the course over "
                       f"ground by {np.median(gap):.3g} deg (median; plausible at most "
                       f"{COURSE_MISMATCH_DEG:g}): is it in degrees? (trial {label!r})")
    course_turn = float(np.subtract(*np.percentile(chi, [95, 5])))
    heading_turn = float(np.subtract(*np.percentile(psi, [95, 5])))
    if course_turn > MIN_TURN_DEG and not (
            course_turn / TURN_RATIO <= heading_turn <= course_turn * TURN_RATIO):
        raise BadInput(f"{where}:{column}: {cname}: heading turns by {heading_turn:.3g} deg "
                       f"while the track turns by {course_turn:.3g} deg: is it in degrees? "
                       f"(trial {label!r})")


def _channel(name, label, du, plant, channel_col, sl, lines, where) -> str:
    if channel_col is not None:
        values = set(channel_col.values[sl])
        if len(values) != 1:
            raise BadInput(f"{where}:{channel_col.index + 1}: channel: trial {label!r} has "
                           f"several channels {sorted(values)}")
        channel = values.pop()
        if channel not in CHANNELS:
            raise BadInput(f"{where}:{channel_col.index + 1}: channel: unknown channel "
                           f"{channel!r} (expected one of {', '.join(CHANNELS)})")
        return channel
    varies = [np.max(np.abs(du[:, i])) > 1e-9 for i in range(du.shape[1])]
    names = plant.input_names
    if sum(varies) >= 2:
        return "both"
    if sum(varies) == 1:
        varied = names[varies.index(True)]
        if varied in CHANNELS:
            return varied
        raise BadInput(f"{where}: trial {label!r}: input {varied!r} is not a channel; give "
                       f"a channel column")
    raise BadInput(f"{where}: trial {label!r}: no input leaves the operating point, the "
                   f"channel cannot be inferred; give a channel column")
