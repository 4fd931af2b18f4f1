"""Design from dynamics: the grid a channel's trials should use, proposed and ranked.

The paper ends its method with "a procedure which allows for a fast input signal change period
and its standard deviation selection. It involves plant dynamics analysis based on its response
to the input signal deviations for each channel". This module is that procedure, made precise:

1. **Dynamics** (:func:`lim.core.study.dynamics.analyse_dynamics`): the channel's delay and settling
   time from its step responses.
2. **Admissible bound per std, the paper's way** (:func:`switch_bounds`): the input is held at
   ``+s`` for ``T`` seconds and then switched to ``-s`` for another ``T`` (and the mirror
   image, ``-s`` first). The bound is the *latest switch* ``T`` for which every output
   deviation that the channel's criteria limit (a finite ``max_abs``) stays within its limit
   over the whole cycle ``[0, 2T]``: the paper's "preserving the value of dx in the predefined
   limits requires a change of azipod set-points from n = 6 to n = 8 after 68 seconds". The
   outputs keep moving after the switch (the plant's lag), so this is shorter than the first
   time a held step leaves the limit (what :mod:`lim.core.study.dynamics` reports). Found by batched
   bisection to :data:`BOUND_RESOLUTION_S`.
3. **Proposed grid** (:func:`propose_grid`):

   * stds: :data:`STD_LADDER` times the channel's *reference std* (:func:`reference_std`): the
     half-width of the input's design band when it declares one (the paper's "set-points
     should oscillate between 6 and 8" gives the ship's std 1), else the largest std whose
     typical change (``2 sqrt(2) s``, 95 % of the changes between two held values) the
     actuator's declared rate completes within the shortest period (the delay), else the
     channel's declared step; rounded down to :data:`SERIES`;
   * change periods: the values of :data:`SERIES` from the delay (and the identification
     sample time, holds shorter than one sample are averaged away) up to the largest bound,
     and at most a quarter of the trial (:data:`MIN_CHANGES` values a trial);
   * a cell ``(std, period)`` is admissible when ``delay <= period <= bound(std)``; the others
     are listed with the reason and never simulated (periods below the delay are rejected).
   * the *default grid* of a plant (what its :class:`~lim.core.plant.info.ChannelInfo`
     declares, no sweep needed): the periods of :data:`SERIES` (or the plant's own series)
     from the delay to :data:`DEFAULT_PERIOD_SHARE` of the tightest bound
     (:attr:`DesignGrid.default_periods_s`); the ship's channel n gives Table 1's 10, 15, 20,
     30 s, the robot's channels their declared 1, 2, 5, 10 s (``lim.core.plants.robot_design``).
4. **Ranking** (:func:`design_channel`): every admissible cell is simulated with ``seeds``
   seeds (default :data:`DESIGN_SEEDS`) and screened; the cell's *acceptance* (with its
   Wilson 95 % interval) is the share accepted, the share of trials an expert would keep.
   Simulation and screening are cheap (vectorised; only the verdicts are kept), so the
   acceptance gets many seeds: with the 20 seeds a cell of before, 5/20 had the interval
   11-47 % and the ship's 50- and 70-s cells of n (16 and 11 % over 200 seeds) could not be
   told from Table 1's 10-30 s (27-17 %); with 200 seeds the interval is about +-6 points.
   A model is identified from the cell's *first* ``model_trials`` (:data:`MODEL_TRIALS`)
   accepted trials in seed order, *as measured in the plant's design disturbance* (below)
   (:func:`lim.core.ident.identification.identify_channel_model`, structured, a small fixed
   order): the same number of trials for every cell, so the model's fit says what a trial
   of the cell teaches (its excitation of the dynamics, its signal-to-noise), and the
   acceptance, counted once, how many trials it takes to get one. The model is checked
   (:func:`lim.core.ident.checks.check_model`: from rest, poles, held steps against the
   plant; 60 s ahead for the :data:`KSTEP_CELLS` best cells, shown, never ranked on) on one
   common check set: the accepted trials of a second seed block (``first_seed +``
   :data:`CHECK_SEED_OFFSET`, :data:`CHECK_SEEDS` a cell) over every admissible cell, so
   each cell's model is judged on the whole admissible design, not on its own kind of
   trial. The cell's *score* is ``acceptance x fit / 100``, the fit being the worst fitted
   output's pooled from-rest fit [%] (0 when the cell gives no model: fewer than
   :data:`MIN_MODEL_TRIALS` accepted trials, or an identification error); cells are ranked
   by score, then acceptance.

   **Why a disturbance.** The paper's stds are large enough to stand out: a small std's
   response is small beside what else moves the ship (its signal-to-noise), so its data
   teach a model less. On the calm simulated plant nothing but the plant's small
   nonlinearity limits a model, and a model from std 0.3 of the ship's n fits the check set
   as well as one from std 1 (96-97 % each, seed blocks 0, 1000, 5000): the calm fit cannot
   tell stds apart, and the ranking falls to the acceptance, which the shape criteria decide
   alike for every std (about 25 % at 10-20 s). So each accepted trial is simulated again
   with the same input in the plant's *design environment*
   (:meth:`lim.core.plant.Plant.design_environment`, one of its
   :meth:`~lim.core.plant.Plant.environments`; the ship's wind gusts), and the cell's model
   is identified from those outputs, then checked against the *calm* check set and plant
   (the dynamics a LIM should have); the identification takes a constant drift per trial
   as a nuisance there (``drift``, as ``lim-core batch`` does under a mean wind or a current),
   so what is left is the random part, the noise. Acceptance stays the calm screening (the paper's
   criteria on the plant as modelled). The disturbance is seeded by the trial, so the k-th
   trial of every cell meets the same gusts (common random numbers: cells differ by their
   input only). ``environment="calm"`` (or a plant that declares none) ranks on the calm
   fit.

Everything is seeded (trial ``k`` of a cell has seed ``first_seed + k``); the same call gives
the same result. Nothing here prints; progress goes to a callback.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from lim.core.base.errors import BadInput, LimError
from lim.core.base.ports import SweepStore
from lim.core.base.resources import check_sweep
from lim.core.base.trial import MAX_SEED, InputDesign, TrialResult, TrialSpec
from lim.core.base.verdict import Verdict
from lim.core.ident.checks import WINDOW_S, from_rest_fit, held_steps, kstep_fit, pole_report
from lim.core.ident.data import ChannelTrial, model_data
from lim.core.ident.identification import identify_channel_model
from lim.core.ident.model import LimModel
from lim.core.plant import Plant
from lim.core.screening.screen import CriteriaConfig, load_criteria, screen_results
from lim.core.sim.simulate import simulate_commands, simulate_trials
from lim.core.study.design_defaults import DESIGN_SEEDS, MIN_MODEL_TRIALS, MODEL_TRIALS
from lim.core.study.dynamics import analyse_dynamics

SERIES = (1.0, 1.5, 2.0, 3.0, 5.0, 7.0)
"""Nice values per decade for change periods and stds (10, 15, 20, 30, 50, 70, 100 s ...)."""

STD_LADDER = (0.3, 0.6, 0.8, 1.0)
"""Proposed stds as shares of the channel's reference std (:func:`reference_std`)."""

