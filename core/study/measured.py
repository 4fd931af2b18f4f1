"""Measured trials (sea trials, tank tests) read from CSV.

File format
-----------
A header row of column names, then one row per sample; several trials may share a file,
told apart by the ``trial`` column (a trial's rows must be contiguous). Column names are
matched case-insensitively, extra columns are ignored, blank lines and lines starting with
``#`` are skipped. Decimal point ``.``, comma separated, UTF-8 with or without a byte-order
mark (Excel's "CSV UTF-8"). The file is read as it streams: memory is about 8 bytes per
number, whatever the file's size.

Absolute signals (the default):

========  ======  =====================================================
column    unit    meaning
========  ======  =====================================================
trial     text    trial label
t         s       time; strictly increasing with a uniform step per trial
INPUT     unit    one column per plant input, named and in the unit the plant declares
                  (the built-in ship: ``n`` [-], its azipod set point; ``delta`` [deg],
                  its azipod angle)
x, y      m       earth-frame position (x north, y east)
psi       deg     heading from x towards y (wrapped or not)
channel   text    optional: an input's name (that input varied alone) or ``both``
INPUT_    unit    optional, per input: the position the actuator reached (a logged pod
actual            angle, a measured propeller rate), in the input's unit; identification
                  may use it instead of the set point (the ship's channel delta does)
========  ======  =====================================================

Reference from the data (``u0_mps="data"``, the default of ``lim-core import``): the trial's
mean velocity over ground over its first ``u0_window_s`` (default 10 s) or over its run-in
(``run_in_s``: a steady run at the operating point, then dropped): straight lines fitted by
least squares to ``x``, ``y`` and ``psi`` over that window give the velocity over ground
``(vx, vy)``, the start position and the initial heading at the start of the sequence.
Deviations are then those from a reference run at that velocity, in the frame of that
heading: a uniform current (a constant velocity over ground) is taken out exactly, and the
speed is the measured one rather than the plant's. Its magnitude must match the expected
speed (``u0_mps`` when a number is given, else the operating point's) within
``speed_tolerance`` (default 15 %). 1-Hz GPS with 0.5-m noise measures the speed to about
0.05 m/s over 10 s and 0.004 m/s over a 60-s run-in: use a run-in when positions are
noisy.

Deviations (``deviations=True``, ``lim-core import --deviations``): ``trial``, ``t`` [s],
``d`` + each input's name (the built-in ship: ``dn`` [-], ``ddelta`` [deg]), the plant's output
names (``dx``, ``dy`` [m], ``dpsi`` [deg]), optional ``channel``. For another plant the input
columns are its input names (or ``d`` + name) and its outputs, in its units.

Deviations from absolute signals are computed by :func:`lim.core.base.deviations.deviations`, as
for simulated trials: the reference starts at the trial's first sample and advances at the
operating speed ``u0`` along the initial heading; input deviations subtract the operating
point (default plant: ``n0 = 7``, ``delta0 = 0 deg``). Times are shifted to start at 0.

Channel of a trial: the ``channel`` column when present, else inferred from which input
deviations are ever nonzero (a held step counts): only ``dn`` -> ``n``, only ``ddelta`` ->
``delta``, both -> ``both`` (a trial that never leaves the operating point is an error).

Validation (every error is a :class:`~lim.core.base.errors.BadInput` naming
``FILE:LINE:COLUMN`` where it applies, and nothing from the file is returned):

* every required column present; every value a finite number;
* at least ``min_samples`` samples per trial; time strictly increasing, every step within
  ``dt_tolerance`` (relative) of the trial's median step, and at most
  :data:`MAX_STEP_S` (a step of hours is a wrong time unit or column);
* inputs within the plant's actuator limits (a ``delta`` column in degrees of the default
  plant lies within +-35: values beyond it are a wrong unit, or a wrong plant);
* positions plausible: within :data:`MAX_POSITION_M` of the origin, and a speed over
  ground (over the course window) of at most :data:`MAX_SPEED_FACTOR` times u0, and at
  most :data:`MAX_SPEED_MPS`;
* heading plausibility, against the track: yaw rate ``|dpsi/dt|`` (over
  :data:`YAW_RATE_WINDOW_S`, 1 s, so compass noise logged at 10 Hz is not a turn) at most
  ``max_yaw_rate_deg_s`` (default 20 deg/s; a heading in a unit larger than degrees, or
  radians multiplied wrongly, moves implausibly fast), and the heading must agree with the
  course over ground ``chi`` of the track (direction of the displacement over
  :data:`COURSE_WINDOW_S`, or longer when the fixes are noisy: ``14 sigma / u0`` with the
  position noise ``sigma`` estimated from the track's second differences, so 1-Hz GPS with
  a 1-m error is judged over 13 s; only where the ship makes way at >= 0.3 u0). Three
  readings of the
  column are compared explicitly: as given (degrees), as radians, and with the opposite
  sign (heading measured from y towards x). The median ``|psi - chi|`` (wrapped, psi
  averaged over the same window) of the reading as given must be at most
  ``heading_tolerance_deg`` (default 30 deg; raise it for noisy positions, e.g. 1-Hz GPS
  with a 1-m error, or a strong current), and neither other reading may agree with the
  track markedly better: by more than the course's own scatter (its median absolute
  deviation from a running median) plus 3 deg, and to less than half the mismatch of the
  reading as given. When the course turns by more than 5 deg (5th to 95th percentile
  range) the heading must also turn by between 1/5 and 5 times as much. A heading near 0
  on a straight course cannot tell the three readings apart (the mistake hardly matters
  there), and is accepted. In deviation files the track is rebuilt from ``dx, dy`` and the
  reference, and ``dpsi`` is checked the same way;
* a ``channel`` column must agree with the inputs: a channel-``n`` trial whose other
  inputs leave the operating point (or the reverse) is refused.
"""

