"""The differential-drive robot: calibration, limits, determinism, its design against its own
dynamics analysis, and the built-in registry that names it."""

import json
import math

import numpy as np
import pytest

from lim.core.base.errors import BadInput
from lim.core.cli.main import main
from lim.core.plant import load_plant
from lim.core.plants import robot_design as design
from lim.core.plants.lng_carrier import LngCarrier
from lim.core.plants.robot import DiffDriveRobot, RobotParameters
from lim.core.sim.simulate import simulate_commands, simulate_trials
from lim.core.study.dynamics import analyse_dynamics
from lim.core.study.sweep import SweepGrid

DT = 0.1


@pytest.fixture(scope="module")
def robot():
    return DiffDriveRobot()


def held(robot, v_cmd, w_cmd_deg_s, duration_s=20.0):
    """One held step of both commands from the operating point, with the state history."""
    cmd = np.tile([v_cmd, w_cmd_deg_s], (1, int(round(duration_s / DT)), 1)).astype(float)
    sim = simulate_commands(robot, cmd, DT, keep_states=True)
    assert sim.status == ["ok"]
    return sim


def first_time(t, mask):
    assert mask.any()
    return float(t[np.argmax(mask)])


# ------------------------------------------------------------------ calibration

def test_the_operating_point_is_a_straight_line_at_the_commanded_speed(robot):
    assert robot.operating_point.speed_mps == 0.5
    assert robot.operating_point.inputs == {"v_cmd": 0.5, "w_cmd": 0.0}
    sim = held(robot, 0.5, 0.0, 50.0)
    assert np.abs(sim.deviations[0]).max() < 1e-12
    assert robot.steady_speeds() == {"0.3": 0.3, "0.5": 0.5, "0.7": 0.7}


def test_a_speed_step_settles_at_the_command_with_the_delay_and_lag(robot):
    sim = held(robot, 0.52, 0.0)
    v = sim.state(robot, "v")[0]
    t = sim.t_s
    assert v[-1] == pytest.approx(0.52, abs=1e-9)
    assert first_time(t, v > 0.5 + 1e-9) == pytest.approx(0.1 + DT, abs=1e-9)  # delay 0.1 s
    # 63 % of the step one time constant (0.3 s) after the delay
    assert first_time(t, v - 0.5 >= 0.63 * 0.02) == pytest.approx(0.4, abs=1e-9)
    # ds integrates the speed deviation: 0.02 m/s less the delay and the lag (0.4 s)
    assert sim.deviations[0, -1, 0] == pytest.approx(0.02 * (20.0 - 0.4), abs=2e-3)
    assert np.abs(sim.deviations[0, :, 1:]).max() == 0.0  # a symmetric robot does not turn


def test_a_turn_rate_step_turns_the_heading_and_drives_the_cross_track(robot):
    sim = held(robot, 0.5, 0.1, 50.0)
    w = np.degrees(sim.state(robot, "w")[0])
    t = sim.t_s
    assert w[-1] == pytest.approx(0.1, abs=1e-9)
    assert first_time(t, w >= 0.63 * 0.1) == pytest.approx(0.3, abs=1e-9)  # 0.1 s + 0.2 s
    dth = sim.deviations[0, :, 2]
    assert dth[-1] == pytest.approx(0.1 * (50.0 - 0.3), abs=0.01)
    # de' = u0 sin(dth): half a parabola (a turn from x towards y drives de positive)
    de_linear = 0.5 * math.radians(0.1) * (50.0 - 0.3) ** 2 / 2
    assert sim.deviations[0, -1, 1] == pytest.approx(de_linear, rel=0.01)


def test_a_full_circle_at_the_turn_radius_comes_back(robot):
    w_deg = 18.0  # 20 s a turn, radius u0 / w = 1.59 m; below a_w T_w = 20 deg/s: linear
    sim = held(robot, 0.5, w_deg, 20.0 + 0.3)  # the delay and lag hold the turn back 0.3 s
    assert math.degrees(sim.states[0, -1, 2]) == pytest.approx(360.0, abs=0.5)
    # straight on for the delay and the lag (0.3 s at 0.5 m/s), then round the circle
    x, y = sim.states[0, -1, 0], sim.states[0, -1, 1]
    assert np.hypot(x, y) == pytest.approx(0.15, abs=0.01)
    radius = 0.5 / math.radians(w_deg)
    assert np.abs(sim.states[0, :, 1]).max() == pytest.approx(2 * radius, rel=0.02)


# ------------------------------------------------------------------ limits

def test_acceleration_limits_shape_large_steps(robot):
    sim = held(robot, 1.0, 60.0, 5.0)
    dv = np.diff(sim.state(robot, "v")[0]) / DT
    dw = np.degrees(np.diff(sim.state(robot, "w")[0])) / DT
    assert dv.max() == pytest.approx(0.3, rel=1e-6)  # TransAccel 300 mm/s^2
    assert dw.max() == pytest.approx(100.0, rel=1e-6)  # RotAccel 100 deg/s^2
    # the 0.5-m/s step ramps at 0.3 m/s^2 (1.67 s), then closes the lag
    v = sim.state(robot, "v")[0]
    assert 1.7 <= first_time(sim.t_s, v >= 0.95) <= 2.4