MIN_CHANGES = 4
"""A trial holds at least this many values: the longest proposed period is duration / 4."""

DEFAULT_PERIOD_SHARE = 0.5
"""The default grid's longest period as a share of the tightest admissible bound."""

BOUND_RESOLUTION_S = 0.5
"""Resolution of the latest-switch bound [s]."""

CHECK_SEED_OFFSET = 700_000
"""The common check set's seeds start at ``first_seed`` plus this (never a cell's own)."""

ACCEPTANCE_CHUNK = 100
"""Trials of a cell simulated and screened at once (only verdicts are kept)."""

CHECK_TRIALS_MAX = 60
"""At most this many check trials (evenly chosen from the accepted ones), to stay cheap."""

CHECK_SEEDS = 20
"""Seeds per admissible cell of the common check set (at most ``seeds``): about a quarter
are accepted, so a grid of 3 cells still checks on some 15 trials (with 5 seeds a cell a
3-cell grid of the ship's n checked on 1), and the ship's grids reach :data:`CHECK_TRIALS_MAX`."""

CHECK_HORIZON_S = 60.0
"""The k-step check's horizon [s] (the MPC's longest)."""

KSTEP_CELLS = 15
"""The k-step check is run for this many of the best-ranked cells (it is shown, never ranked
on, and costs as much as the from-rest check)."""

WILSON_Z = 1.959964
"""The Wilson interval's z (95 %)."""


# ---------------------------------------------------------------------- small rules

def _series_values(lo: float, hi: float, series: Sequence[float]) -> list[float]:
    """Every value ``m 10^k`` (``m`` in ``series``) within ``[lo, hi]``, ascending."""
    if not (lo > 0 and hi >= lo and math.isfinite(hi)):
        return []
    out = []
    for k in range(int(math.floor(math.log10(lo))) - 1, int(math.floor(math.log10(hi))) + 2):
        for m in series:
            v = float(f"{m * 10.0 ** k:.6g}")
            if lo - 1e-9 <= v <= hi + 1e-9:
                out.append(v)
    return sorted(set(out))


def series_between(lo: float, hi: float, series: Sequence[float] = SERIES) -> list[float]:
    """The nice values of ``series`` from ``lo`` up to ``hi`` (both included when on it).

    Parameters
    ----------
    lo, hi : float
        Range, in the unit of the values (s for periods); ``lo > 0``.
    series : sequence of float
        Mantissas per decade, e.g. :data:`SERIES` or ``(1, 2, 5)``.

    Returns
    -------
    list of float
        Ascending; empty when the range holds none.
    """
    return _series_values(lo, hi, series)


def nice_floor(x: float, series: Sequence[float] = SERIES) -> float:
    """The largest value of ``series`` (any decade) not above ``x`` (``x`` itself if none)."""
    below = _series_values(x / 100.0, x, series)
    return below[-1] if below else float(x)


def wilson_interval(accepted: int, trials: int, z: float = WILSON_Z) -> tuple[float, float]:
    """Wilson score interval of a share ``accepted / trials`` (0..1; ``(0, 1)`` for none)."""
    if trials <= 0:
        return (0.0, 1.0)
    p = accepted / trials
    den = 1.0 + z * z / trials
    mid = (p + z * z / (2 * trials)) / den
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))


def reference_std(plant: Plant, channel: str, delay_s: float,
                  series: Sequence[float] = SERIES) -> tuple[float, str]:
    """The channel's reference std (input unit) and the rule that gave it.

    The half-width of the input's design band around the operating point (the nearer edge)
    when the input declares a band; else, with a declared rate limit ``r`` [unit/s], the
    largest std whose 95 % change between two held values (``2 sqrt(2) s``) completes within
    the delay: ``r delay / (2 sqrt(2))``; else the channel's declared step. Rounded down to
    ``series``.

    Returns
    -------
    std : float
    rule : str
        ``"band"``, ``"rate"`` or ``"step"``.
    """
    info = plant.info()
    inp = info.input(channel)
    if inp.band is not None:
        half = min(inp.operating - inp.band[0], inp.band[1] - inp.operating)
        if half > 0:
            return nice_floor(half, series), "band"
    if inp.rate_per_s is not None and inp.rate_per_s > 0 and delay_s > 0:
        return nice_floor(inp.rate_per_s * delay_s / (2.0 * math.sqrt(2.0)), series), "rate"
    return nice_floor(info.channel(channel).step, series), "step"


# ---------------------------------------------------------------------- the bound

@dataclass(frozen=True)
class SwitchBound:
    """The admissible change period of one std, the paper's way.

    Attributes
    ----------
    std : float
        Input std (input unit).
    bound_s : float or None
        Latest switch [s] keeping every limited deviation within its limit over a cycle
        ``+s`` for ``T``, ``-s`` for ``T`` (both orders); ``None`` when a held step never
        leaves the limits within the analysis run.
    output : str or None
        The deviation that limits it (first to leave its limit just past the bound).
    limit : float or None
        That deviation's limit (its unit).
    held_s : float or None
        First time a held step of ``+-s`` leaves a limit [s] (the upper end of the search).
    """
    std: float
    bound_s: float | None
    output: str | None
    limit: float | None
    held_s: float | None

    def to_dict(self) -> dict:
        return {"std": self.std, "bound_s": self.bound_s, "output": self.output,
                "limit": self.limit, "held_s": self.held_s}


