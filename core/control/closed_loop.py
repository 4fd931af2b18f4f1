"""The MPC on a LIM in closed loop with the nonlinear plant, in scenarios the plant declares.

A scenario puts a moving reference point beside the plant: for the built-in ship, underway
replenishment (UNREP), a supply ship running straight along our initial heading at ``u0`` (or
at a changed speed), beside which our ship keeps station. The deviations are those of
:mod:`lim.core.base.deviations` with the reference point's track as the reference: along the
track from the station point (which moves with the reference), across it, and the heading
minus the track's, named and ordered as the plant declares its three outputs (for the ship
``dx`` [m], ``dy`` [m], ``dpsi`` [deg]; positions from :meth:`~lim.core.plant.Plant.pose`,
the heading in degrees as every lim deviation). With the reference at ``u0`` they are
exactly the identification deviations.

The plant is integrated at its own step (default its ``dt_s``, fixed-step RK4: the plant's
compiled stepper when it has one, :meth:`~lim.core.plant.Plant.compiled_stepper`, else a
numpy RK4 of ``plant.derivatives``), the MPC samples at the model's ``ts_s``: at
``t_k = k ts`` it measures the deviations (plus seeded noise), and its command is held over
``[t_k, t_k + ts)`` (no computation delay). Disturbances: a uniform current
(:meth:`~lim.core.plant.Plant.with_current`) and a seeded wind
(:class:`lim.core.base.environment.WindModel`) as an external force series, for plants that model
them.

Scenarios are TOML files (:func:`load_scenario`; a plant declares its own,
:meth:`~lim.core.plant.Plant.scenarios`: the ship's are ``core/plants/lng_scenarios``),
validated against the plant's outputs. For the ship:

.. code-block:: toml

    [scenario]
    name = "station_keeping"          # required
    description = "..."
    duration_s = 1200.0               # required
    transient_s = 200.0               # required: excluded after the start and every event
    settle_tolerance_m = 0.5          # settle_tolerance_UNIT, per output unit (default 0.5)
    settle_tolerance_deg = 0.5
    settle_hold_s = 60.0              # within the band at least this long to count as settled
    seed = 1                          # gusts and measurement noise
    [supply]                          # the reference point's speed: u0 + offset, then a change
    speed_offset_mps = 0.0
    speed_change_mps = 0.0
    speed_change_at_s = 0.0
    speed_change_ramp_s = 20.0
    [current]                         # uniform current, going towards (earth frame)
    speed_mps = 0.0
    direction_deg = 0.0
    [operating_point]                 # optional: the plant trimmed at another point
    n = 6.0                           # (input -> value; default the plant's own)
    [wind]                            # any field of lim.core.base.environment.WindModel
    mean_speed_mps = 0.0
    [noise]                           # measurement noise std per output (its unit)
    dx = 0.0
    dy = 0.0
    dpsi = 0.0
    [reference]                       # per output: steps [[t_s, value], ...], held from t_s
    dx = [[0.0, 0.0], [100.0, 5.0]]
    [mpc]                             # any lim.core.control.mpc.MpcSettings field (tables merge)

Metrics (:class:`ScenarioResult`): RMS and maximum tracking error per output over the
evaluation window (the run minus ``transient_s`` after each event: the start, every reference
change, the reference point's speed change; in calm water without noise the loop sits on the
reference there and these are ~0), the mean error there (the steady offset: with fewer
inputs than weighted outputs not every output can be held at zero, ``offset`` says so), the
peak error over the whole run, settling time of every output after each step event (a
reference change or the reference point's speed change: from the step until the error stays
within the tolerance up to the next event; ``None`` with a note: no step in the scenario, or
not settled), input use, the QP's excess over the exact command constraints before
projection (the constraint figure: the applied command is projected, so the hard-constraint
violations counted on it are 0 by construction, a check), QP solve times, stability (the
plant stayed in its envelope and the deviations within the divergence limits for the whole
run) and failed QPs with their step and OSQP status.

:func:`run_scenario` is what a user interface calls (from a worker thread: it holds no global
state): one scenario, an optional ``progress`` callback, the time series kept on request.
"""

from __future__ import annotations

import math
import time
import tomllib
from collections import defaultdict
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from lim.core.base.environment import WindModel, measurement_noise
from lim.core.base.errors import BadInput, Source, not_toml
from lim.core.base.input_file import read_bounded_text
from lim.core.base.resources import check_memory
from lim.core.control.mpc import DEFAULT_HORIZON_S, MpcModel, MpcSettings
from lim.core.control.schedule import ModelSchedule, ScheduledMpc, model_schedule
from lim.core.plant import Plant
from lim.core.plant.info import PlantInfo

DEFAULT_SETTLE_TOLERANCE = 0.5
"""Settling band of an output, in its unit, unless the scenario gives
``settle_tolerance_UNIT`` (0.5 m, 0.5 deg)."""


# ====================================================================== scenarios

_REQUIRED = object()
_NUMBER = "number"


def _schema(info: PlantInfo) -> dict[str, dict[str, tuple[str, object]]]:
    """Section -> key -> (type, default) of a scenario of the plant ``info``."""
    units = dict.fromkeys(info.output_units)
    return {
        "scenario": {"name": ("string", _REQUIRED), "description": ("string", ""),
                     "duration_s": (_NUMBER, _REQUIRED), "transient_s": (_NUMBER, _REQUIRED),
                     **{f"settle_tolerance_{u}": (_NUMBER, DEFAULT_SETTLE_TOLERANCE)
                        for u in units},
                     "settle_hold_s": (_NUMBER, 60.0), "seed": ("integer", 0)},
        "supply": {"speed_offset_mps": (_NUMBER, 0.0), "speed_change_mps": (_NUMBER, 0.0),
                   "speed_change_at_s": (_NUMBER, 0.0), "speed_change_ramp_s": (_NUMBER, 20.0)},
        "current": {"speed_mps": (_NUMBER, 0.0), "direction_deg": (_NUMBER, 0.0)},
        "noise": {name: (_NUMBER, 0.0) for name in info.output_names},
        "reference": {name: ("steps", ((0.0, 0.0),)) for name in info.output_names},
    }


