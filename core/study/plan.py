"""Test plans for the lake: the input sequences of approved simulated trials.

The paper calls the step from simulation to the model ship "a huge amount of
experimentation"; the method's answer is to sail only sequences that passed in simulation.
:func:`build_plan` takes the approved simulated trials of one channel from a store and
:func:`write_plan` writes them as a test plan, CSV or JSON:

* per trial and sample: the time ``t`` [s] from the start of the trial, the **set point of
  every plant input** (absolute, in the plant's units: the operating point plus the trial's
  command deviation; the built-in ship: ``n`` [-] and ``delta`` [deg]), held from ``t`` until
  the next sample;
* optionally a **run-in** first (``run_in_s``): the operating point held, from which
  ``lim-core import --run-in`` measures the reference run;
* the **expected deviations** of every plant output (the simulated ones: the plant model in
  its simulated environment, from rest at the operating point, deviations as in
  :mod:`lim.core.base.deviations`), and their **envelope**: ``OUTPUT_low`` and ``OUTPUT_high`` =
  the expected deviation minus / plus ``fraction`` times the trial's largest absolute
  expected deviation of that output (default :data:`ENVELOPE_FRACTION`, 25 %). A run on the
  lake that leaves the envelope behaves unlike the simulated plant (a disturbance, a
  fault, a model error): worth a note in the log, not a verdict (screening and review give
  that, after import).

The CSV has ``#`` comment lines first (plant, channel, operating point, units, the envelope's
definition), then the header ``trial, t, INPUT..., channel, OUTPUT, OUTPUT_low,
OUTPUT_high...`` and one row per sample; the trial label is ``plan-<trial id>``. Its
``trial, t`` and input columns are those of a measured file (:mod:`lim.core.study.measured`): the
logged positions and heading go beside them. The JSON holds the same, with the plant's
declaration of inputs and outputs and each trial's design (std, period, seed). Names and
units come from the plant's declaration (:class:`lim.core.plant.info.PlantInfo`) the store
keeps with the trials.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lim.core.base.errors import BadInput, Source
from lim.core.base.input_file import data_limit_bytes, read_bounded_text
from lim.core.base.output_file import check_output, write_atomic
from lim.core.plant import load_plant
from lim.core.plant.info import PlantInfo

ENVELOPE_FRACTION = 0.25
"""Default half-width of the envelope, as a share of the trial's peak |expected deviation|."""

FORMATS = ("csv", "json")

PLAN_FORMAT = "lim-test-plan"
PLAN_VERSION = 1


@dataclass(frozen=True)
class PlanTrial:
    """One trial of a test plan.

    Attributes
    ----------
    trial_id : int
        The simulated trial's id in the store.
    std, period_s : float or None
        Its design (input std in the input's unit, change period [s]).
    seed : int or None
    t_s : ndarray, shape (K,)
        Times [s] from the start.
    setpoints : ndarray, shape (K, n_inputs)
        Absolute set points, in the plant's input order and units.
    expected : ndarray, shape (K, n_outputs)
        Simulated output deviations, in the plant's output units.
    margin : ndarray, shape (n_outputs,)
        Envelope half-width per output (output units).
    """
    trial_id: int
    std: float | None
    period_s: float | None
    seed: int | None
    t_s: np.ndarray
    setpoints: np.ndarray
    expected: np.ndarray
    margin: np.ndarray

    @property
    def label(self) -> str:
        return f"plan-{self.trial_id}"


@dataclass(frozen=True)
class TestPlan:
    """The plan of one channel: the plant's declaration, the envelope rule, the trials."""
    __test__ = False  # not a pytest class

    channel: str
    plant: PlantInfo
    plant_name: str | None
    plant_hash: str | None
    envelope_fraction: float
    dt_s: float
    trials: tuple[PlanTrial, ...]
    run_in_s: float = 0.0

    @property
    def envelope_definition(self) -> str:
        return (f"OUTPUT_low / OUTPUT_high = the expected (simulated) deviation of OUTPUT "
                f"minus / plus {self.envelope_fraction:g} x the trial's largest absolute "
                f"expected deviation of OUTPUT")