from __future__ import annotations

import csv
import math
from array import array
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lim.core.base.deviations import deviations as compute_deviations
from lim.core.base.errors import BadInput, Hint, Source
from lim.core.base.input_file import bounded_lines, data_limit_bytes
from lim.core.base.names import COMBINED
from lim.core.base.trial import TrialResult
from lim.core.plant import OperatingPoint, Plant, load_plant

MAX_YAW_RATE_DEG_S = 20.0
"""Fastest plausible heading change of a ship [deg/s]."""

YAW_RATE_WINDOW_S = 1.0
"""The yaw rate of the plausibility check is taken over this time [s] (or one sample)."""

HEADING_TOLERANCE_DEG = 30.0
"""Default largest median difference between heading and course over ground [deg]."""

TURN_RATIO = 5.0
"""Heading and course turns may differ by at most this factor either way."""

MIN_TURN_DEG = 5.0
"""Course turns smaller than this [deg] are not used to check the heading's unit."""

COURSE_WINDOW_S = 5.0
"""The course over ground is taken from displacements over this time [s]."""

MIN_MAKING_WAY = 0.3
"""Course over ground is used only where the speed over ground is at least this times u0."""

MAX_STEP_S = 10.0
"""Largest plausible sample step of a measured trial [s]."""

MAX_POSITION_M = 1e7
"""Positions farther than this from the origin [m] are not a trial's."""

MAX_SPEED_FACTOR = 10.0
MAX_SPEED_MPS = 30.0
"""Speed over ground at most ``MAX_SPEED_FACTOR * u0`` and at most ``MAX_SPEED_MPS``."""

SPEED_TOLERANCE = 0.15
"""Default largest relative difference between the measured and the expected speed."""

U0_WINDOW_S = 10.0
"""Default window of the measured speed at the start of a trial [s]."""

CHANNEL_INPUT_TOLERANCE = 1e-9
"""An input whose deviation never exceeds this is held at the operating point."""


@dataclass
class _Block:
    """One trial's rows while the file streams: numbers per column, lines, channels seen."""

    label: str
    first_line: int
    columns: dict[str, array]
    lines: array = field(default_factory=lambda: array("q"))
    channels: dict[str, int] = field(default_factory=dict)
    """Channel value -> first line it appears on."""