_WIND_KEYS = {f.name for f in fields(WindModel)} - {"seed", "ship_speed_mps", "heading_deg"}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (see the module docstring for the file format).

    Attributes
    ----------
    name, description : str
    duration_s, transient_s : float
        Run length and the time excluded from the metrics after each event [s].
    outputs, units : tuple of str
        The plant's output names and units, in its order (what the scenario was validated
        against).
    settle_tolerance : dict
        Output unit -> settling band in that unit.
    settle_hold_s : float
        An output has settled when it stays within its band from then on, for at least
        this long [s] before the next event (or the end); else it has not settled.
    seed : int
    supply_speed_offset_mps, supply_speed_change_mps : float
    supply_speed_change_at_s, supply_speed_change_ramp_s : float
    current_speed_mps, current_direction_deg : float
    wind : dict
        WindModel fields (the seed and the nominal speed and heading are set by the run).
    noise_std : tuple of float
        Measurement noise std per output (its unit).
    reference : dict
        Output name -> tuple of (t_s, value) steps, increasing in time.
    mpc : dict
        MpcSettings overrides.
    operating_point : dict
        Input name -> value the plant is trimmed at for the run (empty: its own point).
    source : str
        The file it came from (or ``"<dict>"``).
    """

    name: str
    duration_s: float
    transient_s: float
    outputs: tuple[str, ...]
    units: tuple[str, ...]
    description: str = ""
    settle_tolerance: dict = field(default_factory=dict)
    settle_hold_s: float = 60.0
    seed: int = 0
    supply_speed_offset_mps: float = 0.0
    supply_speed_change_mps: float = 0.0
    supply_speed_change_at_s: float = 0.0
    supply_speed_change_ramp_s: float = 20.0
    current_speed_mps: float = 0.0
    current_direction_deg: float = 0.0
    wind: dict = field(default_factory=dict)
    noise_std: tuple[float, ...] = ()
    reference: dict = field(default_factory=dict)
    mpc: dict = field(default_factory=dict)
    source: str = "<dict>"
    operating_point: dict = field(default_factory=dict)

    def tolerance(self, unit: str) -> float:
        """Settling band of an output of ``unit``."""
        return float(self.settle_tolerance.get(unit, DEFAULT_SETTLE_TOLERANCE))

    def reference_at(self, t_s: np.ndarray) -> np.ndarray:
        """Reference of every output at the times ``t_s`` (K,), shape (K, p)."""
        t = np.asarray(t_s, dtype=float)
        out = np.zeros(t.shape + (len(self.outputs),))
        for i, name in enumerate(self.outputs):
            steps = self.reference.get(name, ((0.0, 0.0),))
            times = np.array([s[0] for s in steps])
            values = np.array([s[1] for s in steps])
            idx = np.searchsorted(times, t, side="right") - 1
            out[..., i] = np.where(idx >= 0, values[np.maximum(idx, 0)], 0.0)
        return out

    def supply_position(self, t_s: np.ndarray, u0_mps: float) -> np.ndarray:
        """Distance [m] the reference point (the supply ship) ran along its track."""
        t = np.asarray(t_s, dtype=float)
        base = (u0_mps + self.supply_speed_offset_mps) * t
        dv, tc, tr = (self.supply_speed_change_mps, self.supply_speed_change_at_s,
                      self.supply_speed_change_ramp_s)
        if dv == 0.0:
            return base
        tau = np.maximum(t - tc, 0.0)
        if tr <= 0:
            extra = tau
        else:
            extra = np.where(tau < tr, tau * tau / (2 * tr), tau - 0.5 * tr)
        return base + dv * extra

    def events(self) -> list[float]:
        """Times [s] of the start, of every reference change and of the reference point's
        speed change: settling is measured from each, and ``transient_s`` after each is left
        out of the RMS and maximum errors."""
        ev = {0.0}
        for output in self.outputs:
            prev = 0.0
            for t, v in self.reference.get(output, ((0.0, 0.0),)):
                if v != prev and t > 0:
                    ev.add(float(t))
                prev = v
        if self.supply_speed_change_mps != 0.0:
            ev.add(float(self.supply_speed_change_at_s))
        return sorted(e for e in ev if e < self.duration_s)

    def step_events(self) -> dict[float, str]:
        """The events that are steps, time [s] -> what steps there: a change of an output's
        reference (a start off the reference included) or of the reference point's speed.
        Only these define a settling time; the start of a run on its reference does not
        (there is nothing to settle from, only disturbances to hold against)."""
        steps: dict[float, list[str]] = defaultdict(list)
        for output in self.outputs:
            prev = 0.0
            for t, v in self.reference.get(output, ((0.0, 0.0),)):
                if v != prev:
                    steps[float(t)].append(f"{output} reference")
                prev = v
        if self.supply_speed_change_mps != 0.0:
            steps[float(self.supply_speed_change_at_s)].append("speed")
        return {t: ", ".join(w) for t, w in sorted(steps.items()) if t < self.duration_s}

    def to_dict(self) -> dict:
        d = asdict(self)
        d["reference"] = {k: [list(s) for s in v] for k, v in self.reference.items()}
        d["noise_std"] = list(self.noise_std)
        d["outputs"], d["units"] = list(self.outputs), list(self.units)
        return d


def _type_ok(kind: str, value) -> bool:
    if kind == "string":
        return isinstance(value, str)
    if kind == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == _NUMBER:
        return (isinstance(value, (int, float)) and not isinstance(value, bool)
                and math.isfinite(value))
    return False


def _steps(value, where: str, at: Source) -> tuple[tuple[float, float], ...]:
    """The ``[t_s, value]`` steps of the key ``where`` of the scenario file ``at``."""
    if not isinstance(value, list) or not value:
        raise BadInput(f"must be a list of [t_s, value] pairs, got {value!r}", param=where,
                       value=value, source=at)
    out = []
    for i, pair in enumerate(value):
        if (not isinstance(pair, list) or len(pair) != 2
                or not all(_type_ok(_NUMBER, x) for x in pair)):
            raise BadInput(f"must be a pair of numbers [t_s, value], got {pair!r}",
                           param=f"{where}[{i}]", value=pair, source=at)
        out.append((float(pair[0]), float(pair[1])))
    times = [p[0] for p in out]
    if times[0] < 0 or any(b <= a for a, b in zip(times, times[1:], strict=False)):
        raise BadInput(f"times must be >= 0 and strictly increasing, got {times}",
                       param=where, value=times, source=at)
    return tuple(out)


def _info(plant: Plant | PlantInfo) -> PlantInfo:
    return plant if isinstance(plant, PlantInfo) else plant.info()


def _unknown_key(at: Source, section: str, key: str, info: PlantInfo) -> BadInput:
    param = f"{section}.{key}"
    if section in ("noise", "reference"):
        return BadInput(f"unknown key: plant {info.name!r} has no output {key!r} (outputs: "
                        f"{', '.join(info.output_names)})", param=param, source=at)
    if section == "scenario" and key.startswith("settle_tolerance_"):
        return BadInput(f"unknown key: no output of plant {info.name!r} is in "
                        f"{key.removeprefix('settle_tolerance_')!r} (units: "
                        f"{', '.join(dict.fromkeys(info.output_units))})", param=param,
                        source=at)
    return BadInput("unknown key", param=param, source=at)


def scenario_from_dict(d: Mapping, plant: Plant | PlantInfo,
                       source: str = "<dict>") -> Scenario:
    """Validate a scenario's tables (as read from TOML) against the plant's declaration.

    Parameters
    ----------
    d : mapping
    plant : Plant or PlantInfo
        Its output names key ``[noise]`` and ``[reference]``, its output units the
        settling tolerances, its names the ``[mpc]`` tables.
    source : str
        The file (or label) the tables came from: the errors' ``source``.

    Raises
    ------
    BadInput
        ``param`` the key (``scenario.duration_s``): a missing required key, a wrong-typed
        value, an unknown section or key (an output the plant lacks among them), or an
        impossible value (duration <= 0, transient >= duration, negative std).
    """
    info = _info(plant)
    at = Source(source)
    if not isinstance(d, Mapping):
        raise BadInput("a scenario must be a table", source=at)
    schema = _schema(info)
    known = set(schema) | {"wind", "mpc", "operating_point"}
    for section in d:
        if section not in known:
            raise BadInput(f"unknown section [{section}] (known: {', '.join(sorted(known))})",
                           param=section, source=at)
        if not isinstance(d[section], Mapping):
            raise BadInput(f"[{section}] must be a table", param=section, source=at)
    values: dict[str, Any] = {}  # of the schema's kinds
    for section, keys in schema.items():
        table = d.get(section, {})
        for key in table:
            if key not in keys:
                raise _unknown_key(at, section, key, info)
        for key, (kind, default) in keys.items():
            where = f"{section}.{key}"
            if key not in table:
                if default is _REQUIRED:
                    raise BadInput("missing", param=where, source=at)
                values[where] = default
                continue
            value = table[key]
            if kind == "steps":
                values[where] = _steps(value, where, at)
            elif not _type_ok(kind, value):
                raise BadInput(f"must be {'an' if kind == 'integer' else 'a'} {kind}, got "
                               f"{type(value).__name__} {value!r}", param=where, value=value,
                               source=at)
            else:
                values[where] = float(value) if kind == _NUMBER else value
    wind = dict(d.get("wind", {}))
    for key, value in wind.items():
        if key not in _WIND_KEYS:
            raise BadInput(f"unknown key (known: {', '.join(sorted(_WIND_KEYS))})",
                           param=f"wind.{key}", source=at)
        if not _type_ok(_NUMBER, value):
            raise BadInput(f"must be a number, got {type(value).__name__} {value!r}",
                           param=f"wind.{key}", value=value, source=at)
    try:
        # arg-type: a float for every field, seed (an int) included to mypy; seed is no wind key
        WindModel(**{k: float(v) for k, v in wind.items()})  # type: ignore[arg-type]
    except BadInput as exc:  # its param is the [wind] key already
        raise exc.replace(source=at) from None
    mpc = dict(d.get("mpc", {}))
    MpcSettings.for_plant(info, mpc, where="mpc", source=at)
    point = _operating_point(d.get("operating_point", {}), info, at)
    duration, transient = values["scenario.duration_s"], values["scenario.transient_s"]
    if duration <= 0:
        raise BadInput(f"must be > 0, got {duration}", param="scenario.duration_s",
                       value=duration, source=at)
    if not 0 <= transient < duration:
        raise BadInput(f"must be in [0, duration_s), got {transient}",
                       param="scenario.transient_s", value=transient, source=at)
    noise = tuple(values[f"noise.{k}"] for k in info.output_names)
    if any(x < 0 for x in noise):
        raise BadInput(f"std values must be >= 0, got {list(noise)}", param="noise",
                       value=list(noise), source=at)
    tolerances = {u: values[f"scenario.settle_tolerance_{u}"]
                  for u in dict.fromkeys(info.output_units)}
    for key in (*(f"scenario.settle_tolerance_{u}" for u in tolerances),
                "scenario.settle_hold_s", "scenario.seed", "current.speed_mps",
                "supply.speed_change_ramp_s"):
        positive = "settle" in key
        if values[key] < 0 or (positive and values[key] == 0):
            raise BadInput(f"must be {'>' if positive else '>='} 0, got {values[key]}",
                           param=key, value=values[key], source=at)
    return Scenario(
        name=values["scenario.name"], description=values["scenario.description"],
        duration_s=duration, transient_s=transient, outputs=info.output_names,
        units=info.output_units, settle_tolerance=tolerances,
        settle_hold_s=values["scenario.settle_hold_s"],
        seed=values["scenario.seed"],
        supply_speed_offset_mps=values["supply.speed_offset_mps"],
        supply_speed_change_mps=values["supply.speed_change_mps"],
        supply_speed_change_at_s=values["supply.speed_change_at_s"],
        supply_speed_change_ramp_s=values["supply.speed_change_ramp_s"],
        current_speed_mps=values["current.speed_mps"],
        current_direction_deg=values["current.direction_deg"],
        wind={k: float(v) for k, v in wind.items()}, noise_std=noise,
        reference={k: values[f"reference.{k}"] for k in info.output_names}, mpc=mpc,
        source=source, operating_point=point)


def _operating_point(table: Mapping, info: PlantInfo, at: Source) -> dict:
    """The ``[operating_point]`` table: input names of the plant, numbers (the plant judges
    the values when the run moves it there)."""
    for key, value in table.items():
        if key not in info.input_names:
            raise BadInput(f"no input {key!r} (inputs: {', '.join(info.input_names)})",
                           param=f"operating_point.{key}", source=at)
        if not _type_ok(_NUMBER, value):
            raise BadInput(f"must be a number, got {type(value).__name__} {value!r}",
                           param=f"operating_point.{key}", value=value, source=at)
    return {k: float(v) for k, v in table.items()}


def _merge(base: Mapping, over: Mapping) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, Mapping) and isinstance(
            out.get(k), Mapping) else v
    return out


def load_scenario(path, plant: Plant | PlantInfo, overrides: Mapping | None = None
                  ) -> Scenario:
    """Read and validate a scenario file of ``plant``; ``overrides`` (same tables) are merged
    over it.

    Parameters
    ----------
    path : str, Path or traversable
        A TOML file, or the name of one of the plant's scenarios (:func:`builtin_scenarios`).
    plant : Plant or PlantInfo
        The plant the scenario is for (with a declaration only, files only).
    overrides : mapping, optional

    Raises
    ------
    BadInput
        No such file or scenario, not valid TOML, or a bad scenario
        (:func:`scenario_from_dict`).
    """
    declared = plant.scenarios() if isinstance(plant, Plant) else {}
    label = str(path)
    if isinstance(plant, Plant) and not declared and label in DEFAULT_SCENARIOS:
        return scenario_from_dict(_merge(default_scenarios(plant.info())[label],
                                         overrides or {}), plant,
                                  source=f"default scenario {label}")
    if isinstance(path, str) and path in declared:
        path = declared[label]
    elif isinstance(path, str):
        path = Path(path)
    try:
        # a plant's packaged scenario is a resources traversable, read as such
        text = (read_bounded_text(path) if isinstance(path, Path)
                else path.read_text(encoding="utf-8"))
        d = tomllib.loads(text)
    except (FileNotFoundError, IsADirectoryError):
        known = ", ".join(declared) or "none"
        raise BadInput(f"no such scenario file (plant {plant.name!r} declares the scenarios: "
                       f"{known})", source=Source(label)) from None
    except tomllib.TOMLDecodeError as exc:
        raise not_toml(exc, label) from None
    except UnicodeDecodeError as exc:
        raise BadInput(f"not UTF-8 text ({exc.reason})", source=Source(label)) from None
    source = path.name if label in declared else str(path)
    return scenario_from_dict(_merge(d, overrides or {}), plant, source=source)


def builtin_scenarios(plant: Plant) -> list[str]:
    """Names of the scenarios ``plant`` declares (:meth:`~lim.core.plant.Plant.scenarios`),
    in run order; for a plant that declares none, :data:`DEFAULT_SCENARIOS`."""
    return list(plant.scenarios()) or list(DEFAULT_SCENARIOS)


DEFAULT_SCENARIOS = ("hold", "steps")
"""The scenarios of a plant that declares none (:func:`default_scenarios`)."""


def default_scenarios(info: PlantInfo) -> dict[str, dict]:
    """Scenario tables for a plant that declares none: ``hold`` keeps the reference point
    for 400 s under measurement noise; ``steps`` steps the along-track deviation, then the
    cross-track one, each by a tenth of its soft bound (the MPC settings' ``output_bounds``
    for the plant), and back. Sizes in the outputs' own units."""
    settings = MpcSettings.for_plant(info)
    along, across, heading = info.output_names
    size = {o: 0.1 * max(abs(b) for b in settings.output_bounds[o]) for o in (along, across)}
    noise = {o: float(settings.measurement_std[o]) for o in info.output_names}
    hold = {"scenario": {"name": "hold", "duration_s": 400.0, "transient_s": 60.0, "seed": 1,
                         "description": "hold the reference point under measurement noise"},
            "noise": noise,
            "reference": {o: [[0.0, 0.0]] for o in info.output_names}}
    steps = {"scenario": {"name": "steps", "duration_s": 600.0, "transient_s": 60.0,
                          "seed": 2, "description": f"step {along} by {size[along]:g}, then "
                                                    f"{across} by {size[across]:g}, and back"},
             "noise": noise,
             "reference": {along: [[0.0, 0.0], [60.0, size[along]], [200.0, 0.0]],
                           across: [[0.0, 0.0], [300.0, size[across]], [450.0, 0.0]],
                           heading: [[0.0, 0.0]]}}
    return {"hold": hold, "steps": steps}


