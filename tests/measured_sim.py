"""Measured trials, simulated: a test plan sailed by the plant in a disturbed environment.

Until the lake, the real-ship path (plan -> sail -> import -> screen -> review -> identify ->
model checks) is tested on trials that look like measured ones: :func:`sail` runs each
trial's set points (a test plan, :mod:`lim.core.study.plan`) through the plant in its environment
(a current, wind gusts: plant parameters, e.g. ``Plant.with_parameters``), from a steady run at
the operating point, and logs what a model ship logs: time, the set points, the position
fixes ``x, y`` [m] with white GPS noise and the heading ``psi`` [deg] with white compass
noise, at the logger's rate; optionally the actuator positions the plant reached
(``INPUT_actual``). :func:`write_measured_csv` writes them in the absolute format of
:mod:`lim.core.study.measured`.

Everything is seeded: trial ``k`` of a call draws its noise from
``default_rng([seed, k, NOISE_STREAM])`` and its wind from ``seed * 1000 + k``.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lim.core.base.errors import BadInput
from lim.core.plant import Plant
from lim.core.sim.simulate import simulate_commands

NOISE_STREAM = 7001


@dataclass(frozen=True)
class Logger:
    """What the model ship logs, and how the trial starts.

    Attributes
    ----------
    gps_noise_m : float
        Std of the white noise on each position fix, per axis [m].
    compass_noise_deg : float
        Std of the white noise on the heading [deg].
    sample_s : float
        Logging step [s] (a whole multiple of the simulation step).
    run_in_s : float
        A steady run at the operating point before the plan's sequence starts [s] (a whole
        multiple of ``sample_s``); ``lim-core import --run-in`` takes the reference from it.
    heading_deg : float
        Initial heading (the course the trial is sailed on) [deg].
    actual : bool
        Also log the actuator positions the plant reached (``INPUT_actual`` columns).
    settle_s : float
        Time the plant sails at the operating point in its environment before the log starts
        [s] (not logged): a wind switched on at the start would otherwise still be
        accelerating the ship during the run-in.
    """

    gps_noise_m: float = 0.5
    compass_noise_deg: float = 0.5
    sample_s: float = 1.0
    run_in_s: float = 0.0
    heading_deg: float = 0.0
    actual: bool = False
    settle_s: float = 0.0


@dataclass(frozen=True)
class SailedTrial:
    """One logged trial: times from 0 [s], set points, fixes, heading, actuators."""

    label: str
    t_s: np.ndarray
    setpoints: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    psi_deg: np.ndarray
    actual: np.ndarray | None
    status: str


def _whole(ratio: float, what: str) -> int:
    q = int(round(ratio))
    if q < 1 or abs(ratio - q) > 1e-9 * max(1.0, ratio):
        raise BadInput(f"{what}: must be a whole multiple, got a ratio of {ratio:g}")
    return q


def sail(plant: Plant, trials: Sequence[tuple[str, np.ndarray]], plan_dt_s: float,
         logger: Logger = Logger(), seed: int = 0) -> list[SailedTrial]:
    """Sail each trial's set points with ``plant`` (in its environment) and log them.

    Parameters
    ----------
    plant : Plant
        The plant with its environment (current, wind) set.
    trials : sequence of (label, setpoints)
        ``setpoints`` (K, n_inputs): absolute, each held for ``plan_dt_s``.
    plan_dt_s : float
        Step of the set points [s], a whole multiple of the plant's simulation step.
    logger : Logger
    seed : int

    Returns
    -------
    list of SailedTrial
        In the order of ``trials``; a trial whose simulation diverged has ``status``
        ``"failed"`` (and is not logged past it: its arrays stop there).
    """
    dt = float(plant.info().dt_s)
    hold = _whole(plan_dt_s / dt, "plan_dt_s (a multiple of the plant's step)")
    every = _whole(logger.sample_s / dt, "sample_s (a multiple of the plant's step)")
    run_in = 0 if logger.run_in_s == 0 else _whole(logger.run_in_s / logger.sample_s,
                                                    "run_in_s (a multiple of sample_s)")
    op = plant.operating_inputs()
    out = []
    for k, (label, sp) in enumerate(trials):
        sp = np.asarray(sp, dtype=float)
        cmd = np.repeat(sp, hold, axis=0)
        if run_in:
            cmd = np.concatenate([np.tile(op, (run_in * every, 1)), cmd])
        settle = int(round(logger.settle_s / dt))
        if settle:
            cmd = np.concatenate([np.tile(op, (settle, 1)), cmd])
        n_steps = cmd.shape[0]
        forces = plant.external_forces(seed * 1000 + k, n_steps, dt)
        res = simulate_commands(plant, cmd[None], dt, pose0=(0.0, 0.0, logger.heading_deg),
                                keep_states=True,
                                forces=None if forces is None else forces[None])
        states = res.states[0]
        x, y, psi = (np.asarray(v, dtype=float) for v in plant.pose(states))
        act = plant.actuated(states) if logger.actual else None
        idx = np.arange(settle, n_steps + 1, every)
        last_cmd = np.concatenate([cmd, cmd[-1:]])
        if res.status[0] != "ok":
            alive = np.all(np.isfinite(res.deviations[0]), axis=1)
            idx = idx[alive[idx]]
        rng = np.random.default_rng([seed, k, NOISE_STREAM])
        n = idx.size
        out.append(SailedTrial(
            label=str(label), t_s=(idx - settle) * dt, setpoints=last_cmd[idx],
            x_m=x[idx] + logger.gps_noise_m * rng.standard_normal(n),
            y_m=y[idx] + logger.gps_noise_m * rng.standard_normal(n),
            psi_deg=np.degrees(psi[idx]) + logger.compass_noise_deg * rng.standard_normal(n),
            actual=None if act is None else act[idx], status=res.status[0]))
    return out


def measured_csv_text(sailed: Sequence[SailedTrial], input_names: Sequence[str],
                      channel: str | None = None) -> str:
    """The logged trials as CSV in the absolute format of :mod:`lim.core.study.measured`."""
    buf = io.StringIO()
    names = list(input_names)
    has_actual = any(s.actual is not None for s in sailed)
    header = ["trial", "t", *names, "x", "y", "psi"]
    if has_actual:
        header += [f"{n}_actual" for n in names]
    if channel is not None:
        header.append("channel")
    buf.write(",".join(header) + "\n")
    for s in sailed:
        for i in range(s.t_s.size):
            row = [s.label, f"{s.t_s[i]:.6g}", *(f"{v:.10g}" for v in s.setpoints[i]),
                   f"{s.x_m[i]:.4f}", f"{s.y_m[i]:.4f}", f"{s.psi_deg[i]:.4f}"]
            if has_actual:
                row += [f"{v:.6g}" for v in s.actual[i]]
            if channel is not None:
                row.append(channel)
            buf.write(",".join(row) + "\n")
    return buf.getvalue()


def write_measured_csv(path: str | Path, sailed: Sequence[SailedTrial],
                       input_names: Sequence[str], channel: str | None = None) -> Path:
    """Write :func:`measured_csv_text` to ``path`` (replacing it)."""
    p = Path(path)
    p.write_text(measured_csv_text(sailed, input_names, channel))
    return p



# ----------------------------------------------------------------- the whole path

def environment(plant: Plant, current_mps: float = 0.1, current_direction_deg: float = 30.0,
                gusts: bool = True) -> Plant:
    """``plant`` in a uniform current and, with ``gusts``, the wind of its ``gusts``
    environment preset (:meth:`~lim.core.plant.Plant.environments`; the ship: 0.3 m/s from
    60 deg, Gauss-Markov gusts of 0.1 m/s over 12 s, 9 discrete gusts an hour of up to
    1 m/s). Its own measurement noise is left out: the logger adds GPS and compass noise to
    the absolute signals."""
    params: dict = {}
    if gusts:
        preset = plant.environments().get("gusts")
        if preset is None:
            raise BadInput(f"gusts: plant {plant.name!r} declares no gusts environment")
        params.update(preset["parameters"])
    if current_mps:
        params.update(current_speed_mps=current_mps,
                      current_direction_deg=current_direction_deg)
    return plant.with_parameters(**params) if params else plant


def measured_criteria(plant: Plant, prefilter_s: float = 2.0) -> dict:
    """Screening changes for measured trials (a criteria document merged onto the plant's):
    every criterion sees a ``prefilter_s`` moving average (GPS and compass noise), and the
    limits on outputs a channel is declared not to excite are not checked (under a current,
    wind and position noise they judge the disturbance, not the trial: the ship's channel-n
    limits on dy and dpsi, its channel-delta limit on dx)."""
    info = plant.info()
    doc: dict = {"prefilter_s": float(prefilter_s)}
    for name, ch in info.channels.items():
        for out in ch.not_excited:
            doc.setdefault(name, {})[out] = {"max_abs": math.inf, "oscillates": False}
    return doc


def measured_path(sim_store, meas_store, plant: Plant, disturbed: Plant, channel: str,
                  folder: str | Path, *, logger: Logger = Logger(run_in_s=60.0),
                  seed: int = 0, criteria: dict | None = None,
                  identify_options: dict | None = None,
                  measured_options: dict | None = None, same_order: bool = True) -> dict:
    """The real-ship path on simulated measurements, against the noise-free LIM.

    1. The noise-free LIM: ``channel`` identified from the approved simulated trials of
       ``sim_store`` (``lim-core identify``, ``identify_options``).
    2. The test plan of those trials (:func:`lim.core.study.plan.build_plan`, at the logger's
       step, with its run-in), written as CSV and read back.
    3. Sailed by ``disturbed`` (current, gusts) and logged with GPS and compass noise
       (:func:`sail`), written as a measured CSV in the absolute format.
    4. Imported (:func:`lim.core.study.measured.read_measured_csv`, the reference from the
       run-in), screened with the plant's criteria and ``criteria`` merged onto them, stored
       in ``meas_store``; the trials that pass are approved (the review).
    5. The measured LIM: identified from them (``measured_options``, e.g. ``drift``,
       ``highpass_s``: the high-pass weighted error of
       :func:`lim.core.ident.structured.fit_structured`), with ``same_order`` at the order
       established in simulation (the noise-free LIM's; under GPS and compass noise the
       automatic order's hold-out score cannot see channel delta's second pole pair and
       picks one fewer).
    6. Both LIMs checked on the same clean held-out simulated trials (those the noise-free
       LIM held out; their sailed versions were held out of the measured LIM too).

    Returns
    -------
    dict
        ``channel``, ``plan_trials``, ``imported``, ``passed``, ``approved``, ``outputs`` (the
        fitted ones), ``noise_free`` / ``measured`` (each ``from_rest`` and ``kstep_60``:
        pooled fit per output [%], ``worst_step_error_pct``, ``model_id``), ``gap``
        (noise-free minus measured, points, per check and output), ``checked_on`` (trial
        ids), ``measured_own_checks`` (the measured LIM's checks on its held-out measured
        trials, as ``identify`` reports them).
    """
    from lim.core.ident.checks import check_model
    from lim.core.pipeline.workflow import identify_channel, load_trials
    from lim.core.plant.stored import plant_of
    from lim.core.screening.screen import load_criteria, screen, with_overrides
    from lim.core.study.measured import read_measured_csv
    from lim.core.study.plan import build_plan, plan_setpoints, read_plan, write_plan

    folder = Path(folder)
    ref = identify_channel(sim_store, channel, **(identify_options or {}))
    plan = build_plan(sim_store, channel, dt_s=logger.sample_s, run_in_s=logger.run_in_s)
    plan_file = write_plan(plan, folder / f"plan-{channel}.csv", overwrite=True)
    doc = read_plan(plan_file)
    sailed = sail(disturbed, [(lab, sp) for lab, _, sp in plan_setpoints(doc)],
                  plan.dt_s, Logger(logger.gps_noise_m, logger.compass_noise_deg,
                                    logger.sample_s, 0.0, logger.heading_deg, logger.actual,
                                    logger.settle_s),
                  seed=seed)
    sailed = [s for s in sailed if s.status == "ok"]
    csv_file = write_measured_csv(folder / f"measured-{channel}.csv", sailed,
                                  plant.input_names)
    results = read_measured_csv(csv_file, plant, u0_mps="data", run_in_s=logger.run_in_s)
    info = plant.info()
    config = load_criteria(None, info)
    if criteria:
        config = with_overrides(config, criteria, info, "measured criteria")
    verdicts = [screen(r, config) for r in results]
    meas_store.plants.register(info, None)
    added = meas_store.trials.add(results, verdicts, plant.name, plant.parameter_hash())
    passed = [i for i, v in zip(added.ids, verdicts, strict=True) if v.passed]
    approved = meas_store.decisions.approve_pending(passed, "measured_path")
    options = dict(measured_options or {})
    if same_order and options.get("order") is None:
        options["order"] = ref.model.identification.get("order")
    meas = identify_channel(meas_store, channel, **options)
    held = ref.model.identification["holdout_ids"]
    data = load_trials(sim_store, held)
    calm = plant_of(sim_store, data.plant_hash)
    out: dict = {"channel": channel, "plan_trials": len(plan.trials),
                 "imported": len(results), "passed": len(passed), "approved": len(approved),
                 "checked_on": list(held), "measured_own_checks": meas.model.checks}
    fitted = [o for o, e in zip(info.output_names, ref.model.excited, strict=True) if e]
    out["outputs"] = fitted
    for name, ident in (("noise_free", ref), ("measured", meas)):
        checks = check_model(ident.model, data.trials, data.dt_s, plant=calm)
        steps = [v for ch in (checks.get("steps") or {}).values()
                 for per in ch["max_abs_error_pct"].values() for v in per.values()
                 if v is not None]
        out[name] = {"model_id": ident.model_id, "order": ident.model.order,
                     "from_rest": {o: checks["from_rest"]["pooled"][o] for o in fitted},
                     "kstep_60": {o: checks["kstep"]["60"]["pooled"][o] for o in fitted},
                     "worst_step_error_pct": max(steps) if steps else None,
                     "unstable_poles": checks["poles"]["unstable"]}
    out["gap"] = {k: {o: out["noise_free"][k][o] - out["measured"][k][o] for o in fitted}
                  for k in ("from_rest", "kstep_60")}
    return out