def build_plan(store, channel: str, *, envelope_fraction: float = ENVELOPE_FRACTION,
               dt_s: float | None = None, campaign_id: int | None = None,
               run_in_s: float = 0.0) -> TestPlan:
    """The test plan of ``channel`` from its approved simulated trials.

    Parameters
    ----------
    store : a store (``lim.data.Store``; this module never imports it)
    channel : str
        A channel (an input of the plant, or the combined channel).
    envelope_fraction : float
        Envelope half-width as a share of each trial's peak |expected deviation| (> 0).
    dt_s : float, optional
        Sample step of the plan [s], a whole multiple of the trials' step at which every
        set point change falls on a sample; default the trials' step.
    campaign_id : int, optional
        Only the trials of this campaign.
    run_in_s : float
        A steady run at the operating point before each sequence [s] (a whole multiple of
        the plan's step; 0: none): the plan's trials then start with it (set points at the
        operating point, expected deviations 0) and the sequence starts at ``t = run_in_s``.
        ``lim-core import --run-in`` measures the reference run over it and drops it.

    Raises
    ------
    BadInput
        No approved simulated trial of ``channel`` (that finished), trials of several
        plants or steps, a bad ``envelope_fraction`` or ``dt_s``.
    """
    if not (isinstance(envelope_fraction, int | float) and math.isfinite(envelope_fraction)
            and envelope_fraction > 0):
        raise BadInput(f"must be a finite number > 0, got {envelope_fraction!r}",
                       param="envelope_fraction", value=envelope_fraction)
    if not (isinstance(run_in_s, int | float) and math.isfinite(run_in_s) and run_in_s >= 0):
        raise BadInput(f"must be a finite number >= 0 s, got {run_in_s!r}", param="run_in_s",
                       value=run_in_s)
    if dt_s is not None and not (math.isfinite(dt_s) and dt_s > 0):
        raise BadInput(f"must be a finite number > 0, got {dt_s!r}", param="dt_s", value=dt_s)
    where = f" of campaign {campaign_id}" if campaign_id is not None else ""
    rows = store.trials.list(channel=channel, decision="approve", source="simulated",
                             campaign_id=campaign_id)
    rows = [r for r in rows if r["status"] == "ok"]
    if not rows:
        raise BadInput(f"channel {channel} has no approved simulated trials{where} in "
                       f"{store.path} (approve some: lim-core decide ID approve); nothing "
                       f"written", param="channel", value=channel)
    plants = {r["plant_hash"] for r in rows}
    if len(plants) > 1:
        raise BadInput(f"the approved trials of channel {channel}{where} come from "
                       f"{len(plants)} plants ({', '.join(sorted(map(str, plants)))}); "
                       f"choose one campaign (campaign_id)", param="channel", value=channel)
    first = store.trials.get(rows[0]["id"])
    info = store.plants.info(first.plant_hash)
    if info is None:

        info = load_plant(None).info()
    info.check_channel(channel)
    trials = []
    step = None
    for r in rows:
        stored = first if r["id"] == first.id else store.trials.get(r["id"])
        res = stored.result
        t = np.asarray(res.t_s, dtype=float)
        dt = round(float(t[1] - t[0]), 12)
        step = dt if step is None else step
        if dt != step:
            raise BadInput(f"approved trials of channel {channel} have different steps "
                           f"({step:g} s, {dt:g} s in trial {r['id']})", param="channel",
                           value=channel)
        q = _decimation(dt, dt_s)
        du = np.asarray(res.du, dtype=float)
        setpoints = du + np.array([i.operating for i in info.inputs])
        _check_grid(setpoints, t, q, r["id"], dt_s)
        expected = np.asarray(res.dy, dtype=float)
        peak = np.max(np.abs(expected), axis=0)
        t, setpoints, expected = t[::q], setpoints[::q], expected[::q]
        if run_in_s:
            k = _run_in_samples(run_in_s, dt * q)
            step_s = dt * q
            t = np.concatenate([np.arange(k) * step_s, t + k * step_s])
            hold = np.array([i.operating for i in info.inputs])
            setpoints = np.concatenate([np.tile(hold, (k, 1)), setpoints])
            expected = np.concatenate([np.zeros((k, expected.shape[1])), expected])
        trials.append(PlanTrial(int(r["id"]), r.get("std"), r.get("period_s"), r.get("seed"),
                                t, setpoints, expected, float(envelope_fraction) * peak))
    assert step is not None
    return TestPlan(channel, info, first.plant_name, first.plant_hash,
                    float(envelope_fraction), step * _decimation(step, dt_s), tuple(trials),
                    float(run_in_s))


def _run_in_samples(run_in_s: float, step_s: float) -> int:
    k = run_in_s / step_s
    if abs(k - round(k)) > 1e-9 * max(1.0, k):
        raise BadInput(f"{run_in_s:g} s is not a whole multiple of the plan's step "
                       f"{step_s:g} s", param="run_in_s", value=run_in_s)
    return int(round(k))


def _decimation(step_s: float, dt_s: float | None) -> int:
    if dt_s is None:
        return 1
    q = dt_s / step_s
    if abs(q - round(q)) > 1e-9 * max(1.0, q) or round(q) < 1:
        raise BadInput(f"{dt_s:g} s is not a whole multiple of the trials' step {step_s:g} s",
                       param="dt_s", value=dt_s)
    return int(round(q))


