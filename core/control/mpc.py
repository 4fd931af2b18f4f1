"""Linear MPC on a Linear Incremental Model (LIM), solved by OSQP.

The model is the exported LIM (:mod:`lim.core.ident.export`): ``x[k+1] = A x[k] + B v[k]``,
``dy[k] = C x[k]`` at the sample time ``ts_s``, where ``v`` are the model's inputs as its
:class:`~lim.core.ident.input_map.InputMap` defines them from the plant's commands ``u`` (default
plant: ``n`` [-] and ``delta`` [deg]): the plain deviation ``u - u0`` (the paper's LIM), the
thrust map ``(n|n| - n0^2) / (2 n0)`` or the ``pair`` (deviation and square), each of the
command (a model fed the achieved actuator position is refused: :class:`MpcModel`). The QP
decides, per command, its primary model input (:class:`MpcModel`), inverted exactly to the
command; the other terms of the map are evaluated along the previous plan and enter the
prediction as known inputs. A model without a map (lim 0.1) uses identity maps of its input
names.

The controller (:class:`Mpc`), at every sample ``k``:

1. **Observer.** A steady-state Kalman filter on the LIM augmented with disturbance states
   (:class:`KalmanObserver`), one drift rate ``d`` per output (as many disturbances as
   outputs: with a detectable augmented model the loop has no steady offset; Muske & Badgwell
   2002, Pannocchia & Rawlings 2003). ``integrator``: ``x[k+1] = A x + B v + ts C^+ d``, the
   drift enters the model's kinematic integrators, which is what a current (``dx'``, ``dy'``),
   a change of the supply ship's speed (``dx'``) or a steady yaw moment (``dpsi'``) is to a
   ship's LIM with exact integrators; ``output_ramp``: ``y = C x + w``, ``w[k+1] = w + ts d``,
   the same drift outside the model's dynamics, for black-box LIMs whose integrators are not
   exact (there ``C^+`` does not point along an integrator and a constant ``d`` gives no ramp);
   ``auto`` (default) takes ``integrator`` when ``A`` has an eigenvalue within 1e-6 of 1, else
   ``output_ramp``; ``output`` (``y = C x + d``) is refused on LIMs with integrators (not
   detectable). Tuning (:class:`MpcSettings`): measurement noise std per output (``R``),
   random-walk std of each drift per sample (``Q_d``), process noise entering as input noise
   ``B diag(std^2) B^T`` plus ``eps I`` (``Q_x``). The filter runs on a diagonally rebalanced
   copy of the model (:func:`balance_states`): identified models can come badly scaled.
2. **QP.** Condensed over the prediction horizon (default 60 s) with move blocking (the inputs
   are held over blocks of samples; default blocks 1, 1, 1, 1, 2, 2, 3, 4, 5, 5, ... samples,
   17 blocks for 60 samples). Cost (halved, as OSQP states it):
   ``sum_j ||(y_j - r_j) / s_y||^2`` over the horizon plus ``sum_b ||(v_b - v_{b-1}) / s_dv||^2``
   over the block moves (``v_{-1}`` the input applied last), plus ``rho2 sum s^2`` (and an
   optional ``rho1 sum s``) for the slacks ``s >= 0`` of the soft output bounds
   ``y_min - s s_y <= y_j <= y_max + s s_y``, one slack per output and constrained sample. Only
   moves are penalised, never the absolute input, so the disturbance model makes the tracking
   offset-free. Hard input constraints: the command band (by default the plant's design
   band, else its actuator limits: for the built-in ship ``n`` in 6..8, the paper's "azipod
   set-points should oscillate between 6 and 8", and ``delta`` within +-35 deg) and the
   command rate limits (the plant's declared rates: ``n`` 0.2 1/s, ``delta`` 15 deg/s), the
   rate limit applied to every block change (a block changes in one sample). Through a
   nonlinear map, the band is mapped exactly (maps are monotonic) and the rate limit
   conservatively, with the map's smallest slope over the band. The QP is set up once in OSQP
   (sparse matrices), then ``update`` (``q``, ``l``, ``u``) and a warm-started ``solve`` at every
   sample. The quadratic-only slack penalty is deliberate: a large linear (exact) penalty makes
   OSQP's ADMM build large duals slowly, and QPs then stop at the iteration limit.
3. The first block's input is mapped back to a command and projected on the exact command
   constraints (band, rate); how far the QP's answer lay outside them is reported
   (``constraint_excess``). A QP whose status is not "solved" (``solved inaccurate`` and
   ``maximum iterations reached`` included) raises :class:`QpFailed` naming the sample and
   OSQP's status, or is returned flagged (``raise_on_failure=False``, the previous command
   held), never used silently.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from numpy.typing import ArrayLike

from lim.core.base.errors import BadInput, LimError, Source
from lim.core.base.input_file import MODEL_LIMIT_BYTES, read_bounded_text
from lim.core.ident.export import model_from_dict
from lim.core.ident.input_map import InputMap
from lim.core.ident.model import LimModel
from lim.core.plant.info import PlantInfo

DEFAULT_HORIZON_S = 60.0
"""Prediction horizon [s] (issue 11: 60 s)."""


# ====================================================================== input maps

PRIMARY_KINDS = ("deviation", "thrust")
"""Map terms the QP can decide and invert: one per command (monotonic in it)."""


def _number(value, where: str, source: Source | None = None) -> float:
    """``value`` of the setting ``where`` (its key) as a finite float."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise BadInput(f"must be a number, got {type(value).__name__} {value!r}", param=where,
                       value=value, source=source)
    value = float(value)
    if not math.isfinite(value):
        raise BadInput(f"must be finite, got {value!r}", param=where, value=value,
                       source=source)
    return value


@dataclass(frozen=True)
class CommandMap:
    """The monotonic map between one absolute command ``u`` and its primary model input
    ``v`` (a :class:`~lim.core.ident.input_map.MapTerm` of kind ``deviation`` or ``thrust``).

    ``deviation``: ``v = u - u0``; ``thrust``: ``v = (u|u| - u0^2) / (2 u0)``, so
    ``dv/du = |u| / u0`` (1 at the operating point).

    Attributes
    ----------
    kind : {"deviation", "thrust"}
    u0 : float
        The command at the operating point (``v = 0``), command units.
    """
    kind: str
    u0: float

    def forward(self, command):
        """Model input of absolute commands (scalar or ndarray)."""
        u = np.asarray(command, dtype=float)
        if self.kind == "thrust":
            return (u * np.abs(u) - self.u0**2) / (2.0 * self.u0)
        return u - self.u0

    def inverse(self, v):
        """Absolute command of model inputs."""
        v = np.asarray(v, dtype=float)
        if self.kind == "thrust":
            m = 2.0 * self.u0 * v + self.u0**2
            return np.sign(m) * np.sqrt(np.abs(m))
        return v + self.u0

    def min_slope(self, lo: float, hi: float) -> float:
        """Smallest ``dv/du`` over the command interval ``[lo, hi]``."""
        if self.kind != "thrust":
            return 1.0
        if lo <= 0.0 <= hi:
            return 0.0
        return min(abs(lo), abs(hi)) / abs(self.u0)