def _limits(plant: Plant, channel: str, criteria: CriteriaConfig) -> dict[int, float]:
    outs = criteria.channel(channel).outputs
    return {j: float(o.max_abs) for j, o in enumerate(outs) if math.isfinite(o.max_abs)}


def switch_bounds(plant: Plant, channel: str, stds: Sequence[float],
                  criteria: CriteriaConfig | None = None, run_s: float | None = None,
                  dt_s: float = 0.1, resolution_s: float = BOUND_RESOLUTION_S
                  ) -> list[SwitchBound]:
    """The latest-switch bound of each std (module docstring, step 2).

    Parameters
    ----------
    plant : Plant
    channel : str
        A channel of the plant (the input switched).
    stds : sequence of float
        Input stds (input unit), each > 0.
    criteria : CriteriaConfig, optional
        Its ``max_abs`` limits in the channel bound the deviations; default the plant's.
    run_s : float, optional
        Length of the held-step runs [s] (default: the channel's ``dynamics_duration_s``).
    dt_s : float
        Simulation step [s].
    resolution_s : float
        The bisection stops when the bound is known to this [s].

    Returns
    -------
    list of SwitchBound
        In the order of ``stds``.

    Raises
    ------
    BadInput
        No deviation of the channel has a finite ``max_abs`` (nothing bounds a hold).
    LimError
        A step or cycle run diverged.
    """
    info = plant.info()
    setup = info.channel(channel)
    criteria = criteria or load_criteria(None, info)
    limits = _limits(plant, channel, criteria)
    if not limits:
        raise BadInput(f"channel {channel} limits no deviation (no max_abs); nothing bounds "
                       "how long an input may be held", param="criteria")
    run_s = float(setup.dynamics_duration_s if run_s is None else run_s)
    inp = plant.input_index(channel)
    op = plant.operating_inputs()
    stds = [float(s) for s in stds]
    k_run = int(round(run_s / dt_s))

    # held steps +-s: the first time any limited deviation leaves its limit
    cmd = np.tile(op, (2 * len(stds), k_run, 1))
    for j, s in enumerate(stds):
        cmd[2 * j, :, inp] += s
        cmd[2 * j + 1, :, inp] -= s
    sim = simulate_commands(plant, cmd, dt_s)
    _check_runs(sim, channel, "held step")
    held: list[float | None] = []
    worst: dict[int, int] = {}
    for j in range(len(stds)):
        first = [f for f in (_first_over(sim.deviations[2 * j + k], limits, dt_s)
                             for k in (0, 1)) if f is not None]
        held.append(min(first)[0] if first else None)
        if first:
            worst[j] = min(first)[1]

    # bisection on the switch time, every std at once: lo always passes, hi always fails
    brackets = {j: [0.0, h] for j, h in enumerate(held) if h is not None}
    candidates = 16
    while brackets and any(hi - lo > resolution_s for lo, hi in brackets.values()):
        jobs = []
        for j, (lo, hi) in brackets.items():
            if hi - lo <= resolution_s:
                continue
            for t in np.linspace(lo, hi, candidates + 2)[1:-1]:
                t = max(dt_s, round(float(t) / dt_s) * dt_s)
                jobs.append((j, t))
        k_max = int(round(2 * max(t for _, t in jobs) / dt_s)) + 1
        cmd = np.tile(op, (2 * len(jobs), k_max, 1))
        for i, (j, t) in enumerate(jobs):
            ks = int(round(t / dt_s))
            for k, sign in enumerate((1.0, -1.0)):
                cmd[2 * i + k, :ks, inp] += sign * stds[j]
                cmd[2 * i + k, ks:2 * ks, inp] -= sign * stds[j]
        sim = simulate_commands(plant, cmd, dt_s)
        _check_runs(sim, channel, "switch cycle")
        for i, (j, t) in enumerate(jobs):
            ks = int(round(t / dt_s))
            found = [_first_over(sim.deviations[2 * i + k, :2 * ks + 1], limits, dt_s)
                     for k in (0, 1)]
            over = [o for o in found if o is not None]
            lo, hi = brackets[j]
            if over:
                if t < hi:
                    brackets[j] = [lo, t]
                    worst[j] = min(over)[1]
            elif t > lo:
                brackets[j] = [t, hi]
    out = []
    for j, s in enumerate(stds):
        held_s = held[j]
        if held_s is None:
            out.append(SwitchBound(s, None, None, None, None))
            continue
        lo, _ = brackets[j]
        o = worst[j]  # the first limit left just past the bound (or by the held step)
        out.append(SwitchBound(s, _round(lo), info.output_names[o], limits[o],
                               _round(held_s)))
    return out


def _check_runs(sim, channel: str, what: str) -> None:
    for st, why in zip(sim.status, sim.reason, strict=True):
        if st != "ok":
            raise LimError(f"design: a {what} of channel {channel} failed: {why}")


def _first_over(dev: np.ndarray, limits: dict[int, float], dt_s: float
                ) -> tuple[float, int] | None:
    """``(time [s], output index)`` of the first sample beyond a limit, or ``None``."""
    best = None
    for j, lim in limits.items():
        over = np.flatnonzero(np.abs(dev[:, j]) > lim)
        if over.size and (best is None or over[0] < best[0]):
            best = (int(over[0]), j)
    return None if best is None else (_round(best[0] * dt_s), best[1])


def _round(t: float) -> float:
    return round(float(t), 6)


# ---------------------------------------------------------------------- the grid

