"""The MPC on a LIM in closed loop with the nonlinear plant, in underway-replenishment scenarios.

Underway replenishment (UNREP): a supply ship runs straight along our initial heading, at
``u0`` (or at a changed speed), and our ship keeps station beside it. The deviations are those
of :mod:`lim.core.deviations` with the supply ship's track as the reference: ``dx`` [m] along
the track from the station point (which moves with the supply ship), ``dy`` [m] across it,
``dpsi`` [deg] the heading minus the track's. With the supply ship at ``u0`` they are exactly
the identification deviations.

The plant is integrated at its own step (default 0.1 s, fixed-step RK4: the compiled kernel
:mod:`lim.core.plants._lng_step` for the default plant, a numpy RK4 of ``plant.derivatives``
for any other plant), the MPC samples at the model's ``ts_s``: at ``t_k = k ts`` it measures
the deviations (plus seeded noise), and its command is held over ``[t_k, t_k + ts)`` (no
computation delay). Disturbances: the plant's uniform current and a seeded wind
(:mod:`lim.core.environment`) as an external force series.

Scenarios are TOML files (:func:`load_scenario`; the built-in ones in ``core/scenarios``):

.. code-block:: toml

    [scenario]
    name = "station_keeping"          # required
    description = "..."
    duration_s = 1200.0               # required
    transient_s = 200.0               # required: excluded after the start and every event
    settle_tolerance_m = 0.5
    settle_tolerance_deg = 0.5
    settle_hold_s = 60.0              # within the band at least this long to count as settled
    seed = 1                          # gusts and measurement noise
    [supply]                          # the supply ship's speed: u0 + offset, then a change
    speed_offset_mps = 0.0
    speed_change_mps = 0.0
    speed_change_at_s = 0.0
    speed_change_ramp_s = 20.0
    [current]                         # uniform current, going towards (earth frame)
    speed_mps = 0.0
    direction_deg = 0.0
    [wind]                            # any field of lim.core.environment.WindModel
    mean_speed_mps = 0.0
    [noise]                           # measurement noise std
    dx_m = 0.0
    dy_m = 0.0
    dpsi_deg = 0.0
    [reference]                       # steps [[t_s, value], ...], held from t_s on
    dx = [[0.0, 0.0], [100.0, 5.0]]
    [mpc]                             # any lim.core.mpc.MpcSettings field (tables merge)

Metrics (:class:`ScenarioResult`): RMS and maximum tracking error per output over the
evaluation window (the run minus ``transient_s`` after each event: the start, every reference
change, the supply ship's speed change), the peak error over the whole run, settling time of
every output after each event (from the event until the error stays within the tolerance up
to the next event, 0.5 m or 0.5 deg by default; ``None``: not settled), input use,
hard-constraint violations of the applied commands (band, actuator limits, rate), the QP's
excess over the exact command constraints before projection, QP solve times, stability (the
plant stayed in its envelope and the deviations within the divergence limits for the whole run)
and failed QPs with their step and OSQP status.
"""

from __future__ import annotations

import math
import time
import tomllib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from lim.core.environment import WindModel, measurement_noise, with_current
from lim.core.errors import BadInput
from lim.core.mpc import Mpc, MpcModel, MpcSettings
from lim.core.plant import Plant

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
"""Folder of the built-in scenario files."""

OUTPUTS = ("dx", "dy", "dpsi")
OUTPUT_UNITS = ("m", "m", "deg")
DIVERGENCE_LIMITS = (50.0, 50.0, 45.0)
"""|dx| [m], |dy| [m], |dpsi| [deg] beyond which a run is stopped as diverged."""


# ====================================================================== scenarios