def test_each_wheel_saturates_and_commands_stay_within_the_limits(robot):
    # 1.2 m/s and 100 deg/s ask 1.49 m/s of the outer wheel: it is held at 1.2 m/s
    v_c, w_c = robot.wheel_limited(np.array(1.2), np.array(math.radians(100.0)))
    half = 0.5 * robot.params.track_m * float(w_c)
    assert float(v_c) + half == pytest.approx(1.2) and float(v_c) - half < 1.2
    sim = held(robot, 1.2, 100.0, 20.0)
    assert sim.state(robot, "v")[0, -1] == pytest.approx(float(v_c), abs=1e-9)
    assert sim.state(robot, "w")[0, -1] == pytest.approx(float(w_c), abs=1e-9)
    # commands beyond the actuator limits are clipped to them (1.2 m/s, 300 deg/s)
    fast = held(robot, 5.0, 0.0, 20.0)
    assert fast.state(robot, "v")[0, -1] == pytest.approx(1.2, abs=1e-9)


def test_designed_speed_commands_stay_in_the_band(robot):
    spec = SweepGrid("v_cmd", (0.3,), (1.0,), 1, 50.0).specs()[0]  # std 0.3: often clipped
    from lim.core.base.signals import design_inputs

    commands, clipped = design_inputs(robot, spec)
    assert 0 < clipped < 1
    assert commands[:, 0].min() == 0.3 and commands[:, 0].max() == 0.7


def test_bad_parameters_are_refused():
    with pytest.raises(BadInput, match="track_m"):
        DiffDriveRobot(RobotParameters(track_m=0.0))
    with pytest.raises(BadInput, match="command_delay_s"):
        DiffDriveRobot(RobotParameters(command_delay_s=-1.0))
    with pytest.raises(BadInput, match="v0_mps"):
        DiffDriveRobot(RobotParameters(v0_mps=2.0))


# ------------------------------------------------------------------ determinism

def test_trials_are_deterministic_and_independent_of_their_batch(robot):
    specs = SweepGrid("w_cmd", (0.1,), (2.0,), 3, 50.0, first_seed=11).specs()
    a = simulate_trials(robot, specs)
    b = simulate_trials(robot, specs[::-1])[::-1]
    c = simulate_trials(DiffDriveRobot(), specs[1:2])
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.dy, y.dy) and np.array_equal(x.du, y.du)
    assert np.array_equal(a[1].dy, c[0].dy)
    assert a[0].ua is not None and not np.array_equal(a[0].dy, a[1].dy)


# ------------------------------------------------------------------ design

@pytest.fixture(scope="module")
def analyses(robot):
    return {ch: analyse_dynamics(robot, ch) for ch in robot.info().channel_names}


@pytest.mark.parametrize("channel", ["v_cmd", "w_cmd"])
def test_the_grid_lies_between_the_delay_and_the_admissible_bound(robot, analyses, channel):
    res = analyses[channel]
    info = robot.info().channel(channel)
    assert res.delay_s <= 1.0 <= min(info.periods_s)  # from ts = 1 s, above the delay
    bounds = [b.max_period_s for b in res.period_bounds]
    assert all(b is not None for b in bounds)
    tightest = min(bounds)
    assert max(info.periods_s) <= design.PERIOD_SHARE_OF_BOUND * tightest
    assert min(info.long_periods_s) > max(info.periods_s)
    assert max(info.long_periods_s) > tightest  # one contrast period beyond the bound


@pytest.mark.parametrize("channel", ["v_cmd", "w_cmd"])
def test_held_steps_are_compared_within_the_bound_of_the_step(robot, channel):
    info = robot.info().channel(channel)
    (bound,) = analyse_dynamics(robot, channel, stds=[info.step]).period_bounds
    assert max(info.step_times_s) <= bound.max_period_s < 2 * max(info.step_times_s)


def test_the_largest_speed_std_keeps_the_velocity_loop_linear(robot):
    p = robot.params
    linear_change = p.trans_accel_mps2 * p.speed_time_constant_s
    assert 2 * math.sqrt(2) * max(design.STDS["v_cmd"]) <= linear_change


def test_the_largest_turn_std_gets_the_speed_channels_hold(analyses):
    v, w = (min(b.max_period_s for b in analyses[c].period_bounds) for c in ("v_cmd", "w_cmd"))
    assert w == pytest.approx(v, rel=0.02)


def test_the_coupling_is_the_linearised_kinematics(robot):
    ((src, dst, gain),) = robot.coupling()
    assert (src, dst) == ("dth", "de") and gain == pytest.approx(0.5 * math.pi / 180)


# ------------------------------------------------------------------ registry and CLI

def test_built_in_plants_load_by_name():
    assert isinstance(load_plant("robot"), DiffDriveRobot)
    assert isinstance(load_plant("lng_carrier"), LngCarrier)
    assert isinstance(load_plant("default"), LngCarrier) and isinstance(load_plant(None),
                                                                        LngCarrier)
    assert isinstance(load_plant("lim.core.plants.robot:DiffDriveRobot"), DiffDriveRobot)
    with pytest.raises(BadInput, match=r"built-in plant \(lng_carrier, robot\)"):
        load_plant("Robot")


def run(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def test_plant_command_describes_the_robot(capsys):
    code, out, _ = run(["plant", "--plant", "robot", "--json"], capsys)
    assert code == 0
    doc = json.loads(out)
    assert doc["name"] == "diff_drive_robot"
    assert [o["name"] for o in doc["outputs"]] == ["ds", "de", "dth"]
    assert doc["limits"]["v_cmd"]["band"] == [0.3, 0.7]
    assert doc["channels"]["w_cmd"]["step_times_s"] == [12.0, 25.0, 50.0]
    assert doc["parameter_sources"]["trans_accel_mps2"]["source"].startswith("ARCOS")


def test_unknown_plant_name_is_one_line_exit_2(capsys):
    code, out, err = run(["plant", "--plant", "robots"], capsys)
    assert code == 2 and out == ""
    assert "robots" in err and "lng_carrier, robot" in err and len(err.strip().splitlines()) == 1
