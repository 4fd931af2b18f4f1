"""What a plant declares about itself, as plain data: names, units, limits, defaults.

Everything downstream of the simulator (screening, identification, the store, the TUI, the
MPC) works from a :class:`PlantInfo`, never from a plant's dynamics, so a stored trial can be
shown, screened and identified without importing the code that simulated it: the store keeps
each plant's declaration (JSON) beside its trials.

An astatic plant's output deviations are always the three of its pose (SPEC section 2): the
deviation along the reference track, across it, and of the heading, in that order
(:func:`lim.core.base.deviations.deviations`); their names and units are the plant's.

Channels are named after the plant's inputs: channel ``k`` varies input ``k`` alone. The
channel :data:`COMBINED` varies every input at once (the validation trials of the MIMO
model).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field

from lim.core.base.errors import BadInput
from lim.core.base.names import COMBINED, check_name

DEFAULT_STEP_TIMES_S = (100.0, 200.0, 400.0)
"""Times [s] of the held-step model check, unless a channel declares its own."""

@dataclass(frozen=True)
class InputInfo:
    """One input of a plant.

    Attributes
    ----------
    name, unit, description : str
    lower, upper : float
        Actuator limits (input unit).
    operating : float
        Value at the operating point.
    band : tuple of float or None
        Band the designed set points stay in (the paper's "between 6 and 8" for the ship's
        ``n``), within the actuator limits; ``None``: the actuator limits.
    rate_per_s : float or None
        Largest rate of change of the command [unit/s] (for the MPC); ``None``: none.
    """

    name: str
    unit: str
    description: str
    lower: float
    upper: float
    operating: float
    band: tuple[float, float] | None = None
    rate_per_s: float | None = None

    @property
    def deviation_name(self) -> str:
        """Name of the input's deviation from the operating point: ``"d" + name``."""
        return "d" + self.name

    @property
    def design_band(self) -> tuple[float, float]:
        """Where designed commands are kept: the band, else the actuator limits."""
        return self.band if self.band is not None else (self.lower, self.upper)


@dataclass(frozen=True)
class OutputInfo:
    """One output deviation: along-track, cross-track or heading (in that order)."""

    name: str
    unit: str
    description: str = ""


@dataclass(frozen=True)
class ChannelInfo:
    """Defaults for identifying the channel of one input (its row of the paper's Table 1).

    Attributes
    ----------
    input : str
        The input varied (the channel's name).
    stds, periods_s : tuple of float
        The default design grid: standard deviations (input unit) and change periods [s].
    long_periods_s : tuple of float
        Longer periods swept beside the grid for contrast (they should be accepted less).
    duration_s : float
        Default trial length [s].
    step : float
        Typical deviation the dynamics analysis steps by (input unit).
    observed : str
        Output whose derivative the dynamics analysis observes.
    constrained : str
        Output whose limit bounds how long a held input may last.
    dynamics_duration_s : float
        Length of each step run of the dynamics analysis [s].
    not_excited : tuple of str
        Outputs this channel does not drive to first order (reported as not excited).
    input_map : str
        The preset of the LIM's inputs (:mod:`lim.core.ident.input_map`): ``"identity"``,
        ``"thrust"``, ``"pair"``, ``"servo"`` or ``"actuated"``.
    order : int or None
        Default model order (``None``: chosen from the data).
    refine : bool
        Whether identification refines the subspace model by default.
    step_times_s : tuple of float
        Times [s] at which the held-step check compares model and plant
        (:func:`lim.core.ident.checks.held_steps`): while a held step of ``step`` keeps the
        plant near its reference (default 100, 200, 400 s).
    actuator_time_constant_s : float or None
        The declared lag [s] of the input's actuator, for the ``servo`` map when no trial
        records the achieved input (:mod:`lim.core.ident.actuator`); ``None``: not declared.
    """

    input: str
    stds: tuple[float, ...]
    periods_s: tuple[float, ...]
    duration_s: float
    step: float
    observed: str
    constrained: str
    dynamics_duration_s: float = 300.0
    long_periods_s: tuple[float, ...] = ()
    not_excited: tuple[str, ...] = ()
    input_map: str = "identity"
    order: int | None = None
    refine: bool = False
    step_times_s: tuple[float, ...] = DEFAULT_STEP_TIMES_S
    actuator_time_constant_s: float | None = None


