"""Command-driven models: the servo's lag identified and prepended, the MPC fed commands.

Seeds: the accuracy test draws from block 3000 (``tests/blocks.py``), the block the servo
map was tuned on; bench/model_checks.py reports the blocks nobody tuned on.
"""

from dataclasses import replace

import numpy as np
import pytest
from blocks import block

from lim.core import ChannelTrial, TrialSpec, identify_channel_model, load_plant, simulate_trials
from lim.core.base.errors import BadInput
from lim.core.control.mpc import MpcModel
from lim.core.ident.actuator import ActuatorLag, actuator_states, fit_lag, with_actuator
from lim.core.ident.checks import check_model, from_rest_fit
from lim.core.ident.data import decimate_inputs, model_data
from lim.core.ident.export import model_from_dict, model_to_dict
from lim.core.ident.input_map import channel_map
from lim.core.ident.model import LimModel, merge


def _ship_part() -> LimModel:
    """A small stable model of the achieved angle: one integrator, one rate state."""
    return LimModel(A=np.array([[1.0, 0.4], [0.0, 0.8]]), B=np.array([[0.05], [0.3]]),
                    C=np.array([[1.0, 0.0]]), D=np.zeros((1, 1)), ts_s=1.0,
                    output_names=("dpsi",), channel="delta",
                    input_map=channel_map("actuated", "delta", 0.0, ("n", "delta")),
                    integrator_states=(0,))


def test_the_augmented_model_fed_commands_equals_the_ship_part_fed_the_lags_angle():
    lag = ActuatorLag("delta", 0.5)
    command = np.repeat([0.0, 3.0, -2.0, 4.0, 1.0, 0.0], 30)  # holds of 3 s at 0.1 s
    angle = lag.respond(command, 0.1)
    ship = _ship_part()
    servo = with_actuator(ship, lag, 0.1)
    want = ship.simulate(decimate_inputs(angle[:, None], 10))
    got = servo.simulate(decimate_inputs(command[:, None], 10))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    assert servo.order == ship.order + 1 and servo.integrator_states == (0,)
    assert servo.identification["actuator"]["state"] == 2
    assert servo.input_map.inputs_are == "commands" and ship.input_map.inputs_are == "achieved"


def test_fit_lag_recovers_the_time_constant_and_sees_no_limit_in_small_steps():
    # a PRBS-like command: many equal jumps, all moving at the same largest rate
    command = np.tile(np.repeat([3.5, -3.5], 20), 6)
    angle = ActuatorLag("delta", 0.7).respond(command, 0.1)
    lag = fit_lag([command], [angle], 0.1, "delta")
    assert lag.time_constant_s == pytest.approx(0.7, rel=1e-9)
    assert lag.rate_limit_per_s is None and lag.source == "identified"
    with pytest.raises(BadInput) as exc:
        fit_lag([command], [np.zeros_like(command)], 0.1, "delta")
    assert exc.value.param == "input_map"
    angle[5] = np.nan
    with pytest.raises(BadInput, match="NaN"):
        fit_lag([command], [angle], 0.1, "delta")


def test_the_ship_servo_is_identified_with_its_rate_limit_from_its_trials():
    ship = load_plant(None)
    specs = [TrialSpec.single("delta", 5.0, 1.0, seed, 60.0) for seed in range(2)]
    runs = simulate_trials(ship, specs)
    k = ship.input_index("delta")
    lag = fit_lag([r.du[:, k] for r in runs], [r.ua[:, k] for r in runs], 0.1, "delta")
    assert lag.time_constant_s == pytest.approx(0.5, rel=1e-3)  # declared 0.5 s
    assert lag.rate_limit_per_s == pytest.approx(15.0, rel=1e-3)  # declared 15 deg/s


def _trials(ship, seeds, std=2.0, period_s=2.0, keep_achieved=True):
    specs = [TrialSpec.single("delta", std, period_s, s, 200.0) for s in seeds]
    return [ChannelTrial(s, r.du, r.dy, r.ua if keep_achieved else None)
            for s, r in zip(seeds, simulate_trials(ship, specs), strict=True)]


