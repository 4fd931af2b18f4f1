"""Gain scheduling of the MPC over a family of LIMs by the measured speed.

A family (:class:`lim.core.ident.export.LimFamily`) holds one LIM per operating point, each at
the steady speed of its point (``u_mps``). :class:`ScheduledMpc` builds one MPC per member and
drives the plant with the member the measured speed selects:

- ``nearest``: the member whose speed is nearest, switched with a hysteresis of
  :data:`HYSTERESIS_SHARE` of the gap between neighbours so that noise on the speed at a
  midpoint does not toggle it;
- ``blend``: the two members around the speed both solve their QP and the command applied is
  their mix, linear in the speed between their points (controller blending; beyond the end
  points the end member alone).

Every member's observer is corrected with every measurement and told the command applied,
whichever member chose it, so a member taken over mid-run starts from an estimate of the
plant's present state, not from rest. A single model is a family of one: its gap to the
measured speed is recorded the same way.

The off-point flag: the run records how far the measured speed went from the operating
speed of the member in use; beyond :data:`OFF_POINT_SHARE` of that speed the model is used
away from its point (the n0 = 7 LIM of the ship fits the cross-track deviation at 73-78 % at
n0 = 6.5 and 7.5, about 7 % slower and faster, against 90 % and more at its own point).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from lim.core.base.errors import BadInput
from lim.core.control.mpc import Mpc, MpcModel, MpcSettings, MpcStep
from lim.core.ident.export import LimFamily, family_from_dict, is_family

HOW = ("nearest", "blend")
OFF_POINT_SHARE = 0.05
"""A model is off its operating point when the measured speed differs from the point's
speed by more than this share of it."""
HYSTERESIS_SHARE = 0.1
"""``nearest`` switches past the midpoint between two members by this share of their gap."""
SPEED_FILTER_S = 5.0
"""Time constant of the first-order filter on the measured speed [s]."""


@dataclass(frozen=True)
class ModelSchedule:
    """The MPC models of a family (or one model) and the speeds they are valid at.

    Attributes
    ----------
    members : tuple of MpcModel
    points : tuple of float or None
        Each member's operating speed [m/s] (``None``: a single model that does not say).
    how : {"nearest", "blend"}
    """
    members: tuple[MpcModel, ...]
    points: tuple[float | None, ...]
    how: str = "nearest"

    def __post_init__(self) -> None:
        if self.how not in HOW:
            raise BadInput(f"unknown scheduling {self.how!r} (known: {', '.join(HOW)})",
                           param="schedule", value=self.how)
        if not self.members or len(self.members) != len(self.points):
            raise BadInput("a schedule needs one speed per member", param="model")

    @property
    def is_family(self) -> bool:
        return len(self.members) > 1

    def nearest(self, speed_mps: float) -> int:
        """Index of the member whose operating speed is nearest ``speed_mps``."""
        known = [(abs(p - speed_mps), k) for k, p in enumerate(self.points) if p is not None]
        return min(known)[1] if known else 0

    def weights(self, speed_mps: float) -> tuple[int, int, float]:
        """``(lower, upper, w)``: the members around ``speed_mps`` and the weight of the
        lower one (1 at its point, 0 at the upper's), clipped at the ends."""
        pts = np.array(self.points, dtype=float)
        if len(pts) == 1 or speed_mps <= pts[0]:
            return 0, 0, 1.0
        if speed_mps >= pts[-1]:
            return len(pts) - 1, len(pts) - 1, 1.0
        hi = int(np.searchsorted(pts, speed_mps, side="right"))
        lo = hi - 1
        return lo, hi, float((pts[hi] - speed_mps) / (pts[hi] - pts[lo]))


def model_schedule(model, how: str = "nearest") -> ModelSchedule:
    """The schedule of a model or family: an :class:`MpcModel`, a :class:`LimFamily`, or
    their exported JSON forms (a family file is recognised by its format).

    Raises
    ------
    BadInput
        A malformed family (the field named) or model.
    """
    if isinstance(model, ModelSchedule):
        return model
    if isinstance(model, Mapping) and is_family(model):
        model = family_from_dict(dict(model))
    if isinstance(model, LimFamily):
        return ModelSchedule(tuple(MpcModel.from_lim(m) for m in model.members),
                             model.points, how)
    mdl = model if isinstance(model, MpcModel) else MpcModel.from_dict(model)
    speed = mdl.operating_point.get("u_mps")
    return ModelSchedule((mdl,), (float(speed) if isinstance(speed, (int, float)) else None,),
                         how)


class ScheduledMpc:
    """One :class:`~lim.core.control.mpc.Mpc` per member of a schedule, the measured speed
    choosing which one commands (see the module docstring).

    Parameters
    ----------
    schedule : ModelSchedule
    settings : MpcSettings
    actuator_limits : (lower, upper), optional
        As :class:`~lim.core.control.mpc.Mpc` takes them (the members drive the same inputs).
    start_speed_mps : float
        The speed at the start (the plant's trim): selects the first member.
    """

    def __init__(self, schedule: ModelSchedule, settings: MpcSettings,
                 actuator_limits=None, start_speed_mps: float = 0.0):
        self.schedule = schedule
        self.mpcs = [Mpc(m, settings, actuator_limits=actuator_limits)
                     for m in schedule.members]
        if len({(mp.N, mp.model.plant_inputs) for mp in self.mpcs}) != 1:
            raise BadInput("the family's members differ in sample time or inputs",
                           param="model")
        self.start_speed_mps = float(start_speed_mps)
        self.reset()

    # what the closed loop reads of an Mpc: the member in use's
    @property
    def active_mpc(self) -> Mpc:
        return self.mpcs[self.active]

    def __getattr__(self, name: str):
        # N, observer, command_lower, rate_per_step, n_variables, ...: the member in use's
        if name.startswith("_") or "mpcs" not in self.__dict__:
            raise AttributeError(name)
        return getattr(self.mpcs[self.__dict__.get("active", 0)], name)

    def reset(self, command: Sequence[float] | None = None) -> None:
        """Start a run at ``command`` (default the first member's operating commands) with
        the member nearest the start speed; the records cleared."""
        self.active = self.schedule.nearest(self.start_speed_mps)
        c = self.mpcs[self.active].model.operating_commands if command is None else command
        self.start_command = np.array(c, dtype=float)
        for mp in self.mpcs:
            mp.reset(list(self.start_command))
        self.speed_mps = self.start_speed_mps
        self.switches = 0
        self.gaps: list[float] = []
        self.tolerances: list[float] = []
        self.used = [0] * len(self.mpcs)

    def measure_speed(self, speed_mps: float, ts_s: float) -> float:
        """Filter one speed measurement (first order, :data:`SPEED_FILTER_S`)."""
        a = ts_s / (SPEED_FILTER_S + ts_s)
        self.speed_mps += a * (float(speed_mps) - self.speed_mps)
        return self.speed_mps

    def _choose(self) -> list[tuple[int, float]]:
        """(member, weight) that command this sample."""
        sch, u = self.schedule, self.speed_mps
        if sch.how == "blend" and sch.is_family:
            lo, hi, w = sch.weights(u)
            return [(lo, 1.0)] if lo == hi else [(lo, w), (hi, 1.0 - w)]
        best = sch.nearest(u)
        if best != self.active and sch.points[self.active] is not None:
            here, there = sch.points[self.active], sch.points[best]
            assert here is not None and there is not None  # a family's points are known
            margin = HYSTERESIS_SHARE * abs(there - here)
            if abs(u - here) - abs(u - there) > margin:
                self.active, self.switches = best, self.switches + 1
        return [(self.active, 1.0)]

    def step(self, y: Sequence[float], reference: np.ndarray,
             raise_on_failure: bool = True) -> MpcStep:
        """One sample (as :meth:`Mpc.step`) by the member(s) the filtered speed selects."""
        chosen = self._choose()
        lead = max(chosen, key=lambda kw: kw[1])[0]
        self.active = lead
        steps = {k: self.mpcs[k].step(y, reference, raise_on_failure) for k, _ in chosen}
        st = steps[lead]
        if len(chosen) > 1:  # blended when both solved; else the lead's (held if it failed)
            if all(s.solved for s in steps.values()):
                st.command = np.asarray(sum(w * steps[k].command for k, w in chosen), float)
                st.v = self.mpcs[lead].model.to_v(st.command)
            for k, _ in chosen:
                _apply(self.mpcs[k], steps[k].command, st.command)
        for k, mp in enumerate(self.mpcs):
            if k not in steps:
                _follow(mp, y, st.command, self.mpcs[lead].plan)
        self.used[lead] += 1
        point = self.schedule.points[self.schedule.nearest(self.speed_mps)
                                     if len(chosen) > 1 else lead]
        self.gaps.append(float("nan") if point is None else self.speed_mps - point)
        self.tolerances.append(float("nan") if point is None else OFF_POINT_SHARE * abs(point))
        return st

    def record(self, ts_s: float) -> dict:
        """The run's schedule: the points, how, the time each member commanded [s], the
        switches and the off-point flag (the largest gap between the measured speed and the
        operating speed of the member in use, the time it exceeded :data:`OFF_POINT_SHARE`
        of that speed; ``tolerance_mps`` that share of the speed of the member in use where
        the gap was largest)."""
        sch = self.schedule
        gaps = np.abs(np.array(self.gaps, dtype=float))
        tols = np.array(self.tolerances, dtype=float)
        known = np.isfinite(gaps)
        largest = tol = off_s = None
        if np.any(known):
            at = int(np.argmax(np.where(known, gaps, -1.0)))
            largest, tol = float(gaps[at]), float(tols[at])
            off_s = float(np.count_nonzero(known & (gaps > tols)) * ts_s)
        return {"variable": "u_mps", "points": list(sch.points), "how": sch.how,
                "members": len(sch.members), "used_s": [n * ts_s for n in self.used],
                "switches": self.switches, "max_gap_mps": largest, "tolerance_mps": tol,
                "tolerance_share": OFF_POINT_SHARE, "off_point_s": off_s,
                "off_point": bool(off_s), "final_speed_mps": self.speed_mps}


def _follow(mpc: Mpc, y: Sequence[float], command: np.ndarray, plan: np.ndarray) -> None:
    """A member not commanding this sample kept in step: its observer corrected with ``y``
    and told the ``command`` applied, its last command and plan the commanding member's."""
    mpc.observer.correct(np.asarray(y, dtype=float))
    mpc.last_command = np.array(command, dtype=float)
    mpc.last_v = mpc.model.to_v(mpc.last_command)
    mpc.plan = np.array(plan, dtype=float)
    mpc.observer.predict(mpc.model.model_inputs(mpc.last_command))
    mpc.k += 1


def _apply(mpc: Mpc, own: np.ndarray, applied: np.ndarray) -> None:
    """A member that solved for ``own`` told the ``applied`` command instead: its observer's
    prior moved by the difference (the prediction is linear in the inputs)."""
    obs = mpc.observer
    delta = mpc.model.model_inputs(applied) - mpc.model.model_inputs(own)
    obs.prior = obs.prior + obs.B @ delta
    mpc.last_command = np.array(applied, dtype=float)
    mpc.last_v = mpc.model.to_v(mpc.last_command)
    mpc.plan[0] = mpc.last_command
