"""The MPC on a LIM: a known linear plant first, then a short closed loop on the nonlinear ship."""

import json
import math

import numpy as np
import pytest

from lim.core.base.environment import WindModel
from lim.core.base.errors import BadInput, Source
from lim.core.control.closed_loop import (
    builtin_scenarios,
    load_scenario,
    make_stepper,
    run_scenario,
    scenario_from_dict,
)
from lim.core.control.mpc import (
    CommandMap,
    Mpc,
    MpcModel,
    MpcSettings,
    QpFailed,
    balance_states,
)
from lim.core.ident.export import model_to_dict
from lim.core.ident.input_map import InputMap, MapTerm
from lim.core.ident.model import LimModel, discrete_form
from lim.core.plant.info import InputInfo, OutputInfo, PlantInfo
from lim.core.plants.lng_carrier import LngCarrier
from lim.core.plants.lng_reference_lim import reference_lim
from lim.core.plants.robot import DiffDriveRobot
from lim.core.sim.simulate import simulate_commands

SHIP = LngCarrier().info()

# ----------------------------------------------------------------- a known linear plant
# a "ship surge" in miniature: speed lag (0.9 per 1-s step) then an exact integrator
A_LIN = np.array([[0.9, 0.0], [1.0, 1.0]])
B_LIN = np.array([[0.1], [0.0]])
C_LIN = np.array([[0.0, 1.0]])


def linear_model(**extra) -> MpcModel:
    return MpcModel(A=A_LIN, B=B_LIN, C=C_LIN, ts_s=1.0,
                    input_map=InputMap.identity(("u",), [0.0]), output_names=("y",), **extra)


def linear_settings(**over) -> MpcSettings:
    base = dict(horizon_s=30.0, output_scale={"y": 0.1}, move_scale={"u": 0.5},
                command_bounds={"u": (-1.0, 1.0)}, rate_limits_per_s={"u": 0.5},
                output_bounds={"y": (-100.0, 100.0)}, measurement_std={"y": 0.01},
                disturbance_std={"y": 0.01}, process_std={"u": 0.01})
    base.update(over)
    return MpcSettings(**base)


def run_linear(mpc: Mpc, ref: float, steps: int, u_dist: float = 0.0):
    """The plant is the model itself, plus an optional constant input disturbance."""
    x = np.zeros(2)
    ys, us = [], []
    for _ in range(steps):
        y = C_LIN @ x
        st = mpc.step(y, [ref])
        x = A_LIN @ x + B_LIN @ (st.command + u_dist)
        ys.append(float(y[0]))
        us.append(float(st.command[0]))
    return np.array(ys), np.array(us)


def test_tracks_a_step_reference_on_the_known_plant():
    mpc = Mpc(linear_model(), linear_settings())
    ys, us = run_linear(mpc, ref=2.0, steps=120)
    assert abs(ys[-1] - 2.0) < 1e-3
    assert np.max(ys) < 2.0 * 1.2            # no wild overshoot
    assert abs(us[-1]) < 1e-3                # at rest on an integrator


def test_input_band_is_active_and_respected():
    mpc = Mpc(linear_model(), linear_settings(command_bounds={"u": (-0.3, 0.3)}))
    _, us = run_linear(mpc, ref=20.0, steps=60)
    assert np.max(us) <= 0.3 + 1e-12
    assert np.isclose(np.max(us), 0.3)       # the constraint was active


def test_rate_limit_is_respected():
    mpc = Mpc(linear_model(), linear_settings(rate_limits_per_s={"u": 0.05}))
    _, us = run_linear(mpc, ref=5.0, steps=60)
    steps = np.abs(np.diff(np.concatenate([[0.0], us])))
    assert np.max(steps) <= 0.05 + 1e-12
    assert np.isclose(np.max(steps), 0.05)   # active


def test_offset_free_under_a_constant_input_disturbance():
    mpc = Mpc(linear_model(), linear_settings())
    ys, us = run_linear(mpc, ref=1.0, steps=200, u_dist=0.2)
    assert abs(ys[-1] - 1.0) < 1e-3          # no steady offset
    assert abs(us[-1] + 0.2) < 1e-3          # the controller cancels the disturbance
    assert mpc.observer.kind == "integrator"