@dataclass
class DesignCell:
    """One cell of the design grid and, once swept, its figures.

    Attributes
    ----------
    std : float
        Input std (input unit).
    period_s : float
        Change period [s].
    admissible : bool
        ``delay <= period <= bound(std)`` and the trial holds at least :data:`MIN_CHANGES`
        values.
    reason : str or None
        Why not admissible.
    trials, accepted : int
        Trials simulated (failed ones count as not accepted) and accepted by the screening.
    wilson : tuple of float
        Wilson 95 % interval of the acceptance (0..1).
    model : dict or None
        The checks' headline of the cell's model on the common check set: ``order``,
        ``from_rest`` and ``kstep`` (output -> pooled fit [%]), ``worst_step_error_pct``,
        ``max_non_integrator_pole``, ``unstable_poles``; ``None`` without a model.
    fit_pct : float or None
        Worst fitted output's from-rest fit [%] on the check set.
    score : float
        ``acceptance x max(fit, 0) / 100`` (0 without a model).
    rank : int or None
        1 = best; ``None`` for cells not admissible.
    note : str or None
        Why the cell has no model.
    model_seeds : list of int
        Seeds of the accepted trials the cell's model was identified from (its first
        :data:`MODEL_TRIALS`, or ``model_trials``, in seed order).
    """
    std: float
    period_s: float
    admissible: bool = True
    reason: str | None = None
    trials: int = 0
    accepted: int = 0
    wilson: tuple[float, float] = (0.0, 1.0)
    model: dict | None = None
    fit_pct: float | None = None
    score: float = 0.0
    rank: int | None = None
    note: str | None = None
    model_seeds: list[int] = field(default_factory=list)

    @property
    def acceptance(self) -> float:
        """Share of the cell's trials accepted, 0..1."""
        return self.accepted / self.trials if self.trials else 0.0

    def to_dict(self) -> dict:
        return {"std": self.std, "period_s": self.period_s, "admissible": self.admissible,
                "reason": self.reason, "trials": self.trials, "accepted": self.accepted,
                "acceptance": self.acceptance, "wilson": list(self.wilson),
                "model": self.model, "fit_pct": self.fit_pct, "score": self.score,
                "rank": self.rank, "note": self.note, "model_seeds": list(self.model_seeds)}


@dataclass
class DesignGrid:
    """The proposed grid of a channel (module docstring, steps 1-3).

    Attributes
    ----------
    channel : str
    delay_s, settling_s : float
        From the dynamics analysis [s].
    reference_std : float
        Input unit; ``reference_rule`` says how it was found (``band``, ``rate``, ``step``).
    stds : tuple of float
    periods_s : tuple of float
        The grid's columns [s] (the union over stds).
    bounds : list of SwitchBound
        Per std.
    cells : list of DesignCell
        Every (std, period), std first; the admissible ones are swept.
    duration_s : float
        Trial length [s].
    default_periods_s : tuple of float
        A plant's default grid (no sweep): the series from the delay to
        :data:`DEFAULT_PERIOD_SHARE` of the tightest bound [s].
    """
    channel: str
    delay_s: float
    settling_s: float
    reference_std: float
    reference_rule: str
    stds: tuple[float, ...]
    periods_s: tuple[float, ...]
    bounds: list[SwitchBound]
    cells: list[DesignCell]
    duration_s: float
    default_periods_s: tuple[float, ...] = ()
    unit: str = ""

    def bound(self, std: float) -> SwitchBound:
        for b in self.bounds:
            if b.std == std:
                return b
        raise BadInput(f"{std:g} is not in the design grid", param="std", value=std)

    def to_dict(self) -> dict:
        return {"channel": self.channel, "delay_s": self.delay_s,
                "settling_s": self.settling_s, "reference_std": self.reference_std,
                "reference_rule": self.reference_rule, "unit": self.unit,
                "stds": list(self.stds), "periods_s": list(self.periods_s),
                "bounds": [b.to_dict() for b in self.bounds], "duration_s": self.duration_s,
                "default_periods_s": list(self.default_periods_s)}


def propose_grid(plant: Plant, channel: str, stds: Sequence[float] | None = None,
                 periods_s: Sequence[float] | None = None,
                 criteria: CriteriaConfig | None = None, duration_s: float | None = None,
                 dt_s: float = 0.1, ts_s: float = 1.0, series: Sequence[float] = SERIES,
                 default_share: float = DEFAULT_PERIOD_SHARE) -> DesignGrid:
    """The channel's design grid from its dynamics (module docstring, steps 1-3).

    Parameters
    ----------
    plant : Plant
    channel : str
        A channel of the plant.
    stds : sequence of float, optional
        Stds to use (input unit); default :data:`STD_LADDER` x the reference std.
    periods_s : sequence of float, optional
        Periods to consider [s]; default the series between the delay and the bound. Given
        periods below the delay or above a std's bound are kept as cells not admissible.
    criteria : CriteriaConfig, optional
        The limits (default: the plant's criteria).
    duration_s : float, optional
        Trial length [s] (default: the channel's).
    dt_s : float
        Simulation step [s].
    ts_s : float
        Identification sample time [s]: the shortest proposed period is at least this.
    series : sequence of float
        Mantissas of the proposed periods and stds per decade.
    default_share : float
        The default grid's longest period as a share of the tightest bound, in (0, 1].

    Returns
    -------
    DesignGrid

    Raises
    ------
    BadInput
        Unknown channel, bad numbers, a plant whose analysis gives no bound (no limit, or no
        std reaches one within the analysis run).
    LimError
        A step run diverged.
    """
    info = plant.info()
    info.check_channel(channel, combined=False)
    setup = info.channel(channel)
    criteria = criteria or load_criteria(None, info)
    duration_s = float(setup.duration_s if duration_s is None else duration_s)
    for name, v in (("duration_s", duration_s), ("dt_s", dt_s), ("ts_s", ts_s)):
        if not (math.isfinite(v) and v > 0):
            raise BadInput(f"must be a finite number > 0, got {v!r}", param=name, value=v)
    if not 0 < default_share <= 1:
        raise BadInput(f"must be in (0, 1], got {default_share!r}", param="default_share",
                       value=default_share)
    for name, values in (("stds", stds), ("periods_s", periods_s)):
        if values is not None and (not values or not all(math.isfinite(v) and v > 0
                                                         for v in values)):
            raise BadInput(f"give finite values > 0, got {list(values)}", param=name,
                           value=list(values))
    con_idx = info.output_index(setup.constrained)
    if not math.isfinite(criteria.channel(channel).outputs[con_idx].max_abs):
        # the grid's longest period is the hold this limit allows (the dynamics alone
        # reports it unbounded)
        raise BadInput("not set; the longest change period needs it",
                       param=f"{channel}.{setup.constrained}.max_abs",
                       value=criteria.channel(channel).outputs[con_idx].max_abs)
    dyn = analyse_dynamics(plant, channel, [], criteria, dt_s=dt_s)
    delay = dyn.delay_s
    ref, rule = reference_std(plant, channel, delay, series)
    if stds is None:
        stds = [float(f"{m * ref:.4g}") for m in STD_LADDER]
    stds = sorted({float(s) for s in stds})
    bounds = switch_bounds(plant, channel, stds, criteria, dt_s=dt_s)
    reached = [b.bound_s for b in bounds if b.bound_s is not None]
    if not reached:
        raise BadInput(f"plant {info.name!r}: channel {channel}: no std reaches a limit within "
                       f"the {setup.dynamics_duration_s:g}-s analysis run, so no admissible "
                       "change period bounds the grid (give the criteria a max_abs the "
                       "channel reaches, or larger stds)")
    longest = duration_s / MIN_CHANGES
    shortest = max(delay, ts_s)
    if periods_s is None:
        periods = series_between(shortest, min(max(reached), longest), series)
        if not periods:
            raise BadInput(f"plant {info.name!r}: channel {channel}: no period of the series "
                           f"lies between the delay {delay:g} s and the bound "
                           f"{max(reached):g} s")
    else:
        periods = sorted({float(p) for p in periods_s})
    cells = []
    for b in bounds:
        for p in periods:
            cells.append(DesignCell(b.std, p, *_admissible(p, b, delay, longest, duration_s)))
    tight = min(reached)
    default = series_between(shortest, default_share * tight, series)
    return DesignGrid(channel, delay, dyn.settling_s, ref, rule, tuple(stds), tuple(periods),
                      bounds, cells, duration_s, tuple(default), info.input(channel).unit)