def read_measured_csv(path: str | Path, plant: Plant | None = None, deviations: bool = False,
                      operating_point: OperatingPoint | None = None, min_samples: int = 50,
                      dt_tolerance: float = 0.01,
                      max_yaw_rate_deg_s: float = MAX_YAW_RATE_DEG_S,
                      heading_tolerance_deg: float = HEADING_TOLERANCE_DEG,
                      u0_mps: float | str | None = None,
                      speed_tolerance: float = SPEED_TOLERANCE,
                      u0_window_s: float = U0_WINDOW_S, run_in_s: float = 0.0,
                      position_noise_m: float | None = None) -> list[TrialResult]:
    """Read, validate and convert measured trials.

    Parameters
    ----------
    path : str or Path
        The CSV file (format in the module docstring).
    plant : Plant, optional
        Gives the input names, actuator limits and operating point (default plant if omitted).
    deviations : bool
        The file holds deviations (``d`` + each input name, and the plant's output names)
        instead of absolute signals.
    operating_point : OperatingPoint, optional
        Overrides the plant's operating point (inputs and speed ``u0`` [m/s]).
    min_samples : int
        Fewest samples a trial may have.
    dt_tolerance : float
        Largest relative difference of a time step from the trial's median step.
    max_yaw_rate_deg_s : float
        Fastest plausible heading change [deg/s].
    heading_tolerance_deg : float
        Largest median difference between heading and course over ground [deg]; raise it
        for noisy positions or a strong current.
    u0_mps : float, "data" or None
        The reference speed [m/s] (absolute files): ``None`` the operating point's (the
        plant's, or ``operating_point``'s), exactly as for simulated trials; a number: that
        speed, along the initial heading; ``"data"``: each trial's own mean velocity over
        ground over its first ``u0_window_s`` (see *Reference from the data* above). With a
        number, or ``"data"``, the measured speed must match the expected one (the number,
        or the operating point's) within ``speed_tolerance``.
    speed_tolerance : float
        Largest relative difference between the measured and the expected speed (> 0).
    u0_window_s : float
        Length of the window the measured speed is taken over [s].
    run_in_s : float
        The first ``run_in_s`` of every trial are a steady run at the operating point (the
        test plan's run-in): the measured velocity is taken over it, and it is dropped from
        the trial (which then starts where the sequence starts, at rest: ``meta``
        ``starts_at_rest``, so identification takes its initial state as zero however noisy
        its first fixes are). 0: none.
    position_noise_m : float, optional
        Std of the position fixes' noise [m] for the heading check's course window
        (default: estimated from the track).

    Returns
    -------
    list of TrialResult
        In file order; ``source="measured"``, ``spec=None``, ``meta`` with ``file``,
        ``trial`` (label), ``channel``, ``line`` (first data line) and ``operating_point``.

    Raises
    ------
    BadInput
        Anything wrong in the file: ``source`` ``FILE:LINE:COLUMN``, ``param`` the column.
    """
    if not (math.isfinite(heading_tolerance_deg) and 0 < heading_tolerance_deg <= 180):
        raise BadInput(f"must be within (0, 180] deg, got {heading_tolerance_deg!r}",
                       param="heading_tolerance_deg", value=heading_tolerance_deg)
    reference = _check_reference_options(u0_mps, speed_tolerance, u0_window_s, run_in_s,
                                         position_noise_m, deviations)
    plant = plant or load_plant(None)
    op = operating_point or plant.operating_point
    name = str(path)
    inputs = [("d" + n) if deviations else n for n in plant.input_names]
    outputs = list(plant.info().output_names) if deviations else ["x", "y", "psi"]
    actual = [c for c in (f"{i}_actual" for i in inputs) if c in _header(name, path)]
    header, blocks = _stream(name, path, ["t", *inputs, *outputs, *actual])
    col = {c: header.index(c) + 1 for c in ["trial", "t", *inputs, *outputs, *actual]}
    channel_col = header.index("channel") + 1 if "channel" in header else None
    limits = _Limits(min_samples, dt_tolerance, max_yaw_rate_deg_s, heading_tolerance_deg,
                     reference, speed_tolerance, run_in_s or u0_window_s, run_in_s,
                     position_noise_m)
    results = [_trial(name, b, inputs, outputs, deviations, plant, op, col, channel_col, limits)
               for b in blocks]
    if not results:
        raise _bad("no data rows", name)
    return results


def _bad(message: str, file: str, line: int | None = None, column: int | None = None,
         param: str | None = None, hint: Hint | None = None) -> BadInput:
    """A fault at ``file:line:column`` of the CSV file, ``param`` its column's name."""
    return BadInput(message, param=param, source=Source(file, line, column), hint=hint)


@dataclass(frozen=True)
class _Limits:
    min_samples: int
    dt_tolerance: float
    max_yaw_rate: float
    heading_tolerance: float
    reference: float | str | None = None
    speed_tolerance: float = 0.15
    window_s: float = 10.0
    run_in_s: float = 0.0
    position_noise_m: float | None = None