# ====================================================================== plant stepping

class GenericStepper:
    """Numpy RK4 of ``plant.derivatives`` from any state, for any plant.

    External forces act through ``force_rates(state (n_states,), force (3,)) ->
    (n_states,)``, by default the plant's :meth:`~lim.core.plant.Plant.force_derivatives`
    (for the default plant the formula the compiled kernel uses).
    """

    method = "generic"

    def __init__(self, plant: Plant, force_rates=None):
        self.plant = plant
        self.force_rates = force_rates

    def step(self, state, commands, forces, dt_s, out):
        """Advance ``len(commands)`` steps of ``dt_s``.

        Parameters
        ----------
        state : ndarray, shape (n_states,)
        commands : ndarray, shape (K, n_inputs)
        forces : ndarray, shape (K, 3) or None
        dt_s : float
        out : ndarray, shape (K, n_states)

        Returns
        -------
        states, code, index
            ``code`` 0 ok, 3 the state left the plant's valid envelope (NaN and inf
            included), ``index`` the row of the first invalid state (-1 if none).
        """
        f = self.plant.derivatives
        fr = self.force_rates
        s = np.asarray(state, dtype=float)
        h = dt_s
        has_force = forces is not None and np.any(forces)
        if has_force and fr is None:
            raise BadInput(f"plant {self.plant.name!r} cannot take external forces",
                           param="forces")
        with np.errstate(all="ignore"):
            for k in range(commands.shape[0]):
                c = commands[k][None]

                def rate(x, k=k, c=c):
                    d = f(x[None], c)[0]
                    return d + fr(x, forces[k]) if has_force else d

                k1 = rate(s)
                k2 = rate(s + 0.5 * h * k1)
                k3 = rate(s + 0.5 * h * k2)
                k4 = rate(s + h * k3)
                s = s + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
                out[k] = s
                if not self.plant.valid(s[None])[0]:
                    return out, 3, k
        return out, 0, -1