def _admissible(p: float, b: SwitchBound, delay: float, longest: float, duration: float
                ) -> tuple[bool, str | None]:
    if p < delay - 1e-9:
        return False, f"below the delay {delay:g} s"
    if b.bound_s is None:
        return False, f"no bound at std {b.std:g} (no limit reached)"
    if p > b.bound_s + 1e-9:
        return False, (f"above the bound {b.bound_s:g} s at std {b.std:g} ({b.output} "
                       f"leaves {b.limit:g})")
    if p > longest + 1e-9:
        return False, (f"fewer than {MIN_CHANGES} values in a {duration:g}-s trial")
    return True, None


# ---------------------------------------------------------------------- sweep and rank

@dataclass
class DesignResult:
    """What :func:`design_channel` found.

    Attributes
    ----------
    grid : DesignGrid
    cells : list of DesignCell
        Every cell of the grid with its figures, ranked cells first (by rank), then the
        cells not admissible.
    seeds, first_seed : int
        Seeds per cell and the first one; the check set used seeds from
        ``first_seed + CHECK_SEED_OFFSET``.
    check_trials : int
        Trials in the common check set.
    environment : str
        Where the cells' models were identified from: a key of the plant's
        :meth:`~lim.core.plant.Plant.environments`, or ``"calm"``.
    model_trials : int
        Accepted trials each cell's model was identified from (at most).
    order : int
        Rate order of the cells' models.
    elapsed_s : float
        Wall time [s].
    stored_ids : list of int
        Trials written to a sink (empty without one).
    """
    grid: DesignGrid
    cells: list[DesignCell]
    seeds: int
    first_seed: int
    check_trials: int
    order: int
    elapsed_s: float
    stored_ids: list[int] = field(default_factory=list)
    environment: str = "calm"
    model_trials: int = MODEL_TRIALS

    @property
    def ranked(self) -> list[DesignCell]:
        """The admissible cells, best first."""
        return [c for c in self.cells if c.rank is not None]

    def top(self, k: int) -> list[DesignCell]:
        """The ``k`` best cells."""
        return self.ranked[:k]

    def to_dict(self) -> dict:
        return {"channel": self.grid.channel, "grid": self.grid.to_dict(),
                "cells": [c.to_dict() for c in self.cells], "seeds": self.seeds,
                "first_seed": self.first_seed, "check_seed_offset": CHECK_SEED_OFFSET,
                "check_trials": self.check_trials, "environment": self.environment,
                "order": self.order, "model_trials": self.model_trials,
                "elapsed_s": self.elapsed_s, "stored_ids": list(self.stored_ids)}