def test_a_failing_qp_is_reported_with_its_step_and_status():
    mpc = Mpc(linear_model(), linear_settings(max_iter=1))
    mpc.step([0.0], [0.0], raise_on_failure=False)   # trivial: may or may not solve
    with pytest.raises(QpFailed) as err:
        for _ in range(5):
            mpc.step([0.5], [3.0])
    assert err.value.status == "maximum iterations reached"
    assert "step" in str(err.value) and err.value.step >= 1
    st = mpc.step([0.5], [3.0], raise_on_failure=False)
    assert not st.solved and st.status == "maximum iterations reached"
    assert np.array_equal(st.command, mpc.last_command)   # held, not invented


def test_bad_settings_are_one_line_errors():
    with pytest.raises(BadInput, match="command_bounds.u"):
        Mpc(linear_model(), linear_settings(command_bounds={"u": (0.5, 1.0)}))  # excludes 0
    with pytest.raises(BadInput, match="move_blocks"):
        Mpc(linear_model(), linear_settings(move_blocks=(1, 2)))
    with pytest.raises(BadInput, match="rate_limits_per_s.u"):
        Mpc(linear_model(), linear_settings(rate_limits_per_s={"u": 0.0}))
    with pytest.raises(BadInput, match="not detectable"):
        Mpc(linear_model(), linear_settings(disturbance_model="output_ramp"))
    with pytest.raises(BadInput, match="mpc.horizon_s"):
        MpcSettings.from_dict({"horizon_s": "long"})


# ----------------------------------------------------------------- maps and model form

def test_thrust_map_round_trip_and_slope():
    mp = CommandMap("thrust", 7.0)
    n = np.array([6.0, 7.0, 8.0])
    assert np.allclose(mp.inverse(mp.forward(n)), n)
    assert mp.forward(7.0) == 0.0
    assert mp.min_slope(6.0, 8.0) == pytest.approx(6.0 / 7.0)
    assert mp.min_slope(-1.0, 8.0) == 0.0      # the slope vanishes at n = 0


def test_a_map_without_a_decidable_term_is_refused():
    only_square = InputMap((MapTerm("du2", "square", "u", 1.0),), ("u",))
    with pytest.raises(BadInput, match="no deviation or thrust term of 'u'"):
        MpcModel(A=A_LIN, B=B_LIN, C=C_LIN, ts_s=1.0, input_map=only_square,
                 output_names=("y",))


# a first-order plant whose input acts as du + du^2 / (2 u0): the pair map, exactly
A_SQ, B_SQ, C_SQ = np.array([[0.9]]), np.array([[0.1, 0.1]]), np.array([[1.0]])
PAIR = InputMap((MapTerm("du", "deviation", "u", 1.0), MapTerm("du2", "square", "u", 1.0)),
                ("u",))


def _run_pair(model: MpcModel, ref: float, steps: int = 150):
    s = linear_settings(command_bounds={"u": (-1.0, 3.0)}, rate_limits_per_s={"u": 1.0})
    mpc = Mpc(model, s)
    x = np.zeros(1)
    for _ in range(steps):
        st = mpc.step(C_SQ @ x, [ref])
        du = st.command[0] - 1.0
        x = A_SQ @ x + B_SQ @ np.array([du, du * du / 2.0])
    return mpc, float((C_SQ @ x)[0]), float(st.command[0])


def test_the_square_of_a_pair_map_enters_the_prediction():
    exact = MpcModel(A=A_SQ, B=B_SQ, C=C_SQ, ts_s=1.0, input_map=PAIR, output_names=("y",))
    assert exact.plant_inputs == ("u",) and exact.primary == (0,) and exact.secondary == (1,)
    mpc, y, c = _run_pair(exact, ref=0.5)
    # steady state: du + du^2 / 2 = 0.5, du = sqrt(2) - 1, with no disturbance left to
    # explain: the model's square term carried it
    assert y == pytest.approx(0.5, abs=1e-3) and c - 1.0 == pytest.approx(math.sqrt(2) - 1,
                                                                          abs=1e-3)
    disturbance = mpc.observer.estimate[mpc.observer.n_model:]   # offset and drift rate
    assert np.max(np.abs(disturbance)) < 1e-4
    plain = MpcModel(A=A_SQ, B=B_SQ[:, :1], C=C_SQ, ts_s=1.0,
                     input_map=InputMap.identity(("u",), [1.0]), output_names=("y",))
    mpc_plain, y_plain, _ = _run_pair(plain, ref=0.5)
    assert y_plain == pytest.approx(0.5, abs=1e-3)           # offset-free all the same
    plain_dist = mpc_plain.observer.estimate[mpc_plain.observer.n_model:]
    assert np.max(np.abs(plain_dist)) > 1e-2  # ... by a disturbance the square explained