def _force_rates(plant: Plant):
    """``rates(state (n_states,), force) -> (n_states,)`` from the plant's
    :meth:`~lim.core.plant.Plant.force_derivatives`."""
    def rates(state, force):
        return plant.force_derivatives(np.asarray(state)[None], np.asarray(force)[None])[0]

    return rates


def make_stepper(plant: Plant, method: str = "auto"):
    """The plant's compiled stepper (:meth:`~lim.core.plant.Plant.compiled_stepper`) when it
    has one, else the generic one.

    Parameters
    ----------
    method : {"auto", "compiled", "generic"}
        ``compiled`` refuses a plant without one.
    """
    if method not in ("auto", "compiled", "generic"):
        raise BadInput(f"expected auto, compiled or generic, got {method!r}", param="method",
                       value=method)
    compiled = plant.compiled_stepper() if method != "generic" else None
    if compiled is not None:
        return compiled
    if method == "compiled":
        raise BadInput(f"plant {plant.name!r} has no compiled stepper", param="method",
                       value=method)
    return GenericStepper(plant, _force_rates(plant))


# ====================================================================== results

@dataclass
class OutputMetrics:
    """Tracking of one output.

    Attributes
    ----------
    name, unit : str
    rms, max_abs : float or None
        RMS and maximum |error| over the evaluation window (None: empty window).
    peak_abs : float or None
        Maximum |error| over the whole run, transients included.
    settling_s : float or None
        Longest settling time over the step events (:meth:`Scenario.step_events`); None
        when there is no step or it did not settle after one, ``settling_note`` says which.
    settling_per_event : list of dict
        ``{"t_s", "settling_s", "step"}`` per event (``step``: what steps there, or None).
    tolerance : float
        The settling band used (output unit).
    mean : float or None
        Mean error over the evaluation window: the steady offset (output unit).
    settling_note : str or None
        Why ``settling_s`` is None.
    """

    name: str
    unit: str
    rms: float | None
    max_abs: float | None
    peak_abs: float | None
    settling_s: float | None
    settling_per_event: list
    tolerance: float = DEFAULT_SETTLE_TOLERANCE
    mean: float | None = None
    settling_note: str | None = None


@dataclass
class InputMetrics:
    """Use of one command.

    Attributes
    ----------
    name : str
    min, max, mean : float
        Command values [command units].
    rms_deviation : float
        RMS of the command minus its operating value.
    mean_abs_rate, max_abs_rate : float
        |change| per second of the command (per sample over ``ts``).
    share_at_bound : float
        Share of samples at a band limit.
    band_violations, actuator_violations, rate_violations : int
        Samples breaking a hard constraint (must be 0).
    max_qp_excess : float
        Largest excess of the QP's move over the exact constraints, before projection.
    lower, upper : float
        The hard command band applied (the settings' band within the actuator limits).
    actuator_lower, actuator_upper : float
        The plant's actuator limits.
    rate_limit_per_s : float
        The hard rate limit applied [command unit/s].
    """

    name: str
    min: float
    max: float
    mean: float
    rms_deviation: float
    mean_abs_rate: float
    max_abs_rate: float
    share_at_bound: float
    band_violations: int
    actuator_violations: int
    rate_violations: int
    max_qp_excess: float
    lower: float = -math.inf
    upper: float = math.inf
    actuator_lower: float = -math.inf
    actuator_upper: float = math.inf
    rate_limit_per_s: float = math.inf


@dataclass
class ScenarioResult:
    """One closed-loop run (``to_dict`` for JSON; the time series are left out unless asked).

    Attributes
    ----------
    scenario : str
    model : str
        A label of the model (its provenance source or the file).
    stable : bool
        The plant stayed valid and the deviations within the divergence limits
        (``MpcSettings.divergence_limits``) for the whole run.
    failed : bool
        Some QP was not solved (see ``qp_failures``); a failed run is never "tracked".
    tracked : bool
        Stable, no failed QP and no hard-constraint violation.
    reason : str or None
        Why the run stopped early or is not stable.
    duration_s, simulated_s : float
        Asked and simulated run length [s].
    outputs : list of OutputMetrics
    inputs : list of InputMetrics
    hard_violations : int
        Sum of the inputs' violations of the applied commands: 0 by construction, the
        command being projected on the constraints before use (a check, not a figure).
    qp_excess : dict
        Input name -> the QP's largest excess over the exact command constraints before
        projection [command unit]: the figure that tells how well the QP kept them.
    schedule : dict
        The models' schedule and the off-point flag
        (:meth:`lim.core.control.schedule.ScheduledMpc.record`): ``points``, ``how``,
        ``used_s``, ``switches``, ``max_gap_mps`` (the measured speed's largest distance
        from the operating speed of the model in use), ``off_point_s`` and ``off_point``.
    offset : dict
        What steady offset the loop can reach: ``inputs``, ``weighted`` (the outputs with
        a tracking weight, ``output_scale`` finite), ``output_scale``, ``square`` (as many
        inputs as weighted outputs), ``mean_error`` (output -> mean error over the
        evaluation window) and ``note`` (the statement in words).
    qp : dict
        ``median_ms``, ``p99_ms``, ``max_ms`` (update + solve, wall), ``iterations_median``,
        ``iterations_max``, ``steps``, ``variables``, ``constraints``.
    qp_failures : list of dict
        ``{"step", "t_s", "status"}`` (the first 20).
    qp_failure_count : int
    slack_max : float
        Largest soft-constraint slack [output scales].
    disturbance_final : list of float
        The observer's disturbance estimate at the end.
    wall_s : float
        Wall time of the run (plant simulation included) [s].
    series : dict or None
        ``t_s`` (plant rate), ``deviations`` (K, p), ``reference`` (K, p), ``t_mpc_s``,
        ``commands`` (Km, m), ``solve_ms`` (Km,), when kept (columns in the order of
        ``outputs`` and ``inputs``).
    """

    scenario: str
    model: str
    stable: bool
    failed: bool
    tracked: bool
    reason: str | None
    duration_s: float
    simulated_s: float
    outputs: list
    inputs: list
    hard_violations: int
    qp: dict
    qp_failures: list
    qp_failure_count: int
    slack_max: float
    disturbance_final: list
    wall_s: float
    series: dict | None = None
    qp_excess: dict = field(default_factory=dict)
    offset: dict = field(default_factory=dict)
    schedule: dict = field(default_factory=dict)

    def to_dict(self, series: bool = False) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "series"}
        d["outputs"] = [asdict(o) for o in self.outputs]
        d["inputs"] = [asdict(i) for i in self.inputs]
        if series and self.series is not None:
            d["series"] = {k: np.asarray(v).tolist() for k, v in self.series.items()}
        return d

    def output(self, name: str) -> OutputMetrics:
        for o in self.outputs:
            if o.name == name:
                return o
        raise KeyError(name)