@dataclass(frozen=True)
class CombinedInfo:
    """The design of the combined trials (every input varies): per input std and period,
    length, how many validate the merged model and how many refine it.

    ``scheduled`` lists ``(channel, by)`` pairs: the channel's gain grows with input ``by``'s
    thrust ratio ``(b|b| - b0^2) / b0^2`` (the ship: the pods steer by their thrust), which
    no channel trial can show (the other inputs are held); the coupled refinement
    (:mod:`lim.core.ident.coupled`) adds that product as a model input. ``refine_seeds``: combined
    trials the batch simulates for it (0: no refinement).

    ``turn_geometry``: ``(heading, along)`` output names when the along-track deviation
    loses ``u0 (1 - cos heading)`` in a turn (kinematics, at the plant's ``speed_mps``; added
    to every merged model, :func:`lim.core.ident.model.turn_loss`). ``step_sizes``: input ->
    sizes of
    the combined held steps (:func:`lim.core.ident.checks.combined_step_set`; default each
    channel's step and half of it).
    """

    stds: dict[str, float]
    periods_s: dict[str, float]
    duration_s: float = 200.0
    seeds: int = 40
    scheduled: tuple[tuple[str, str], ...] = ()
    refine_seeds: int = 0
    step_sizes: dict[str, tuple[float, ...]] = field(default_factory=dict)
    turn_geometry: tuple[str, ...] = ()