# ====================================================================== the model

@dataclass
class MpcModel:
    """The LIM as the MPC uses it: discrete matrices, names and the input map.

    The QP decides one *primary* model input per command (the first ``deviation`` or
    ``thrust`` term of that plant input: invertible, so the command follows exactly); every
    other term of the map (the ``square`` of a ``pair``, a ``scaled`` term) is a *secondary*
    input, evaluated along the controller's previous plan and entering the prediction as a
    known input. A map with an ``actuated`` term (the model fed the position its actuator
    reached) is refused: the MPC sends commands (:mod:`lim.core.ident.actuator`).

    Attributes
    ----------
    A, B, C : ndarray, shapes (n, n), (n, w), (p, n)
        ``w`` = the map's width (every model input).
    ts_s : float
        Sample time [s].
    input_map : InputMap
        The model inputs as functions of the plant's inputs.
    output_names : tuple of str
    operating_point : dict
    provenance : dict
    """
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    ts_s: float
    input_map: InputMap
    output_names: tuple[str, ...]
    operating_point: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.A = np.atleast_2d(np.asarray(self.A, dtype=float))
        n = self.A.shape[0]
        if self.A.shape != (n, n):
            raise BadInput(f"A must be square, got shape {self.A.shape}", param="model")
        self.B = np.asarray(self.B, dtype=float).reshape(n, -1)
        self.C = np.asarray(self.C, dtype=float).reshape(-1, n)
        for name in ("A", "B", "C"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise BadInput(f"matrix {name} has NaN or inf", param="model")
        if not (math.isfinite(self.ts_s) and self.ts_s > 0):
            raise BadInput(f"ts_s must be a finite number > 0, got {self.ts_s!r}",
                           param="model")
        self.output_names = tuple(self.output_names)
        if len(self.output_names) != self.C.shape[0]:
            raise BadInput(f"{len(self.output_names)} output_names for {self.C.shape[0]} "
                           "outputs", param="model")
        if self.input_map.width != self.B.shape[1]:
            raise BadInput(f"the input map gives {self.input_map.width} inputs, B has "
                           f"{self.B.shape[1]} columns", param="model")
        if self.input_map.uses_actuated:
            achieved = [t.name for t in self.input_map.terms if t.source == "actuated"]
            raise BadInput(f"input {achieved[0]} is the position the actuator reached, not "
                           "the command the MPC sends: fed commands, the model leads the "
                           "plant by the actuator's lag; identify it command-driven (the "
                           "'servo' input map)", param="model", value=achieved[0])
        primary: dict[str, int] = {}
        for j, t in enumerate(self.input_map.terms):
            if t.kind in PRIMARY_KINDS and t.input not in primary:
                primary[t.input] = j
        driven = {t.input for t in self.input_map.terms}
        lacking = sorted(driven - set(primary))
        if lacking:
            raise BadInput(f"input map has no deviation or thrust term of {lacking[0]!r}; the "
                           "MPC decides a command through such a term", param="model")
        order = [u for u in self.input_map.plant_inputs if u in primary]
        self.plant_inputs = tuple(order)
        self.primary = tuple(primary[u] for u in order)
        self.secondary = tuple(j for j in range(self.input_map.width)
                               if j not in self.primary)
        terms = self.input_map.terms
        self.maps = tuple(CommandMap(terms[j].kind, float(terms[j].u0)) for j in self.primary)
        self._column = tuple(self.input_map.plant_inputs.index(u) for u in order)

    @property
    def order(self) -> int:
        return int(self.A.shape[0])

    @property
    def input_names(self) -> tuple[str, ...]:
        """Every model input (the map's terms)."""
        return self.input_map.names

    @property
    def B_primary(self) -> np.ndarray:
        return self.B[:, list(self.primary)]

    @property
    def B_secondary(self) -> np.ndarray:
        return self.B[:, list(self.secondary)]

    @property
    def operating_commands(self) -> np.ndarray:
        """Commands at the operating point (``v = 0``), shape (m,)."""
        return np.array([mp.u0 for mp in self.maps])

    def to_v(self, command) -> np.ndarray:
        """Primary model inputs of absolute commands (m,) or (K, m)."""
        c = np.asarray(command, dtype=float)
        return np.stack([mp.forward(c[..., i]) for i, mp in enumerate(self.maps)], axis=-1)

    def to_command(self, v) -> np.ndarray:
        """Absolute commands of primary model inputs (m,) or (K, m)."""
        v = np.asarray(v, dtype=float)
        return np.stack([mp.inverse(v[..., i]) for i, mp in enumerate(self.maps)], axis=-1)

    def model_inputs(self, command) -> np.ndarray:
        """Every model input (K, w) of absolute commands (K, m) or (m,) -> (w,)."""
        c = np.asarray(command, dtype=float)
        single = c.ndim == 1
        c = np.atleast_2d(c)
        du = np.zeros((c.shape[0], len(self.input_map.plant_inputs)))
        du[:, list(self._column)] = c - self.operating_commands
        v = self.input_map.model_inputs(du)
        return v[0] if single else v

    @classmethod
    def from_lim(cls, lim: LimModel) -> MpcModel:
        """From a :class:`~lim.core.ident.model.LimModel` (a map-less model: identity maps of
        its inputs' names without the leading ``d``)."""
        if np.any(lim.D != 0.0):
            raise BadInput("D is not zero; the MPC needs a strictly proper LIM "
                           "(dy[k] = C x[k])", param="model")
        imap = lim.input_map
        if imap is None:
            names = [n[1:] if n.startswith("d") and len(n) > 1 else n for n in lim.input_names]
            op = lim.operating_point
            u0 = [float(op.get(n, op.get(f"{n}_deg", 0.0))) for n in names]
            imap = InputMap.identity(names, u0, list(lim.input_units))
        return cls(A=lim.A, B=lim.B, C=lim.C, ts_s=lim.ts_s, input_map=imap,
                   output_names=lim.output_names, operating_point=dict(lim.operating_point),
                   provenance=dict(lim.provenance))

    @classmethod
    def from_dict(cls, d: Mapping) -> MpcModel:
        """From the exported JSON form (:func:`lim.core.ident.export.model_to_dict`).

        Raises
        ------
        BadInput
            Not a lim model, a missing key, a nonzero ``D`` (the MPC assumes ``D = 0``, as
            the LIM is identified), or a bad input map.
        """
        return cls.from_lim(model_from_dict(dict(d)))

    @classmethod
    def load(cls, path: str | Path) -> MpcModel:
        """Read an exported JSON model (see :meth:`from_dict`)."""
        try:
            d = json.loads(read_bounded_text(path, MODEL_LIMIT_BYTES))
        except FileNotFoundError:
            raise BadInput("the model file does not exist", source=Source(str(path))
                           ) from None
        except json.JSONDecodeError as exc:
            raise BadInput(f"not valid JSON ({exc.msg})",
                           source=Source(str(path), exc.lineno, exc.colno)) from None
        try:
            return cls.from_dict(d)
        except BadInput as exc:
            raise exc.replace(source=Source(str(path))) from None

    def balanced(self) -> MpcModel:
        """The same model in diagonally rescaled state coordinates (:func:`balance_states`).

        Identified models may come badly scaled (entries of ``C`` of 1e7 and of ``B`` of
        1e-7 for the same state); the observer and the QP are computed on this copy.
        """
        A, B, C, _ = balance_states(self.A, self.B, self.C)
        return replace(self, A=A, B=B, C=C)

    def with_input_map(self, input_map: InputMap) -> MpcModel:
        """A copy with another map of the same width (e.g. thrust instead of deviation)."""
        return replace(self, input_map=input_map)


def balance_states(A: np.ndarray, B: np.ndarray, C: np.ndarray, max_sweeps: int = 100
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Diagonal state scaling ``x = diag(t) x'`` balancing ``[[A, B], [C, 0]]`` (as MATLAB's
    ``ssbal``): for every state the norm of its row (of ``A`` and ``B``) and of its column (of
    ``A`` and ``C``), diagonal excluded, are made about equal, in powers of 2 (exact in
    floating point). The input-output map is unchanged.

    Returns
    -------
    A', B', C' : the scaled matrices (``diag(t)^-1 A diag(t)``, ``diag(t)^-1 B``, ``C diag(t)``)
    t : ndarray, shape (n,)
    """
    A = np.array(A, dtype=float)
    B = np.array(B, dtype=float)
    C = np.array(C, dtype=float)
    n = A.shape[0]
    t = np.ones(n)
    for _ in range(max_sweeps):
        done = True
        for i in range(n):
            off_col = np.hypot(np.linalg.norm(np.delete(A[:, i], i)), np.linalg.norm(C[:, i]))
            off_row = np.hypot(np.linalg.norm(np.delete(A[i, :], i)), np.linalg.norm(B[i, :]))
            if off_col == 0.0 or off_row == 0.0:
                continue
            f = 2.0 ** np.round(0.5 * np.log2(off_row / off_col))
            if f == 1.0:
                continue
            done = False
            A[:, i] *= f
            A[i, :] /= f
            C[:, i] *= f
            B[i, :] /= f
            t[i] *= f
        if done:
            break
    return A, B, C, t


# ====================================================================== settings

def _pairs(value, where: str, source: Source | None = None) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise BadInput(f"must be a pair [low, high], got {value!r}", param=where, value=value,
                       source=source)
    lo = _number(value[0], f"{where}[0]", source)
    hi = _number(value[1], f"{where}[1]", source)
    if lo > hi:
        raise BadInput(f"low {lo} above high {hi}", param=where, value=value, source=source)
    return lo, hi


INPUT_KEYED = ("move_scale", "command_bounds", "rate_limits_per_s", "process_std")
"""Settings keyed by the plant's input (command) names."""

OUTPUT_KEYED = ("output_scale", "output_bounds", "measurement_std", "disturbance_std",
                "divergence_limits")
"""Settings keyed by the plant's (the model's) output names."""

PAIRED = ("command_bounds", "output_bounds")
"""Settings whose values are ``[low, high]`` pairs (the others are numbers)."""

GENERIC_RATE_FRACTION_PER_S = 0.1
"""Fallback command rate limit: this share of the command range per second (the band
crossed in 10 s)."""

GENERIC_INPUT_FRACTIONS = {"move_scale": 0.05, "process_std": 0.025}
"""Fallback move scale and process noise std: these shares of the command range (in the
model input's units, which near the operating point are the command's)."""

GENERIC_OUTPUT_SIZES = {"output_scale": 0.5, "output_bounds": 10.0, "measurement_std": 0.05,
                        "disturbance_std": 0.002, "divergence_limits": 50.0}
"""Fallback output settings in multiples of the output's unit size (:data:`UNIT_SIZE`):
tracking scale 0.5, soft bounds +-10, measurement std 0.05, drift-rate random walk 0.002 per
second and sample, divergence at 50."""

UNIT_SIZE = {"m": 1.0, "deg": 1.0, "rad": math.pi / 180.0}
"""Size of one unit of an output for the generic fallbacks (others: 1): a radian output is
treated as degrees."""


@dataclass(frozen=True)
class MpcSettings:
    """Horizon, weights, constraints, observer tuning and solver options.

    Dictionaries are keyed by the plant's command names (:data:`INPUT_KEYED`) or the
    model's output names (:data:`OUTPUT_KEYED`), values in those signals' units. A plant
    declares its tuning (:meth:`lim.core.plant.Plant.mpc_defaults`);
    :meth:`for_plant` completes it with generic fallbacks. ``MpcSettings()`` has empty
    dictionaries: give every entry (as the tests of a known linear plant do) or use
    :meth:`for_plant`.

    Attributes
    ----------
    horizon_s : float
        Prediction horizon [s], rounded to whole samples (default 60).
    move_blocks : tuple of int or None
        Lengths [samples] of the blocks over which the inputs are held, summing to the
        horizon; ``None``: 1, 1, 1, 1, 2, 2, 3, 4, 5, 5, 5, ... (the last one cut to fit).
    output_scale : dict
        Tracking error that costs 1 per sample (weight ``1 / scale^2``), output units.
    move_scale : dict
        Block move (in model-input units, ``v``) that costs 1.
    command_bounds : dict
        Hard command band ``(low, high)``, within the plant's actuator limits (a band beyond
        them is refused).
    rate_limits_per_s : dict
        Hard command rate limits [command unit/s].
    output_bounds : dict
        Soft output bounds ``(low, high)``, output units.
    divergence_limits : dict
        ``|deviation|`` beyond which a closed-loop run is stopped as diverged, output
        units (:mod:`lim.core.control.closed_loop`).
    slack_quadratic, slack_linear : float
        Slack penalties ``rho2`` (1e3) and ``rho1`` (0), slacks in output scales: a
        violation of one output scale at one sample costs 1,000 times a tracking error of
        one scale.
    soft_every : int
        The soft output bounds apply at every ``soft_every``-th predicted sample (1).
    slack_per_step : bool
        One slack per output and constrained sample (True), else one per output.
    disturbance_model : {"auto", "integrator", "output_ramp", "output"}
        See :class:`KalmanObserver` (default ``auto``).
    measurement_std : dict
        Observer ``R``: measurement noise std per output, output units.
    disturbance_std : dict
        Observer ``Q_d``: random-walk std per sample of each output's disturbance (drift
        rate), output units per s.
    process_std : dict
        Observer ``Q_x = B diag(std^2) B^T + eps I``, std in model-input units.
    process_eps : float
        ``eps`` of ``Q_x`` (1e-8).
    preview : bool
        The controller sees the future reference over the horizon (False: only the
        current value, held).
    eps_abs, eps_rel : float
        OSQP tolerances (1e-5, 1e-5).
    max_iter : int
        OSQP iteration limit (4000).
    polish : bool
        OSQP solution polishing (False).
    """
    horizon_s: float = DEFAULT_HORIZON_S
    move_blocks: tuple[int, ...] | None = None
    output_scale: dict = field(default_factory=dict)
    move_scale: dict = field(default_factory=dict)
    command_bounds: dict = field(default_factory=dict)
    rate_limits_per_s: dict = field(default_factory=dict)
    output_bounds: dict = field(default_factory=dict)
    divergence_limits: dict = field(default_factory=dict)
    slack_quadratic: float = 1e3
    slack_linear: float = 0.0
    soft_every: int = 1
    slack_per_step: bool = True
    disturbance_model: str = "auto"
    measurement_std: dict = field(default_factory=dict)
    disturbance_std: dict = field(default_factory=dict)
    process_std: dict = field(default_factory=dict)
    process_eps: float = 1e-8
    preview: bool = False
    eps_abs: float = 1e-5
    eps_rel: float = 1e-5
    max_iter: int = 4000
    polish: bool = False

    def to_dict(self) -> dict:
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, dict):
                v = {k: (list(x) if isinstance(x, tuple) else x) for k, x in v.items()}
            elif isinstance(v, tuple):
                v = list(v)
            out[f.name] = v
        return out

    @classmethod
    def for_plant(cls, plant, overrides: Mapping | None = None,
                  where: str = "mpc", source: Source | None = None) -> MpcSettings:
        """The settings of a plant: its declared tuning, generic fallbacks for the rest,
        then ``overrides`` (e.g. a scenario's ``[mpc]`` table), names checked.

        Fallbacks, per input: the command band is the input's design band, else its
        actuator limits; the rate limit its declared rate (``input_rates``), else
        :data:`GENERIC_RATE_FRACTION_PER_S` of the band per second; the move scale and the
        process noise std :data:`GENERIC_INPUT_FRACTIONS` of the band. Per output:
        :data:`GENERIC_OUTPUT_SIZES` in units of :data:`UNIT_SIZE`.

        Parameters
        ----------
        plant : Plant or PlantInfo
        overrides : mapping, optional
            Changes in the form of :meth:`from_dict` (tables merge key by key).
        where : str
            The key of ``overrides``, the prefix of its errors' ``param``.
        source : Source, optional
            The file ``overrides`` came from, their errors' ``source``.

        Raises
        ------
        BadInput
            A key naming no input or output of the plant, a wrong-typed value, or an input
            without a finite band or actuator limits and no declared command bounds.
        """
        info = plant if isinstance(plant, PlantInfo) else plant.info()
        declared = cls.from_dict(info.mpc or {}, where="mpc_defaults", info=info,
                                 source=Source(f"plant {info.name!r}"))
        filled: dict[str, Any] = {name: dict(getattr(declared, name)) for name in INPUT_KEYED}
        bounds = filled["command_bounds"]
        for i in info.inputs:
            if i.name not in bounds:
                band = i.band or (i.lower, i.upper)
                if not all(math.isfinite(b) for b in band):
                    raise BadInput(f"plant {info.name!r} declares no finite band or actuator "
                                   "limits; give the command bounds",
                                   param=f"{where}.command_bounds.{i.name}")
                bounds[i.name] = (float(band[0]), float(band[1]))
        for i in info.inputs:
            span = bounds[i.name][1] - bounds[i.name][0]
            if i.name not in filled["rate_limits_per_s"]:
                filled["rate_limits_per_s"][i.name] = (
                    float(i.rate_per_s) if i.rate_per_s is not None
                    else GENERIC_RATE_FRACTION_PER_S * span)
            for name, share in GENERIC_INPUT_FRACTIONS.items():
                filled[name].setdefault(i.name, share * span)
        for name, size in GENERIC_OUTPUT_SIZES.items():
            d = dict(getattr(declared, name))
            for o in info.outputs:
                unit = UNIT_SIZE.get(o.unit, 1.0) * size
                d.setdefault(o.name, (-unit, unit) if name in PAIRED else unit)
            filled[name] = d
        base = replace(declared, **filled)
        if overrides:
            base = cls.from_dict(overrides, where=where, base=base, info=info, source=source)
        return base

    @classmethod
    def from_dict(cls, d: Mapping, where: str = "mpc", base: MpcSettings | None = None,
                  info=None, source: Source | None = None) -> MpcSettings:
        """``base`` (default ``MpcSettings()``) overridden by ``d`` (e.g. a scenario's
        ``[mpc]`` table).

        Dictionary-valued settings are merged key by key with the base's.

        Parameters
        ----------
        d : mapping
        where : str
            The key of ``d``: errors' ``param`` is ``where.key``.
        base : MpcSettings, optional
        info : PlantInfo, optional
            When given, the keys of the per-signal tables must be its input or output
            names.
        source : Source, optional
            The file ``d`` came from, the errors' ``source``.

        Raises
        ------
        BadInput
            An unknown key, a name the plant lacks, or a wrong-typed value, ``param``
            ``where.key``.
        """
        if not isinstance(d, Mapping):
            raise BadInput(f"must be a table, got {type(d).__name__}", param=where,
                           source=source)
        base = cls() if base is None else base
        kinds = {f.name: f for f in fields(cls)}
        changes: dict[str, Any] = {}
        for key, value in d.items():
            if key not in kinds:
                raise BadInput(f"unknown key {key!r} (known: {', '.join(sorted(kinds))})",
                               param=where, value=key, source=source)
            current = getattr(base, key)
            w = f"{where}.{key}"
            if isinstance(current, dict):
                if not isinstance(value, Mapping):
                    raise BadInput(f"must be a table, got {type(value).__name__}", param=w,
                                   value=value, source=source)
                if info is not None:
                    names = info.input_names if key in INPUT_KEYED else info.output_names
                    kind = "input" if key in INPUT_KEYED else "output"
                    for k in value:
                        if k not in names:
                            raise BadInput(f"plant {info.name!r} has no {kind} {k!r} "
                                           f"({kind}s: {', '.join(names)})", param=w,
                                           value=k, source=source)
                merged = dict(current)
                for k, x in value.items():
                    merged[k] = _pairs(x, f"{w}.{k}", source) if key in PAIRED else _number(
                        x, f"{w}.{k}", source)
                changes[key] = merged
            elif key == "move_blocks":
                if value is None:
                    changes[key] = None
                    continue
                if (not isinstance(value, (list, tuple)) or not value
                        or any(isinstance(b, bool) or not isinstance(b, int) or b < 1
                               for b in value)):
                    raise BadInput(f"must be a list of integers >= 1, got {value!r}", param=w,
                                   value=value, source=source)
                changes[key] = tuple(value)
            elif isinstance(current, bool):
                if not isinstance(value, bool):
                    raise BadInput(f"must be true or false, got {value!r}", param=w,
                                   value=value, source=source)
                changes[key] = value
            elif isinstance(current, str):
                if not isinstance(value, str):
                    raise BadInput(f"must be a string, got {value!r}", param=w, value=value,
                                   source=source)
                changes[key] = value
            elif isinstance(current, int):
                if isinstance(value, bool) or not isinstance(value, int):
                    raise BadInput(f"must be an integer, got {value!r}", param=w, value=value,
                                   source=source)
                changes[key] = value
            else:
                changes[key] = _number(value, w, source)
        return replace(base, **changes)


