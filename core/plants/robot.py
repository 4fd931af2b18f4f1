"""A built-in plant of another kind: a differential-drive wheeled robot (Pioneer 3-DX class).

The paper names "planes, cars and wheeled robots" as other plants for the method; this one is
a two-wheel differential-drive robot with a rear caster driving along a straight reference
path, the way a mobile-robot controller commands it: a forward speed ``v_cmd`` [m/s] and a
turn rate ``w_cmd`` [deg/s] (positive turns from x towards y, lim's clockwise-from-above
convention, so a positive turn rate drives the cross-track deviation positive).

Model (states x, y [m], psi [rad], v [m/s], w [rad/s])::

    commands  v_c, w_c  held from the controller, ``command_delay_s`` late (serial link)
    wheels    v_c +- w_c b/2 clipped to +-wheel_max_speed_mps (each wheel saturates on its
              own, then v_c and w_c are recomputed from the clipped wheel set points)
    motors    dv/dt = clip((v_c - v) / T_v, -a_v, a_v)          (velocity loop, first order,
              dw/dt = clip((w_c - w) / T_w, -a_w, a_w)           acceleration-limited profile)
    pose      dx/dt = v cos psi,  dy/dt = v sin psi,  dpsi/dt = w

The two wheels' velocity loops have the same first-order lag, so the lag acts on ``v`` and
``w`` alike; the acceleration limits are those of the robot controller's motion profile,
which (as ARCOS does on the Pioneer) limits the translational and the rotational velocity
separately. A velocity-controlled robot holds its commanded speed (integral action in the
wheel loops), so ``u0 = v_cmd`` at the operating point.

Outputs (lim's reference frame, :mod:`lim.core.base.deviations`): along-track ``ds`` [m],
cross-track ``de`` [m] and heading ``dth`` [deg] deviations from the straight path at
``u0``. Linearised at the operating point they are the kinematics the LIM appends exactly
(:meth:`DiffDriveRobot.coupling`): ``ds`` integrates the speed deviation, ``dth`` the turn
rate, and ``de`` integrates ``u0 sin(dth) ~ u0 pi/180 dth``. What the LIM cannot represent
is the nonlinear part: the acceleration limits (active for speed steps over
``a_v T_v`` = 0.09 m/s), the heading's sine, the loss of along-track speed in a turn
(``v (1 - cos dth)``, even in the turn rate) and the product ``dv * dth`` when both inputs
vary.

Sources (this module was written without access to the documents named: their figures are
as recalled from them, to be checked against them; anything not from them is marked
"estimate"):

* Adept MobileRobots, *Pioneer 3-DX* data sheet: maximum forward and backward speed
  1.2 m/s, rotation speed up to 300 deg/s, a 9-kg robot on 195-mm wheels (the model works
  in wheel ground speeds, so the diameter does not enter it).
* MobileRobots, *Pioneer 3 Operations Manual* (ARCOS firmware parameters): motion profile
  defaults TransAccel = TransDecel = 300 mm/s^2 and RotAccel = RotDecel = 100 deg/s^2, and a
  server-information cycle of 100 ms (the controller's command/feedback period).
* Estimates: the track width (0.33 m, from the 38-cm-wide body with its wheels inside), the
  velocity-loop time constants (0.3 s forward, 0.2 s rotation: a 9-kg robot on a PID wheel
  loop), the one-cycle command delay (100 ms), the wheel speed limit (the data sheet's
  1.2 m/s on each wheel) and the operating speed (0.5 m/s, a brisk indoor speed at about
  40 % of the maximum).

The design (grid, criteria, trial lengths) is derived in :mod:`lim.core.plants.robot_design`.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field, fields
from importlib import resources

import numpy as np

from lim.core.base.errors import BadInput
from lim.core.plant import OperatingPoint, Plant, Variable
from lim.core.plant.info import ChannelInfo, CombinedInfo
from lim.core.plants import robot_design as design


def _p(value: float, unit: str, source: str):
    """A parameter field with its unit and source (or 'estimate')."""
    return field(default=value, metadata={"unit": unit, "source": source})


@dataclass(frozen=True)
class RobotParameters:
    """Every number of the robot, with its unit and where it comes from (module docstring)."""

    # --- geometry -------------------------------------------------------------------------
    track_m: float = _p(0.33, "m", "estimate (38-cm body, wheels inside)")
    # --- limits ---------------------------------------------------------------------------
    max_speed_mps: float = _p(1.2, "m/s", "Pioneer 3-DX data sheet (forward and backward)")
    max_turn_rate_deg_s: float = _p(300.0, "deg/s", "Pioneer 3-DX data sheet")
    wheel_max_speed_mps: float = _p(1.2, "m/s", "estimate (the data sheet's top speed)")
    # --- actuators ------------------------------------------------------------------------
    speed_time_constant_s: float = _p(0.3, "s", "estimate (wheel velocity loop, 9-kg robot)")
    turn_time_constant_s: float = _p(0.2, "s", "estimate (wheel velocity loop, rotation)")
    trans_accel_mps2: float = _p(0.3, "m/s^2", "ARCOS TransAccel default (Pioneer 3 manual)")
    rot_accel_deg_s2: float = _p(100.0, "deg/s^2", "ARCOS RotAccel default (Pioneer 3 manual)")
    command_delay_s: float = _p(0.1, "s", "estimate (one 100-ms ARCOS cycle)")
    # --- operating point ------------------------------------------------------------------
    v0_mps: float = _p(0.5, "m/s", "estimate (about 40 % of the top speed)")
    w0_deg_s: float = _p(0.0, "deg/s", "straight path")
    # --- optional measurement noise (off by default) --------------------------------------
    noise_ds_m: float = _p(0.0, "m", "environment: measurement noise std on ds, off")
    noise_de_m: float = _p(0.0, "m", "environment: measurement noise std on de, off")
    noise_dth_deg: float = _p(0.0, "deg", "environment: measurement noise std on dth, off")

    def to_dict(self) -> dict:
        return asdict(self)

    def sources(self) -> dict[str, dict[str, str]]:
        """Unit and source of each parameter."""
        return {f.name: dict(f.metadata) for f in fields(self)}


STATES = (
    Variable("x", "m", "north position"),
    Variable("y", "m", "east position"),
    Variable("psi", "rad", "heading"),
    Variable("v", "m/s", "forward speed (after the velocity loop)"),
    Variable("w", "rad/s", "turn rate (after the velocity loop)"),
)

CRITERIA_FILE = "robot_criteria.toml"
"""The robot's screening criteria (derived in :mod:`lim.core.plants.robot_design`)."""