def _check_reference_options(u0_mps, speed_tolerance, u0_window_s, run_in_s,
                             position_noise_m, deviations) -> float | str | None:
    if isinstance(u0_mps, str):
        if u0_mps != "data":
            raise BadInput(f"expected a speed [m/s] or 'data', got {u0_mps!r}",
                           param="u0_mps", value=u0_mps)
    elif u0_mps is not None and not (math.isfinite(u0_mps) and u0_mps > 0):
        raise BadInput(f"must be a finite speed > 0 m/s, got {u0_mps!r}", param="u0_mps",
                       value=u0_mps)
    if not (math.isfinite(speed_tolerance) and speed_tolerance > 0):
        raise BadInput(f"must be a finite number > 0, got {speed_tolerance!r}",
                       param="speed_tolerance", value=speed_tolerance)
    if not (math.isfinite(u0_window_s) and u0_window_s > 0):
        raise BadInput(f"must be a finite number > 0 s, got {u0_window_s!r}",
                       param="u0_window_s", value=u0_window_s)
    if not (math.isfinite(run_in_s) and run_in_s >= 0):
        raise BadInput(f"must be a finite number >= 0 s, got {run_in_s!r}", param="run_in_s",
                       value=run_in_s)
    if position_noise_m is not None and not (math.isfinite(position_noise_m)
                                             and position_noise_m >= 0):
        raise BadInput(f"must be a finite number >= 0 m, got {position_noise_m!r}",
                       param="position_noise_m", value=position_noise_m)
    if deviations and (u0_mps is not None or run_in_s):
        which = "run_in_s" if run_in_s else "u0_mps"
        raise BadInput("applies to absolute files only (a deviation file carries its "
                       "reference)", param=which, value=run_in_s or u0_mps)
    return u0_mps


def _header(name: str, path) -> list[str]:
    """The header row's column names (lower case), ``[]`` when there is none."""
    try:
        for row in csv.reader(bounded_lines(path, data_limit_bytes())):
            if row and "".join(row).strip() and not row[0].lstrip().startswith("#"):
                return [h.strip().lower() for h in row]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise _bad(f"cannot read CSV: {exc}", name) from None
    return []


def _stream(name: str, path, numeric: list[str]) -> tuple[list[str], list[_Block]]:
    """Read the file row by row into per-trial number arrays (8 bytes a value)."""
    blocks: list[_Block] = []
    seen: set[str] = set()
    header: list[str] | None = None
    try:
        reader = csv.reader(bounded_lines(path, data_limit_bytes()))
        for row in reader:
            if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
                continue
            if header is None:
                header = [h.strip().lower() for h in row]
                index = _required(name, header, ["trial", *numeric])
                chan_i = header.index("channel") if "channel" in header else None
                continue
            line = reader.line_num
            if len(row) != len(header):
                raise _bad(f"{len(row)} fields, the header has {len(header)}", name, line)
            label = row[index["trial"]].strip()
            if not blocks or label != blocks[-1].label:
                if label == "":
                    raise _bad("empty trial label", name, line, index["trial"] + 1)
                if label in seen:
                    raise _bad(f"rows of trial {label!r} are not contiguous", name, line,
                               index["trial"] + 1)
                seen.add(label)
                blocks.append(_Block(label, line, {c: array("d") for c in numeric}))
            block = blocks[-1]
            for c in numeric:
                block.columns[c].append(_number(name, line, index[c], c, row[index[c]]))
            block.lines.append(line)
            if chan_i is not None:
                block.channels.setdefault(row[chan_i].strip(), line)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise _bad(f"cannot read CSV: {exc}", name) from None
    if header is None:
        raise _bad("empty file, expected a header row", name)
    return header, blocks


def _required(name: str, header: list[str], required: list[str]) -> dict[str, int]:
    for c in required:
        if c not in header:
            raise _bad(f"missing column (header: {', '.join(header)})", name, 1, param=c)
    return {c: header.index(c) for c in required}