_REQUIRED = object()
_NUMBER = "number"
_SCHEMA: dict[str, dict[str, tuple[str, object]]] = {
    "scenario": {"name": ("string", _REQUIRED), "description": ("string", ""),
                 "duration_s": (_NUMBER, _REQUIRED), "transient_s": (_NUMBER, _REQUIRED),
                 "settle_tolerance_m": (_NUMBER, 0.5), "settle_tolerance_deg": (_NUMBER, 0.5),
                 "settle_hold_s": (_NUMBER, 60.0),
                 "seed": ("integer", 0)},
    "supply": {"speed_offset_mps": (_NUMBER, 0.0), "speed_change_mps": (_NUMBER, 0.0),
               "speed_change_at_s": (_NUMBER, 0.0), "speed_change_ramp_s": (_NUMBER, 20.0)},
    "current": {"speed_mps": (_NUMBER, 0.0), "direction_deg": (_NUMBER, 0.0)},
    "noise": {"dx_m": (_NUMBER, 0.0), "dy_m": (_NUMBER, 0.0), "dpsi_deg": (_NUMBER, 0.0)},
    "reference": {name: ("steps", [[0.0, 0.0]]) for name in OUTPUTS},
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
    settle_tolerance_m, settle_tolerance_deg : float
        Settling bands [m] (dx, dy) and [deg] (dpsi).
    settle_hold_s : float
        An output has settled when it stays within its band from then on, for at least
        this long [s] before the next event (or the end); else it has not settled.
    seed : int
    supply_speed_offset_mps, supply_speed_change_mps : float
    supply_speed_change_at_s, supply_speed_change_ramp_s : float
    current_speed_mps, current_direction_deg : float
    wind : dict
        WindModel fields (the seed and the nominal speed and heading are set by the run).
    noise_std : tuple of 3 float
        dx [m], dy [m], dpsi [deg].
    reference : dict
        Output name -> tuple of (t_s, value) steps, increasing in time.
    mpc : dict
        MpcSettings overrides.
    source : str
        The file it came from (or ``"<dict>"``).
    """

    name: str
    duration_s: float
    transient_s: float
    description: str = ""
    settle_tolerance_m: float = 0.5
    settle_tolerance_deg: float = 0.5
    settle_hold_s: float = 60.0
    seed: int = 0
    supply_speed_offset_mps: float = 0.0
    supply_speed_change_mps: float = 0.0
    supply_speed_change_at_s: float = 0.0
    supply_speed_change_ramp_s: float = 20.0
    current_speed_mps: float = 0.0
    current_direction_deg: float = 0.0
    wind: dict = field(default_factory=dict)
    noise_std: tuple[float, float, float] = (0.0, 0.0, 0.0)
    reference: dict = field(default_factory=dict)
    mpc: dict = field(default_factory=dict)
    source: str = "<dict>"

    def reference_at(self, t_s: np.ndarray) -> np.ndarray:
        """Reference [dx m, dy m, dpsi deg] at the times ``t_s`` (K,), shape (K, 3)."""
        t = np.asarray(t_s, dtype=float)
        out = np.zeros(t.shape + (3,))
        for i, name in enumerate(OUTPUTS):
            steps = self.reference.get(name, ((0.0, 0.0),))
            times = np.array([s[0] for s in steps])
            values = np.array([s[1] for s in steps])
            idx = np.searchsorted(times, t, side="right") - 1
            out[..., i] = np.where(idx >= 0, values[np.maximum(idx, 0)], 0.0)
        return out

    def supply_position(self, t_s: np.ndarray, u0_mps: float) -> np.ndarray:
        """Distance [m] the supply ship (and the station point) ran along its track."""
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
        """Times [s] of the start, of every reference change and of the supply ship's speed
        change: settling is measured from each, and ``transient_s`` after each is left out
        of the RMS and maximum errors."""
        ev = {0.0}
        for output in OUTPUTS:
            prev = 0.0
            for t, v in self.reference.get(output, ((0.0, 0.0),)):
                if v != prev and t > 0:
                    ev.add(float(t))
                prev = v
        if self.supply_speed_change_mps != 0.0:
            ev.add(float(self.supply_speed_change_at_s))
        return sorted(e for e in ev if e < self.duration_s)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["reference"] = {k: [list(s) for s in v] for k, v in self.reference.items()}
        d["noise_std"] = list(self.noise_std)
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


def _steps(value, where: str) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, list) or not value:
        raise BadInput(f"{where}: must be a list of [t_s, value] pairs, got {value!r}")
    out = []
    for i, pair in enumerate(value):
        if (not isinstance(pair, list) or len(pair) != 2
                or not all(_type_ok(_NUMBER, x) for x in pair)):
            raise BadInput(f"{where}[{i}]: must be a pair of numbers [t_s, value], "
                           f"got {pair!r}")
        out.append((float(pair[0]), float(pair[1])))
    times = [p[0] for p in out]
    if times[0] < 0 or any(b <= a for a, b in zip(times, times[1:], strict=False)):
        raise BadInput(f"{where}: times must be >= 0 and strictly increasing, got {times}")
    return tuple(out)


def scenario_from_dict(d: Mapping, source: str = "<dict>") -> Scenario:
    """Validate a scenario's tables (as read from TOML).

    Raises
    ------
    BadInput
        ``"SOURCE: key 'section.key' ..."``: a missing required key, a wrong-typed value, an
        unknown section or key, or an impossible value (duration <= 0, transient >= duration,
        negative std).
    """
    if not isinstance(d, Mapping):
        raise BadInput(f"{source}: a scenario must be a table")
    known = set(_SCHEMA) | {"wind", "mpc"}
    for section in d:
        if section not in known:
            raise BadInput(f"{source}: unknown section [{section}] (known: "
                           f"{', '.join(sorted(known))})")
        if not isinstance(d[section], Mapping):
            raise BadInput(f"{source}: [{section}] must be a table")
    values: dict[str, object] = {}
    for section, keys in _SCHEMA.items():
        table = d.get(section, {})
        for key in table:
            if key not in keys:
                raise BadInput(f"{source}: unknown key '{section}.{key}'")
        for key, (kind, default) in keys.items():
            where = f"{source}: key '{section}.{key}'"
            if key not in table:
                if default is _REQUIRED:
                    raise BadInput(f"{where} is missing")
                values[f"{section}.{key}"] = default
                continue
            value = table[key]
            if kind == "steps":
                values[f"{section}.{key}"] = _steps(value, where)
            elif not _type_ok(kind, value):
                raise BadInput(f"{where} must be {'an' if kind == 'integer' else 'a'} {kind}, "
                               f"got {type(value).__name__} {value!r}")
            else:
                values[f"{section}.{key}"] = float(value) if kind == _NUMBER else value
    wind = dict(d.get("wind", {}))
    for key, value in wind.items():
        if key not in _WIND_KEYS:
            raise BadInput(f"{source}: unknown key 'wind.{key}' (known: "
                           f"{', '.join(sorted(_WIND_KEYS))})")
        if not _type_ok(_NUMBER, value):
            raise BadInput(f"{source}: key 'wind.{key}' must be a number, got "
                           f"{type(value).__name__} {value!r}")
    try:
        WindModel(**{k: float(v) for k, v in wind.items()})
    except BadInput as exc:
        raise BadInput(f"{source}: {exc}") from None
    mpc = dict(d.get("mpc", {}))
    try:
        MpcSettings.from_dict(mpc)
    except BadInput as exc:
        raise BadInput(f"{source}: {exc}") from None
    duration, transient = values["scenario.duration_s"], values["scenario.transient_s"]
    if duration <= 0:
        raise BadInput(f"{source}: key 'scenario.duration_s' must be > 0, got {duration}")
    if not 0 <= transient < duration:
        raise BadInput(f"{source}: key 'scenario.transient_s' must be in [0, duration_s), "
                       f"got {transient}")
    noise = tuple(values[f"noise.{k}"] for k in ("dx_m", "dy_m", "dpsi_deg"))
    if any(x < 0 for x in noise):
        raise BadInput(f"{source}: [noise] std values must be >= 0, got {list(noise)}")
    for key in ("settle_tolerance_m", "settle_tolerance_deg", "settle_hold_s"):
        if values[f"scenario.{key}"] <= 0:
            raise BadInput(f"{source}: key 'scenario.{key}' must be > 0")
    if values["scenario.seed"] < 0:
        raise BadInput(f"{source}: key 'scenario.seed' must be >= 0")
    if values["current.speed_mps"] < 0:
        raise BadInput(f"{source}: key 'current.speed_mps' must be >= 0")
    if values["supply.speed_change_ramp_s"] < 0:
        raise BadInput(f"{source}: key 'supply.speed_change_ramp_s' must be >= 0")
    return Scenario(
        name=values["scenario.name"], description=values["scenario.description"],
        duration_s=duration, transient_s=transient,
        settle_tolerance_m=values["scenario.settle_tolerance_m"],
        settle_tolerance_deg=values["scenario.settle_tolerance_deg"],
        settle_hold_s=values["scenario.settle_hold_s"],
        seed=values["scenario.seed"],
        supply_speed_offset_mps=values["supply.speed_offset_mps"],
        supply_speed_change_mps=values["supply.speed_change_mps"],
        supply_speed_change_at_s=values["supply.speed_change_at_s"],
        supply_speed_change_ramp_s=values["supply.speed_change_ramp_s"],
        current_speed_mps=values["current.speed_mps"],
        current_direction_deg=values["current.direction_deg"],
        wind={k: float(v) for k, v in wind.items()}, noise_std=noise,
        reference={k: values[f"reference.{k}"] for k in OUTPUTS}, mpc=mpc, source=source)


def _merge(base: Mapping, over: Mapping) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, Mapping) and isinstance(
            out.get(k), Mapping) else v
    return out


def load_scenario(path: str | Path, overrides: Mapping | None = None) -> Scenario:
    """Read and validate a scenario file; ``overrides`` (same tables) are merged over it.

    ``path`` may also be the name of a built-in scenario (:func:`builtin_scenarios`).
    """
    p = Path(path)
    if not p.suffix and not p.exists():
        p = SCENARIO_DIR / f"{path}.toml"
    try:
        d = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise BadInput(f"scenario file {str(path)!r} does not exist (built-in: "
                       f"{', '.join(builtin_scenarios())})") from None
    except tomllib.TOMLDecodeError as exc:
        raise BadInput(f"{p}: not valid TOML ({exc})") from None
    return scenario_from_dict(_merge(d, overrides or {}), source=str(p.name if
                              p.parent == SCENARIO_DIR else p))


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with lim, in run order."""
    order = ["station_keeping", "repositioning", "approach", "speed_change"]
    names = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
    return [n for n in order if n in names] + [n for n in names if n not in order]


# ====================================================================== plant stepping

class CompiledStepper:
    """RK4 steps of the default plant from any state (:mod:`lim.core.plants._lng_step`)."""

    method = "compiled"

    def __init__(self, plant):
        from lim.core.plants._lng_step import envelope_bounds, step_lng

        self._step = step_lng
        self.plant = plant
        self._p = np.ascontiguousarray(plant.p_vector, dtype=np.float64)
        self._bounds = envelope_bounds(plant.params)

    def step(self, state, commands, forces, dt_s, out):
        """See :meth:`GenericStepper.step`."""
        return self._step(state, commands, forces, dt_s, self._p, self._bounds, out)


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
            raise BadInput(f"wind: plant {self.plant.name!r} cannot take external forces")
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
    """The compiled stepper for the default plant, else the generic one.

    Parameters
    ----------
    method : {"auto", "compiled", "generic"}
    """
    from lim.core.plants.lng_carrier import LngCarrier

    if method not in ("auto", "compiled", "generic"):
        raise BadInput(f"method: expected auto, compiled or generic, got {method!r}")
    is_lng = isinstance(plant, LngCarrier) and type(plant).derivatives is LngCarrier.derivatives
    if method in ("auto", "compiled") and is_lng:
        return CompiledStepper(plant)
    if method == "compiled":
        raise BadInput(f"method: plant {plant.name!r} has no compiled stepper")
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
        Longest settling time over the events (None: not settled after some event).
    settling_per_event : list of dict
        ``{"t_s", "settling_s"}`` per event.
    """

    name: str
    unit: str
    rms: float | None
    max_abs: float | None
    peak_abs: float | None
    settling_s: float | None
    settling_per_event: list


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


@dataclass
class ScenarioResult:
    """One closed-loop run (``to_dict`` for JSON; the time series are left out unless asked).

    Attributes
    ----------
    scenario : str
    model : str
        A label of the model (its provenance source or the file).
    stable : bool
        The plant stayed valid and the deviations within :data:`DIVERGENCE_LIMITS` for the
        whole run.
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
        Sum of the inputs' violations.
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
        ``t_s`` (plant rate), ``deviations`` (K, 3), ``reference`` (K, 3), ``t_mpc_s``,
        ``commands`` (Km, m), ``solve_ms`` (Km,), when kept.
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

def _check_match(model: MpcModel, plant: Plant) -> list[int]:
    if tuple(model.output_names) != OUTPUTS:
        raise BadInput(f"model outputs {list(model.output_names)} do not match the closed "
                       f"loop's {list(OUTPUTS)}")
    names = plant.input_names
    if sorted(model.plant_inputs) != sorted(names):
        raise BadInput(f"model inputs drive {list(model.plant_inputs)}, plant "
                       f"{plant.name!r} has inputs {list(names)}")
    return [model.plant_inputs.index(n) for n in names]


def run_scenario(plant: Plant, model: MpcModel | Mapping, scenario: Scenario,
                 settings: MpcSettings | None = None, dt_s: float = 0.1,
                 method: str = "auto", keep_series: bool = False,
                 stop_on_qp_failure: bool = False, model_label: str | None = None
                 ) -> ScenarioResult:
    """Run one scenario: the MPC on ``model`` driving the nonlinear ``plant``.

    Parameters
    ----------
    plant : Plant
        The nonlinear plant (its current is replaced by the scenario's).
    model : MpcModel or mapping
        The LIM, or its exported JSON form (with the optional ``"input_map"``).
    scenario : Scenario
    settings : MpcSettings, optional
        Base settings; the scenario's ``[mpc]`` table is merged over them.
    dt_s : float
        Plant step [s]; the model's ``ts_s`` must be a whole multiple of it.
    method : {"auto", "compiled", "generic"}
        Plant integration (see :func:`make_stepper`).
    keep_series : bool
        Keep the time series in the result.
    stop_on_qp_failure : bool
        Stop at the first failed QP (else the previous command is held and the run goes on,
        flagged failed).
    model_label : str, optional

    Returns
    -------
    ScenarioResult

    Raises
    ------
    BadInput
        Model and plant do not match, the horizon is longer than the run, ``ts_s`` is not a
        multiple of ``dt_s``, or bad settings.
    """
    t_wall = time.perf_counter()
    mdl = model if isinstance(model, MpcModel) else MpcModel.from_dict(model)
    order = _check_match(mdl, plant)
    base = settings or MpcSettings()
    merged = base
    if scenario.mpc:
        merged = MpcSettings.from_dict(_merge(base.to_dict(), scenario.mpc),
                                       where=f"{scenario.source}: mpc")
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise BadInput(f"dt_s: must be a finite number > 0, got {dt_s!r}")
    ts = mdl.ts_s
    n_sub = int(round(ts / dt_s))
    if n_sub < 1 or abs(n_sub * dt_s - ts) > 1e-9 * ts:
        raise BadInput(f"model sample time {ts} s is not a whole multiple of the plant step "
                       f"{dt_s} s")
    K = int(round(scenario.duration_s / ts))
    if merged.horizon_s > scenario.duration_s:
        raise BadInput(f"mpc.horizon_s {merged.horizon_s} s is longer than the run "
                       f"({scenario.duration_s} s)")
    plant = with_current(plant, scenario.current_speed_mps, scenario.current_direction_deg)
    lo_a = np.array([plant.input_lower[plant.input_index(n)] for n in mdl.plant_inputs])
    hi_a = np.array([plant.input_upper[plant.input_index(n)] for n in mdl.plant_inputs])
    mpc = Mpc(mdl, merged, actuator_limits=(lo_a, hi_a))
    stepper = make_stepper(plant, method)
    u0 = plant.operating_point.speed_mps
    wind = WindModel(**{**scenario.wind, "seed": scenario.seed, "ship_speed_mps": u0,
                        "heading_deg": 0.0})
    n_steps = K * n_sub
    forces = wind.forces(n_steps, dt_s)
    noise = measurement_noise(np.array(scenario.noise_std), K + 1, scenario.seed)
    n_states = len(plant.states)
    states = np.full((n_steps + 1, n_states), np.nan)
    states[0] = plant.initial_state()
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
    needs_prepare = _needs_prepare(plant)
    history = np.empty((n_steps, m)) if needs_prepare else None
    mpc.reset()
    done = 0
    lim_dev = np.array(DIVERGENCE_LIMITS)
    for k in range(K):
        s = states[k * n_sub]
        y = np.array([s[0] - s_supply[k], s[1], math.degrees(s[2])])
        if np.any(np.abs(y) > lim_dev):
            stable = False
            reason = (f"diverged at t = {k * ts:.6g} s: deviations "
                      f"{np.round(y, 3).tolist()} beyond {list(DIVERGENCE_LIMITS)}")
            break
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
    ran = int(np.count_nonzero(np.isfinite(solve_s)))
    t_all = np.arange(done + 1) * dt_s
    st_ok = states[:done + 1]
    s_all = scenario.supply_position(t_all, u0)
    dev = np.column_stack([st_ok[:, 0] - s_all, st_ok[:, 1], np.degrees(st_ok[:, 2])])
    ref_plant = scenario.reference_at(np.floor(t_all / ts + 1e-9) * ts)
    if stable and np.any(np.abs(dev) > lim_dev):
        stable = False
        first = int(np.argmax(np.any(np.abs(dev) > lim_dev, axis=1)))
        reason = f"diverged at t = {t_all[first]:.6g} s"
    outputs = _output_metrics(scenario, t_all, dev, ref_plant, dt_s)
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
        wall_s=time.perf_counter() - t_wall, series=series)