def _check_grid(setpoints: np.ndarray, t: np.ndarray, q: int, trial_id: int,
                dt_s: float | None) -> None:
    """Every set point change on a sample of the plan (else a row would hide it)."""
    if q == 1:
        return
    changes = np.flatnonzero(np.any(np.diff(setpoints, axis=0) != 0, axis=1)) + 1
    off = changes[changes % q != 0]
    if off.size:
        raise BadInput(f"trial {trial_id} changes its set points at t = {t[off[0]]:g} s, "
                       f"between samples {dt_s:g} s apart; use a smaller step", param="dt_s",
                       value=dt_s)


# ----------------------------------------------------------------- writing

def plan_document(plan: TestPlan) -> dict:
    """The plan as the JSON document :func:`write_plan` writes."""
    info = plan.plant
    ins, outs = info.inputs, info.outputs
    return {
        "format": PLAN_FORMAT, "version": PLAN_VERSION, "channel": plan.channel,
        "plant": {"name": plan.plant_name or info.name, "hash": plan.plant_hash},
        "operating_point": {**{i.name: i.operating for i in ins}, "u_mps": info.speed_mps},
        "inputs": [{"name": i.name, "unit": i.unit, "operating": i.operating,
                    "lower": i.lower, "upper": i.upper} for i in ins],
        "outputs": [{"name": o.name, "unit": o.unit} for o in outs],
        "dt_s": plan.dt_s, "run_in_s": plan.run_in_s,
        "setpoints": "absolute, in the inputs' units; each held from its time until the next",
        "expected": "simulated deviations from the operating point's reference run "
                    "(from rest, at the operating speed along the initial heading)",
        "envelope": {"fraction": plan.envelope_fraction,
                     "definition": plan.envelope_definition},
        "trials": [{
            "label": tr.label, "trial_id": tr.trial_id, "std": tr.std,
            "period_s": tr.period_s, "seed": tr.seed,
            "duration_s": float(tr.t_s[-1] - tr.t_s[0]),
            "t_s": _rounded(tr.t_s),
            "setpoints": {i.name: _rounded(tr.setpoints[:, k]) for k, i in enumerate(ins)},
            "expected": {o.name: _rounded(tr.expected[:, j]) for j, o in enumerate(outs)},
            "envelope": {o.name: {"margin": float(tr.margin[j]),
                                  "low": _rounded(tr.expected[:, j] - tr.margin[j]),
                                  "high": _rounded(tr.expected[:, j] + tr.margin[j])}
                         for j, o in enumerate(outs)},
        } for tr in plan.trials],
    }


def _rounded(v: np.ndarray) -> list[float]:
    """Ten significant digits: exact for set points, far below any measurement's noise."""
    return [float(f"{x:.10g}") for x in np.asarray(v, dtype=float)]


def plan_csv_text(plan: TestPlan) -> str:
    """The plan as the CSV text :func:`write_plan` writes."""
    info = plan.plant
    ins, outs = info.inputs, info.outputs
    buf = io.StringIO()
    op = ", ".join(f"{i.name} = {i.operating:g} {i.unit}".rstrip() for i in ins)
    units = ", ".join([f"{i.name} [{i.unit or '-'}]" for i in ins]
                      + [f"{o.name} [{o.unit or '-'}]" for o in outs])
    buf.write(f"# {PLAN_FORMAT} {PLAN_VERSION}: channel {plan.channel} of plant "
              f"{plan.plant_name or info.name} ({plan.plant_hash}), {len(plan.trials)} "
              f"approved simulated trials\n")
    buf.write(f"# operating point: {op}, u = {info.speed_mps:g} m/s\n")
    buf.write(f"# units: t [s], {units}\n")
    buf.write("# set points: absolute, each held from its t until the next row; expected: "
              "the simulated deviations\n")
    if plan.run_in_s:
        buf.write(f"# run-in: every trial starts with {plan.run_in_s:g} s at the operating "
                  f"point (import with --run-in {plan.run_in_s:g}); its sequence starts at "
                  f"t = {plan.run_in_s:g} s\n")
    buf.write(f"# envelope: {plan.envelope_definition}\n")
    w = csv.writer(buf, lineterminator="\n")
    header = ["trial", "t", *[i.name for i in ins], "channel"]
    for o in outs:
        header += [o.name, f"{o.name}_low", f"{o.name}_high"]
    w.writerow(header)
    for tr in plan.trials:
        for k in range(tr.t_s.size):
            row = [tr.label, f"{tr.t_s[k]:.10g}", *[f"{v:.10g}" for v in tr.setpoints[k]],
                   plan.channel]
            for j in range(len(outs)):
                e = tr.expected[k, j]
                row += [f"{e:.10g}", f"{e - tr.margin[j]:.10g}", f"{e + tr.margin[j]:.10g}"]
            w.writerow(row)
    return buf.getvalue()