def default_blocks(n_steps: int) -> tuple[int, ...]:
    """Move-blocking lengths 1, 1, 1, 1, 2, 2, 3, 4, 5, 5, ... summing to ``n_steps``."""
    pattern = [1, 1, 1, 1, 2, 2, 3, 4]
    blocks, total = [], 0
    i = 0
    while total < n_steps:
        b = pattern[i] if i < len(pattern) else 5
        b = min(b, n_steps - total)
        blocks.append(b)
        total += b
        i += 1
    return tuple(blocks)


# ====================================================================== observer

DISTURBANCE_MODELS = ("auto", "integrator", "output_ramp", "output")


def resolve_disturbance_model(model: MpcModel, kind: str) -> str:
    """``auto`` -> ``integrator`` when ``A`` has an exact integrator (an eigenvalue within
    1e-6 of 1, as the kinematics of a LIM are meant to be), else ``output_ramp``."""
    if kind not in DISTURBANCE_MODELS:
        raise BadInput(f"expected one of {', '.join(DISTURBANCE_MODELS)}, got {kind!r}",
                       param="mpc.disturbance_model", value=kind)
    if kind != "auto":
        return kind
    eig = np.linalg.eigvals(model.A)
    return "integrator" if np.any(np.abs(eig - 1.0) < 1e-6) else "output_ramp"