def test_mpc_reads_the_exported_json_form_with_its_input_map():
    lim = LimModel(A=A_LIN, B=np.hstack([B_LIN, B_LIN]), C=np.vstack([C_LIN] * 3),
                   D=np.zeros((3, 2)), ts_s=1.0, operating_point={"n": 7.0, "delta_deg": 0.0},
                   input_names=("dn", "ddelta"), output_names=("dx", "dy", "dpsi"))
    d = json.loads(json.dumps(model_to_dict(lim)))
    m = MpcModel.from_dict(d)   # no map: identity maps of the input names
    assert m.maps == (CommandMap("deviation", 7.0), CommandMap("deviation", 0.0))
    thrust = InputMap((MapTerm("vn", "thrust", "n", 7.0), MapTerm("ddelta", "deviation",
                                                                   "delta", 0.0)),
                      ("n", "delta"))
    lim.input_map, lim.input_names = thrust, thrust.names
    m = MpcModel.from_dict(json.loads(json.dumps(model_to_dict(lim))))
    assert m.maps[0] == CommandMap("thrust", 7.0) and m.plant_inputs == ("n", "delta")
    assert np.allclose(m.operating_commands, [7.0, 0.0])


def test_state_balancing_keeps_the_input_output_map():
    T = np.diag([1e7, 1.0])
    A, B, C = np.linalg.solve(T, A_LIN @ T), np.linalg.solve(T, B_LIN), C_LIN @ T
    Ab, Bb, Cb, _ = balance_states(A, B, C)
    markov = [C_LIN @ np.linalg.matrix_power(A_LIN, k) @ B_LIN for k in range(5)]
    got = [Cb @ np.linalg.matrix_power(Ab, k) @ Bb for k in range(5)]
    assert np.allclose(markov, got)
    assert np.abs(Bb).max() / np.abs(Bb[Bb != 0]).min() < 1e3


# ----------------------------------------------------------------- scenarios

def test_builtin_scenarios_load():
    plant = LngCarrier()
    names = builtin_scenarios(plant)
    assert names[:4] == ["station_keeping", "repositioning", "approach", "speed_change"]
    for name in names:
        sc = load_scenario(name, plant)
        assert sc.duration_s == 1200.0 and sc.outputs == plant.info().output_names