# ====================================================================== the run

def _check_match(model: MpcModel, info: PlantInfo) -> list[int]:
    """Plant input order -> the model's command index; refuses a model of other signals."""
    if tuple(model.output_names) != info.output_names:
        raise BadInput(f"its outputs {list(model.output_names)} do not match plant "
                       f"{info.name!r}'s outputs {list(info.output_names)}", param="model")
    names = info.input_names
    if sorted(model.plant_inputs) != sorted(names):
        raise BadInput(f"its inputs drive {list(model.plant_inputs)}, plant {info.name!r} has "
                       f"inputs {list(names)}", param="model")
    return [model.plant_inputs.index(n) for n in names]


def _pose_deviations(plant: Plant, states: np.ndarray, supply_m: np.ndarray,
                     pose0: tuple[float, float, float], previous_deg: float = 0.0
                     ) -> np.ndarray:
    """Deviations (K, 3) of states (K, n_states) from the reference point's track (along
    ``pose0``'s heading, ``supply_m`` ahead of ``pose0``): along, across [position unit] and
    the heading [deg], unwrapped as the trials' (:func:`lim.core.base.deviations.deviations`)
    starting from ``previous_deg``, the heading deviation before the first state."""
    x, y, psi = (np.asarray(a, dtype=float) for a in plant.pose(states))
    x0, y0, psi0 = pose0
    c, s = math.cos(psi0), math.sin(psi0)
    ex, ey = x - x0, y - y0
    return np.column_stack([c * ex + s * ey - supply_m, -s * ex + c * ey,
                            unwrapped_heading_deg(psi, psi0, previous_deg)])


def unwrapped_heading_deg(psi_rad: np.ndarray, psi0_rad: float,
                          previous_deg: float = 0.0) -> np.ndarray:
    """Heading deviations [deg] of headings ``psi_rad`` (K,) from ``psi0_rad``, each within
    half a turn of the one before (the first of ``previous_deg``): a plant whose pose wraps
    its heading (into ``[0, 2 pi)`` or ``(-pi, pi]``) gives what an unwrapped one gives.

    Examples
    --------
    >>> import numpy as np
    >>> unwrapped_heading_deg(np.array([0.1, 2 * np.pi - 0.1]), 0.0).round(3).tolist()
    [5.73, -5.73]
    """
    first = np.radians(previous_deg) + psi0_rad
    path = np.unwrap(np.concatenate([[first], np.asarray(psi_rad, dtype=float).ravel()]))
    return np.degrees(path[1:] - psi0_rad)


SETTLE_BAND = 0.1
"""A response has settled within this share of its final rate: a fit's slow mode of a few
per cent of the gain (the skiff's surge model drifts 5 % over 600 s) is not the plant's
settling."""

MAX_GENERIC_HORIZON_S = 600.0
"""The longest horizon [s] the generic tuning derives from a model's settling."""


def slowest_settling_s(model: MpcModel, longest_s: float = MAX_GENERIC_HORIZON_S) -> float:
    """The settling time [s] of the model's slowest response: per model input, a unit step
    held for ``longest_s``; per output it drives, the time after which the output's rate
    stays within 5 % of its final value (the outputs of a LIM integrate: their rates settle).
    The largest over the pairs whose final rate is at least 1 % of that input's largest,
    so a slow mode of small gain left by the fit does not count; ``longest_s`` when one
    never settles.

    Examples
    --------
    >>> import numpy as np
    >>> from lim.core.control.mpc import MpcModel
    >>> from lim.core.ident.input_map import InputMap
    >>> lag = MpcModel(A=np.array([[1.0, 1.0], [0.0, 0.9]]), B=np.array([[0.0], [0.1]]),
    ...                C=np.eye(2)[:1], ts_s=1.0, input_map=InputMap.identity(("u",), (0.0,)),
    ...                output_names=("y",))
    >>> slowest_settling_s(lag)  # the rate of y follows 0.9^k: within 10 % after 22 samples
    22.0
    """
    a, b, c = (np.asarray(m, dtype=float) for m in (model.A, model.B, model.C))
    k_steps = max(2, int(round(longest_s / model.ts_s)))
    worst = 0.0
    for j in range(b.shape[1]):
        x = np.zeros(a.shape[0])
        y = np.empty((k_steps + 1, c.shape[0]))
        y[0] = c @ x
        for k in range(k_steps):
            x = a @ x + b[:, j]
            y[k + 1] = c @ x
        for order in (1, 2):  # an output integrating once (its rate settles) or twice
            worst = max(worst, _settled_after(np.diff(y, n=order, axis=0)) * model.ts_s)
    return float(min(worst, longest_s))


