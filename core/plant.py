"""The plant interface: any astatic object lim can identify (ships, cars, wheeled robots).

A plant declares its inputs, states, operating point and actuator limits, and evaluates its
dynamics for a whole batch of trials at once. Subclass :class:`Plant`; load one from the
command line with ``--plant module:factory`` (:func:`load_plant`).
"""

from __future__ import annotations

import hashlib
import importlib
import json
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from lim.core.errors import BadInput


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
    """A nonlinear plant simulated in batches.

    Subclasses set the class attributes and implement :meth:`derivatives`,
    :meth:`initial_state` and :meth:`pose`; they may override :meth:`simulate` with a
    compiled fast path that must agree with the generic RK4 of :mod:`lim.core.simulate`.
    """

    name: str = "plant"
    inputs: tuple[Variable, ...] = ()
    states: tuple[Variable, ...] = ()
    operating_point: OperatingPoint
    input_lower: np.ndarray
    """Actuator lower limits, shape (n_inputs,), input units."""
    input_upper: np.ndarray
    """Actuator upper limits, shape (n_inputs,), input units."""

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.inputs)

    def input_index(self, name: str) -> int:
        try:
            return self.input_names.index(name)
        except ValueError:
            raise BadInput(f"plant {self.name!r} has no input {name!r} "
                           f"(inputs: {', '.join(self.input_names)})") from None

    def operating_inputs(self) -> np.ndarray:
        """Input values at the operating point, shape (n_inputs,)."""
        return np.array([self.operating_point.inputs[n] for n in self.input_names], float)

    @abstractmethod
    def parameters(self) -> dict:
        """All parameter values as a JSON-serialisable dict (hashed for provenance)."""

    def parameter_hash(self) -> str:
        """Hash of the plant's name and parameters: trials on different plants never mix."""
        text = json.dumps({"name": self.name, "parameters": self.parameters()},
                          sort_keys=True, default=float)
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

    def measurement_noise_std(self) -> np.ndarray:
        """Std of white measurement noise on dx [m], dy [m], dpsi [deg], shape (3,).

        Zero by default; :func:`lim.core.simulate.simulate_trials` adds it from the trial's
        own seed (``default_rng([seed, 1000])``).
        """
        return np.zeros(3)

    def compiled_simulator(self):
        """An optional compiled fast path, or ``None`` (the generic numpy RK4 is used).

        If given, a callable ``run(commands, dt_s, state0, u0_mps, keep_states)`` returning
        ``(deviations (N, K+1, 3), code (N,), fail_step (N,), fail_state (N, n_states),
        states (N, K+1, n_states) or None)`` with code 0 ok, 1 NaN, 2 inf, 3 envelope,
        ``fail_step`` the sample index of the first invalid state (-1 if none) and
        ``fail_state`` that state; it must agree with the generic path of
        :func:`lim.core.simulate.simulate_commands`.
        """
        return None

    def describe(self) -> dict:
        """Name, inputs, states, operating point and limits, JSON-serialisable."""
        return {
            "name": self.name,
            "inputs": [vars(v) for v in self.inputs],
            "states": [vars(v) for v in self.states],
            "operating_point": dict(self.operating_point.inputs,
                                    u=self.operating_point.speed_mps),
            "input_lower": self.input_lower.tolist(),
            "input_upper": self.input_upper.tolist(),
            "parameter_hash": self.parameter_hash(),
        }


def load_plant(ref: str | None) -> Plant:
    """Instantiate a plant from ``"module:factory"``, or the default plant for ``None``.

    Raises
    ------
    BadInput
        The reference is malformed, the module cannot be imported, the factory is missing,
        raises, or does not return a :class:`Plant`.
    """
    if ref is None or ref == "default":
        from lim.core.plants.lng_carrier import LngCarrier

        return LngCarrier()
    if ":" not in ref:
        raise BadInput(f"--plant: expected module:factory, got {ref!r}")
    mod_name, _, attr = ref.partition(":")
    try:
        module = importlib.import_module(mod_name)
    except Exception as exc:  # any import failure of user code is bad input
        raise BadInput(f"--plant: cannot import module {mod_name!r}: {exc}") from None
    factory = getattr(module, attr, None)
    if factory is None:
        raise BadInput(f"--plant: module {mod_name!r} has no {attr!r}")
    try:
        plant = factory()
    except Exception as exc:
        raise BadInput(f"--plant: {ref} raised {type(exc).__name__}: {exc}") from None
    if not isinstance(plant, Plant):
        raise BadInput(f"--plant: {ref} returned {type(plant).__name__}, not a lim Plant")
    return plant