def test_scenario_errors_name_the_file_and_key(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('[scenario]\nname = "x"\nduration_s = 100.0\n')
    for text, key, message in (
            ('duration_s = 100.0\n', "scenario.transient_s", "missing"),
            ('duration_s = "long"\ntransient_s = 1.0\n', "scenario.duration_s",
             "must be a number"),
            ('duration_s = 10.0\ntransient_s = 1.0\n[wind]\nmean_speed = 1.0\n',
             "wind.mean_speed", "unknown key")):
        path.write_text(f'[scenario]\nname = "x"\n{text}')
        with pytest.raises(BadInput, match=message) as exc:
            load_scenario(path, SHIP)
        assert (exc.value.source, exc.value.param) == (Source(str(path)), key)
    with pytest.raises(BadInput, match="strictly increasing") as exc:
        scenario_from_dict({"scenario": {"name": "x", "duration_s": 10.0, "transient_s": 1.0},
                            "reference": {"dx": [[5.0, 1.0], [2.0, 0.0]]}}, SHIP)
    assert exc.value.param == "reference.dx"


# ----------------------------------------------------------------- the nonlinear plant

def test_wind_is_seeded():
    w = WindModel(mean_speed_mps=1.5, direction_deg=60.0, gust_std_mps=0.5, seed=3,
                  ship_speed_mps=1.1)
    f1, f2 = w.forces(2000, 0.1), w.forces(2000, 0.1)
    assert np.array_equal(f1, f2)
    assert not np.array_equal(f1, w.with_(seed=4).forces(2000, 0.1))
    # starboard-bow wind pushes the ship to port (-y) and astern (-x)
    assert f1[:, 1].mean() < 0 and f1[:, 0].mean() < 0


def test_stepper_agrees_with_the_batch_kernel_and_the_generic_path():
    plant = LngCarrier()
    rng = np.random.default_rng(0)
    cmd = np.column_stack([7 + 0.5 * rng.standard_normal(300), 3 * rng.standard_normal(300)])
    batch = simulate_commands(plant, cmd[None], 0.1, keep_states=True).states[0, 1:]
    s0 = plant.initial_state()
    compiled = make_stepper(plant)
    out = np.empty((300, 8))
    _, code, _ = compiled.step(s0, cmd, np.zeros((300, 3)), 0.1, out)
    assert code == 0 and compiled.method == "compiled"
    assert np.allclose(out, batch, rtol=1e-12, atol=1e-12)
    forces = WindModel(mean_speed_mps=2.0, direction_deg=90.0, gust_std_mps=0.5,
                       seed=1).forces(300, 0.1)
    out_c, out_g = np.empty((300, 8)), np.empty((300, 8))
    compiled.step(s0, cmd, forces, 0.1, out_c)
    make_stepper(plant, "generic").step(s0, cmd, forces, 0.1, out_g)
    assert np.allclose(out_c, out_g, rtol=1e-9, atol=1e-12)
    assert not np.allclose(out_c, out)        # the wind did something


def test_short_closed_loop_on_the_nonlinear_plant_is_stable_and_deterministic():
    plant = LngCarrier()
    model = reference_lim(plant)
    sc = load_scenario("station_keeping", plant, {"scenario": {"duration_s": 300.0,
                                                                "transient_s": 200.0}})
    a = run_scenario(plant, model, sc, keep_series=True)
    b = run_scenario(plant, model, sc, keep_series=True)
    assert a.stable and not a.failed and a.tracked and a.hard_violations == 0
    assert np.array_equal(a.series["deviations"], b.series["deviations"])
    assert a.output("dx").rms < 1.0 and a.output("dy").rms < 0.5
    assert a.output("dpsi").rms < 1.0
    d = json.loads(json.dumps(a.to_dict()))
    assert d["scenario"] == "station_keeping" and d["qp"]["steps"] == 300
    n = a.inputs[0]
    assert 6.0 <= n.min and n.max <= 8.0 and n.max_abs_rate <= 0.2 + 1e-9


def test_closed_loop_refuses_a_mismatched_model_or_a_long_horizon():
    plant = LngCarrier()
    model = reference_lim(plant)
    short = load_scenario("repositioning", plant, {"scenario": {"duration_s": 30.0,
                                                                 "transient_s": 5.0}})
    with pytest.raises(BadInput, match="longer than the run"):
        run_scenario(plant, model, short)
    bad = dict(model, output_names=["dx", "dy", "psi"])
    with pytest.raises(BadInput, match="do not match"):
        run_scenario(plant, bad, load_scenario("repositioning", plant))
    assert math.isclose(MpcModel.from_dict(model).ts_s, 1.0)


def test_settling_and_rms_definitions_on_synthetic_errors():
    from lim.core.control.closed_loop import _output_metrics

    sc = scenario_from_dict({"scenario": {"name": "s", "duration_s": 400.0, "transient_s": 50.0},
                             "reference": {"dx": [[0.0, 0.0], [100.0, 5.0]]}}, SHIP)
    t = np.arange(4001) * 0.1
    ref = sc.reference_at(t)
    dev = ref.copy()
    dev[:, 0] += np.where((t >= 100) & (t < 130), 3.0 * (130 - t) / 30, 0.0)  # 3 m, 30 s
    dev[:, 1] = np.where(t > 395, 1.0, 0.0)          # leaves its band at the very end
    out = {o.name: o for o in _output_metrics(sc, t, dev, ref, 0.1)}
    assert sc.events() == [0.0, 100.0]
    assert out["dx"].settling_s == pytest.approx(25.0)      # error 3 (130 - t) / 30 <= 0.5
    assert out["dx"].rms == pytest.approx(0.0) and out["dx"].peak_abs == pytest.approx(3.0)
    assert out["dy"].settling_s is None              # not within its band at the end
    assert out["dpsi"].settling_s == 0.0


def test_the_controllers_lead_on_the_next_event_belongs_to_that_event():
    """The command over [t_k, t_k + ts) aims at the reference of t_k + ts: a move in the
    last sample before an event neither unsettles the previous event nor counts as a
    tracking error, and the RMS window is everything but the transients."""
    from lim.core.control.closed_loop import _output_metrics

    sc = scenario_from_dict({"scenario": {"name": "s", "duration_s": 400.0,
                                          "transient_s": 50.0},
                             "reference": {"dx": [[0.0, 0.0], [200.0, 5.0]]}}, SHIP)
    t = np.arange(4001) * 0.1
    ref = sc.reference_at(t)
    dev = ref.copy()
    dev[:, 0] += np.where((t >= 199.0) & (t < 200.0), 1.0, 0.0)   # reacts one sample early
    dev[:, 0] += np.where(t >= 250.0, 0.2, 0.0)                     # a steady offset after
    out = {o.name: o for o in _output_metrics(sc, t, dev, ref, 0.1, lead_s=1.0)}
    assert [e["settling_s"] for e in out["dx"].settling_per_event] == [0.0, 0.0]
    # evaluation window [50, 199) and [250, 400]: zero error, then 0.2 m
    n_zero, n_off = np.sum((t >= 50) & (t < 199)), np.sum(t >= 250)
    assert out["dx"].rms == pytest.approx(0.2 * math.sqrt(n_off / (n_zero + n_off)))
    late = {o.name: o for o in _output_metrics(sc, t, dev, ref, 0.1)}
    assert late["dx"].settling_per_event[0]["settling_s"] is None   # without the lead


# ----------------------------------------------------------------- generic plants

TOY = PlantInfo("toy", "h", (InputInfo("thrust", "N", "", 0.0, 10.0, 5.0, (2.0, 8.0), 1.0),
                             InputInfo("steer", "deg", "", -30.0, 30.0, 0.0)),
                (OutputInfo("e_along", "m"), OutputInfo("e_cross", "m"),
                 OutputInfo("e_head", "rad")), 1.0,
                mpc={"output_scale": {"e_cross": 0.2}, "move_scale": {"steer": 3.0}})


def test_a_generic_plants_settings_come_from_its_declaration():
    s = MpcSettings.for_plant(TOY)
    assert s.command_bounds == {"thrust": (2.0, 8.0), "steer": (-30.0, 30.0)}  # band, limits
    assert s.rate_limits_per_s == {"thrust": 1.0, "steer": pytest.approx(6.0)}  # 10 % / s
    assert s.move_scale == {"thrust": pytest.approx(0.3), "steer": 3.0}         # declared
    assert s.output_scale == {"e_along": 0.5, "e_cross": 0.2,
                              "e_head": pytest.approx(0.5 * math.pi / 180)}    # rad as deg
    assert s.output_bounds["e_head"] == pytest.approx((-10 * math.pi / 180,
                                                       10 * math.pi / 180))
    assert set(s.divergence_limits) == {"e_along", "e_cross", "e_head"}
    over = MpcSettings.for_plant(TOY, {"rate_limits_per_s": {"steer": 2.0}})
    assert over.rate_limits_per_s["steer"] == 2.0 and over.move_scale["steer"] == 3.0
    with pytest.raises(BadInput, match=r"^mpc.move_scale: plant 'toy' has no input 'n'"):
        MpcSettings.for_plant(TOY, {"move_scale": {"n": 1.0}})
    bad = PlantInfo("toy", "h", TOY.inputs, TOY.outputs, 1.0, mpc={"output_scale": {"dx": 1}})
    with pytest.raises(BadInput, match=r"mpc_defaults.output_scale: plant 'toy' has no "
                                       r"output 'dx'"):
        MpcSettings.for_plant(bad)
    free = PlantInfo("toy", "h", (InputInfo("u", "-", "", -math.inf, math.inf, 0.0),),
                     TOY.outputs, 1.0)
    with pytest.raises(BadInput, match=r"mpc.command_bounds.u: .*no finite band"):
        MpcSettings.for_plant(free)


def test_the_ships_settings_follow_its_declared_band_and_rates():
    ship = LngCarrier()
    s = MpcSettings.for_plant(ship)
    assert s.command_bounds == {"n": (6.0, 8.0), "delta": (-35.0, 35.0)}
    assert s.rate_limits_per_s == {"n": 0.2, "delta": 15.0}
    assert s.output_scale == {"dx": 0.5, "dy": 0.5, "dpsi": 1.0}
    narrow = MpcSettings.for_plant(ship.with_bands({"n": (6.5, 7.5)}))
    assert narrow.command_bounds["n"] == (6.5, 7.5)
    assert MpcSettings.for_plant(ship.info()) == s   # from the declaration alone


ROBOT_SCENARIO = {"scenario": {"name": "follow", "duration_s": 120.0, "transient_s": 40.0,
                               "settle_tolerance_m": 0.05, "seed": 2},
                  "noise": {"de": 0.01},
                  "reference": {"de": [[0.0, 0.0], [30.0, 0.3]]}}


def test_a_scenario_is_validated_against_the_plants_outputs():
    robot = DiffDriveRobot()
    sc = scenario_from_dict(ROBOT_SCENARIO, robot, "follow.toml")
    assert sc.outputs == ("ds", "de", "dth") and sc.noise_std == (0.0, 0.01, 0.0)
    assert sc.settle_tolerance == {"m": 0.05, "deg": 0.5}
    assert sc.reference_at(np.array([0.0, 31.0])).tolist() == [[0, 0, 0], [0, 0.3, 0]]
    for section, key in (("reference", "dx"), ("noise", "dy")):
        bad = {**ROBOT_SCENARIO, section: {key: [[0.0, 1.0]] if section == "reference"
                                           else 0.1}}
        with pytest.raises(BadInput) as err:
            scenario_from_dict(bad, robot, "follow.toml")
        assert str(err.value) == (f"follow.toml: {section}.{key}: unknown key: plant "
                                  f"'diff_drive_robot' has no output {key!r} (outputs: ds, "
                                  "de, dth)")
    with pytest.raises(BadInput, match=r"follow.toml: mpc.output_bounds: plant "
                                       r"'diff_drive_robot' has no output 'dpsi'"):
        scenario_from_dict({**ROBOT_SCENARIO, "mpc": {"output_bounds": {"dpsi": [-1, 1]}}},
                           robot, "follow.toml")
    with pytest.raises(BadInput, match="settle_tolerance_rad"):
        scenario_from_dict({**ROBOT_SCENARIO, "scenario": {
            **ROBOT_SCENARIO["scenario"], "settle_tolerance_rad": 0.1}}, robot)
    ship_scenario = load_scenario("approach", LngCarrier())
    with pytest.raises(BadInput, match="written for the outputs"):
        run_scenario(robot, robot_lim(robot), ship_scenario)


def robot_lim(robot: DiffDriveRobot) -> dict:
    """The robot's LIM written down: first-order velocity loops, the path kinematics."""
    p = robot.params
    u0 = robot.operating_point.speed_mps
    # states: dv [m/s], w [deg/s], ds [m], de [m], dth [deg]; inputs dv_cmd, w_cmd
    Ac = np.zeros((5, 5))
    Ac[0, 0], Ac[1, 1] = -1 / p.speed_time_constant_s, -1 / p.turn_time_constant_s
    Ac[2, 0], Ac[3, 4], Ac[4, 1] = 1.0, u0 * math.pi / 180, 1.0
    Bc = np.zeros((5, 2))
    Bc[0, 0], Bc[1, 1] = 1 / p.speed_time_constant_s, 1 / p.turn_time_constant_s
    A, B = discrete_form(Ac, Bc, 1.0)
    info = robot.info()
    imap = InputMap.identity(info.input_names, [i.operating for i in info.inputs],
                             [i.unit for i in info.inputs])
    C = np.zeros((3, 5))
    C[0, 2] = C[1, 3] = C[2, 4] = 1.0
    return model_to_dict(LimModel(A=A, B=B, C=C, D=np.zeros((3, 2)), ts_s=1.0,
                                  operating_point=dict(robot.operating_point.inputs),
                                  input_map=imap, output_names=info.output_names,
                                  output_units=info.output_units))


def test_the_robot_follows_a_leader_with_its_own_tuning():
    robot = DiffDriveRobot()
    assert builtin_scenarios(robot) == ["station_keeping"]
    assert load_scenario("station_keeping", robot).outputs == ("ds", "de", "dth")
    sc = scenario_from_dict(ROBOT_SCENARIO, robot)
    seen = []
    res = run_scenario(robot, robot_lim(robot), sc, keep_series=True,
                       progress=lambda done, total: seen.append((done, total)))
    assert res.tracked and res.qp["steps"] == 120
    assert seen[0] == (0, 120) and seen[-1] == (120, 120) and len(seen) > 10
    assert res.series["deviations"].shape == (1201, 3)
    de = res.output("de")
    assert de.settling_s is not None and de.settling_s < 30.0 and de.tolerance == 0.05
    w = res.inputs[1]
    assert (w.lower, w.upper) == (-60.0, 60.0) and w.max_abs_rate <= 100.0 + 1e-9
    with pytest.raises(BadInput, match="current: plant 'diff_drive_robot' does not model"):
        run_scenario(robot, robot_lim(robot), scenario_from_dict(
            {**ROBOT_SCENARIO, "current": {"speed_mps": 0.1}}, robot))
    with pytest.raises(BadInput, match="forces: plant 'diff_drive_robot'"):
        run_scenario(robot, robot_lim(robot), scenario_from_dict(
            {**ROBOT_SCENARIO, "wind": {"mean_speed_mps": 1.0}}, robot))
    with pytest.raises(BadInput, match="no compiled stepper"):
        make_stepper(robot, "compiled")


def test_cli_mpc_command_runs_and_reports(monkeypatch, capsys, tmp_path):
    from lim.core.cli import main as cli

    if "mpc" not in cli.COMMANDS:                    # until main.py lists it
        monkeypatch.setattr(cli, "COMMANDS", cli.COMMANDS + ("mpc",))
    model = tmp_path / "ideal.json"
    model.write_text(json.dumps(reference_lim(LngCarrier())))
    rc = cli.main(["mpc", "--models", f"ideal-dn,{model}", "--scenario", "approach",
                   "--duration", "200", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and len(doc["runs"]) == 2 and doc["diverged"] == [] == doc["failed"]
    assert all(r["stable"] and r["hard_violations"] == 0 for r in doc["runs"])
    assert cli.main(["mpc", "--models", "nope"]) == 2
    assert "not a model id" in capsys.readouterr().err
    assert cli.main(["mpc", "--models", "ideal", "--scenario", str(tmp_path / "x.toml")]) == 2


def test_a_failed_qp_in_the_loop_marks_the_run_failed_with_its_step(capsys, tmp_path):
    from lim.core.cli import main as cli

    sc = tmp_path / "starved.toml"
    sc.write_text('[scenario]\nname = "starved"\nduration_s = 100.0\ntransient_s = 10.0\n'
                  '[reference]\ndx = [[0.0, 0.0], [5.0, 2.0]]\n[mpc]\nmax_iter = 1\n')
    res = run_scenario(LngCarrier(), reference_lim(LngCarrier()),
                       load_scenario(sc, LngCarrier()))
    assert res.failed and not res.tracked and res.qp_failure_count > 0
    first = res.qp_failures[0]
    assert first["status"] == "maximum iterations reached" and first["t_s"] == first["step"]
    assert cli.main(["mpc", "--models", "ideal", "--scenario", str(sc)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert f"QP not solved at step {first['step']}" in err and "maximum iterations" in err


# ----------------------------------------------------------------- honest metrics

def test_settling_is_given_only_after_a_step_and_says_why_not_otherwise():
    from lim.core.control.closed_loop import _output_metrics

    calm = scenario_from_dict({"scenario": {"name": "s", "duration_s": 400.0,
                                            "transient_s": 50.0}}, SHIP)
    t = np.arange(4001) * 0.1
    ref = calm.reference_at(t)
    dev = ref + np.where(t > 300, 0.3, 0.0)[:, None]  # wanders within its band: no step
    out = _output_metrics(calm, t, dev, ref, 0.1)
    assert calm.step_events() == {}
    assert all(o.settling_s is None and o.settling_note.startswith("no step") for o in out)
    stepped = scenario_from_dict({"scenario": {"name": "s", "duration_s": 400.0,
                                               "transient_s": 50.0},
                                  "reference": {"dy": [[0.0, 0.0], [100.0, 2.0]]}}, SHIP)
    ref = stepped.reference_at(t)
    dev = ref.copy()
    dev[:, 1] -= np.where((t >= 100) & (t < 120), 2.0 * (120 - t) / 20, 0.0)
    dev[:, 2] += np.where(t >= 390, 1.0, 0.0)   # leaves its band before the end
    out = {o.name: o for o in _output_metrics(stepped, t, dev, ref, 0.1)}
    assert stepped.step_events() == {100.0: "dy reference"}
    assert out["dy"].settling_s == pytest.approx(15.0) and out["dy"].settling_note is None
    assert out["dpsi"].settling_s is None and "not settled after the step at 100 s" in \
        out["dpsi"].settling_note
    assert out["dx"].mean == pytest.approx(0.0) and out["dpsi"].mean > 0


def test_the_offset_statement_names_the_weighted_outputs_and_the_mean_errors():
    plant = LngCarrier()
    sc = load_scenario("station_keeping", plant, {"scenario": {"duration_s": 200.0,
                                                               "transient_s": 50.0}})
    res = run_scenario(plant, reference_lim(plant), sc)
    off = res.offset
    assert off["inputs"] == 2 and off["weighted"] == ["dx", "dy", "dpsi"] and not off["square"]
    assert off["mean_error"] == {o.name: o.mean for o in res.outputs}
    assert "at most 2 can be held at zero mean error" in off["note"]
    assert f"dpsi {res.output('dpsi').mean:+.3g} deg" in off["note"]
    assert set(res.qp_excess) == {"n", "delta"} and res.hard_violations == 0
    assert res.qp_excess == {i.name: i.max_qp_excess for i in res.inputs}


def test_the_mpc_table_fits_80_columns_when_piped(tmp_path):
    """Piped at COLUMNS=80: no line wider, no value cut to an ellipsis, 'ideal' and
    'ideal-dn' told apart, a long file label abbreviated with a legend, and --json the
    values at full precision."""
    import os
    import subprocess
    import sys

    model = tmp_path / "a-model-file-with-a-long-name.json"
    model.write_text(json.dumps(reference_lim(LngCarrier())))
    argv = [sys.executable, "-m", "lim.core.cli.main", "mpc", "--models",
            f"ideal,ideal-dn,{model}", "--scenario", "repositioning", "--duration", "150"]
    env = {**os.environ, "COLUMNS": "80"}
    text = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=600,
                          check=True).stdout
    doc = json.loads(subprocess.run(argv + ["--json"], capture_output=True, text=True,
                                    env=env, timeout=600, check=True).stdout)
    lines = text.splitlines()
    assert max(len(line) for line in lines) <= 80 and "…" not in text
    header = next(line.split() for line in lines if line.split()[:1] == ["metric"])
    assert header[1:] == ["ideal", "ideal-dn", "M3"]
    assert f"M3: {model}" in "".join(lines).replace("M3:", "M3: ", 1).replace("  ", " ")
    assert "ideal-dn: the plant linearised" in text
    rms = next(line.split() for line in lines if line.strip().startswith("RMS dx"))
    full = [r["outputs"][0]["rms"] for r in doc["runs"]]
    assert rms[3:] == [f"{v:.3g}" for v in full] and all(len(repr(v)) > 8 for v in full)