class KalmanObserver:
    """Steady-state Kalman filter on the LIM augmented with output disturbances.

    Disturbance models (``settings.disturbance_model``):

    - ``integrator``: ``x[k+1] = A x + B v + ts C^+ d``, ``d`` a random walk (p states): a
      drift rate of each output entering the model's integrators;
    - ``output_ramp``: ``y = C x + w``, ``w[k+1] = w + ts d`` (2p states): a ramp on the
      outputs outside the model's dynamics, for black-box LIMs without exact integrators
      (on a LIM with integrators ``w`` is not detectable and the model is refused);
    - ``output``: ``y = C x + d`` (p states), a constant output offset;
    - ``auto``: :func:`resolve_disturbance_model`.

    Parameters
    ----------
    model : MpcModel
    settings : MpcSettings

    Attributes
    ----------
    kind : str
        The disturbance model used.
    A, B, C : ndarray
        Augmented matrices (the model's states, then the disturbance states).
    gain : ndarray
        Filter gain ``L`` of ``xi[k|k] = xi[k|k-1] + L (y[k] - C xi[k|k-1])``.
    """
    def __init__(self, model: MpcModel, settings: MpcSettings):
        n, m = model.B.shape
        p = model.C.shape[0]
        kind = resolve_disturbance_model(model, settings.disturbance_model)
        self.kind = kind
        nd = 2 * p if kind == "output_ramp" else p
        A = np.zeros((n + nd, n + nd))
        A[:n, :n] = model.A
        A[n:, n:] = np.eye(nd)
        C = np.zeros((p, n + nd))
        C[:, :n] = model.C
        if kind == "integrator":
            A[:n, n:] = model.ts_s * np.linalg.pinv(model.C)
        elif kind == "output":
            C[:, n:] = np.eye(p)
        else:                                        # output_ramp: [w; d]
            A[n:n + p, n + p:] = model.ts_s * np.eye(p)
            C[:, n:n + p] = np.eye(p)
        B = np.zeros((n + nd, m))
        B[:n] = model.B
        self.A, self.B, self.C = A, B, C
        self.n_model = n
        _check_detectable(A, C, kind)
        r_std = _vector(settings.measurement_std, model.output_names, "mpc.measurement_std")
        d_std = _vector(settings.disturbance_std, model.output_names, "mpc.disturbance_std")
        w_std = _vector(settings.process_std, model.plant_inputs, "mpc.process_std")
        if np.any(r_std <= 0):
            raise BadInput("every value must be > 0", param="mpc.measurement_std")
        if np.any(d_std < 0) or np.any(w_std < 0) or settings.process_eps < 0:
            raise BadInput("observer noise std values must be >= 0", param="mpc")
        Q = np.zeros((n + nd, n + nd))
        Bp = model.B_primary
        Q[:n, :n] = Bp @ np.diag(w_std**2) @ Bp.T + settings.process_eps * np.eye(n)
        q_d = np.maximum(d_std, 1e-12) ** 2
        Q[n + nd - p:, n + nd - p:] = np.diag(q_d)
        if kind == "output_ramp":                    # the offset w wanders a little too
            Q[n:n + p, n:n + p] = np.diag(q_d * model.ts_s**2)
        R = np.diag(r_std**2)
        try:
            P = sla.solve_discrete_are(A.T, C.T, Q, R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise LimError(f"observer: no steady-state Kalman filter for this model and "
                           f"disturbance model {kind!r} ({exc})") from None
        self.gain = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
        err = (np.eye(n + nd) - self.gain @ C) @ A
        rho = float(np.max(np.abs(np.linalg.eigvals(err))))
        if not rho < 1.0:
            raise LimError(f"observer: estimation error not stable (spectral radius "
                           f"{rho:.6g}); the augmented model is not detectable")
        self.error_spectral_radius = rho
        self.prior = np.zeros(n + p)
        self.estimate = np.zeros(n + p)

    def reset(self, xi0: np.ndarray | None = None) -> None:
        """Start from ``xi0`` (default: at rest at the operating point, no disturbance)."""
        self.prior = np.zeros(self.A.shape[0]) if xi0 is None else np.array(xi0, float)
        self.estimate = self.prior.copy()

    def correct(self, y: np.ndarray) -> np.ndarray:
        """Filtered estimate from the measurement ``y`` (p,) of this sample."""
        self.estimate = self.prior + self.gain @ (np.asarray(y, float) - self.C @ self.prior)
        return self.estimate

    def predict(self, v: np.ndarray) -> None:
        """Prior of the next sample, given every model input ``v`` (w,) applied now."""
        self.prior = self.A @ self.estimate + self.B @ np.asarray(v, float)

    @property
    def disturbance(self) -> np.ndarray:
        """Current disturbance estimate (p,): the drift rate [output units per s] for
        ``integrator`` and ``output_ramp``, the offset [output units] for ``output``."""
        return self.estimate[-self.C.shape[0]:]


def _check_detectable(A: np.ndarray, C: np.ndarray, kind: str) -> None:
    """PBH test of every mode of ``A`` on or outside the unit circle."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if abs(lam) < 1.0 - 1e-9:
            continue
        pbh = np.vstack([A - lam * np.eye(n), C])
        s = np.linalg.svd(pbh, compute_uv=False)
        if s[-1] <= 1e-9 * max(1.0, s[0]):
            raise BadInput(f"{kind!r}: the augmented model is not detectable (mode "
                           f"{complex(lam):.6g}); use 'integrator' on a LIM with exact "
                           "integrators", param="mpc.disturbance_model", value=kind)


def _vector(d: Mapping, names: Sequence[str], where: str) -> np.ndarray:
    out = []
    for name in names:
        if name not in d:
            raise BadInput(f"no value for {name!r}", param=where)
        out.append(_number(d[name], f"{where}.{name}"))
    return np.array(out)


# ====================================================================== the controller

class QpFailed(LimError):
    """The QP of a sample was not solved.

    Attributes
    ----------
    step : int
        Sample index (0 = the first call of :meth:`Mpc.step` after a reset).
    status : str
        OSQP's status text (e.g. ``"maximum iterations reached"``).
    """
    def __init__(self, step: int, status: str):
        super().__init__(f"MPC QP not solved at step {step}: OSQP status {status!r}")
        self.step = step
        self.status = status


@dataclass
class MpcStep:
    """One sample of the controller.

    Attributes
    ----------
    step : int
    command : ndarray, shape (m,)
        Absolute command to apply (within the hard constraints).
    v : ndarray, shape (m,)
        Model input of ``command``.
    solved : bool
    status : str
        OSQP status.
    iterations : int
    solve_time_s : float
        Wall time of the QP update and solve [s].
    constraint_excess : ndarray, shape (m,)
        How far the QP's first move lay outside the exact command constraints, command
        units (0 within OSQP's tolerance); the command was projected back.
    slack : ndarray, shape (p,)
        Soft-constraint slacks (output scales).
    predicted : ndarray, shape (N, p)
        Predicted outputs over the horizon.
    """
    step: int
    command: np.ndarray
    v: np.ndarray
    solved: bool
    status: str
    iterations: int
    solve_time_s: float
    constraint_excess: np.ndarray
    slack: np.ndarray
    predicted: np.ndarray


class Mpc:
    """Linear offset-free MPC on a LIM (see the module docstring).

    Parameters
    ----------
    model : MpcModel
    settings : MpcSettings
        E.g. :meth:`MpcSettings.for_plant` of the plant the model is of.
    actuator_limits : (lower, upper) sequences of float, optional
        The plant's actuator limits per model input's command (``plant.input_lower`` /
        ``input_upper`` reordered); the command band is intersected with them.

    Raises
    ------
    BadInput
        Missing settings for an input or output, a band outside the actuator limits, a rate
        limit <= 0, a horizon shorter than one sample, blocks not summing to the horizon, a
        map whose slope vanishes in the band, or soft bounds that exclude the operating point.
    """
    def __init__(self, model: MpcModel, settings: MpcSettings,
                 actuator_limits: tuple[ArrayLike, ArrayLike] | None = None):
        import osqp

        s = settings
        self.model, self.settings = model, s
        model = model.balanced()
        self.internal_model = model
        m = len(model.primary)
        p = model.C.shape[0]
        ts = model.ts_s
        N = int(round(s.horizon_s / ts))
        if N < 1:
            raise BadInput(f"{s.horizon_s!r} s is shorter than one sample ({ts} s)",
                           param="mpc.horizon_s", value=s.horizon_s)
        blocks = s.move_blocks or default_blocks(N)
        if sum(blocks) != N:
            raise BadInput(f"lengths sum to {sum(blocks)} samples, the horizon is {N} samples "
                           f"({s.horizon_s} s at {ts} s)", param="mpc.move_blocks",
                           value=blocks)
        self.N, self.blocks = N, tuple(blocks)
        nb = len(blocks)
        # --- command constraints ------------------------------------------------------------
        lo_c, hi_c = np.empty(m), np.empty(m)
        for i, name in enumerate(model.plant_inputs):
            if name not in s.command_bounds:
                raise BadInput(f"no band for input {name!r}", param="mpc.command_bounds")
            lo_c[i], hi_c[i] = _pairs(s.command_bounds[name], f"mpc.command_bounds.{name}")
        if actuator_limits is not None:
            alo = np.asarray(actuator_limits[0], float)
            ahi = np.asarray(actuator_limits[1], float)
            for i, name in enumerate(model.plant_inputs):
                # refused, not cut to the limits: the MPC would not command what was asked
                if lo_c[i] < alo[i] or hi_c[i] > ahi[i]:
                    raise BadInput(f"band [{lo_c[i]:g}, {hi_c[i]:g}] leaves the actuator "
                                   f"limits [{alo[i]:g}, {ahi[i]:g}]",
                                   param=f"mpc.command_bounds.{name}",
                                   value=(float(lo_c[i]), float(hi_c[i])))
        c0 = model.operating_commands
        for i, name in enumerate(model.plant_inputs):
            if not lo_c[i] <= c0[i] <= hi_c[i]:
                raise BadInput(f"band [{lo_c[i]}, {hi_c[i]}] excludes the operating point "
                               f"{c0[i]}", param=f"mpc.command_bounds.{name}")
        rate = _vector(s.rate_limits_per_s, model.plant_inputs, "mpc.rate_limits_per_s")
        if np.any(rate <= 0):
            bad = model.plant_inputs[int(np.argmin(rate))]
            raise BadInput("must be > 0", param=f"mpc.rate_limits_per_s.{bad}")
        self.command_lower, self.command_upper = lo_c, hi_c
        self.rate_per_step = rate * ts                     # command units per sample
        v_lo = np.array([float(mp.forward(lo_c[i])) for i, mp in enumerate(model.maps)])
        v_hi = np.array([float(mp.forward(hi_c[i])) for i, mp in enumerate(model.maps)])
        slope = np.array([mp.min_slope(lo_c[i], hi_c[i]) for i, mp in enumerate(model.maps)])
        if np.any(slope <= 0):
            bad = model.plant_inputs[int(np.argmin(slope))]
            raise BadInput("the input map's slope vanishes in the band; keep the band on one "
                           "side of 0", param=f"mpc.command_bounds.{bad}")
        self.v_lower, self.v_upper = v_lo, v_hi
        self.v_rate = self.rate_per_step * slope           # conservative, model units
        # --- weights ------------------------------------------------------------------------
        y_scale = _vector(s.output_scale, model.output_names, "mpc.output_scale")
        dv_scale = _vector(s.move_scale, model.plant_inputs, "mpc.move_scale")
        if np.any(y_scale <= 0) or np.any(dv_scale <= 0):
            raise BadInput("every value must be > 0", param="mpc.output_scale"
                           if np.any(y_scale <= 0) else "mpc.move_scale")
        y_lo, y_hi = np.empty(p), np.empty(p)
        for i, name in enumerate(model.output_names):
            if name not in s.output_bounds:
                raise BadInput(f"no bounds for output {name!r}", param="mpc.output_bounds")
            y_lo[i], y_hi[i] = _pairs(s.output_bounds[name], f"mpc.output_bounds.{name}")
            if not y_lo[i] <= 0.0 <= y_hi[i]:
                raise BadInput(f"[{y_lo[i]}, {y_hi[i]}] excludes 0",
                               param=f"mpc.output_bounds.{name}")
        if s.slack_quadratic <= 0 or s.slack_linear < 0:
            raise BadInput("must be > 0, and mpc.slack_linear >= 0",
                           param="mpc.slack_quadratic" if s.slack_quadratic <= 0
                           else "mpc.slack_linear")
        self.y_lower, self.y_upper, self.y_scale = y_lo, y_hi, y_scale
        # --- observer -----------------------------------------------------------------------
        self.observer = KalmanObserver(model, s)
        Aa, Ca = self.observer.A, self.observer.C
        Ba = self.observer.B[:, list(model.primary)]
        Bs = self.observer.B[:, list(model.secondary)]
        ms = Bs.shape[1]
        na = Aa.shape[0]
        # --- move blocking, weights, soft-constraint rows -----------------------------------
        nz = nb * m
        block_of = np.repeat(np.arange(nb), blocks)        # block of each predicted sample
        M = np.zeros((N * m, nz))
        for k, b in enumerate(block_of):
            M[k * m:(k + 1) * m, b * m:(b + 1) * m] = np.eye(m)
        Dz = np.eye(nz) - np.eye(nz, k=-m)                 # block differences
        wy = 1.0 / y_scale**2
        wu = np.tile(1.0 / dv_scale**2, nb)
        H_move = Dz.T @ (wu[:, None] * Dz)
        self._q_v = Dz.T @ (wu[:, None] * np.vstack([np.eye(m), np.zeros((nz - m, m))]))
        sel = np.arange(s.soft_every - 1, N, s.soft_every)  # soft-constrained samples
        n_soft = sel.size * p
        S = np.eye(n_soft) if s.slack_per_step else np.tile(np.eye(p), (sel.size, 1))
        n_slack = S.shape[1]
        sig = np.tile(y_scale, sel.size)
        n_var = nz + n_slack
        P = sp.lil_matrix((n_var, n_var))
        P[nz:nz + n_slack, nz:nz + n_slack] = s.slack_quadratic * np.eye(n_slack)
        rows_box = sp.hstack([sp.eye(nz), sp.csc_matrix((nz, n_var - nz))])
        rows_rate = sp.hstack([sp.csc_matrix(Dz), sp.csc_matrix((nz, n_var - nz))])
        rows_slack = sp.hstack([sp.csc_matrix((n_slack, nz)), sp.eye(n_slack)])
        # Y = Phi xi + G z: the outputs over the horizon, condensed
        Phi = np.empty((N * p, na))
        Gam = np.zeros((N * p, N * m))
        Gam_s = np.zeros((N * p, N * ms))
        Apow = np.eye(na)
        CAB, CAS = [], []
        for j in range(N):
            CAB.append(Ca @ Apow @ Ba)
            CAS.append(Ca @ Apow @ Bs)
            Apow = Aa @ Apow
            Phi[j * p:(j + 1) * p] = Ca @ Apow
        for j in range(N):
            for i in range(j + 1):
                Gam[j * p:(j + 1) * p, i * m:(i + 1) * m] = CAB[j - i]
                Gam_s[j * p:(j + 1) * p, i * ms:(i + 1) * ms] = CAS[j - i]
        self._Gam_s = Gam_s
        self._M = M
        G = Gam @ M
        wyN = np.tile(wy, N)
        H = G.T @ (wyN[:, None] * G) + H_move
        P[:nz, :nz] = 0.5 * (H + H.T)
        self._Phi, self._G = Phi, G
        self._q_xi = G.T @ (wyN[:, None] * Phi)
        self._q_r = G.T * wyN[None, :]
        soft_rows = (sel[:, None] * p + np.arange(p)[None, :]).reshape(-1)
        Gs = sp.csc_matrix(G[soft_rows])
        rows_lo = sp.hstack([Gs, sp.csc_matrix(sig[:, None] * S)])
        rows_hi = sp.hstack([Gs, sp.csc_matrix(-sig[:, None] * S)])
        self._soft_rows = soft_rows
        Acon = sp.vstack([rows_box, rows_rate, rows_lo, rows_hi, rows_slack]).tocsc()
        self._nz, self._n_slack, self._n_soft = nz, n_slack, n_soft
        self._l = np.concatenate([np.tile(v_lo, nb), np.zeros(nz), np.zeros(n_soft),
                                  np.full(n_soft, -np.inf), np.zeros(n_slack)])
        self._u = np.concatenate([np.tile(v_hi, nb), np.zeros(nz), np.full(n_soft, np.inf),
                                  np.zeros(n_soft), np.full(n_slack, np.inf)])
        self._q = np.concatenate([np.zeros(nz), np.full(n_slack, s.slack_linear)])
        self._y_lo_soft = np.tile(y_lo, sel.size)
        self._y_hi_soft = np.tile(y_hi, sel.size)
        self._slack_output = (np.tile(np.arange(p), sel.size) if s.slack_per_step
                              else np.arange(p))
        self._rate_tiled = np.tile(self.v_rate, nb)
        self._solver = osqp.OSQP()
        self._solver.setup(sp.triu(P.tocsc()).tocsc(), self._q, Acon, self._l, self._u,
                           verbose=False, warm_starting=True, polishing=s.polish,
                           eps_abs=s.eps_abs, eps_rel=s.eps_rel, max_iter=s.max_iter,
                           check_termination=10, adaptive_rho=True)
        self._solved_code = osqp.SolverStatus.OSQP_SOLVED
        self.n_variables, self.n_constraints = n_var, Acon.shape[0]
        self.reset()

    # ------------------------------------------------------------------------------------
    def reset(self, command: Sequence[float] | None = None, xi0: np.ndarray | None = None
              ) -> None:
        """Start a run: the last applied command (default the operating point) and the
        observer's state (default at rest, no disturbance)."""
        m = len(self.model.plant_inputs)
        c = self.model.operating_commands if command is None else np.asarray(command, float)
        if c.shape != (m,):
            raise BadInput(f"must have shape ({m},)", param="command")
        self.last_command = c.copy()
        self.last_v = self.model.to_v(c)
        # the commands planned over the horizon (N, m): at first the last one, held
        self.plan = np.broadcast_to(c, (self.N, m)).copy()
        self.observer.reset(xi0)
        self.k = 0

    def _secondary_free(self) -> np.ndarray | float:
        """Predicted outputs (N p,) of the secondary inputs along the plan shifted by one
        sample (its last command held)."""
        if not self.model.secondary:
            return 0.0
        plan = np.vstack([self.plan[1:], self.plan[-1:]])
        vs = self.model.model_inputs(plan)[:, list(self.model.secondary)]
        return self._Gam_s @ vs.reshape(-1)

    def reference_horizon(self, reference: np.ndarray) -> np.ndarray:
        """The reference over the horizon (N, p) from (p,) or (>= N, p) values."""
        r = np.asarray(reference, dtype=float)
        p = self.model.C.shape[0]
        if r.ndim == 1:
            if r.shape != (p,):
                raise BadInput(f"expected {p} values, got {r.shape}", param="reference")
            return np.broadcast_to(r, (self.N, p))
        if r.ndim != 2 or r.shape[1] != p or r.shape[0] < self.N:
            raise BadInput(f"expected shape (>= {self.N}, {p}), got {r.shape}",
                           param="reference")
        return r[:self.N]

    def step(self, y: Sequence[float], reference: np.ndarray,
             raise_on_failure: bool = True) -> MpcStep:
        """One sample: correct the observer with ``y``, solve the QP, return the command.

        Parameters
        ----------
        y : sequence of float, shape (p,)
            Measured outputs of this sample (e.g. dx [m], dy [m], dpsi [deg]).
        reference : ndarray, shape (p,) or (>= N, p)
            Reference now, or over the next ``N`` samples (``reference[j]`` for sample
            ``k + 1 + j``); with ``settings.preview`` False only its first row is used.
        raise_on_failure : bool
            Raise :class:`QpFailed` when the QP is not solved (default); else return the
            step flagged ``solved=False`` with the previous command held.

        Returns
        -------
        MpcStep
        """
        ym = np.asarray(y, dtype=float)
        if ym.shape != (self.model.C.shape[0],) or not np.all(np.isfinite(ym)):
            raise BadInput(f"step {self.k}: must be {self.model.C.shape[0]} finite values, got "
                           f"{ym!r}", param="y")
        r = self.reference_horizon(reference)
        if not self.settings.preview:
            r = np.broadcast_to(r[0], r.shape)
        xi = self.observer.correct(ym)
        nz, ns, nsl = self._nz, self._n_soft, self._n_slack
        N, p = self.N, self.model.C.shape[0]
        q = self._q.copy()
        lo, hi = self._l.copy(), self._u.copy()
        q[:nz] = -self._q_v @ self.last_v
        sec = self._secondary_free()
        free = self._Phi @ xi + sec
        q[:nz] += self._q_xi @ xi + self._q_r @ (sec - r.reshape(-1))
        free_soft = free[self._soft_rows]
        rate_c = np.zeros(nz)
        rate_c[:self.last_v.size] = self.last_v
        lo[nz:2 * nz] = -self._rate_tiled + rate_c
        hi[nz:2 * nz] = self._rate_tiled + rate_c
        lo[2 * nz:2 * nz + ns] = self._y_lo_soft - free_soft
        hi[2 * nz + ns:2 * nz + 2 * ns] = self._y_hi_soft - free_soft
        t0 = time.perf_counter()
        self._solver.update(q=q, l=lo, u=hi)
        res = self._solver.solve(raise_error=False)
        elapsed = time.perf_counter() - t0
        status = str(res.info.status)
        solved = res.info.status_val == self._solved_code
        k = self.k
        self.k += 1
        m = len(self.model.plant_inputs)
        if not solved:
            if raise_on_failure:
                raise QpFailed(k, status)
            command = self.last_command.copy()
            v = self.last_v.copy()
            self.plan = np.vstack([self.plan[1:], self.plan[-1:]])
            self.observer.predict(self.model.model_inputs(command))
            return MpcStep(k, command, v, False, status, int(res.info.iter), elapsed,
                           np.zeros(m), np.full(p, np.nan), np.full((self.N, p), np.nan))
        z = np.asarray(res.x, dtype=float)
        v_qp = z[:m]
        raw = self.model.to_command(v_qp)
        lo_c = np.maximum(self.command_lower, self.last_command - self.rate_per_step)
        hi_c = np.minimum(self.command_upper, self.last_command + self.rate_per_step)
        command = np.minimum(np.maximum(raw, lo_c), hi_c)
        excess = np.abs(raw - command)
        v = self.model.to_v(command)
        predicted = (free + self._G @ z[:nz]).reshape(N, p)
        self.last_command, self.last_v = command, v
        self.plan = self.model.to_command((self._M @ z[:nz]).reshape(N, m))
        self.plan[0] = command
        self.observer.predict(self.model.model_inputs(command))
        slack = np.zeros(p)
        np.maximum.at(slack, self._slack_output, z[nz:nz + nsl])
        return MpcStep(k, command, v, True, status, int(res.info.iter), elapsed, excess,
                       slack, predicted)
