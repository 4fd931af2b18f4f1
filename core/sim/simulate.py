"""Batch simulation: fixed-step RK4 over many trials at once, with their deviations.

Two paths compute the same thing:

- the generic numpy RK4 (:func:`rk4_generic`), vectorised over trials, for any
  :class:`~lim.core.plant.Plant` that implements ``derivatives``;
- a plant's compiled fast path (:meth:`~lim.core.plant.Plant.compiled_simulator`), e.g.
  the numba kernel of the default plant, which must agree with the generic path.

Commands are held over each step (zero-order hold, as Simulink's held noise). A trial
that produces NaN or inf or leaves the plant's valid envelope is marked failed with the
reason and its deviations after that instant are NaN; other trials are unaffected.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from lim.core.base.deviations import deviations
from lim.core.base.errors import BadInput
from lim.core.base.signals import design_inputs
from lim.core.base.trial import TrialResult, TrialSpec
from lim.core.plant import Plant, PlantInfo

CHUNK_TRIALS = 256
"""Trials simulated together by :func:`simulate_trials` (bounds memory)."""

STEPS_PER_CALL = 2_000_000
"""At most this many trial-steps per call of a compiled kernel (about 0.3 s here): Ctrl-C is
seen between calls, since a compiled loop cannot be interrupted, so long trials go fewer at
a time."""

NOISE_STREAM = 1000
"""Measurement noise of a trial draws from ``default_rng([seed, NOISE_STREAM])``."""

_CODE_REASON = {1: "state became NaN", 2: "state became infinite"}


@dataclass
class SimOutput:
    """What :func:`simulate_commands` returns.

    Attributes
    ----------
    t_s : ndarray, shape (K+1,)
        Sample times [s], ``k dt_s``.
    deviations : ndarray, shape (N, K+1, 3)
        dx [m], dy [m], dpsi [deg] in the reference frame; NaN after a failure.
    status : list of str, length N
        ``"ok"`` or ``"failed"``.
    reason : list of (str or None), length N
        Why a trial failed (and when), else ``None``.
    states : ndarray, shape (N, K+1, n_states), or None
        Full state history when asked for (``keep_states=True``); names in
        ``plant.states`` (default plant: x, y, psi, u [m/s], v, r [rad/s], n_act,
        delta_act [rad]).
    method : str
        ``"compiled"`` or ``"generic"``.
    """

    t_s: np.ndarray
    deviations: np.ndarray
    status: list[str]
    reason: list[str | None]
    states: np.ndarray | None = None
    method: str = "generic"
    actuated: np.ndarray | None = None
    """(N, K+1, n_inputs): the inputs as the actuators achieved them, when the plant has
    actuator states (:meth:`Plant.actuated`)."""

    @property
    def ok(self) -> np.ndarray:
        """Which trials succeeded, shape (N,) bool."""
        return np.array([s == "ok" for s in self.status], dtype=bool)

    def state(self, plant: Plant, name: str) -> np.ndarray:
        """History of one state by name, shape (N, K+1); needs ``keep_states=True``."""
        if self.states is None:
            raise BadInput("state history not kept: simulate with keep_states=True",
                           param="keep_states")
        names = [v.name for v in plant.states]
        if name not in names:
            raise BadInput(f"plant {plant.name!r} has no state {name!r} "
                           f"(states: {', '.join(names)})", param="name", value=name)
        return self.states[..., names.index(name)]


def _initial_state(plant: Plant, pose0) -> np.ndarray:
    s0 = np.array(plant.initial_state(), dtype=float)
    if pose0 is not None:
        x0, y0, psi0_deg = (float(v) for v in pose0)
        s0 = _with_pose(plant, s0, x0, y0, np.radians(psi0_deg))
    return s0


def _with_pose(plant: Plant, s0: np.ndarray, x0: float, y0: float, psi0: float) -> np.ndarray:
    """Move the initial state to a pose; plants expose their pose states by name."""
    names = [v.name for v in plant.states]
    for key, value in (("x", x0), ("y", y0), ("psi", psi0)):
        if key not in names:
            raise BadInput(f"plant {plant.name!r} has no state {key!r}", param="pose0")
        s0[names.index(key)] = value
    return s0


def _check_commands(plant: Plant, commands: np.ndarray, dt_s: float) -> np.ndarray:
    cmd = np.asarray(commands, dtype=float)
    if cmd.ndim != 3 or cmd.shape[2] != len(plant.inputs):
        raise BadInput(f"expected shape (N, K, {len(plant.inputs)}), got {cmd.shape}",
                       param="commands")
    if not (np.isfinite(dt_s) and dt_s > 0):
        raise BadInput(f"must be a finite number > 0, got {dt_s!r}", param="dt_s", value=dt_s)
    if not np.isfinite(cmd).all():
        raise BadInput("contain NaN or inf", param="commands")
    lo, hi = plant.input_lower, plant.input_upper
    if (cmd < lo).any() or (cmd > hi).any():
        cmd = np.minimum(np.maximum(cmd, lo), hi)
    return cmd


def simulate_commands(plant: Plant, commands: np.ndarray, dt_s: float, pose0=None,
                      keep_states: bool = False, method: str = "auto",
                      forces: np.ndarray | None = None) -> SimOutput:
    """Simulate a batch of trials from their absolute commands.

    Parameters
    ----------
    plant : Plant
    commands : ndarray, shape (N, K, n_inputs)
        Absolute commands in input units; ``commands[:, k]`` is held over
        ``[k dt, (k+1) dt)``. Values outside the actuator limits are clipped.
    dt_s : float
        Step [s].
    pose0 : (x0_m, y0_m, psi0_deg), optional
        Initial pose (default: the plant's initial state, the origin).
    keep_states : bool
        Also return the full state history (memory N (K+1) n_states floats).
    method : {"auto", "compiled", "generic"}
        ``auto`` uses the plant's compiled path when it has one.
    forces : ndarray, shape (N, K, n_force), optional
        External forces held over each step (:meth:`~lim.core.plant.Plant.external_forces`).

    Returns
    -------
    SimOutput
    """
    cmd = plant.prepare_commands(_check_commands(plant, commands, dt_s), dt_s)
    if forces is not None:
        forces = np.asarray(forces, dtype=float)
        if forces.ndim != 3 or forces.shape[:2] != cmd.shape[:2]:
            raise BadInput(f"expected shape ({cmd.shape[0]}, {cmd.shape[1]}, ...), got "
                           f"{forces.shape}", param="forces")
    s0 = _initial_state(plant, pose0)
    u0 = plant.operating_point.speed_mps
    n_steps = cmd.shape[1]
    t_s = np.arange(n_steps + 1) * dt_s
    runner = plant.compiled_simulator() if method in ("auto", "compiled") else None
    if method == "compiled" and runner is None:
        raise BadInput(f"plant {plant.name!r} has no compiled simulator", param="method",
                       value=method)
    if method not in ("auto", "compiled", "generic"):
        raise BadInput(f"expected auto, compiled or generic, got {method!r}", param="method",
                       value=method)
    if runner is not None:
        dev, code, fail_step, fail_state, states, act = runner(cmd, dt_s, s0, u0, keep_states,
                                                               forces)
        status, reason = _statuses(plant, code, fail_step, fail_state, dt_s)
        return SimOutput(t_s, dev, status, reason, states, "compiled", act)
    states, fail_step, why = rk4_generic(plant, cmd, dt_s, s0, forces)
    x, y, psi = plant.pose(states)
    dev = deviations(t_s, x, y, psi, u0)
    act = plant.actuated(states)
    status, reason = [], []
    for i, k in enumerate(fail_step):
        if k < 0:
            status.append("ok")
            reason.append(None)
        else:
            dev[i, k:] = np.nan
            if act is not None:
                act[i, k:] = np.nan
            status.append("failed")
            reason.append(f"{why[i]} at t = {k * dt_s:.6g} s")
    return SimOutput(t_s, dev, status, reason, states if keep_states else None, "generic",
                     act)


def _statuses(plant, code, fail_step, fail_state, dt_s):
    status, reason = [], []
    for i, c in enumerate(code):
        if c == 0:
            status.append("ok")
            reason.append(None)
            continue
        status.append("failed")
        why = _CODE_REASON.get(int(c)) or plant.envelope_reason(fail_state[i])
        reason.append(f"{why} at t = {fail_step[i] * dt_s:.6g} s")
    return status, reason


def rk4_generic(plant: Plant, commands: np.ndarray, dt_s: float, state0: np.ndarray,
                forces: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, list[str | None]]:
    """Fixed-step RK4 of ``plant.derivatives``, vectorised over trials.

    A trial that fails is frozen at its last valid state (so NaN never spreads into
    the batch arithmetic) and reported.

    Parameters
    ----------
    plant : Plant
    commands : ndarray, shape (N, K, n_inputs)
        Absolute commands, within the limits.
    dt_s : float
    state0 : ndarray, shape (n_states,)
    forces : ndarray, shape (N, K, n_force), optional
        External forces, their effect from ``plant.force_derivatives``.

    Returns
    -------
    states : ndarray, shape (N, K+1, n_states)
    fail_step : ndarray of int, shape (N,)
        Sample index of the first invalid state, -1 for trials that stayed valid.
    why : list of (str or None)
        The reason of each failure (``plant.envelope_reason``).
    """
    n_trials, n_steps, _ = commands.shape
    states = np.empty((n_trials, n_steps + 1, state0.size))
    s = np.tile(state0, (n_trials, 1))
    states[:, 0] = s
    alive = np.ones(n_trials, dtype=bool)
    fail_step = np.full(n_trials, -1)
    why: list[str | None] = [None] * n_trials
    try:
        _rk4_loop(plant, commands, dt_s, s, states, alive, fail_step, why, forces)
    except BadInput:
        raise
    except Exception as exc:  # a user plant's bug, named as such
        # chained: the CLI names the plant's reference from the plant's own frames
        raise BadInput(f"{plant.name!r} raised {type(exc).__name__} while simulated: {exc}",
                       param="plant", value=plant.name) from exc
    return states, fail_step, why


def _rk4_loop(plant, commands, h, s, states, alive, fail_step, why, forces=None) -> None:
    """The RK4 steps of :func:`rk4_generic`, filling ``states`` and the failures in place."""
    n_steps = commands.shape[1]
    with np.errstate(all="ignore"):
        for k in range(n_steps):
            c = commands[:, k]
            if forces is None:
                f = plant.derivatives
            else:
                fk = forces[:, k]

                def f(x, c, fk=fk):
                    return plant.derivatives(x, c) + plant.force_derivatives(x, fk)
            k1 = f(s, c)
            k2 = f(s + 0.5 * h * k1, c)
            k3 = f(s + 0.5 * h * k2, c)
            k4 = f(s + h * k3, c)
            new = s + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
            bad = alive & ~plant.valid(new)
            if bad.any():
                for i in np.flatnonzero(bad):
                    fail_step[i] = k + 1
                    why[i] = plant.envelope_reason(new[i])
                alive &= ~bad
            s = np.where(alive[:, None], new, s)
            states[:, k + 1] = s


def check_designs(plant: Plant | PlantInfo, specs: Sequence[TrialSpec]) -> None:
    """Refuse a design whose std is wider than its input's actuator range.

    Designed set points are cut to the actuator limits (or the design band), so a std
    beyond the whole range designs nothing but a square wave between the limits, and a std
    of 1e308 overflows. Checked before a sweep stores its campaign and again here.

    Raises
    ------
    BadInput
        ``param`` ``std``, naming the admissible range.
    """
    if isinstance(plant, PlantInfo):
        limits = {i.name: (i.lower, i.upper, i.unit) for i in plant.inputs}
    else:
        limits = {v.name: (float(plant.input_lower[k]), float(plant.input_upper[k]), v.unit)
                  for k, v in enumerate(plant.inputs)}
    for d in dict.fromkeys(d for spec in specs for d in spec.designs):  # first bad one first
        if d.input not in limits:
            continue  # TrialSpec and the plant's own checks name an unknown input
        lower, upper, unit = limits[d.input]
        unit = "" if unit in ("", "-") else f" {unit}"
        if d.std > upper - lower:
            raise BadInput(f"{d.std:g}{unit} is wider than the actuator range of {d.input}: "
                           f"give a std in [0, {upper - lower:g}]{unit} (limits {lower:g} .. "
                           f"{upper:g})", param="std", value=d.std)


def simulate_trials(plant: Plant, specs: Sequence[TrialSpec], pose0=None,
                    chunk_trials: int = CHUNK_TRIALS, method: str = "auto"
                    ) -> list[TrialResult]:
    """Design, simulate and package trials, in chunks of ``chunk_trials``.

    Trials of different lengths or steps are grouped; each trial's inputs come from its own
    seed (:func:`lim.core.base.signals.design_inputs`), so results never depend on the batch.

    Parameters
    ----------
    plant : Plant
    specs : sequence of TrialSpec
    pose0 : (x0_m, y0_m, psi0_deg), optional
    chunk_trials : int
    method : {"auto", "compiled", "generic"}

    Returns
    -------
    list of TrialResult, in the order of ``specs``

    Examples
    --------
    >>> from lim.core import TrialSpec, load_plant, simulate_trials
    >>> ship = load_plant(None)
    >>> [trial] = simulate_trials(ship, [TrialSpec.single("delta", 2.0, 2.0, 1, 200.0)])
    >>> trial.status, trial.du.shape, trial.dy.shape   # samples x (inputs, deviations)
    ('ok', (2001, 2), (2001, 3))
    """
    if chunk_trials < 1:
        raise BadInput(f"must be >= 1, got {chunk_trials!r}", param="chunk_trials",
                       value=chunk_trials)
    check_designs(plant, specs)
    results: list[TrialResult | None] = [None] * len(specs)
    groups: dict[tuple[int, float], list[int]] = {}
    for i, spec in enumerate(specs):
        groups.setdefault((spec.n_steps, spec.dt_s), []).append(i)
    op = plant.operating_inputs()
    # (x0, y0, psi0): simulate_commands unpacks it as three values
    pose = (cast("tuple[float, float, float]", tuple(float(v) for v in pose0))
            if pose0 is not None else (0.0, 0.0, 0.0))
    for (n_steps, dt_s), members in groups.items():
        chunk = max(1, min(chunk_trials, STEPS_PER_CALL // max(n_steps, 1)))
        for start in range(0, len(members), chunk):
            idx = members[start:start + chunk]
            designed = [design_inputs(plant, specs[i]) for i in idx]
            cmd = np.empty((len(idx), n_steps, op.size))
            for j, (c, _) in enumerate(designed):
                cmd[j] = c[:-1]
            forces = _trial_forces(plant, [specs[i] for i in idx], n_steps, dt_s)
            out = simulate_commands(plant, cmd, dt_s, pose0, method=method, forces=forces)
            noise = np.asarray(plant.measurement_noise_std(), dtype=float)
            for j, i in enumerate(idx):
                dev = out.deviations[j]
                if noise.any():  # seeded by the trial alone, like its inputs
                    rng = np.random.default_rng([specs[i].seed, NOISE_STREAM])
                    dev = dev + noise * rng.standard_normal(dev.shape)
                ua = None if out.actuated is None else out.actuated[j] - op
                results[i] = TrialResult(
                    t_s=out.t_s, du=designed[j][0] - op, dy=dev, pose0=pose,
                    spec=specs[i], clipped_fraction=designed[j][1], status=out.status[j],
                    reason=out.reason[j], ua=ua)
    return results  # type: ignore[return-value]  # every slot filled: specs are grouped


def _trial_forces(plant: Plant, specs: Sequence[TrialSpec], n_steps: int, dt_s: float
                  ) -> np.ndarray | None:
    """Each trial's external forces (its own seed), stacked; ``None`` for a calm plant."""
    series = [plant.external_forces(spec.seed, n_steps, dt_s) for spec in specs]
    if all(f is None for f in series):
        return None
    width = next(f for f in series if f is not None).shape[1]
    return np.stack([np.zeros((n_steps, width)) if f is None else f for f in series])
