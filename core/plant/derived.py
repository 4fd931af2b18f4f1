"""Channel defaults derived for a plant that declares none: what a channel steps by, observes
and is bounded by, and a first grid, from step runs of the plant itself.

A plant's :meth:`~lim.core.plant.Plant.channel_defaults` may leave out any input (the docs
say they are optional); :func:`lim.core.plant.load_plant` then derives them here, so
``dynamics``, ``design``, ``simulate`` and ``batch`` work on the plant as it is:

step
    a quarter of the room the input's band leaves on its narrower side (the actuator
    limits when it has no band);
observed and constrained
    a step up and down held for :data:`STEP_RUN_S`: an input that moves the plant more
    across the track than along it steers (the heading deviation), else it drives the
    along-track deviation;
not excited
    the outputs whose response is even in the step's sign (or none at all): not driven to
    first order;
grid
    stds of a half and the whole step; change periods from the observed derivative's delay
    up to its settling time (at least two plant steps apart).

The simulation is a plain fixed-step RK4 through the plant's
:meth:`~lim.core.plant.Plant.prepare_commands` and
:meth:`~lim.core.plant.Plant.derivatives` (as the generic simulator's), so this layer needs
no simulator.
"""

from __future__ import annotations

import math

import numpy as np

from lim.core.base.deviations import deviations
from lim.core.plant.info import ChannelInfo
from lim.core.plant.interface import Plant

STEP_RUN_S = 120.0
"""Length [s] of the step runs a derived channel is read from."""

DURATION_S = 200.0
"""Trial length [s] of a derived channel."""


def simulate_rk4(plant: Plant, commands: np.ndarray, dt_s: float) -> np.ndarray:
    """States (N, K+1, n_states) of a plain RK4 from the initial state, commands (N, K, m)."""
    cmd = np.asarray(plant.prepare_commands(np.asarray(commands, dtype=float), dt_s), float)
    n, k_steps = cmd.shape[:2]
    s = np.tile(np.asarray(plant.initial_state(), dtype=float), (n, 1))
    out = np.empty((n, k_steps + 1, s.shape[1]))
    out[:, 0] = s
    f = plant.derivatives
    for k in range(k_steps):
        u = cmd[:, k]
        k1 = f(s, u)
        k2 = f(s + 0.5 * dt_s * k1, u)
        k3 = f(s + 0.5 * dt_s * k2, u)
        k4 = f(s + dt_s * k3, u)
        s = s + dt_s / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        out[:, k + 1] = s
    return out


def deviations_of(plant: Plant, states: np.ndarray, dt_s: float) -> np.ndarray:
    """Output deviations (N, K+1, 3) [position unit, position unit, deg] of states."""
    x, y, psi = (np.asarray(a, dtype=float) for a in plant.pose(states))
    t = np.arange(states.shape[1]) * dt_s
    return deviations(t, x, y, psi, float(plant.operating_point.speed_mps))


def step_of(plant: Plant, name: str) -> float:
    """A quarter of the room input ``name``'s band (else its limits) leaves on its narrower
    side of the operating point (input unit)."""
    inp = plant.info().input(name)
    lo, hi = inp.design_band
    rooms = [r for r in (hi - inp.operating, inp.operating - lo) if math.isfinite(r) and r > 0]
    return 0.25 * min(rooms) if rooms else 1.0


def derive_channel(plant: Plant, name: str, step: float | None = None) -> ChannelInfo:
    """The defaults of input ``name``'s channel, from step runs (module docstring)."""
    info = plant.info()
    dt = float(info.dt_s)
    step = step_of(plant, name) if step is None else float(step)
    k = plant.input_index(name)
    n_steps = max(2, int(round(STEP_RUN_S / dt)))
    cmd = np.tile(plant.operating_inputs(), (2, n_steps, 1))
    cmd[0, :, k] += step
    cmd[1, :, k] -= step
    dev = deviations_of(plant, simulate_rk4(plant, cmd, dt), dt)
    outs = info.output_names
    steers = np.nanmax(np.abs(dev[:, :, 1])) > np.nanmax(np.abs(dev[:, :, 0]))
    observed = outs[2] if steers else outs[0]
    odd = np.abs(dev[0] - dev[1]).max(axis=0) / 2
    size = np.abs(dev).max(axis=(0, 1))
    not_excited = tuple(o for j, o in enumerate(outs) if o != observed
                        and not (odd[j] > 0.05 * size[j] and size[j] > 1e-9))
    rate = np.gradient(dev[0, :, outs.index(observed)], dt)
    periods = _periods(rate, dt)
    return ChannelInfo(name, (0.5 * step, step), periods, DURATION_S, step=step,
                       observed=observed, constrained=observed,
                       dynamics_duration_s=STEP_RUN_S, not_excited=not_excited)


def _periods(rate: np.ndarray, dt_s: float) -> tuple[float, ...]:
    """Change periods [s] from the delay of ``rate`` (12 % of its final value) to its
    settling (within 5 %), three of them, rounded to the plant step."""
    final = float(np.mean(rate[-max(1, rate.size // 50):]))
    t = np.arange(rate.size) * dt_s
    if not math.isfinite(final) or final == 0.0:
        return (2 * dt_s, 10 * dt_s, 50 * dt_s)
    delay = float(t[np.argmax(np.abs(rate) > 0.12 * abs(final))])
    off = np.flatnonzero(np.abs(rate - final) > 0.05 * abs(final))
    settle = float(t[off[-1] + 1]) if off.size and off[-1] + 1 < t.size else delay
    lo = max(delay, 2 * dt_s)
    hi = max(settle, 4 * lo)
    picks = (lo, math.sqrt(lo * hi), hi)
    return tuple(sorted({round(max(round(p / dt_s), 2) * dt_s, 9) for p in picks}))


def with_derived_channels(plant: Plant) -> Plant:
    """``plant`` with the defaults of every channel it does not declare derived (kept on the
    instance, which :meth:`~lim.core.plant.Plant.info` reads)."""
    declared = plant.channel_defaults()
    missing = [n for n in plant.input_names if n not in declared]
    plant.derived_channels = {}
    if missing:
        plant.derived_channels = {n: derive_channel(plant, n) for n in missing}
    return plant