def plan_format(path: str | Path, fmt: str | None = None) -> str:
    """The format of ``path``: ``fmt`` or its suffix; checked against each other.

    Raises
    ------
    BadInput
        Unknown format, a suffix naming another format than ``fmt``, a folder.
    """
    target = Path(path)
    if target.is_dir() or not target.name:
        raise BadInput(f"{str(path)!r} is a directory, give a file name", param="path",
                       value=str(path))
    suffix = target.suffix.lstrip(".").lower()
    chosen = fmt or suffix
    if chosen not in FORMATS:
        raise BadInput(f"unknown format {chosen or '(no suffix)'!r} for {target.name!r} "
                       f"(expected one of {', '.join(FORMATS)}: name the file .csv or .json)",
                       param="fmt" if fmt else "path", value=fmt or str(path))
    if suffix in FORMATS and suffix != chosen:
        raise BadInput(f"{target.name!r} names a .{suffix} file but the format is {chosen}; "
                       f"name it .{chosen}", param="path", value=str(path))
    return chosen


def write_plan(plan: TestPlan, path: str | Path, fmt: str | None = None,
               overwrite: bool = False, protected=()) -> Path:
    """Write ``plan`` as CSV or JSON (format from ``fmt`` or the suffix), atomically.

    Raises
    ------
    BadInput
        See :func:`plan_format`; ``path`` exists and ``overwrite`` is false; ``path`` is
        one of the ``protected`` databases, their ``-wal``/``-shm``, or an SQLite database
        (:func:`lim.core.base.output_file.check_output`); its folder is missing or not writable.
    """
    chosen = plan_format(path, fmt)
    check_output(path, overwrite=overwrite, protected=protected)
    if chosen == "csv":
        data = plan_csv_text(plan).encode()
    else:
        data = json.dumps(plan_document(plan), allow_nan=False).encode()
    return write_atomic(path, lambda f: f.write(data))


def read_plan(path: str | Path) -> dict:
    """A plan written by :func:`write_plan` as its JSON document (either format).

    A CSV plan is read back into the JSON document's shape (``trials`` with ``t_s``,
    ``setpoints``, ``expected``, ``envelope``); the plant's declaration is not in a CSV:
    its ``inputs`` and ``outputs`` are the column names.

    Raises
    ------
    BadInput
        A file that is not a plan.
    """
    p = Path(path)
    try:
        text = read_bounded_text(p, data_limit_bytes(), encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise BadInput(f"cannot read the plan: {exc}", source=Source(str(p))) from None
    if p.suffix.lower() == ".json":
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise BadInput(f"not valid JSON ({exc.msg})",
                           source=Source(str(p), exc.lineno, exc.colno)) from None
        if not isinstance(doc, dict) or doc.get("format") != PLAN_FORMAT:
            raise BadInput(f"not a {PLAN_FORMAT} file", source=Source(str(p)))
        return doc
    return _read_csv_plan(p, text)


def _read_csv_plan(p: Path, text: str) -> dict:
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    if not lines:
        raise BadInput("empty plan", source=Source(str(p)))
    rows = list(csv.reader(lines))
    header = rows[0]
    if header[:2] != ["trial", "t"] or "channel" not in header:
        raise BadInput(f"not a {PLAN_FORMAT} CSV (header {', '.join(header)})",
                       source=Source(str(p), 1))
    ci = header.index("channel")
    inputs = header[2:ci]
    outputs = header[ci + 1::3]
    trials: dict[str, dict] = {}
    for row in rows[1:]:
        tr = trials.setdefault(row[0], {"label": row[0], "t_s": [],
                                        "setpoints": {n: [] for n in inputs},
                                        "expected": {o: [] for o in outputs}})
        tr["t_s"].append(float(row[1]))
        for k, n in enumerate(inputs):
            tr["setpoints"][n].append(float(row[2 + k]))
        for j, o in enumerate(outputs):
            tr["expected"][o].append(float(row[ci + 1 + 3 * j]))
    channel = rows[1][ci] if len(rows) > 1 else None
    return {"format": PLAN_FORMAT, "channel": channel,
            "inputs": [{"name": n} for n in inputs], "outputs": [{"name": o} for o in outputs],
            "trials": list(trials.values())}


def plan_setpoints(doc: dict) -> Sequence[tuple[str, np.ndarray, np.ndarray]]:
    """``(label, t_s, setpoints (K, n_inputs))`` of every trial of a plan document."""
    names = [i["name"] for i in doc["inputs"]]
    return [(tr["label"], np.asarray(tr["t_s"], dtype=float),
             np.column_stack([np.asarray(tr["setpoints"][n], dtype=float) for n in names]))
            for tr in doc["trials"]]