def _needs_prepare(plant: Plant) -> bool:
    from lim.core.plants.lng_carrier import LngCarrier

    if type(plant).prepare_commands is Plant.prepare_commands:
        return False
    if isinstance(plant, LngCarrier) and type(plant).prepare_commands is \
            LngCarrier.prepare_commands:
        return plant.params.n_dead_time_s > 0
    return True


def _q(x: np.ndarray, pct: float) -> float | None:
    return float(np.percentile(x, pct)) if x.size else None


def _output_metrics(sc: Scenario, t: np.ndarray, dev: np.ndarray, ref: np.ndarray,
                    dt_s: float) -> list[OutputMetrics]:
    err = dev - ref
    events = sc.events()
    mask = np.ones(t.size, dtype=bool)
    for e in events:
        mask &= ~((t >= e) & (t < e + sc.transient_s))
    out = []
    for i, (name, unit) in enumerate(zip(OUTPUTS, OUTPUT_UNITS, strict=True)):
        e_i = err[:, i]
        sel = e_i[mask & np.isfinite(e_i)]
        rms = float(np.sqrt(np.mean(sel**2))) if sel.size else None
        mx = float(np.max(np.abs(sel))) if sel.size else None
        fin = np.abs(e_i[np.isfinite(e_i)])
        peak = float(fin.max()) if fin.size else None
        tol = sc.settle_tolerance_deg if unit == "deg" else sc.settle_tolerance_m
        per = []
        worst: float | None = 0.0
        for j, e in enumerate(events):
            end = events[j + 1] if j + 1 < len(events) else sc.duration_s
            win = (t >= e) & (t < end) if j + 1 < len(events) else (t >= e)
            idx = np.flatnonzero(win)
            if idx.size == 0 or not np.isfinite(e_i[idx]).all() or t[idx[-1]] + dt_s < end \
                    - 1e-9:
                per.append({"t_s": e, "settling_s": None})
                worst = None
                continue
            outside = np.flatnonzero(np.abs(e_i[idx]) > tol)
            if outside.size == 0:
                settle = 0.0
            else:
                settle = float(t[idx[outside[-1]]] + dt_s - e)
                if end - (e + settle) < min(sc.settle_hold_s, end - e) - 1e-9 or \
                        outside[-1] == idx.size - 1:
                    settle = None                  # not within tolerance long enough
            per.append({"t_s": e, "settling_s": settle})
            if settle is None:
                worst = None
            elif worst is not None:
                worst = max(worst, settle)
        out.append(OutputMetrics(name, unit, rms, mx, peak, worst, per))
    return out