def _settled_after(rate: np.ndarray) -> int:
    """Samples after which each column of ``rate`` (K, p) stays within :data:`SETTLE_BAND`
    of its final value, the largest over the columns that settle (their last tenth within 2 %)
    with a final value at least 1 % of the largest."""
    final = rate[-1]
    big = np.abs(final) >= 0.01 * max(float(np.max(np.abs(final))), 1e-300)
    tail = rate[-max(2, rate.shape[0] // 10):]
    worst = 0
    for o in np.flatnonzero(big & (np.abs(final) > 0)):
        band = SETTLE_BAND * abs(final[o])
        if np.any(np.abs(tail[:, o] - final[o]) > 0.02 * abs(final[o])):
            continue  # still moving over the last tenth: it integrates once more
        off = np.flatnonzero(np.abs(rate[:, o] - final[o]) > band)
        worst = max(worst, int(off[-1]) + 1 if off.size else 0)
    return worst


def tuned_for_model(info: PlantInfo, model: MpcModel,
                    max_horizon_s: float = MAX_GENERIC_HORIZON_S) -> MpcSettings:
    """The plant's MPC settings (:meth:`MpcSettings.for_plant`); for a plant that declares no
    tuning at all, derived from the model and the plant rather than fixed: the horizon covers twice
    the model's slowest settling (:func:`slowest_settling_s`; at least the generic 60 s, at
    most :data:`MAX_GENERIC_HORIZON_S`), so a slow ship is not steered on a horizon shorter
    than its own response; the tracking scale of each output is a tenth of its screening
    limit where the criteria set one (:func:`_criteria_limits`: the deviation the method
    already calls large), and a run diverges no sooner than ten times that limit."""
    base = MpcSettings.for_plant(info)
    if info.mpc:  # the plant's own tuning, completed by the fallbacks, as it was tuned
        return base
    horizon = min(max(base.horizon_s, 2.0 * slowest_settling_s(model)), max_horizon_s,
                  MAX_GENERIC_HORIZON_S)
    horizon = max(model.ts_s, model.ts_s * math.floor(horizon / model.ts_s + 1e-9))
    scale, diverged = dict(base.output_scale), dict(base.divergence_limits)
    for name, limit in _criteria_limits(info).items():
        scale[name] = 0.1 * limit
        diverged[name] = max(diverged[name], 10.0 * limit)  # far beyond any accepted trial
    return replace(base, horizon_s=float(horizon), output_scale=scale,
                   divergence_limits=diverged)


def _criteria_limits(info: PlantInfo) -> dict[str, float]:
    """Output name -> its largest finite ``max_abs`` over the criteria's channels (the limit
    where a channel drives it; the others are quiet limits of what it must not drive)."""
    out: dict[str, float] = {}
    for table in (info.criteria or {}).values():
        if not isinstance(table, Mapping):
            continue
        for name, limits in table.items():
            value = limits.get("max_abs") if isinstance(limits, Mapping) else None
            if (name in info.output_names and isinstance(value, int | float)
                    and math.isfinite(value) and value > 0):
                out[name] = max(out.get(name, 0.0), float(value))
    return out


def _check_environment(plant: Plant, wind: WindModel, state0: np.ndarray) -> None:
    """Refuse a wind on a plant that does not model external forces, before the run."""
    if wind.active:
        plant.force_derivatives(state0[None], np.zeros((1, 3)))


def run_scenario(plant: Plant, model: MpcModel | ModelSchedule | Mapping,
                 scenario: Scenario, settings: MpcSettings | None = None, dt_s: float | None = None,
                 method: str = "auto", keep_series: bool = False,
                 stop_on_qp_failure: bool = False, model_label: str | None = None,
                 progress: Callable[[int, int], None] | None = None,
                 schedule: str = "nearest") -> ScenarioResult:
    """Run one scenario: the MPC on ``model`` driving the nonlinear ``plant``.

    Parameters
    ----------
    plant : Plant
        The nonlinear plant (its current is replaced by the scenario's,
        :meth:`~lim.core.plant.Plant.with_current`).
    model : MpcModel, ModelSchedule or mapping
        The LIM, or its exported JSON form (with the optional ``"input_map"``), of the
        plant's inputs and outputs; or a family of LIMs (a
        :class:`~lim.core.control.schedule.ModelSchedule` or a family file's JSON form),
        scheduled by the measured speed (:mod:`lim.core.control.schedule`).
    scenario : Scenario
        Validated against this plant (:func:`load_scenario`).
    settings : MpcSettings, optional
        Base settings (default :meth:`MpcSettings.for_plant` of ``plant``); the scenario's
        ``[mpc]`` table is merged over them.
    dt_s : float, optional
        Plant step [s] (default the plant's ``dt_s``); the model's ``ts_s`` must be a whole
        multiple of it.
    method : {"auto", "compiled", "generic"}
        Plant integration (see :func:`make_stepper`).
    keep_series : bool
        Keep the time series in the result.
    stop_on_qp_failure : bool
        Stop at the first failed QP (else the previous command is held and the run goes on,
        flagged failed).
    model_label : str, optional
    progress : callable, optional
        ``progress(samples_done, samples_total)`` about every 1 % of the run and at the end
        (from the calling thread; it may raise to stop the run, e.g. when a user cancels).
    schedule : {"nearest", "blend"}
        How a family's members share the command (:mod:`lim.core.control.schedule`).

    Returns
    -------
    ScenarioResult

    Raises
    ------
    BadInput
        Model and plant do not match, a scenario of other outputs, the horizon is longer
        than the run, ``ts_s`` is not a multiple of ``dt_s``, a wind or current the plant
        does not model, or bad settings.

    Examples
    --------
    The ship's linearised model in 200 s of its station-keeping scenario (current, gusts):

    >>> from lim.core import load_plant, run_scenario
    >>> from lim.core.control.closed_loop import load_scenario
    >>> ship = load_plant(None)
    >>> short = {"scenario": {"duration_s": 200.0, "transient_s": 50.0}}
    >>> result = run_scenario(ship, ship.reference_model(),
    ...                       load_scenario("station_keeping", ship, short))
    >>> result.stable, result.failed, result.hard_violations
    (True, False, 0)
    """
    t_wall = time.perf_counter()
    plant = plant.with_operating_point(**scenario.operating_point)
    info = plant.info()
    models = model_schedule(model, schedule)
    mdl = models.members[models.nearest(plant.operating_point.speed_mps)]
    for member in models.members:
        order = _check_match(member, info)
    if tuple(scenario.outputs) != info.output_names:
        raise BadInput(f"{scenario.name!r} is written for the outputs {list(scenario.outputs)}, "
                       f"plant {info.name!r} has {list(info.output_names)}", param="scenario",
                       value=scenario.name)
    base = settings if settings is not None else tuned_for_model(
        info, mdl, max_horizon_s=max(DEFAULT_HORIZON_S, 0.5 * scenario.duration_s))
    merged = base
    if scenario.mpc:
        merged = MpcSettings.from_dict(scenario.mpc, where="mpc", base=base, info=info,
                                       source=Source(scenario.source))
    dt_s = info.dt_s if dt_s is None else dt_s
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise BadInput(f"must be a finite number > 0, got {dt_s!r}", param="dt_s", value=dt_s)
    ts = mdl.ts_s
    n_sub = int(round(ts / dt_s))
    if n_sub < 1 or abs(n_sub * dt_s - ts) > 1e-9 * ts:
        raise BadInput(f"its sample time {ts} s is not a whole multiple of the plant step "
                       f"{dt_s} s", param="model")
    K = int(round(scenario.duration_s / ts))
    # the run's arrays (states, forces, noise: about n_states + 3 floats a plant step)
    # before any is allocated: a duration of 1e9 s would need hundreds of GB
    check_memory(8.0 * (K * n_sub + 1) * (len(plant.states) + 3 + len(mdl.plant_inputs)),
                 f"a run of {scenario.duration_s:g} s", "give a shorter duration",
                 param="scenario.duration_s")
    if merged.horizon_s > scenario.duration_s:
        raise BadInput(f"{merged.horizon_s} s is longer than the run ({scenario.duration_s} s)",
                       param="mpc.horizon_s", value=merged.horizon_s)
    lim_dev = np.array([_divergence(merged, o) for o in info.output_names])
    plant = plant.with_current(scenario.current_speed_mps, scenario.current_direction_deg)
    lo_a = np.array([plant.input_lower[plant.input_index(n)] for n in mdl.plant_inputs])
    hi_a = np.array([plant.input_upper[plant.input_index(n)] for n in mdl.plant_inputs])
    mpc = ScheduledMpc(models, merged, actuator_limits=(lo_a, hi_a),
                       start_speed_mps=plant.operating_point.speed_mps)
    stepper = make_stepper(plant, method)
    u0 = plant.operating_point.speed_mps
    n_states = len(plant.states)
    state0 = np.asarray(plant.initial_state(), dtype=float)
    x0, y0, psi0 = (float(np.asarray(a).reshape(-1)[0]) for a in plant.pose(state0[None]))
    pose0 = (x0, y0, psi0)
    wind = WindModel(**{**scenario.wind, "seed": scenario.seed, "ship_speed_mps": u0,
                        "heading_deg": math.degrees(pose0[2])})
    _check_environment(plant, wind, state0)
    n_steps = K * n_sub
    forces = wind.forces(n_steps, dt_s)
    noise = measurement_noise(np.array(scenario.noise_std), K + 1, scenario.seed)
    states = np.full((n_steps + 1, n_states), np.nan)
    states[0] = state0
    t_mpc = np.arange(K) * ts
    N = mpc.N
    ref_all = scenario.reference_at(np.arange(K + N + 1) * ts)
    s_supply = scenario.supply_position(np.arange(K + 1) * ts, u0)
    m = len(mdl.plant_inputs)
    commands = np.full((K, m), np.nan)
    solve_s = np.full(K, np.nan)
    iters = np.zeros(K, dtype=int)
    excess = np.zeros((K, m))
    slack_max = 0.0
    failures: list[dict] = []
    n_fail = 0
    reason = None
    stable = True
    plant_cmd = np.empty((n_sub, m))
    needs_prepare = plant.prepares_commands
    history = np.empty((n_steps, m)) if needs_prepare else None
    mpc.reset([plant.operating_point.inputs[n] for n in mdl.plant_inputs])  # the trim
    heading_deg = 0.0  # the last sample's heading deviation: each unwrapped from the one before
    done = 0
    every = max(1, K // 100)
    for k in range(K):
        if progress is not None and k % every == 0:
            progress(k, K)
        s = states[k * n_sub]
        y = _pose_deviations(plant, s[None], s_supply[k:k + 1], pose0, heading_deg)[0]
        heading_deg = float(y[2])
        if np.any(np.abs(y) > lim_dev):
            stable = False
            reason = (f"diverged at t = {k * ts:.6g} s: deviations "
                      f"{np.round(y, 3).tolist()} beyond {lim_dev.tolist()}")
            break
        if k:
            mpc.measure_speed(_along_speed(plant, states[(k - 1) * n_sub], s, psi0, ts), ts)
        ref = ref_all[k + 1:k + 1 + N]
        st = mpc.step(y + noise[k], ref, raise_on_failure=False)
        solve_s[k] = st.solve_time_s
        iters[k] = st.iterations
        if not st.solved:
            n_fail += 1
            if len(failures) < 20:
                failures.append({"step": k, "t_s": k * ts, "status": st.status})
            if stop_on_qp_failure:
                reason = f"QP not solved at step {k} (t = {k * ts:.6g} s): {st.status}"
                break
        else:
            excess[k] = st.constraint_excess
            slack_max = max(slack_max, float(np.max(st.slack)))
        commands[k] = st.command
        plant_cmd[:] = st.command[order]
        if needs_prepare:
            assert history is not None  # made when needs_prepare
            history[k * n_sub:(k + 1) * n_sub] = plant_cmd
            prepared = plant.prepare_commands(history[None, :(k + 1) * n_sub], dt_s)[0]
            plant_cmd[:] = prepared[k * n_sub:]
        seg = slice(k * n_sub + 1, (k + 1) * n_sub + 1)
        _, code, idx = stepper.step(s, plant_cmd, forces[k * n_sub:(k + 1) * n_sub], dt_s,
                                    states[seg])
        if code != 0:
            stable = False
            bad = states[k * n_sub + 1 + idx]
            why = plant.envelope_reason(bad) if code == 3 else (
                "state became NaN" if code == 1 else "state became infinite")
            reason = f"plant failed at t = {k * ts + (idx + 1) * dt_s:.6g} s: {why}"
            states[k * n_sub + 2 + idx:] = np.nan
            done = k * n_sub + 1 + idx
            break
        done = (k + 1) * n_sub
    else:
        done = n_steps
    if progress is not None:
        progress(K, K)
    ran = int(np.count_nonzero(np.isfinite(solve_s)))
    t_all = np.arange(done + 1) * dt_s
    dev = _pose_deviations(plant, states[:done + 1], scenario.supply_position(t_all, u0),
                           pose0)
    ref_plant = scenario.reference_at(np.floor(t_all / ts + 1e-9) * ts)
    if stable and np.any(np.abs(dev) > lim_dev):
        stable = False
        first = int(np.argmax(np.any(np.abs(dev) > lim_dev, axis=1)))
        reason = f"diverged at t = {t_all[first]:.6g} s"
    outputs = _output_metrics(scenario, t_all, dev, ref_plant, dt_s, lead_s=ts)
    inputs = _input_metrics(mdl, mpc, commands[:ran], excess[:ran], ts, lo_a, hi_a)
    hard = sum(i.band_violations + i.actuator_violations + i.rate_violations for i in inputs)
    sol = solve_s[:ran] * 1e3
    qp = {"median_ms": _q(sol, 50), "p99_ms": _q(sol, 99), "max_ms": _q(sol, 100),
          "iterations_median": float(np.median(iters[:ran])) if ran else None,
          "iterations_max": int(np.max(iters[:ran])) if ran else None, "steps": ran,
          "variables": mpc.n_variables, "constraints": mpc.n_constraints}
    simulated = done * dt_s
    if stable and simulated + 1e-9 < scenario.duration_s and reason is None:
        reason = "stopped early"
    series = None
    if keep_series:
        series = {"t_s": t_all, "deviations": dev, "reference": ref_plant,
                  "t_mpc_s": t_mpc[:ran], "commands": commands[:ran], "solve_ms": sol}
    label = model_label or str(mdl.provenance.get("source", "model"))
    failed = n_fail > 0
    return ScenarioResult(
        scenario=scenario.name, model=label, stable=bool(stable), failed=failed,
        tracked=bool(stable and not failed and hard == 0
                     and simulated + 1e-9 >= scenario.duration_s),
        reason=reason, duration_s=scenario.duration_s, simulated_s=simulated,
        outputs=outputs, inputs=inputs, hard_violations=int(hard), qp=qp,
        qp_failures=failures, qp_failure_count=n_fail, slack_max=slack_max,
        disturbance_final=mpc.observer.disturbance.tolist(),
        wall_s=time.perf_counter() - t_wall, series=series,
        qp_excess={i.name: i.max_qp_excess for i in inputs},
        offset=_offset(outputs, merged, len(mdl.plant_inputs)), schedule=mpc.record(ts))


def _along_speed(plant: Plant, before: np.ndarray, now: np.ndarray, heading_rad: float,
                 ts_s: float) -> float:
    """The speed over ground along the track [m/s] between two states ``ts_s`` apart (what
    the schedule measures: a log's speed, here from the plant's positions)."""
    x, y, _ = (np.asarray(a, dtype=float).reshape(-1) for a in plant.pose(np.stack([before,
                                                                                    now])))
    return float((math.cos(heading_rad) * (x[1] - x[0])
                  + math.sin(heading_rad) * (y[1] - y[0])) / ts_s)


def _offset(outputs: list[OutputMetrics], settings: MpcSettings, n_inputs: int) -> dict:
    """The offset a loop of ``n_inputs`` commands can reach on its weighted outputs, with
    the mean errors measured: with fewer inputs than weighted outputs a steady disturbance
    (current, wind) cannot be held off all of them, and the weights decide the trade."""
    scale = {o.name: float(settings.output_scale[o.name]) for o in outputs}
    weighted = [o.name for o in outputs if math.isfinite(scale[o.name])]
    mean = {o.name: o.mean for o in outputs}
    measured = ", ".join(f"{o.name} {_signed(o.mean)} {o.unit}".rstrip() for o in outputs)
    if n_inputs >= len(weighted):
        note = (f"{n_inputs} inputs for {len(weighted)} weighted outputs: the disturbance "
                "model can hold each at zero mean error")
    else:
        note = (f"{n_inputs} inputs for {len(weighted)} weighted outputs "
                f"({', '.join(weighted)}): at most {n_inputs} can be held at zero mean error "
                "under a steady disturbance; the weights (output_scale "
                + ", ".join(f"{n} {scale[n]:g}" for n in weighted) + ") trade the rest")
    return {"inputs": n_inputs, "weighted": weighted, "output_scale": scale,
            "square": n_inputs >= len(weighted), "mean_error": mean,
            "note": f"{note}; measured mean errors after the transients: {measured}"}


def _signed(v: float | None) -> str:
    return "-" if v is None else f"{v:+.3g}"


def _divergence(settings: MpcSettings, output: str) -> float:
    limit = settings.divergence_limits.get(output)
    if limit is None:
        raise BadInput(f"no value for {output!r}", param="mpc.divergence_limits")
    if not limit > 0:
        raise BadInput(f"must be > 0, got {limit!r}", param=f"mpc.divergence_limits.{output}",
                       value=limit)
    return float(limit)


def _q(x: np.ndarray, pct: float) -> float | None:
    return float(np.percentile(x, pct)) if x.size else None


def _output_metrics(sc: Scenario, t: np.ndarray, dev: np.ndarray, ref: np.ndarray,
                    dt_s: float, lead_s: float = 0.0) -> list[OutputMetrics]:
    """Per output: RMS and max |error| over the evaluation window (every ``transient_s``
    after an event left out), the whole run's peak, settling after each event.

    ``lead_s``: how long before an event the controller reacts to it (one sample ``ts``:
    the command applied over ``[t_k, t_k + ts)`` aims at the reference of ``t_k + ts``).
    That lead belongs to the event's transient, not to the previous event's settled window.
    """
    err = dev - ref
    events = sc.events()
    steps = sc.step_events()
    mask = np.ones(t.size, dtype=bool)
    for e in events:
        mask &= ~((t >= e - lead_s) & (t < e + sc.transient_s))
    out = []
    for i, (name, unit) in enumerate(zip(sc.outputs, sc.units, strict=True)):
        e_i = err[:, i]
        sel = e_i[mask & np.isfinite(e_i)]
        rms = float(np.sqrt(np.mean(sel**2))) if sel.size else None
        mean = float(np.mean(sel)) if sel.size else None
        mx = float(np.max(np.abs(sel))) if sel.size else None
        fin = np.abs(e_i[np.isfinite(e_i)])
        peak = float(fin.max()) if fin.size else None
        tol = sc.tolerance(unit)
        per = []
        for j, e in enumerate(events):
            end = events[j + 1] - lead_s if j + 1 < len(events) else sc.duration_s
            win = (t >= e) & (t < end) if j + 1 < len(events) else (t >= e)
            idx = np.flatnonzero(win)
            if idx.size == 0 or not np.isfinite(e_i[idx]).all() or t[idx[-1]] + dt_s < end \
                    - 1e-9:
                per.append({"t_s": e, "settling_s": None, "step": steps.get(e)})
                continue
            outside = np.flatnonzero(np.abs(e_i[idx]) > tol)
            if outside.size == 0:
                settle = 0.0
            else:
                settle = float(t[idx[outside[-1]]] + dt_s - e)
                if end - (e + settle) < min(sc.settle_hold_s, end - e) - 1e-9 or \
                        outside[-1] == idx.size - 1:
                    settle = None                  # not within tolerance long enough
            per.append({"t_s": e, "settling_s": settle, "step": steps.get(e)})
        worst, note = _settling(per, tol, unit, sc.settle_hold_s)
        out.append(OutputMetrics(name, unit, rms, mx, peak, worst, per, tol, mean, note))
    return out


def _settling(per_event: list[dict], tol: float, unit: str, hold_s: float
              ) -> tuple[float | None, str | None]:
    """The longest settling time over the step events, or None and why."""
    stepped = [p for p in per_event if p["step"]]
    if not stepped:
        return None, ("no step in the scenario: the run starts on the reference and holds "
                      "it (see the RMS and peak errors)")
    unsettled = [p for p in stepped if p["settling_s"] is None]
    if unsettled:
        at = ", ".join(f"{p['t_s']:g} s" for p in unsettled)
        return None, (f"not settled after the step at {at}: not within ±{tol:g} {unit} "
                      f"for {hold_s:g} s before the next event or the end").replace("  ", " ")
    return max(p["settling_s"] for p in stepped), None


def _input_metrics(mdl: MpcModel, mpc: ScheduledMpc, cmd: np.ndarray,
                   excess: np.ndarray, ts: float, lo_a: np.ndarray, hi_a: np.ndarray
                   ) -> list[InputMetrics]:
    out = []
    c0 = mpc.start_command  # the trim the run started from
    tol = 1e-9
    for i, name in enumerate(mdl.plant_inputs):
        c = cmd[:, i]
        lo, hi = mpc.command_lower[i], mpc.command_upper[i]
        limits = {"lower": float(lo), "upper": float(hi), "actuator_lower": float(lo_a[i]),
                  "actuator_upper": float(hi_a[i]),
                  "rate_limit_per_s": float(mpc.rate_per_step[i] / ts)}
        if c.size == 0:
            nan = float("nan")
            out.append(InputMetrics(name, nan, nan, nan, nan, nan, nan, nan, 0, 0, 0, 0.0,
                                    **limits))
            continue
        prev = np.concatenate([[c0[i]], c[:-1]])
        rate = np.abs(c - prev) / ts
        scale = tol * max(1.0, abs(lo), abs(hi))
        band = int(np.count_nonzero((c < lo - scale) | (c > hi + scale)))
        act = int(np.count_nonzero((c < lo_a[i] - scale) | (c > hi_a[i] + scale)))
        rate_v = int(np.count_nonzero(rate * ts > mpc.rate_per_step[i] * (1 + 1e-9) + 1e-12))
        at_bound = float(np.mean((np.abs(c - lo) <= 1e-6) | (np.abs(c - hi) <= 1e-6)))
        out.append(InputMetrics(
            name=name, min=float(c.min()), max=float(c.max()), mean=float(c.mean()),
            rms_deviation=float(np.sqrt(np.mean((c - c0[i]) ** 2))),
            mean_abs_rate=float(rate.mean()), max_abs_rate=float(rate.max()),
            share_at_bound=at_bound, band_violations=band, actuator_violations=act,
            rate_violations=rate_v, max_qp_excess=float(excess[:, i].max()), **limits))
    return out


def run_scenarios(plant: Plant, model: MpcModel | Mapping, scenarios=None,
                  settings: MpcSettings | None = None, **kwargs) -> list[ScenarioResult]:
    """Run several scenarios (default: every one the plant declares) with the same model."""
    names = builtin_scenarios(plant) if scenarios is None else scenarios
    out = []
    for sc in names:
        scenario = sc if isinstance(sc, Scenario) else load_scenario(sc, plant)
        out.append(run_scenario(plant, model, scenario, settings, **kwargs))
    return out