def design_channel(plant: Plant, channel: str, *, seeds: int = DESIGN_SEEDS,
                   first_seed: int = 0, model_trials: int = MODEL_TRIALS,
                   stds: Sequence[float] | None = None,
                   periods_s: Sequence[float] | None = None,
                   criteria: CriteriaConfig | None = None, duration_s: float | None = None,
                   dt_s: float = 0.1, ts_s: float = 1.0, order: int | None = None,
                   signal: str = "blwn", environment: str | None = None,
                   sink: SweepStore | None = None, campaign_id: int | None = None,
                   plant_ref: str | None = None,
                   progress: Callable[[int, int, str], None] | None = None) -> DesignResult:
    """Propose a channel's grid from its dynamics, sweep it and rank the cells.

    Parameters
    ----------
    plant : Plant
    channel : str
        A channel of the plant.
    seeds : int
        Seeds per cell (>= 1), ``first_seed .. first_seed + seeds - 1``, each simulated and
        screened: the cell's acceptance. The check set uses :data:`CHECK_SEEDS` (at most
        ``seeds``) per cell from ``first_seed + CHECK_SEED_OFFSET``.
    first_seed : int
    model_trials : int
        The cell's model is identified from its first ``model_trials`` accepted trials
        (seed order; >= :data:`MIN_MODEL_TRIALS`), whatever ``seeds``.
    stds, periods_s, criteria, duration_s, dt_s, ts_s
        See :func:`propose_grid`; ``ts_s`` is also the models' sample time [s].
    order : int, optional
        Rate order of the cells' models (default: the channel's declared order, else 2).
    signal : str
        Input kind (``blwn``, ``rbs``, ``prbs``).
    environment : str, optional
        The disturbance the cells' models are identified in (module docstring, step 4): a
        key of the plant's :meth:`~lim.core.plant.Plant.environments` or ``"calm"``;
        default the plant's :meth:`~lim.core.plant.Plant.design_environment` (calm when it
        declares none). Acceptance, the check set and the stored trials are always calm.
    sink : SweepStore, optional
        Where to store the cells' trials (the store, :class:`lim.core.base.ports.SweepStore`):
        each cell's screened trials up to the last one its model uses (all of them when it has
        fewer accepted); trials already stored are not stored twice. ``None``: nothing is
        stored.
    campaign_id : int, optional
        Campaign of the stored trials.
    plant_ref : str, optional
        The plant's reference, registered with the sink.
    progress : callable(done, total, stage), optional
        Called after each step: the analysis, the sweep, each cell's model.

    Returns
    -------
    DesignResult

    Raises
    ------
    BadInput
        Bad options (unknown channel, ``seeds`` < 1, an environment the plant does not
        declare, ...) or a plant whose analysis gives no bound. LimError: a run diverged
        during the analysis.

    Examples
    --------
    Two cells of channel delta, 10 seeds each (the default is 200): the 2-s period accepts
    more trials than the 30-s one, which lets the ship's heading drift too far:

    >>> from lim.core import design_channel, load_plant
    >>> r = design_channel(load_plant(None), "delta", seeds=10, stds=[2.0],
    ...                    periods_s=[2.0, 30.0], model_trials=2)
    >>> [(c.period_s, c.accepted, c.trials) for c in r.ranked]
    [(2.0, 6, 10), (30.0, 1, 10)]
    """
    t0 = time.perf_counter()
    if isinstance(seeds, bool) or int(seeds) != seeds or seeds < 1:
        raise BadInput(f"must be a whole number >= 1, got {seeds!r}", param="seeds",
                       value=seeds)
    if (isinstance(model_trials, bool) or int(model_trials) != model_trials
            or model_trials < MIN_MODEL_TRIALS):
        raise BadInput(f"must be a whole number >= {MIN_MODEL_TRIALS}, got {model_trials!r}",
                       param="model_trials", value=model_trials)
    model_trials = int(model_trials)
    if int(first_seed) != first_seed or not 0 <= first_seed < MAX_SEED - CHECK_SEED_OFFSET - seeds:
        raise BadInput(f"must be a whole number from 0, got {first_seed!r}",
                       param="first_seed", value=first_seed)
    info = plant.info()
    info.check_channel(channel, combined=False)
    if order is None:
        order = info.channel(channel).order or 2
    if int(order) != order or order < 1:
        raise BadInput(f"must be a whole number >= 1, got {order!r}", param="order",
                       value=order)
    criteria = criteria or load_criteria(None, info)
    env_name, env_plant = design_environment(plant, environment)
    grid = propose_grid(plant, channel, stds, periods_s, criteria, duration_s, dt_s, ts_s)
    cells = [DesignCell(c.std, c.period_s, c.admissible, c.reason) for c in grid.cells]
    swept = [c for c in cells if c.admissible]
    # before the first chunk is allocated: a duration of 1e9 s would need terabytes
    check_sweep(len(swept) * seeds, int(round(grid.duration_s / dt_s)) + 1, len(plant.inputs),
                what=f"{grid.duration_s:g} s", param="duration_s")
    total = 2 + len(swept)
    if progress:
        progress(1, total, f"dynamics {channel}")

    def spec(c: DesignCell, k: int) -> TrialSpec:
        return TrialSpec(channel, (InputDesign(channel, c.std, c.period_s, signal),),
                         first_seed + k, grid.duration_s, dt_s)

    # acceptance: every cell's seeds simulated and screened in chunks (only the verdicts
    # are kept, and the results of the trials a model or the sink needs)
    results: dict[int, tuple[TrialResult, Verdict, TrialSpec]] = {}
    passed = np.zeros((len(swept), seeds), dtype=bool)
    model_ks: list[list[int]] = []
    for i, cell in enumerate(swept):
        spec_i = [spec(cell, k) for k in range(seeds)]
        for start in range(0, seeds, ACCEPTANCE_CHUNK):
            part = spec_i[start:start + ACCEPTANCE_CHUNK]
            res = simulate_trials(plant, part)
            ver = screen_results(res, criteria)
            for j, (r, v) in enumerate(zip(res, ver, strict=True)):
                passed[i, start + j] = r.ok and v.passed
            first = np.flatnonzero(passed[i, :start + len(part)])[:model_trials]
            keep_to = (first[-1] + 1 if len(first) == model_trials
                       else start + len(part))  # the trials up to the last model trial
            for j in range(start, min(keep_to, start + len(part))):
                results[i * seeds + j] = (res[j - start], ver[j - start], part[j - start])
        model_ks.append([int(k) for k in np.flatnonzero(passed[i])[:model_trials]])
    stored: list[int] = []
    if sink is not None:
        kept = [results[key] for key in sorted(results)]
        stored = _store(sink, info, plant, plant_ref, [r for r, _, _ in kept],
                        [v for _, v, _ in kept], [s for _, _, s in kept], campaign_id)
    chk_specs = [spec(c, CHECK_SEED_OFFSET + k) for c in swept
                 for k in range(min(seeds, CHECK_SEEDS))]
    chk_results = simulate_trials(plant, chk_specs)
    chk_verdicts = screen_results(chk_results, criteria)
    if progress:
        progress(2, total, f"sweep {channel}")
    check = [ChannelTrial(f"check{k}", r.du, r.dy, r.ua, True)
             for k, (r, v) in enumerate(zip(chk_results, chk_verdicts, strict=True))
             if r.ok and v.passed]
    if len(check) > CHECK_TRIALS_MAX:
        pick = np.linspace(0, len(check) - 1, CHECK_TRIALS_MAX).round().astype(int)
        check = [check[i] for i in pick]
    checker = _Checker(check, plant, info, channel, dt_s)
    used = [(i, k) for i, ks in enumerate(model_ks) for k in ks]
    measured: dict[tuple[int, int], TrialResult | None]
    measured = {(i, k): results[i * seeds + k][0] for i, k in used}  # as identified from
    if env_plant is not None and used:  # the same inputs in the design environment
        again = simulate_trials(env_plant, [results[i * seeds + k][2] for i, k in used])
        measured = {ik: (r if r.ok else None) for ik, r in zip(used, again, strict=True)}
    models: dict[int, LimModel] = {}
    for i, cell in enumerate(swept):
        cell.trials = seeds
        cell.accepted = int(passed[i].sum())
        ok = [k for k in model_ks[i] if measured[(i, k)] is not None]
        cell.model_seeds = [int(first_seed) + k for k in ok]
        cell.wilson = wilson_interval(cell.accepted, cell.trials)
        if not check:
            cell.note = "no check trial was accepted: no model checked"
        elif len(ok) < MIN_MODEL_TRIALS:
            cell.note = (f"{len(ok)} accepted trial(s)"
                         + (f" that ran in {env_name}" if len(ok) < len(model_ks[i]) else "")
                         + ": too few for a model")
        else:
            runs = [(k, measured[(i, k)]) for k in ok]  # every one ran (ok)
            trials = [ChannelTrial(k, r.du, r.dy, r.ua, True) for k, r in runs if r is not None]
            try:
                model = identify_channel_model(trials, info, channel, dt_s=dt_s, ts_s=ts_s,
                                               order=int(order), holdout_every=0,
                                               drift=env_plant is not None)
                cell.model = checker.check(model)
                models[i] = model
            except LimError as exc:
                cell.note = f"no model: {exc}"
            else:
                fits = [v for v in cell.model["from_rest"].values() if v is not None]
                cell.fit_pct = min(fits) if fits else None
        fit = max(0.0, cell.fit_pct) if cell.fit_pct is not None else 0.0
        cell.score = round(cell.acceptance * fit / 100.0, 6)
        if progress:
            progress(3 + i, total, f"models {channel}")
    order_key = sorted(swept, key=lambda c: (-c.score, -c.acceptance, c.std, c.period_s))
    for rank, c in enumerate(order_key, start=1):
        c.rank = rank
    index = {id(c): i for i, c in enumerate(swept)}
    for c in order_key[:KSTEP_CELLS]:  # the k-step fit, shown but never ranked on
        if index[id(c)] in models:
            assert c.model is not None  # checked when its model was made
            c.model.update(checker.kstep(models[index[id(c)]]))
    rest = [c for c in cells if not c.admissible]
    return DesignResult(grid, order_key + rest, seeds, int(first_seed), len(check), int(order),
                        time.perf_counter() - t0, stored, env_name, model_trials)