class DiffDriveRobot(Plant):
    """The differential-drive robot (module docstring).

    Parameters
    ----------
    params : RobotParameters, optional
        Defaults to the values of the module docstring.
    """

    name = "diff_drive_robot"
    inputs = (Variable("v_cmd", "m/s", "forward speed command"),
              Variable("w_cmd", "deg/s", "turn-rate command; + turns from x towards y"))
    states = STATES
    outputs = (Variable("ds", "m", "along-track deviation from the reference path"),
               Variable("de", "m", "cross-track deviation (+ towards the reference's y)"),
               Variable("dth", "deg", "heading deviation"))
    description = ("differential-drive wheeled robot of the Pioneer 3-DX class: speed and "
                   "turn-rate commands, acceleration-limited first-order velocity loops, "
                   "wheel saturation, a one-cycle command delay")

    def __init__(self, params: RobotParameters | None = None):
        self.params = p = params or RobotParameters()
        for name in ("track_m", "wheel_max_speed_mps", "speed_time_constant_s",
                     "turn_time_constant_s", "trans_accel_mps2", "rot_accel_deg_s2",
                     "max_speed_mps", "max_turn_rate_deg_s"):
            value = getattr(p, name)
            if not (math.isfinite(value) and value > 0):
                raise BadInput(f"{name} must be a finite number > 0, got {value!r}",
                               param="parameters", value=value)
        if not (math.isfinite(p.command_delay_s) and p.command_delay_s >= 0):
            raise BadInput(f"command_delay_s must be >= 0, got {p.command_delay_s!r}",
                           param="parameters", value=p.command_delay_s)
        self.input_lower = np.array([-p.max_speed_mps, -p.max_turn_rate_deg_s])
        self.input_upper = np.array([p.max_speed_mps, p.max_turn_rate_deg_s])
        if not -p.max_speed_mps <= p.v0_mps <= p.max_speed_mps:
            raise BadInput(f"v0_mps {p.v0_mps!r} outside +-{p.max_speed_mps}",
                           param="parameters", value=p.v0_mps)
        self.operating_point = OperatingPoint({"v_cmd": p.v0_mps, "w_cmd": p.w0_deg_s},
                                              self.steady_speed(p.v0_mps))
        self.input_bands = {"v_cmd": design.speed_band(p.v0_mps)}
        self.input_rates = {"v_cmd": p.trans_accel_mps2, "w_cmd": p.rot_accel_deg_s2}

    # --- Plant interface ------------------------------------------------------------------
    def parameters(self) -> dict:
        return self.params.to_dict()

    def channel_defaults(self) -> dict[str, ChannelInfo]:
        """The grid of each channel as derived by the dynamics analysis (robot_design).

        Channel v_cmd drives the speed: d(ds)/dt is observed and ds bounds the hold; the
        robot is symmetric, so a speed change alone turns it neither way (de, dth not
        excited). Channel w_cmd: the turn rate d(dth)/dt is observed and dth bounds the
        hold; ds (the speed lost along the track in a turn) is even in the turn rate: not
        excited to first order. Both LIMs take the commands (identity map): the velocity
        loop's lag and delay are part of the model, as an MPC commanding the robot needs.
        """
        return {
            "v_cmd": ChannelInfo("v_cmd", design.STDS["v_cmd"], design.PERIODS_S["v_cmd"],
                                 design.DURATION_S, step=design.STEP["v_cmd"],
                                 observed="ds", constrained="ds",
                                 dynamics_duration_s=design.DYNAMICS_DURATION_S,
                                 long_periods_s=design.LONG_PERIODS_S["v_cmd"],
                                 not_excited=("de", "dth"), input_map="identity",
                                 step_times_s=design.STEP_TIMES_S["v_cmd"]),
            "w_cmd": ChannelInfo("w_cmd", design.STDS["w_cmd"], design.PERIODS_S["w_cmd"],
                                 design.DURATION_S, step=design.STEP["w_cmd"],
                                 observed="dth", constrained="dth",
                                 dynamics_duration_s=design.DYNAMICS_DURATION_S,
                                 long_periods_s=design.LONG_PERIODS_S["w_cmd"],
                                 not_excited=("ds",), input_map="identity",
                                 step_times_s=design.STEP_TIMES_S["w_cmd"]),
        }

    def combined_defaults(self) -> CombinedInfo:
        """Validation trials: both inputs vary at the middle of their grids."""
        return CombinedInfo(dict(design.COMBINED_STDS), dict(design.COMBINED_PERIODS_S),
                            design.DURATION_S, 20)

    def default_criteria(self) -> dict:
        return tomllib.loads(resources.files("lim.core.plants").joinpath(CRITERIA_FILE)
                             .read_text("utf-8"))

    def coupling(self) -> tuple[tuple[str, str, float], ...]:
        """de' = v sin(dth): the cross-track deviation integrates the heading deviation,
        u0 pi / 180 m/s per deg (linearised at the operating point)."""
        return (("dth", "de", self.operating_point.speed_mps * math.pi / 180.0),)

    def mpc_defaults(self) -> dict:
        """MPC tuning for following a leader on the path (estimates, tuned on the
        ``station_keeping`` scenario with the batch's LIM): a 20-s horizon (the robot's
        motions take seconds, not minutes); tracking scales ``ds`` 0.1 m, ``de`` 0.05 m,
        ``dth`` 2 deg; block moves ``v_cmd`` 0.05 m/s, ``w_cmd`` 2 deg/s; the turn rate
        kept within +-60 deg/s (a fifth of the robot's); soft bounds ``ds``, ``de`` +-1 m,
        ``dth`` +-20 deg; observer: measurement std 0.02 m, 0.02 m, 0.5 deg (indoor
        localisation), drift-rate random walk 0.001 m/s, 0.001 m/s, 0.02 deg/s, process std
        0.01 m/s and 1 deg/s; divergence beyond 5 m or 90 deg. The rates are the declared
        acceleration limits."""
        return {
            "horizon_s": 20.0,
            "output_scale": {"ds": 0.1, "de": 0.05, "dth": 2.0},
            "move_scale": {"v_cmd": 0.05, "w_cmd": 2.0},
            "command_bounds": {"w_cmd": (-60.0, 60.0)},
            "output_bounds": {"ds": (-1.0, 1.0), "de": (-1.0, 1.0), "dth": (-20.0, 20.0)},
            "measurement_std": {"ds": 0.02, "de": 0.02, "dth": 0.5},
            "disturbance_std": {"ds": 0.001, "de": 0.001, "dth": 0.02},
            "process_std": {"v_cmd": 0.01, "w_cmd": 1.0},
            "divergence_limits": {"ds": 5.0, "de": 5.0, "dth": 90.0},
        }

    def scenarios(self) -> dict:
        """Following a leader on the straight path with a lane change
        (``robot_scenarios/station_keeping.toml``)."""
        folder = resources.files("lim.core.plants").joinpath("robot_scenarios")
        return {"station_keeping": folder.joinpath("station_keeping.toml")}

    def initial_state(self) -> np.ndarray:
        p = self.params
        return np.array([0.0, 0.0, 0.0, self.operating_point.speed_mps,
                         math.radians(p.w0_deg_s)])

    def wheel_limited(self, v_c: np.ndarray, w_c_rad: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Speed and turn-rate set points [m/s, rad/s] after each wheel's speed limit."""
        p = self.params
        half = 0.5 * p.track_m * w_c_rad
        lim = p.wheel_max_speed_mps
        right = np.minimum(np.maximum(v_c + half, -lim), lim)
        left = np.minimum(np.maximum(v_c - half, -lim), lim)
        return 0.5 * (right + left), (right - left) / p.track_m

    def derivatives(self, state: np.ndarray, command: np.ndarray) -> np.ndarray:
        p = self.params
        s = np.asarray(state, dtype=float)
        c = np.asarray(command, dtype=float)
        psi, v, w = s[..., 2], s[..., 3], s[..., 4]
        v_c, w_c = self.wheel_limited(c[..., 0], c[..., 1] * (math.pi / 180.0))
        a_v, a_w = p.trans_accel_mps2, math.radians(p.rot_accel_deg_s2)
        out = np.empty(s.shape)
        out[..., 0] = v * np.cos(psi)
        out[..., 1] = v * np.sin(psi)
        out[..., 2] = w
        out[..., 3] = np.minimum(np.maximum((v_c - v) / p.speed_time_constant_s, -a_v), a_v)
        out[..., 4] = np.minimum(np.maximum((w_c - w) / p.turn_time_constant_s, -a_w), a_w)
        return out

    def pose(self, state: np.ndarray):
        s = np.asarray(state)
        return s[..., 0], s[..., 1], s[..., 2]

    def actuated(self, states: np.ndarray) -> np.ndarray:
        """Forward speed [m/s] and turn rate [deg/s] as the velocity loops reached them."""
        s = np.asarray(states)
        return np.stack([s[..., 3], np.degrees(s[..., 4])], axis=-1)

    def measurement_noise_std(self) -> np.ndarray:
        p = self.params
        return np.array([p.noise_ds_m, p.noise_de_m, p.noise_dth_deg])

    def prepare_commands(self, commands: np.ndarray, dt_s: float) -> np.ndarray:
        """The command delay: set points arrive ``command_delay_s`` late (held at the
        operating point before)."""
        steps = int(round(self.params.command_delay_s / dt_s))
        if steps <= 0:
            return commands
        out = np.array(commands, dtype=float, copy=True)
        out[:, steps:] = commands[:, :-steps]
        out[:, :steps] = self.operating_inputs()
        return out

    # --- steady states ----------------------------------------------------------------------
    def steady_speed(self, v_cmd: float) -> float:
        """Steady straight-line speed [m/s] at command ``v_cmd`` [m/s]: the command, within
        the wheel limit (the velocity loops have integral action)."""
        v, _ = self.wheel_limited(np.asarray(float(v_cmd)), np.asarray(0.0))
        return float(v)

    def steady_speeds(self) -> dict[str, float]:
        """Steady speed [m/s] at the ends and the middle of the speed band (the actuator
        limits when the band is off)."""
        lo, hi = self.info().input("v_cmd").design_band
        return {f"{v:g}": self.steady_speed(v) for v in (lo, self.params.v0_mps, hi)}

    def describe(self) -> dict:
        d = super().describe()
        d["parameters"] = self.parameters()
        d["parameter_sources"] = self.params.sources()
        return d