def _number(name: str, line: int, index: int, column: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        raise _bad(f"not a finite number: {text.strip()!r}", name, line, index + 1, column)
    return v


def _trial(name, block: _Block, inputs, outputs, deviations, plant, op, col, channel_col,
           limits: _Limits) -> TrialResult:
    num = {c: np.frombuffer(a, dtype=np.float64) for c, a in block.columns.items()}
    lines = np.frombuffer(block.lines, dtype=np.int64)
    label = block.label
    t = num["t"]
    first = block.first_line
    if len(t) < limits.min_samples:
        raise _bad(f"trial {label!r} has {len(t)} samples, at least {limits.min_samples} "
                   "needed", name, first, col["t"])
    dt_s = _check_time(name, label, t, lines, col["t"], limits.dt_tolerance)
    u_op = np.array([op.inputs[n] for n in plant.input_names], float)
    values = np.column_stack([num[c] for c in inputs])
    absolute_inputs = values + u_op if deviations else values
    _check_limits(name, label, absolute_inputs, plant, inputs, lines, col)
    du = absolute_inputs - u_op
    ua = None
    if any(f"{c}_actual" in num for c in inputs):  # the actuators' positions, when logged
        names = [f"{c}_actual" if f"{c}_actual" in num else c for c in inputs]
        achieved = np.column_stack([num[c] for c in names])
        achieved = achieved + u_op if deviations else achieved
        _check_limits(name, label, achieved, plant, names, lines, col)
        ua = achieved - u_op
    ts = t - t[0]
    given = limits.reference if isinstance(limits.reference, float | int) else None
    expected_speed = float(given) if given is not None else op.speed_mps
    u_ref, source, measured = expected_speed, "given" if given is not None else "plant", None
    if deviations:
        dev = np.column_stack([num[c] for c in outputs])
        pose0 = (0.0, 0.0, 0.0)
        x, y, psi_deg = _track_from_deviations(ts, dev, op.speed_mps)
    else:
        x, y, psi_deg = num["x"], num["y"], _unwrap_deg(num["psi"])
    _check_positions(name, label, lines, col, outputs, x, y, ts, dt_s, expected_speed)
    start = 0
    if not deviations:
        start = _run_in_start(name, label, ts, du, lines, col, inputs, limits)
        if limits.reference is not None or limits.run_in_s:
            measured = _measured_velocity(name, label, ts, x, y, psi_deg, start, lines, col,
                                          outputs, limits)
            _check_speed(name, label, measured, expected_speed, source, lines, col, outputs,
                         limits)
        if measured is not None and given is None:  # the reference from the data
            u_ref, source = measured["speed_mps"], "data"
            dev = _deviations_from(ts, x, y, psi_deg, start, measured)
            pose0 = (measured["x0_m"], measured["y0_m"], measured["psi0_deg"])
        else:
            dev = compute_deviations(ts[start:], x[start:], y[start:],
                                     np.radians(psi_deg[start:]), u_ref)
            pose0 = (float(x[start]), float(y[start]), float(num["psi"][start]))
    _check_heading(Source(name, first, col[outputs[2]]), outputs[2], label, ts, x, y,
                   psi_deg, dt_s, u_ref, limits)
    if start:
        ts, du = ts[start:] - ts[start], du[start:]
        ua = None if ua is None else ua[start:]
        if len(ts) < limits.min_samples:
            raise _bad(f"trial {label!r} has {len(ts)} samples after its "
                       f"{limits.run_in_s:g}-s run-in, at least {limits.min_samples} needed",
                       name, first, col["t"])
    channel = _channel(name, label, du, plant, block, channel_col)
    meta = {"file": name, "trial": label, "channel": channel, "line": block.first_line,
            "dt_s": dt_s, "operating_point": dict(op.inputs, u=u_ref),
            "reference": {"u0_mps": u_ref, "source": source, "run_in_s": limits.run_in_s}}
    if start:  # a steady run at the operating point before: the sequence starts at rest
        meta["starts_at_rest"] = True
    if measured is not None:
        meta["reference"].update(measured_speed_mps=measured["speed_mps"],
                                 measured_course_deg=measured["course_deg"],
                                 window_s=measured["window_s"])
    return TrialResult(t_s=ts, du=du, dy=dev, pose0=pose0, spec=None, source="measured",
                       meta=meta, ua=ua)


def _run_in_start(name, label, ts, du, lines, col, inputs, limits: _Limits) -> int:
    """Index of the first sample after the run-in (0 without one); its inputs held."""
    if not limits.run_in_s:
        return 0
    start = int(np.searchsorted(ts, limits.run_in_s - 1e-9 * max(1.0, limits.run_in_s)))
    if start < 3 or start >= len(ts) - 1:
        raise _bad(f"trial {label!r} ({ts[-1]:g} s) cannot hold a run-in of "
                   f"{limits.run_in_s:g} s and a sequence", name, lines[0], col["t"], "t",
                   Hint("run_in_s", "to shorten the run-in", None))
    moved = np.flatnonzero(np.any(np.abs(du[:start]) > CHANNEL_INPUT_TOLERANCE, axis=1))
    if moved.size:
        k = moved[0]
        i = int(np.flatnonzero(np.abs(du[k]) > CHANNEL_INPUT_TOLERANCE)[0])
        raise _bad(f"leaves the operating point at t = {ts[k]:g} s, inside the "
                   f"{limits.run_in_s:g}-s run-in of trial {label!r}", name, lines[k],
                   col[inputs[i]], inputs[i], Hint("run_in_s", "to shorten the run-in", None))
    return start


def _measured_velocity(name, label, ts, x, y, psi_deg, start, lines, col, outputs,
                       limits: _Limits) -> dict:
    """The mean velocity over ground over the run-in (or the first ``window_s``): straight
    lines fitted to ``x``, ``y`` and the heading by least squares, evaluated at the start of
    the sequence."""
    m = start if start else int(np.searchsorted(ts, limits.window_s * (1 + 1e-9),
                                                side="right"))
    if m < 3:
        raise _bad(f"trial {label!r} has {m} samples in its first {limits.window_s:g} s, too "
                   "few to measure its speed", name, lines[0], col["t"], "t",
                   Hint("u0_window_s", "to measure it over a longer window", None))
    tw = ts[:m]
    t0 = ts[start]
    fits = [np.polyfit(tw, v[:m], 1) for v in (x, y, psi_deg)]
    vx, vy = float(fits[0][0]), float(fits[1][0])
    return {"vx_mps": vx, "vy_mps": vy, "speed_mps": math.hypot(vx, vy),
            "course_deg": math.degrees(math.atan2(vy, vx)),
            "x0_m": float(np.polyval(fits[0], t0)), "y0_m": float(np.polyval(fits[1], t0)),
            "psi0_deg": float(np.polyval(fits[2], t0)), "t0_s": float(t0),
            "window_s": float(tw[-1] - tw[0])}


def _check_speed(name, label, measured, expected, source, lines, col, outputs,
                 limits: _Limits) -> None:
    speed = measured["speed_mps"]
    if abs(speed - expected) > limits.speed_tolerance * expected:
        what = "the reference speed given" if source == "given" else \
            "the operating point's speed"
        raise _bad(f"{outputs[0]}, {outputs[1]}: trial {label!r} moves at {speed:.3g} m/s "
                   f"over ground over its first {measured['window_s']:.3g} s, not "
                   f"{expected:.3g} m/s ({what}) within the speed tolerance "
                   f"{limits.speed_tolerance:g}: another operating point, or positions not in "
                   "metres?", name, lines[0], col[outputs[0]],
                   hint=Hint("u0_mps", "to give the reference speed", None))


def _deviations_from(ts, x, y, psi_deg, start, measured) -> np.ndarray:
    """Deviations from the reference run at the measured velocity over ground, in the
    frame of the measured initial heading, from the start of the sequence."""
    t = ts[start:] - measured["t0_s"]
    ex = x[start:] - measured["x0_m"] - measured["vx_mps"] * t
    ey = y[start:] - measured["y0_m"] - measured["vy_mps"] * t
    psi0 = math.radians(measured["psi0_deg"])
    c, s = math.cos(psi0), math.sin(psi0)
    out = np.empty((t.size, 3))
    out[:, 0] = c * ex + s * ey
    out[:, 1] = -s * ex + c * ey
    out[:, 2] = psi_deg[start:] - measured["psi0_deg"]
    return out


def _check_time(name, label, t, lines, column, tol) -> float:
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        k = bad[0] + 1
        raise _bad(f"time does not increase in trial {label!r} ({t[k - 1]:g} then {t[k]:g})",
                   name, lines[k], column, "t")
    dt = float(np.median(steps))
    off = np.flatnonzero(np.abs(steps - dt) > tol * dt)
    if off.size:
        k = off[0] + 1
        raise _bad(f"step {steps[k - 1]:g} s differs from the trial's step {dt:g} s by more "
                   f"than {tol:.0%} (trial {label!r})", name, lines[k], column, "t")
    if dt > MAX_STEP_S:
        raise _bad(f"a step of {dt:g} s is implausible for a manoeuvring trial (at most "
                   f"{MAX_STEP_S:g} s): is t in seconds? (trial {label!r})", name, lines[1],
                   column, "t")
    return dt


def _check_limits(name, label, absolute, plant, inputs, lines, col) -> None:
    for i, c in enumerate(inputs):
        lo, hi = float(plant.input_lower[i]), float(plant.input_upper[i])
        slack = 1e-6 * max(1.0, hi - lo)
        bad = np.flatnonzero((absolute[:, i] < lo - slack) | (absolute[:, i] > hi + slack))
        if bad.size:
            k = bad[0]
            unit = plant.inputs[i].unit
            raise _bad(f"value {absolute[k, i]:g} is outside the actuator range {lo:g}..{hi:g} "
                       f"{unit} of plant {plant.name!r} (wrong unit?) in trial {label!r}",
                       name, lines[k], col[c], c)


def _check_positions(name, label, lines, col, outputs, x, y, ts, dt_s, u0) -> None:
    for c, v in ((outputs[0], x), (outputs[1], y)):
        far = np.flatnonzero(np.abs(v) > MAX_POSITION_M)
        if far.size:
            k = far[0]
            raise _bad(f"{v[k]:g} m is not a position of a trial (more than "
                       f"{MAX_POSITION_M:g} m from the origin; trial {label!r})", name,
                       lines[k], col[c], c)
    w = max(1, int(round(COURSE_WINDOW_S / dt_s)))
    if len(ts) <= w:
        return
    speed = np.hypot(x[w:] - x[:-w], y[w:] - y[:-w]) / (ts[w:] - ts[:-w])
    limit = min(MAX_SPEED_MPS, MAX_SPEED_FACTOR * max(abs(u0), 0.1))
    fast = np.flatnonzero(speed > limit)
    if fast.size:
        k = fast[0] + w
        raise _bad(f"{outputs[0]}, {outputs[1]}: the track moves at {speed[fast[0]]:.3g} m/s "
                   f"(plausible at most {limit:.3g} m/s): are the positions in metres? (trial "
                   f"{label!r})", name, lines[k], col[outputs[0]])


def _unwrap_deg(psi_deg: np.ndarray) -> np.ndarray:
    return np.degrees(np.unwrap(np.radians(psi_deg)))


def _track_from_deviations(ts, dev, u0):
    """Track and heading in the reference frame, from deviations (initial pose at 0)."""
    return u0 * ts + dev[:, 0], dev[:, 1], dev[:, 2]


def _wrapped_gap(a_deg: np.ndarray, b_deg: np.ndarray) -> np.ndarray:
    return np.abs((a_deg - b_deg + 180.0) % 360.0 - 180.0)


def _check_heading(at: Source, cname, label, ts, x, y, psi_deg, dt_s, u0,
                   limits: _Limits) -> None:
    """The heading column ``cname`` (its first cell ``at``) in degrees, from x towards y."""
    # over at least YAW_RATE_WINDOW_S: compass noise at a high logging rate is not a turn
    w = max(1, int(math.ceil(YAW_RATE_WINDOW_S / dt_s - 1e-9)))
    rate = np.abs(psi_deg[w:] - psi_deg[:-w]) / (w * dt_s)
    if rate.size and rate.max() > limits.max_yaw_rate:
        raise BadInput(f"heading changes at {rate.max():.3g} deg/s (plausible at most "
                       f"{limits.max_yaw_rate:g} deg/s): is it in degrees? (trial {label!r})",
                       param=cname, source=at)
    # course over ground from displacements over a window long enough for the position
    # noise to average out: at least COURSE_WINDOW_S, longer for noisy fixes (GPS)
    noise_m = (_position_noise_m(x, y) if limits.position_noise_m is None
               else limits.position_noise_m)
    window_s = max(COURSE_WINDOW_S, 14.0 * noise_m / max(u0, 1e-3))
    w = max(1, int(round(window_s / dt_s)))
    if len(ts) <= 4 * w:
        return
    ex, ey = x[w:] - x[:-w], y[w:] - y[:-w]
    way = np.hypot(ex, ey) >= MIN_MAKING_WAY * u0 * (ts[w:] - ts[:-w])
    if way.sum() < 2:
        return
    chi = np.degrees(np.unwrap(np.arctan2(ey[way], ex[way])))
    psi = 0.5 * (psi_deg[w:] + psi_deg[:-w])[way]
    readings = {"as given": psi, "in radians": np.degrees(psi), "with the opposite sign": -psi}
    gaps = {k: float(np.median(_wrapped_gap(v, chi))) for k, v in readings.items()}
    # how much the course scatters from noise alone [deg]: from the fixes' noise, or the
    # course's own deviation from its running median, whichever is larger
    scatter = max(math.degrees(math.sqrt(2.0) * noise_m / max(u0 * w * dt_s, 1e-9)),
                  _course_scatter(chi))
    given = gaps["as given"]
    reading = min(("in radians", "with the opposite sign"), key=gaps.__getitem__)
    if given - gaps[reading] > scatter + 3.0 and gaps[reading] < 0.5 * given:
        raise BadInput(f"the heading agrees with the course over ground {reading} (median "
                       f"difference {gaps[reading]:.3g} deg) far better than as given "
                       f"({given:.3g} deg): is it in degrees, from x towards y? (trial "
                       f"{label!r})", param=cname, source=at)
    if given > limits.heading_tolerance:
        raise BadInput(f"heading differs from the course over ground by {given:.3g} deg "
                       f"(median; plausible at most {limits.heading_tolerance:g}): is it in "
                       f"degrees? (trial {label!r})", param=cname, source=at,
                       hint=Hint("heading_tolerance_deg", "to allow more", None))
    course_turn = float(np.subtract(*np.percentile(chi, [95, 5])))
    heading_turn = float(np.subtract(*np.percentile(psi, [95, 5])))
    if course_turn > MIN_TURN_DEG + 4.0 * scatter and not (
            course_turn / TURN_RATIO <= heading_turn <= course_turn * TURN_RATIO):
        raise BadInput(f"heading turns by {heading_turn:.3g} deg while the track turns by "
                       f"{course_turn:.3g} deg: is it in degrees? (trial {label!r})",
                       param=cname, source=at)


def _position_noise_m(x: np.ndarray, y: np.ndarray) -> float:
    """Standard deviation of white noise on the position fixes [m], from second differences.

    A ship's track is smooth at the sampling rate: its second differences are noise, of
    standard deviation ``sqrt(6) sigma`` (robust estimate: 1.4826 x the median absolute
    value).
    """
    if x.size < 5:
        return 0.0
    d2 = np.concatenate([np.diff(x, 2), np.diff(y, 2)])
    return float(1.4826 * np.median(np.abs(d2)) / math.sqrt(6.0))


def _course_scatter(chi_deg: np.ndarray, window: int = 9) -> float:
    """Median absolute deviation of the course from its running median [deg]: its noise."""
    if chi_deg.size < window:
        return 0.0
    from scipy.ndimage import median_filter

    smooth = median_filter(chi_deg, size=window, mode="nearest")
    return float(np.median(np.abs(chi_deg - smooth)))


def _channel(name, label, du, plant, block: _Block, channel_col) -> str:
    varies = [bool(np.max(np.abs(du[:, i])) > CHANNEL_INPUT_TOLERANCE)
              for i in range(du.shape[1])]
    names = plant.input_names
    if channel_col is not None:
        if len(block.channels) != 1:
            raise _bad(f"trial {label!r} has several channels {sorted(block.channels)}", name,
                       block.first_line, channel_col, "channel")
        channel, line = next(iter(block.channels.items()))
        known = plant.info().all_channels
        if channel not in known:
            raise _bad(f"unknown channel {channel!r} (expected one of {', '.join(known)})",
                       name, line, channel_col, "channel")
        if channel in names:
            others = [n for n, v in zip(names, varies, strict=True) if v and n != channel]
            if others:
                raise _bad(f"trial {label!r} says {channel!r} but input {others[0]!r} leaves "
                           "the operating point too (a channel varies one input)", name, line,
                           channel_col, "channel")
        return channel
    if sum(varies) >= 2:
        return COMBINED
    if sum(varies) == 1:
        varied = names[varies.index(True)]
        if varied in plant.info().channel_names:
            return varied
        raise _bad(f"trial {label!r}: input {varied!r} is not a channel; give a channel "
                   "column", name, block.first_line)
    raise _bad(f"trial {label!r}: no input leaves the operating point, the channel cannot be "
               "inferred; give a channel column", name, block.first_line)