def design_environment(plant: Plant, name: str | None = None) -> tuple[str, Plant | None]:
    """The environment the design identifies its cells' models in, and the plant in it.

    Parameters
    ----------
    plant : Plant
    name : str, optional
        ``"calm"``, a key of the plant's :meth:`~lim.core.plant.Plant.environments`, or
        ``None`` for the plant's :meth:`~lim.core.plant.Plant.design_environment`.

    Returns
    -------
    name : str
        ``"calm"`` or the environment's key.
    plant : Plant or None
        The plant in that environment; ``None`` for calm (the plant itself).

    Raises
    ------
    BadInput
        An environment the plant does not declare (the message names ``environment`` and
        lists those it does).
    """
    if name is None:
        name = plant.design_environment() or "calm"
    if name == "calm":
        return "calm", None
    presets = plant.environments()
    if name not in presets:
        known = ", ".join(["calm", *presets])
        raise BadInput(f"plant {plant.name!r} has no environment {name!r} (known: {known})",
                       param="environment", value=name)
    return name, plant.with_parameters(**presets[name].get("parameters", {}))


class _Checker:
    """The cells' model checks on the common check set, its data decimated once per input
    map: from rest and :data:`CHECK_HORIZON_S` ahead (:mod:`lim.core.ident.checks`), the
    poles, held steps of the channel's step against the plant at its declared times. (The
    fit with an estimated initial state, never quoted alone, is left out: it costs more than
    the rest together.)"""
    def __init__(self, trials, plant, info, channel, dt_s) -> None:
        self.trials, self.plant, self.channel, self.dt_s = trials, plant, channel, dt_s
        self.setup = info.channel(channel)
        self._data: dict[str, tuple] = {}

    def _model_data(self, model):
        import json

        key = json.dumps(model.input_map.to_dict(), sort_keys=True) + f"|{model.ts_s}"
        if key not in self._data:
            self._data[key] = model_data(self.trials, model.input_map, self.dt_s, model.ts_s)
        return self._data[key]

    @staticmethod
    def _named(model, values):
        return {o: (round(float(v), 4) if e and np.isfinite(v) else None)
                for o, v, e in zip(model.output_names, np.asarray(values, dtype=float),
                                   model.excited, strict=True)}

    def kstep(self, model) -> dict:
        """The pooled fit :data:`CHECK_HORIZON_S` ahead (``kstep``, ``kstep_horizon_s``)."""
        vs, ys = self._model_data(model)
        shortest = min(len(y) for y in ys) * model.ts_s
        if not CHECK_HORIZON_S + WINDOW_S < shortest:
            return {}
        ks = kstep_fit(model.A, model.B, model.C, model.D, vs, ys, (CHECK_HORIZON_S,),
                       WINDOW_S, model.ts_s)
        return {"kstep": self._named(model, ks[CHECK_HORIZON_S]["pooled"]),
                "kstep_horizon_s": CHECK_HORIZON_S}

    def check(self, model) -> dict:

        vs, ys = self._model_data(model)
        A, B, C, D = model.A, model.B, model.C, model.D

        def named(values):
            return self._named(model, values)

        rest = from_rest_fit(A, B, C, D, vs, ys)
        doc = {"order": model.order, "from_rest": named(rest["pooled"]), "kstep": {},
               "kstep_horizon_s": None}
        poles = pole_report(A, model.integrator_states or None)
        doc["max_non_integrator_pole"] = poles["max_non_integrator"]
        doc["unstable_poles"] = poles["unstable"]
        outputs = [j for j, o in enumerate(model.output_names)
                   if model.excited[j] and o not in self.setup.not_excited]
        worst = None
        if outputs:
            res = held_steps(model, self.plant, self.channel,
                             (self.setup.step, -self.setup.step), outputs,
                             self.setup.step_times_s, self.dt_s)
            errs = [v for per in res["max_abs_error_pct"].values() for v in per.values()
                    if v is not None and np.isfinite(v)]
            worst = max(errs) if errs else None
        doc["worst_step_error_pct"] = worst
        return doc