@dataclass(frozen=True)
class PlantInfo:
    """A plant's declaration (see the module docstring).

    Attributes
    ----------
    name : str
    parameter_hash : str
    inputs : tuple of InputInfo
    outputs : tuple of OutputInfo
        Along-track, cross-track and heading deviations, in this order.
    speed_mps : float
        Speed at the operating point ``u0`` [m/s]: the reference advances at it.
    channels : dict of str to ChannelInfo
        One per input that can be identified on its own (usually every input).
    combined : CombinedInfo or None
    criteria : dict
        The default screening criteria, as the TOML document of
        :mod:`lim.core.screening.screen` (``{}``: no criterion, every trial passes).
    coupling : tuple of (str, str, float)
        Known linearised kinematics between outputs: ``(source, target, gain)`` means
        ``d(target)/dt`` gains ``gain * source`` (the ship: the cross-track deviation grows
        with the heading deviation, ``u0 pi / 180`` m/s per deg). Used by identification.
    dt_s : float
        Default simulation step [s].
    description : str
    mpc : dict
        The plant's MPC tuning (:meth:`lim.core.plant.Plant.mpc_defaults`; completed by
        :meth:`lim.core.control.mpc.MpcSettings.for_plant`).
    operating_points : tuple of dict
        A default grid of operating points for a family of LIMs (input name -> value each;
        :meth:`lim.core.plant.Plant.operating_grid`, ``lim-core batch --operating-points``
        without a value); empty: none.
    """

    name: str
    parameter_hash: str
    inputs: tuple[InputInfo, ...]
    outputs: tuple[OutputInfo, ...]
    speed_mps: float
    channels: dict[str, ChannelInfo] = field(default_factory=dict)
    combined: CombinedInfo | None = None
    criteria: dict = field(default_factory=dict)
    coupling: tuple[tuple[str, str, float], ...] = ()
    dt_s: float = 0.1
    description: str = ""
    mpc: dict = field(default_factory=dict)
    operating_points: tuple[dict, ...] = ()

    def __post_init__(self) -> None:
        names = [i.name for i in self.inputs]
        outs = [o.name for o in self.outputs]
        try:  # the MPC tuning in its JSON form (pairs as lists), as the store keeps it
            object.__setattr__(self, "mpc", json.loads(json.dumps(dict(self.mpc or {}))))
        except (TypeError, ValueError) as exc:
            raise self._bad(f"mpc_defaults must be JSON data ({exc})") from None
        for kind, values in (("input", names), ("output", outs)):
            for v in values:
                try:
                    check_name(f"{kind}s", v, f"{kind} name: ")
                except BadInput as exc:
                    raise self._bad(exc.message) from None
            if len(set(values)) != len(values):
                raise self._bad(f"{kind} names must be unique, got {values}")
        if not (math.isfinite(self.dt_s) and self.dt_s > 0):
            raise self._bad(f"dt_s must be a finite step > 0 [s], got {self.dt_s!r}")
        if len(outs) != 3:
            raise self._bad(f"declares {len(outs)} outputs; an astatic plant has three "
                            "(along-track, cross-track and heading deviation)")
        if set(names) & set(outs) or COMBINED in names:
            raise self._bad(f"input names {names} must differ from the output names {outs} "
                            f"and from {COMBINED!r}")
        for i in self.inputs:
            if not i.lower <= i.upper:  # NaN limits fail too
                raise self._bad(f"input {i.name!r}: lower limit {i.lower:g} is above the "
                                f"upper limit {i.upper:g}")
            if i.band is not None and not (i.lower <= i.band[0] < i.band[1] <= i.upper):
                raise self._bad(f"input {i.name!r}: band {i.band[0]:g} .. {i.band[1]:g} is "
                                f"not within the actuator limits {i.lower:g} .. {i.upper:g}")
            if not i.lower <= i.operating <= i.upper:
                raise self._bad(f"operating point {i.name} = {i.operating:g} is outside the "
                                f"actuator limits {i.lower:g} .. {i.upper:g}")
        for ch, info in self.channels.items():
            if ch not in names or info.input != ch:
                raise self._bad(f"channel {ch!r} must be named after one of its inputs "
                                f"{names}")
            for o in (info.observed, info.constrained, *info.not_excited):
                if o not in outs:
                    raise self._bad(f"channel {ch!r} names output {o!r}, not one of {outs}")
            if not info.step_times_s or not all(math.isfinite(t) and t > 0
                                                for t in info.step_times_s):
                raise self._bad(f"channel {ch!r}: step_times_s must be finite times > 0, got "
                                f"{list(info.step_times_s)}")
            if info.input_map not in ("identity", "thrust", "pair", "servo", "actuated"):
                raise self._bad(f"channel {ch!r}: unknown input map {info.input_map!r}")
        for point in self.operating_points:
            if not point or set(point) - set(names):
                raise self._bad(f"operating point {point} must set some of the inputs "
                                f"{names}")
        for src, dst, _ in self.coupling:
            if src not in outs or dst not in outs:
                raise self._bad(f"coupling {src!r} -> {dst!r} names an unknown output "
                                f"(outputs {outs})")

    def _bad(self, problem: str) -> BadInput:
        """A fault of the declaration itself: the plant (``value``: its name) is the bad
        input."""
        return BadInput(problem, param="plant", value=self.name)

    # -- names --------------------------------------------------------------------------

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(i.name for i in self.inputs)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(o.name for o in self.outputs)

    @property
    def output_units(self) -> tuple[str, ...]:
        return tuple(o.unit for o in self.outputs)

    @property
    def heading_output(self) -> str:
        """Name of the heading deviation (the third output)."""
        return self.outputs[2].name

    @property
    def channel_names(self) -> tuple[str, ...]:
        """The identification channels (inputs varied alone), in input order."""
        return tuple(n for n in self.input_names if n in self.channels)

    @property
    def all_channels(self) -> tuple[str, ...]:
        """Every channel a trial may belong to: one per input, and :data:`COMBINED`."""
        return (*self.input_names, COMBINED) if len(self.inputs) > 1 else self.input_names

    def input(self, name: str) -> InputInfo:
        for i in self.inputs:
            if i.name == name:
                return i
        raise BadInput(f"plant {self.name!r} has no input {name!r} (inputs: "
                       f"{', '.join(self.input_names)})", value=name)

    def input_index(self, name: str) -> int:
        return self.input_names.index(self.input(name).name)

    def output_index(self, name: str) -> int:
        if name not in self.output_names:
            raise BadInput(f"plant {self.name!r} has no output {name!r} (outputs: "
                           f"{', '.join(self.output_names)})", value=name)
        return self.output_names.index(name)

    def channel(self, name: str) -> ChannelInfo:
        """The channel's defaults; :class:`BadInput` naming the known channels."""
        if name not in self.channels:
            raise BadInput(f"plant {self.name!r} has no channel {name!r} (channels: "
                           f"{', '.join(self.channel_names)})", param="channel", value=name)
        return self.channels[name]

    def check_channel(self, name: str, combined: bool = True) -> str:
        """``name`` if it is one of the plant's channels (or :data:`COMBINED`)."""
        allowed = self.all_channels if combined else self.channel_names
        if name not in allowed:
            raise BadInput(f"expected one of {', '.join(allowed)} for plant {self.name!r}, got "
                           f"{name!r}", param="channel", value=name)
        return name

    def unit_of(self, name: str) -> str:
        """Unit of an input or output by name ("" when unknown)."""
        named: tuple[InputInfo | OutputInfo, ...] = (*self.inputs, *self.outputs)
        for v in named:
            if v.name == name:
                return v.unit
        return ""

    # -- JSON ---------------------------------------------------------------------------

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> PlantInfo:
        """Inverse of :meth:`to_dict` (tuples restored)."""
        d = dict(d)
        d["inputs"] = tuple(InputInfo(**{**i, "band": tuple(i["band"]) if i.get("band")
                                          else None}) for i in d["inputs"])
        d["outputs"] = tuple(OutputInfo(**o) for o in d["outputs"])
        d["channels"] = {k: ChannelInfo(**{**c, **{f: tuple(c[f]) for f in
                                                   ("stds", "periods_s", "long_periods_s",
                                                    "not_excited", "step_times_s")
                                                   if f in c}})
                         for k, c in d.get("channels", {}).items()}
        if d.get("combined") is not None:
            comb = dict(d["combined"])
            comb["scheduled"] = tuple(tuple(x) for x in comb.get("scheduled", ()))
            comb["step_sizes"] = {k: tuple(v) for k, v in comb.get("step_sizes", {}).items()}
            comb["turn_geometry"] = tuple(comb.get("turn_geometry", ()))
            d["combined"] = CombinedInfo(**comb)
        d["coupling"] = tuple(tuple(c) for c in d.get("coupling", ()))
        d["operating_points"] = tuple(dict(p) for p in d.get("operating_points", ()))
        return cls(**d)

    @classmethod
    def generic(cls, name: str, n_inputs: int, input_names: tuple[str, ...] | None = None,
                parameter_hash: str = "") -> PlantInfo:
        """A placeholder declaration for stored trials whose plant declared nothing (trials
        written by an older lim, or by a script): inputs ``u0..`` (or the names given),
        outputs ``e_along, e_cross, e_heading``, no limits, no defaults."""
        names = tuple(input_names or (f"u{k}" for k in range(n_inputs)))
        inputs = tuple(InputInfo(n, "", "", -math.inf, math.inf, 0.0) for n in names)
        outputs = (OutputInfo("e_along", "m"), OutputInfo("e_cross", "m"),
                   OutputInfo("e_heading", "deg"))
        return cls(name, parameter_hash, inputs, outputs, math.nan)
