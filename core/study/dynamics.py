"""Dynamics analysis of a channel: step responses, delay, settling, admissible change periods.

Following the paper (SPEC section 2, step 2), the channel's input is stepped from the
operating point by its typical deviation, up and down, and the derivative of the most
sensitive deviation is observed. What is stepped, observed and constrained is the plant's
declaration of the channel (:class:`lim.core.plant.info.ChannelInfo`: ``step``,
``observed``, ``constrained``, ``dynamics_duration_s``); the built-in ship steps its set point
by 1 and observes d(dx)/dt [m/s], or its pod angle by 2 deg and observes the yaw rate
d(dpsi)/dt [deg/s].

Definitions (per step; the reported value is the larger over the two directions):

final derivative
    ``D = mean`` of the derivative over the last 2 % of the run.
delay
    The first time ``|derivative| > b |D|``, with the band ``b = delay_band`` (default 0.12):
    where the response visibly departs from 0 on a plot scaled to its final value, as the
    paper reads its Figures 6 and 9. 0.12 is chosen so that the default plant gives the
    paper's figures (about 10 s for n, under a second for delta); smaller bands read the
    very start of the surge lag as the delay.
settling time
    The first time after which ``|derivative - D| <= 0.05 |D|`` for the rest of the run
    (95 % of the final derivative reached and kept).

Admissible change period for a std ``s``: shortest = the delay (an input held shorter than
the plant's delay does not excite it); longest = the first time ``|constrained deviation|``
exceeds its limit after a step of ``+s`` and after a step of ``-s`` held from the operating
point, whichever is earlier (the paper's 68 s for the ship's ``n`` at std 1). ``None`` when
the limit is not reached within the run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from lim.core.base.errors import BadInput, LimError
from lim.core.base.resources import check_sweep
from lim.core.plant import Plant
from lim.core.screening.screen import CriteriaConfig, load_criteria
from lim.core.sim.simulate import simulate_commands

DELAY_BAND = 0.12
"""The delay ends when the derivative exceeds this share of its final value."""

SETTLE_FRACTION = 0.05
"""Settled once within this share of the final derivative (95 %)."""


@dataclass(frozen=True)
class PeriodBound:
    """Admissible change period of the input at one std [s]; ``max_period_s`` may be None."""
    std: float
    min_period_s: float
    max_period_s: float | None


@dataclass
class DynamicsResult:
    """Outcome of :func:`analyse_dynamics`.

    Attributes
    ----------
    channel : str
    delay_s, settling_s : float
        Delay and settling time [s] (the larger over the up and down steps).
    steps : tuple of float
        The step sizes analysed, ``(+step, -step)``, input unit.
    t_s : ndarray, shape (K,)
    step_input : ndarray, shape (2, K)
        The channel's input deviation per step (as the simulator commanded it).
    derivative : ndarray, shape (2, K)
        Derivative of the observed deviation, ``derivative_unit``.
    deviation : ndarray, shape (2, K)
        The observed deviation (m or deg).
    observed, derivative_unit, constrained : str
    limit : float
        Limit of the constrained deviation (m or deg).
    band : float
        The delay band as a share of the final derivative.
    final_derivative : tuple of float
        Per step, ``derivative_unit``.
    period_bounds : list of PeriodBound
    notes : list of str
        What the analysis could not settle, in words: no limit of the constrained
        deviation (no longest period), a derivative that does not settle within the run
        (the plant unstable, or the run too short), a std with no admissible period.
    """
    channel: str
    delay_s: float
    settling_s: float
    steps: tuple[float, float]
    t_s: np.ndarray
    step_input: np.ndarray
    derivative: np.ndarray
    deviation: np.ndarray
    observed: str
    derivative_unit: str
    constrained: str
    limit: float
    band: float
    final_derivative: tuple[float, float]
    period_bounds: list[PeriodBound] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        """The JSON document of ``lim-core dynamics`` (without the time series)."""
        return {
            "channel": self.channel, "delay_s": self.delay_s, "settling_s": self.settling_s,
            "steps": list(self.steps), "observed": self.observed,
            "derivative_unit": self.derivative_unit, "constrained": self.constrained,
            "limit": self.limit if math.isfinite(self.limit) else None, "band": self.band,
            "final_derivative": list(self.final_derivative),
            "period_bounds": [vars(b) for b in self.period_bounds],
            "notes": list(self.notes),
        }


def analyse_dynamics(plant: Plant, channel: str, stds: list[float] | None = None,
                     criteria: CriteriaConfig | None = None, step: float | None = None,
                     duration_s: float | None = None, dt_s: float = 0.1,
                     delay_band: float = DELAY_BAND) -> DynamicsResult:
    """Step analysis of one channel and the admissible change period per std.

    Parameters
    ----------
    plant : Plant
        Declares the channel (:meth:`Plant.info`).
    channel : str
        A channel of the plant (the input stepped).
    stds : list of float, optional
        Input stds to bound (input unit); default the channel's declared grid.
    criteria : CriteriaConfig, optional
        Gives the constrained deviation's limit (its ``max_abs`` in the channel); default
        the plant's criteria.
    step : float, optional
        Typical deviation to step by (default: the channel's declaration).
    duration_s : float, optional
        Length of each run [s] (default: the channel's declaration).
    dt_s : float
        Simulation step [s].
    delay_band : float
        Share of the final derivative that ends the delay, in (0, 1).

    Returns
    -------
    DynamicsResult

    Raises
    ------
    BadInput
        Unknown channel, bad numbers. LimError: a step run diverged.

    Examples
    --------
    The ship's surge channel: a delay of about 8 s and the longest change period per std
    that keeps ``dx`` within its limit:

    >>> from lim.core import analyse_dynamics, load_plant
    >>> d = analyse_dynamics(load_plant(None), "n")
    >>> d.delay_s, [(b.std, b.min_period_s) for b in d.period_bounds][:2], d.notes
    (8.1, [(0.6, 8.1), (0.8, 8.1)], [])
    """
    info = plant.info()
    setup = info.channel(channel)
    stds = list(setup.stds if stds is None else stds)
    step = setup.step if step is None else float(step)
    duration_s = setup.dynamics_duration_s if duration_s is None else float(duration_s)
    _check(step, duration_s, dt_s, delay_band, stds)
    criteria = criteria or load_criteria(None, info)
    out_idx = info.output_index(setup.observed)
    con_idx = info.output_index(setup.constrained)
    limit = criteria.channel(channel).outputs[con_idx].max_abs
    sizes = [step, -step] + [s * sign for s in stds for sign in (1.0, -1.0)]
    k_steps = int(round(duration_s / dt_s))
    check_sweep(len(sizes), k_steps + 1, len(plant.inputs), what=f"{duration_s:g} s",
                param="duration_s")
    inp = plant.input_index(channel)
    cmd = np.tile(plant.operating_inputs(), (len(sizes), k_steps, 1))
    cmd[:, :, inp] += np.asarray(sizes)[:, None]
    sim = simulate_commands(plant, cmd, dt_s)
    for s, st, why in zip(sizes, sim.status, sim.reason, strict=True):
        if st != "ok":
            raise LimError(f"dynamics: the step of {s:+g} on {channel} failed: {why}")
    t = sim.t_s
    applied = np.clip(cmd[:, :, inp], plant.input_lower[inp], plant.input_upper[inp])
    du = np.concatenate([applied, applied[:, -1:]], axis=1) - plant.operating_inputs()[inp]
    dev = sim.deviations
    deriv = np.gradient(dev[:2, :, out_idx], dt_s, axis=1)
    finals = _final(deriv)
    delay = max(_delay(t, d, delay_band * abs(f)) for d, f in zip(deriv, finals, strict=True))
    settling = max(_settling(t, d, f) for d, f in zip(deriv, finals, strict=True))
    bounds = []
    for j, s in enumerate(stds):
        holds = [_first_exceed(t, dev[2 + 2 * j + k, :, con_idx], limit) for k in (0, 1)]
        reached = [h for h in holds if h is not None]
        longest = min(reached) if reached else None
        bounds.append(PeriodBound(float(s), delay, longest))
    unit = info.outputs[out_idx].unit + "/s"
    return DynamicsResult(channel, delay, settling, (step, -step), t, du[:2], deriv,
                          dev[:2, :, out_idx], setup.observed, unit, setup.constrained,
                          float(limit), float(delay_band), (float(finals[0]), float(finals[1])),
                          bounds, _notes(setup.constrained, limit, settling, duration_s,
                                         bounds))


def _notes(constrained: str, limit: float, settling_s: float, duration_s: float,
           bounds: list[PeriodBound]) -> list[str]:
    """What the analysis leaves open, in words (:attr:`DynamicsResult.notes`)."""
    notes = []
    if not math.isfinite(limit):
        notes.append(f"no limit of {constrained} in the criteria: the longest change period "
                     "is not bounded (give the limit to bound it)")
    if settling_s >= 0.9 * duration_s:
        notes.append(f"the derivative has not settled after {settling_s:g} of {duration_s:g} s:"
                     " the plant may be unstable (check_plant names the state that diverges)"
                     " or the run too short")
    empty = [b.std for b in bounds if b.max_period_s is not None
             and b.max_period_s < b.min_period_s]
    if empty:
        notes.append(f"no admissible change period for std {', '.join(f'{s:g}' for s in empty)}"
                     f": {constrained} leaves its limit before the response shows (the "
                     "plant unstable, or a std too large)")
    return notes


def _check(step, duration_s, dt_s, delay_band, stds) -> None:
    for name, v in (("step", step), ("duration_s", duration_s), ("dt_s", dt_s)):
        if not (math.isfinite(v) and v > 0):
            raise BadInput(f"must be a finite number > 0, got {v!r}", param=name, value=v)
    if not 0 < delay_band < 1:
        raise BadInput(f"must be in (0, 1), got {delay_band!r}", param="delay_band",
                       value=delay_band)
    if duration_s < 20 * dt_s:
        raise BadInput(f"{duration_s:g} s is too short for the step {dt_s:g} s",
                       param="duration_s", value=duration_s)
    for s in stds:
        if not (math.isfinite(s) and s > 0):
            raise BadInput(f"values must be finite and > 0, got {s!r}", param="stds", value=s)


def _final(deriv: np.ndarray) -> np.ndarray:
    """Mean derivative over the last 2 % of each run, shape (S,)."""
    tail = max(2, deriv.shape[1] // 50)
    return deriv[:, -tail:].mean(axis=1)


def _delay(t: np.ndarray, d: np.ndarray, band: float) -> float:
    out = np.flatnonzero(np.abs(d) > band)
    if out.size == 0:
        raise LimError(f"dynamics: the derivative never left the band {band:g}; the step "
                       f"is too small or the run too short")
    return _time(t[out[0]])


def _settling(t: np.ndarray, d: np.ndarray, final: float) -> float:
    far = np.flatnonzero(np.abs(d - final) > SETTLE_FRACTION * abs(final))
    if far.size == 0:
        return _time(t[0])
    return _time(t[min(far[-1] + 1, t.size - 1)])


def _first_exceed(t: np.ndarray, x: np.ndarray, limit: float) -> float | None:
    over = np.flatnonzero(np.abs(x) > limit)
    return _time(t[over[0]]) if over.size else None


def _time(t: float) -> float:
    """A sample time without float noise from ``k * dt`` (e.g. 9.6, not 9.600000000000001)."""
    return round(float(t), 9)