def test_command_driven_model_beats_the_achieved_angle_one_fed_commands():
    ship = load_plant(None)
    first = block(3000)
    est = _trials(ship, range(first, first + 8))
    fresh = _trials(ship, range(first + 100, first + 104), std=3.0, period_s=1.5)
    servo = identify_channel_model(est, ship.info(), "delta", holdout_every=0)
    achieved = identify_channel_model(est, ship.info(), "delta", input_map="actuated",
                                      holdout_every=0)
    fits = {}
    for name, m in (("servo", servo), ("achieved", achieved)):
        vs, ys = model_data(fresh, channel_map("identity", "delta", 0.0, ("n", "delta")),
                            0.1, 1.0)
        fits[name] = from_rest_fit(m.A, m.B, m.C, m.D, vs, ys)["pooled"]
    assert fits["servo"][2] > fits["achieved"][2] + 1.0  # dpsi, fed commands
    assert fits["servo"][2] > 93.0
    checks = check_model(achieved, fresh, 0.1)
    assert checks["inputs"] == "achieved" and "from_rest_fed_commands" in checks
    assert any("an MPC sends commands" in w for w in checks["warnings"])
    assert check_model(servo, fresh, 0.1)["inputs"] == "commands"


def test_exported_model_inputs_are_commands_and_the_mpc_refuses_an_achieved_one():
    ship = _ship_part()
    servo = with_actuator(ship, ActuatorLag("delta", 0.5), 0.1)
    doc = model_to_dict(servo)
    assert doc["input_map"]["inputs"] == "commands"
    assert [t["source"] for t in doc["input_map"]["terms"]] == ["command"]
    assert doc["identification"]["actuator"]["state_name"] == "delta_actuator"
    back = model_from_dict(doc)
    np.testing.assert_array_equal(back.A, servo.A)
    assert actuator_states(back) == {"delta": 2}
    assert MpcModel.from_lim(back).input_names == ("ddelta",)
    assert model_to_dict(ship)["input_map"]["inputs"] == "achieved"
    with pytest.raises(BadInput) as exc:
        MpcModel.from_lim(ship)
    assert exc.value.param == "model" and "actuator reached" in str(exc.value)


def test_merge_keeps_the_actuator_state_in_place():
    n = LimModel(A=np.eye(1), B=np.ones((1, 1)), C=np.ones((1, 1)), D=np.zeros((1, 1)),
                 ts_s=1.0, output_names=("dpsi",), channel="n",
                 input_map=channel_map("identity", "n", 7.0, ("n", "delta")))
    servo = with_actuator(_ship_part(), ActuatorLag("delta", 0.5), 0.1)
    mimo = merge([n, servo])
    assert actuator_states(mimo) == {"delta": 1 + 2}
    assert mimo.A[3, 3] == pytest.approx(np.exp(-2.0))


def test_without_recorded_angles_the_declared_lag_stands_in_and_else_it_is_refused():
    ship = load_plant(None)
    trials = _trials(ship, range(4), keep_achieved=False)
    model = identify_channel_model(trials, ship.info(), "delta", holdout_every=0, order=2)
    act = model.identification["actuator"]
    assert act["source"] == "declared" and act["time_constant_s"] == 0.5
    again = identify_channel_model(trials, ship.info(), "delta", holdout_every=0, order=2)
    assert np.array_equal(again.A, model.A) and np.array_equal(again.B, model.B)  # bit for bit
    info = ship.info()
    bare = replace(info, channels={**info.channels, "delta": replace(
        info.channels["delta"], actuator_time_constant_s=None)})
    with pytest.raises(BadInput) as exc:
        identify_channel_model(trials, bare, "delta", holdout_every=0, order=2)
    assert exc.value.param == "input_map" and exc.value.hint.value == "identity"