def _input_metrics(mdl: MpcModel, mpc: Mpc, cmd: np.ndarray, excess: np.ndarray,
                   ts: float, lo_a: np.ndarray, hi_a: np.ndarray) -> list[InputMetrics]:
    out = []
    c0 = mdl.operating_commands
    tol = 1e-9
    for i, name in enumerate(mdl.plant_inputs):
        c = cmd[:, i]
        if c.size == 0:
            out.append(InputMetrics(name, *([float("nan")] * 7), 0, 0, 0, 0.0))
            continue
        prev = np.concatenate([[c0[i]], c[:-1]])
        rate = np.abs(c - prev) / ts
        lo, hi = mpc.command_lower[i], mpc.command_upper[i]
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
            rate_violations=rate_v, max_qp_excess=float(excess[:, i].max())))
    return out


def run_scenarios(plant: Plant, model: MpcModel | Mapping, scenarios=None,
                  settings: MpcSettings | None = None, **kwargs) -> list[ScenarioResult]:
    """Run several scenarios (default: every built-in one) with the same model."""
    names = builtin_scenarios() if scenarios is None else scenarios
    out = []
    for sc in names:
        scenario = sc if isinstance(sc, Scenario) else load_scenario(sc)
        out.append(run_scenario(plant, model, scenario, settings, **kwargs))
    return out