def _store(sink: SweepStore, info, plant, plant_ref, results, verdicts, specs, campaign_id
           ) -> list[int]:
    """Store the trials whose keys the sink does not hold yet; their ids."""
    phash = plant.parameter_hash()
    sink.plants.register(info, plant_ref or "default")
    known = sink.trials.existing_keys([s.key(phash) for s in specs])
    keep = [k for k, s in enumerate(specs) if s.key(phash) not in known]
    if not keep:
        return []
    prepared = sink.trials.prepare_batch([results[k] for k in keep], [verdicts[k] for k in keep],
                                         plant.name, phash)
    return list(sink.trials.add_prepared(prepared, campaign_id).ids)


# ---------------------------------------------------------------------- sweep warnings

@dataclass(frozen=True)
class PeriodWarning:
    """A sweep period outside the admissible range of its channel.

    Attributes
    ----------
    channel : str
    period_s : float
    kind : str
        ``"below_delay"``, ``"above_bound"`` or ``"no_bound"`` (a std has no bound: the
        longest period could not be checked).
    delay_s : float
    stds : tuple of float
        The stds the period is outside the range of: every std of the sweep
        (``below_delay``), those whose bound it exceeds (``above_bound``), those without a
        bound (``no_bound``).
    bounds_s : tuple of float
        The bounds of ``stds`` [s] (``above_bound``).
    output : str or None
        The deviation that bounds the tightest of them.
    limit : float or None
        Its limit (its unit).
    admissible : tuple of (float, float or None)
        ``(std, bound_s)`` of every std of the sweep: its admissible range is
        ``delay_s .. bound_s`` (``None``: no bound found).
    """
    channel: str
    period_s: float
    kind: str
    delay_s: float
    stds: tuple[float, ...] = ()
    bounds_s: tuple[float, ...] = ()
    output: str | None = None
    limit: float | None = None
    admissible: tuple[tuple[float, float | None], ...] = ()

    def _ranges(self, stds: Sequence[float] | None = None) -> str:
        keep = [(s, b) for s, b in self.admissible if stds is None or s in stds]
        return ", ".join(f"{self.delay_s:g}-{b:g} s at std {s:g}" if b is not None
                         else f"from {self.delay_s:g} s at std {s:g} (no bound)"
                         for s, b in keep)

    @property
    def message(self) -> str:
        """One line: the channel, the period, the std(s) and the admissible range."""
        stds = ", ".join(f"{s:g}" for s in self.stds)
        if self.kind == "no_bound":
            return (f"channel {self.channel}: no admissible bound at std {stds} (no limited "
                    "deviation leaves its limit within the analysis run); period "
                    f"{self.period_s:g} s is checked against the delay {self.delay_s:g} s "
                    "only")
        if self.kind == "below_delay":
            return (f"channel {self.channel}: period {self.period_s:g} s is below the delay "
                    f"{self.delay_s:g} s at std {stds} (admissible {self._ranges()}; the "
                    "input changes before the plant responds)")
        return (f"channel {self.channel}: period {self.period_s:g} s is above the admissible "
                f"bound at std {stds} (admissible {self._ranges(self.stds)}; a longer hold "
                f"drives {self.output} past {self.limit:g})")

    def to_dict(self) -> dict:
        return {"channel": self.channel, "period_s": self.period_s, "kind": self.kind,
                "delay_s": self.delay_s, "stds": list(self.stds),
                "bounds_s": list(self.bounds_s), "output": self.output,
                "limit": self.limit,
                "admissible": [{"std": s, "min_period_s": self.delay_s, "max_period_s": b}
                               for s, b in self.admissible],
                "message": self.message}


def period_warnings(plant: Plant, channel: str, stds: Sequence[float],
                    periods_s: Sequence[float], criteria: CriteriaConfig | None = None,
                    dt_s: float = 0.1) -> list[PeriodWarning]:
    """The periods of a sweep below the channel's delay or above a std's admissible bound.

    The one check behind ``lim-core sweep``, ``lim-core batch`` (each channel's grid) and
    the TUI's sweep screen.

    Parameters
    ----------
    plant : Plant
    channel : str
    stds : sequence of float
        The sweep's stds (input unit).
    periods_s : sequence of float
        The sweep's periods [s].
    criteria : CriteriaConfig, optional
        The limits of the bound (default: the plant's).
    dt_s : float
        Simulation step of the analysis [s].

    Returns
    -------
    list of PeriodWarning
        One per offending period, ascending; empty when every period is admissible.

    Raises
    ------
    BadInput, LimError
        The analysis cannot run (the caller decides whether that is an error).
    """
    info = plant.info()
    criteria = criteria or load_criteria(None, info)
    if not _limits(plant, channel, criteria):  # nothing bounds a period: not checkable
        raise BadInput(f"channel {channel} limits no deviation (no max_abs); nothing bounds "
                       "how long an input may be held", param="criteria")
    delay = analyse_dynamics(plant, channel, [], criteria, dt_s=dt_s).delay_s
    bounds = switch_bounds(plant, channel, sorted({float(s) for s in stds}), criteria,
                           dt_s=dt_s)
    admissible = tuple((b.std, b.bound_s) for b in bounds)
    out = []
    for p in sorted({float(p) for p in periods_s}):
        if p < delay - 1e-9:
            out.append(PeriodWarning(channel, p, "below_delay", delay,
                                     tuple(b.std for b in bounds), admissible=admissible))
            continue
        over = [(b, b.bound_s) for b in bounds if b.bound_s is not None
                and p > b.bound_s + 1e-9]
        if over:
            tight = min(over, key=lambda o: o[1])[0]
            out.append(PeriodWarning(channel, p, "above_bound", delay,
                                     tuple(b.std for b, _ in over),
                                     tuple(s for _, s in over), tight.output,
                                     tight.limit, admissible))
    unbounded = tuple(b.std for b in bounds if b.bound_s is None)
    if unbounded and not out:
        out.append(PeriodWarning(channel, max(float(p) for p in periods_s), "no_bound", delay,
                                 unbounded, admissible=admissible))
    return out
