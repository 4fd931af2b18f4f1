"""The plant interface: any astatic object lim can identify (ships, cars, wheeled robots).

A plant declares its inputs, states, operating point and actuator limits, and evaluates its
dynamics for a whole batch of trials at once. Subclass :class:`Plant`; load one from the
command line with ``--plant module:factory``, or a built-in one by name (``--plant robot``;
:func:`load_plant`).
"""

from __future__ import annotations

import copy
import hashlib
import json
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Self, cast

import numpy as np

from lim.core.base.errors import BadInput
from lim.core.plant.info import InputInfo, OutputInfo, PlantInfo


@dataclass(frozen=True)
class Variable:
    """A named signal with its unit, e.g. ``Variable("delta", "deg", "azipod angle")``."""

    name: str
    unit: str
    description: str = ""


@dataclass(frozen=True)
class OperatingPoint:
    """Inputs held at the operating point, and the steady speed they give.

    Attributes
    ----------
    inputs : dict of str to float
        Input name -> value in the input's unit (default plant: ``n`` 7, ``delta`` 0 deg).
    speed_mps : float
        Steady forward speed at the operating point ``u0`` [m/s]; the reference trajectory
        advances at this speed.
    """

    inputs: dict[str, float]
    speed_mps: float


class Plant(ABC):
    """A nonlinear plant simulated in batches, and its declaration.

    Subclasses set the class attributes and implement :meth:`derivatives`,
    :meth:`initial_state` and :meth:`pose`; they may override :meth:`compiled_simulator`
    with a compiled fast path that must agree with the generic RK4 of
    :mod:`lim.core.sim.simulate`.

    What a plant declares (names, units, limits, bands, rates, its outputs, the defaults of
    each channel, its screening criteria and known kinematics) is gathered by :meth:`info`
    into a :class:`~lim.core.plant.info.PlantInfo`, which everything after the simulator
    works from.

    Examples
    --------
    A plant is found by name (:func:`~lim.core.plant.load_plant`) and declares itself:

    >>> from lim.core import Plant, load_plant
    >>> robot = load_plant("robot")
    >>> isinstance(robot, Plant), robot.input_names
    (True, ('v_cmd', 'w_cmd'))
    >>> [(v.name, v.unit) for v in robot.outputs]
    [('ds', 'm'), ('de', 'm'), ('dth', 'deg')]
    """

    name: str = "plant"
    inputs: tuple[Variable, ...] = ()
    states: tuple[Variable, ...] = ()
    outputs: tuple[Variable, ...] = ()
    """The three output deviations: along-track, cross-track, heading (names and units)."""
    operating_point: OperatingPoint
    input_lower: np.ndarray
    """Actuator lower limits, shape (n_inputs,), input units."""
    input_upper: np.ndarray
    """Actuator upper limits, shape (n_inputs,), input units."""
    input_bands: dict[str, tuple[float, float]] = {}
    """Input name -> band designed commands stay in (default: the actuator limits)."""
    input_rates: dict[str, float] = {}
    """Input name -> largest command rate [unit/s] (for the MPC)."""
    dt_s: float = 0.1
    """Simulation step [s] every command, the closed loop and the report use unless given
    another (``--dt``): the largest step at which the fixed-step RK4 is still accurate for
    this plant (:func:`lim.core.plant.check_plant` compares it with half of it)."""
    description: str = ""
    derived_channels: dict = {}
    """Input name -> the :class:`~lim.core.plant.info.ChannelInfo` derived for a channel
    :meth:`channel_defaults` leaves out (set by :func:`~lim.core.plant.load_plant`,
    :mod:`lim.core.plant.derived`); the declared defaults win."""

    def channel_defaults(self) -> dict:
        """Input name -> :class:`~lim.core.plant.info.ChannelInfo`: the defaults of each
        channel (design grid, trial length, dynamics set-up). An input left out gets
        defaults derived from step runs of the plant when it is loaded
        (:mod:`lim.core.plant.derived`)."""
        return {}

    def combined_defaults(self):
        """The :class:`~lim.core.plant.info.CombinedInfo` of validation trials, or ``None``."""
        return None

    def default_criteria(self) -> dict:
        """The default screening criteria (a TOML document as a dict; ``{}``: none)."""
        return {}

    def coupling(self) -> tuple[tuple[str, str, float], ...]:
        """Known linearised kinematics between outputs, see :class:`PlantInfo`."""
        return ()

    def operating_grid(self) -> tuple[dict, ...]:
        """The operating points of a default family of LIMs (input name -> value each;
        ``()``: none), see :class:`~lim.core.plant.info.PlantInfo` ``operating_points``."""
        return ()

    def mpc_defaults(self) -> dict:
        """The plant's MPC tuning: :class:`~lim.core.control.mpc.MpcSettings` fields as a dict, the
        per-signal ones keyed by the plant's input or output names (``{}``: none; what is
        missing takes the generic fallbacks of :meth:`~lim.core.control.mpc.MpcSettings.for_plant`).
        Declared in :class:`~lim.core.plant.info.PlantInfo` (``mpc``)."""
        return {}

    def scenarios(self) -> dict:
        """The plant's closed-loop scenarios (``lim-core mpc``): name -> TOML file (a path or
        an :mod:`importlib.resources` traversable, format of :mod:`lim.core.control.closed_loop`),
        in run order; default none."""
        return {}

    def reference_model(self, ts_s: float = 1.0, plain: bool = False) -> dict:
        """The plant linearised at its operating point as an exported LIM (the JSON form of
        :func:`lim.core.ident.export.model_to_dict`): a reference for the MPC independent of
        identification (``lim-core mpc --models ideal``; ``plain``: plain input deviations,
        ``ideal-dn``).

        Raises
        ------
        BadInput
            The plant offers none (default).
        """
        raise BadInput(f"plant {self.name!r} has no linearised reference model ('ideal')")

    def info(self) -> PlantInfo:
        """The plant's declaration (built each call: cheap, no simulation)."""
        lower = np.asarray(self.input_lower, dtype=float)
        upper = np.asarray(self.input_upper, dtype=float)
        inputs = tuple(
            InputInfo(v.name, v.unit, v.description, float(lower[k]), float(upper[k]),
                      float(self.operating_point.inputs[v.name]),
                      # declared a (low, high) pair; PlantInfo.check judges it
                      cast("tuple[float, float]",
                           tuple(float(b) for b in self.input_bands[v.name]))
                      if v.name in self.input_bands else None,
                      self.input_rates.get(v.name))
            for k, v in enumerate(self.inputs))
        outputs = tuple(OutputInfo(v.name, v.unit, v.description) for v in self.outputs)
        channels = {**self.derived_channels, **self.channel_defaults()}
        channels = {n: channels[n] for n in self.input_names if n in channels}
        return PlantInfo(self.name, self.parameter_hash(), inputs, outputs,
                         float(self.operating_point.speed_mps), channels,
                         self.combined_defaults(), self.default_criteria(), self.coupling(),
                         dt_s=float(self.dt_s), description=self.description,
                         mpc=self.mpc_defaults(), operating_points=self.operating_grid())

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.inputs)

    def input_index(self, name: str) -> int:
        try:
            return self.input_names.index(name)
        except ValueError:
            raise BadInput(f"plant {self.name!r} has no input {name!r} "
                           f"(inputs: {', '.join(self.input_names)})", value=name) from None

    def operating_inputs(self) -> np.ndarray:
        """Input values at the operating point, shape (n_inputs,)."""
        return np.array([self.operating_point.inputs[n] for n in self.input_names], float)

    @abstractmethod
    def parameters(self) -> dict:
        """All parameter values as a JSON-serialisable dict (hashed for provenance)."""

    def parameter_hash(self) -> str:
        """Hash of the plant's name, parameters and design bands: trials whose commands or
        dynamics differ never share a key."""
        doc = {"name": self.name, "parameters": self.parameters()}
        if self.input_bands:
            doc["bands"] = {k: list(v) for k, v in self.input_bands.items()}
        text = json.dumps(doc, sort_keys=True, default=float)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @abstractmethod
    def initial_state(self) -> np.ndarray:
        """Steady state at the operating point with the pose at the origin, shape (n_states,)."""

    @abstractmethod
    def derivatives(self, state: np.ndarray, command: np.ndarray) -> np.ndarray:
        """State derivatives for a batch.

        Parameters
        ----------
        state : ndarray, shape (N, n_states)
        command : ndarray, shape (N, n_inputs)
            Commanded inputs (absolute values, input units), already within the limits.

        Returns
        -------
        ndarray, shape (N, n_states)
        """

    @abstractmethod
    def pose(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Earth-frame ``x_m``, ``y_m`` and heading ``psi_rad`` of states (..., n_states)."""

    def valid(self, state: np.ndarray) -> np.ndarray:
        """Which states are inside the plant's valid envelope, shape (N,) bool."""
        return np.all(np.isfinite(state), axis=-1)

    def envelope_reason(self, state: np.ndarray) -> str:
        """Why one state (n_states,) is invalid, in words (override to name the bound)."""
        s = np.asarray(state, dtype=float)
        if np.isnan(s).any():
            return "state became NaN"
        if np.isinf(s).any():
            return "state became infinite"
        return "state left the plant's valid envelope"

    def prepare_commands(self, commands: np.ndarray, dt_s: float) -> np.ndarray:
        """Commands (N, K, n_inputs) as the actuators receive them, e.g. with a dead time.

        The default passes them through; both simulation paths call this before integrating.
        """
        return commands

    @property
    def prepares_commands(self) -> bool:
        """Whether :meth:`prepare_commands` changes the commands (e.g. a dead time): the
        closed loop then passes it the whole command history every sample. Default: whether
        a subclass overrides it; a plant whose delay can be off says so exactly."""
        return type(self).prepare_commands is not Plant.prepare_commands

    def measurement_noise_std(self) -> np.ndarray:
        """Std of white measurement noise on the three output deviations, shape (3,).

        Zero by default; :func:`lim.core.sim.simulate.simulate_trials` adds it from the trial's
        own seed (``default_rng([seed, 1000])``).
        """
        return np.zeros(3)

    def actuated(self, states: np.ndarray) -> np.ndarray | None:
        """The inputs as the actuators achieved them, from states (..., n_states).

        Returns an array (..., n_inputs) in input units, or ``None`` when the plant has no
        actuator states (then identification uses the commands).
        """
        return None

    def with_parameters(self, **changes) -> Plant:
        """A copy with some parameters changed (names as in :meth:`parameters`).

        Raises
        ------
        BadInput
            The plant has no settable parameters (default), or an unknown name or bad value.
        """
        if not changes:
            return self
        raise BadInput(f"plant {self.name!r} has no settable parameters", param="parameters",
                       value=changes)

    def with_bands(self, bands: dict) -> Self:
        """A copy whose designed commands stay in other bands: input name -> ``(low, high)``
        in input units, or ``None`` for no band (the actuator limits).

        Raises
        ------
        BadInput
            An unknown input, ``low >= high``, a band outside the actuator limits or one
            that excludes the operating point (``param`` ``bands``).
        """
        merged = dict(self.input_bands)
        for name, band in bands.items():
            if name not in self.input_names:
                raise BadInput(f"plant {self.name!r} has no input {name!r} (inputs: "
                               f"{', '.join(self.input_names)})", param="bands", value=name)
            k = self.input_index(name)
            if band is None:
                merged.pop(name, None)
                continue
            lo, hi = (float(b) for b in band)
            lower, upper = float(self.input_lower[k]), float(self.input_upper[k])
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise BadInput(f"{name} [{lo:g}, {hi:g}] must have low < high", param="bands",
                               value=band)
            if lo < lower or hi > upper:
                raise BadInput(f"{name} [{lo:g}, {hi:g}] leaves the actuator limits "
                               f"[{lower:g}, {upper:g}]", param="bands", value=band)
            merged[name] = (lo, hi)
        op = self.operating_point.inputs
        for name, (lo, hi) in merged.items():
            if not lo <= op[name] <= hi:
                raise BadInput(f"{name} [{lo:g}, {hi:g}] excludes the operating point "
                               f"{op[name]:g}", param="bands", value=(lo, hi))
        new = copy.copy(self)
        new.input_bands = merged
        return new

    def with_operating_point(self, **inputs: float) -> Plant:
        """A copy at another operating point (input name -> value); the reference speed
        follows from the plant at that point.

        Raises
        ------
        BadInput
            The plant cannot move its operating point (default), an unknown input, or a value
            outside the actuator limits (``param`` ``operating_point``).
        """
        if not inputs:
            return self
        raise BadInput(f"plant {self.name!r} cannot move its operating point",
                       param="operating_point", value=inputs)

    def environments(self) -> dict[str, dict]:
        """Named disturbance presets for studies (``lim-core selection``): each
        ``{"parameters": {...}, "criteria": {...}, "description": str}`` (``criteria`` a
        criteria document merged onto the plant's: a prefilter, limits the disturbance breaks
        by itself); default none."""
        return {}

    def design_environment(self) -> str | None:
        """The disturbance (a key of :meth:`environments`) in which ``lim-core design``
        identifies the models it ranks its cells by: the random disturbance a response must
        stand out from, so that a small input std, whose response is small beside it, gives
        a worse model (the design's signal-to-noise; :mod:`lim.core.study.design`). ``None``
        (default): the calm plant, where nothing but the plant's nonlinearity limits a
        model."""
        return None

    def external_forces(self, seed: int, n_steps: int, dt_s: float) -> np.ndarray | None:
        """The environment's external forces over a trial of ``seed`` (e.g. wind), held over
        each step, shape (n_steps, n_force), or ``None`` when the plant has none (default).
        Seeded by the trial alone, like its inputs and its measurement noise."""
        return None

    def force_derivatives(self, state: np.ndarray, forces: np.ndarray) -> np.ndarray:
        """State derivatives (N, n_states) the external ``forces`` (N, n_force) add at
        ``state`` (N, n_states); needed only by plants whose :meth:`external_forces` gives
        some."""
        raise BadInput(f"plant {self.name!r} does not model external forces (no "
                       "force_derivatives)", param="forces")

    def with_current(self, speed_mps: float, direction_deg: float) -> Plant:
        """A copy in a uniform current of ``speed_mps`` [m/s] going towards
        ``direction_deg`` (earth frame), replacing any current it had (speed 0: none).

        Raises
        ------
        BadInput
            A nonzero current on a plant that does not model one (default), or a negative
            or non-finite value (``param`` ``current``).
        """
        if speed_mps == 0.0:
            return self
        raise BadInput(f"plant {self.name!r} does not model a current", param="current",
                       value=speed_mps)

    def compiled_stepper(self):
        """An optional compiled stepper for the closed loop, or ``None`` (default: the
        generic numpy RK4 of :mod:`lim.core.control.closed_loop`).

        If given, an object with ``method = "compiled"`` and ``step(state (n_states,),
        commands (K, n_inputs), forces (K, n_force), dt_s, out (K, n_states))`` returning
        ``(out, code, index)`` (code 0 ok, 1 NaN, 2 inf, 3 envelope; ``index`` the row of
        the first invalid state, -1 if none), agreeing with the generic stepper.
        """
        return None

    def compiled_simulator(self):
        """An optional compiled fast path, or ``None`` (the generic numpy RK4 is used).

        If given, a callable ``run(commands, dt_s, state0, u0_mps, keep_states, forces)``
        (``forces`` (N, K, n_force) or ``None``, see :meth:`external_forces`) returning
        ``(deviations (N, K+1, 3), code (N,), fail_step (N,), fail_state (N, n_states),
        states (N, K+1, n_states) or None, actuated (N, K+1, n_inputs) or None)`` with code
        0 ok, 1 NaN, 2 inf, 3 envelope,
        ``fail_step`` the sample index of the first invalid state (-1 if none) and
        ``fail_state`` that state; it must agree with the generic path of
        :func:`lim.core.sim.simulate.simulate_commands`.
        """
        return None

    def describe(self) -> dict:
        """Name, inputs, states, outputs, operating point and limits, JSON-serialisable."""
        return {
            "name": self.name,
            "inputs": [vars(v) for v in self.inputs],
            "states": [vars(v) for v in self.states],
            "outputs": [vars(v) for v in self.outputs],
            "operating_point": dict(self.operating_point.inputs,
                                    u=self.operating_point.speed_mps),
            "input_lower": self.input_lower.tolist(),
            "input_upper": self.input_upper.tolist(),
            "parameter_hash": self.parameter_hash(),
            "info": self.info().to_dict(),
        }
