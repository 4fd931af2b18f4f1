"""Channel identification: decimation, hold-out split, structured and subspace methods,
not-excited outputs, the initial-state policy, on known ship-like systems."""

import json
import math

import numpy as np
import pytest
from synthetic import ShipLikeSystem, simulate_trials

from lim.core.base.errors import BadInput, LimError
from lim.core.ident.data import ChannelTrial, at_rest, decimate, decimate_inputs, decimate_outputs
from lim.core.ident.export import model_from_dict, model_to_dict
from lim.core.ident.identification import holdout_split, identify_channel_model
from lim.core.plant.info import ChannelInfo, InputInfo, OutputInfo, PlantInfo

DT = 0.1
U0 = 1.1

PLANT = PlantInfo(
    "ship-like", "h", (InputInfo("n", "-", "", 0.0, 10.0, 7.0),
                       InputInfo("delta", "deg", "", -35.0, 35.0, 0.0)),
    (OutputInfo("dx", "m"), OutputInfo("dy", "m"), OutputInfo("dpsi", "deg")), U0,
    {"n": ChannelInfo("n", (1.0,), (10.0,), 300.0, 1.0, "dx", "dx"),
     "delta": ChannelInfo("delta", (2.0,), (2.0,), 300.0, 2.0, "dpsi", "dpsi")},
    coupling=(("dpsi", "dy", U0 * math.pi / 180.0),))
"""A plant declaration matching :class:`ShipLikeSystem`: dy integrates U0 * dpsi."""


def channel_trials(system, column=0, n_trials=10, duration_s=300, period_s=10, noise=0.0,
                   seed=2, first_id=1):
    a, b, c = system.discrete(DT)
    us, ys = simulate_trials(a, b, c, n_trials, int(duration_s / DT) + 1,
                             int(period_s / DT), 1.0, seed, noise)
    out = []
    for i, (u, y) in enumerate(zip(us, ys, strict=True)):
        du = np.zeros((len(u), 2))
        du[:, column] = u[:, 0]
        out.append(ChannelTrial(first_id + i, du, y))
    return out


SURGE = ShipLikeSystem(k_yaw=0.0)  # channel n: only dx
YAW = ShipLikeSystem(k_speed=0.0)  # channel delta: dy and dpsi


def test_decimation_keeps_an_integrating_ramp_exactly_to_the_last_sample():
    t = np.arange(0, 60.01, DT)
    y = np.column_stack([0.3 * t, -2.0 + 0.05 * t])
    out = decimate_outputs(y, 10)
    tk = np.arange(0, 61, 1.0)
    np.testing.assert_allclose(out, np.column_stack([0.3 * tk, -2.0 + 0.05 * tk]), atol=1e-12)


def test_decimation_removes_what_would_alias_and_keeps_slow_motion():
    t = np.arange(0, 200.01, DT)
    slow = np.sin(2 * np.pi * 0.02 * t)
    fast = np.sin(2 * np.pi * 0.8 * t)  # above the new Nyquist 0.5 Hz: would alias to 0.2 Hz
    out = decimate_outputs(np.column_stack([slow + fast]), 10)[:, 0]
    tk = np.arange(0, 201, 1.0)
    assert np.max(np.abs(out - np.sin(2 * np.pi * 0.02 * tk))) < 2e-3


def test_inputs_become_means_of_their_hold_intervals():
    u = np.repeat([0.5, -1.0, 2.0], 20)[:, None]  # holds of 2 s at 0.1 s
    u = np.vstack([u, [[2.0]]])  # K = 61 samples, 0..6 s
    out = decimate_inputs(u, 10)
    np.testing.assert_array_equal(out[:, 0], [0.5, 0.5, -1.0, -1.0, 2.0, 2.0, 2.0])
    shifted = np.repeat([1.0, 3.0], [5, 16])[:, None]  # a change between identification samples
    np.testing.assert_allclose(decimate_inputs(shifted, 10)[:, 0], [2.0, 3.0, 3.0])


def test_sample_time_must_be_a_multiple_of_the_step():
    with pytest.raises(BadInput, match="ts_s"):
        decimate(np.zeros((50, 1)), np.zeros((50, 3)), 0.1, 0.25)


def test_holdout_split_follows_the_content_keys_never_the_ids_or_their_order():
    keys = [f"key{k:02d}" for k in range(12)]
    est, held = holdout_split(list(range(12)), 5, keys=keys)
    assert len(held) == 2 and sorted(est + held) == list(range(12))  # one in five
    # the same trials stored under other ids, in another order: the same trials held out
    ids = [100 + 7 * k for k in range(12)][::-1]
    est2, held2 = holdout_split(ids, 5, keys=keys[::-1])
    by_key = dict(zip(ids, keys[::-1], strict=True))
    assert [by_key[i] for i in held2] == [keys[i] for i in held]
    assert [by_key[i] for i in est2] == [keys[i] for i in est]  # both in key order
    assert holdout_split([4, 2, 3], 5)[1] != [] and len(holdout_split([4, 2, 3], 5)[1]) == 1
    assert holdout_split([4, 2], 0) == ([2, 4], [])
    with pytest.raises(BadInput, match="at least 2 approved trials"):
        holdout_split([1], 5)
    with pytest.raises(BadInput, match="unique"):
        holdout_split([1, 1, 2], 5)
    with pytest.raises(BadInput, match="unique"):
        holdout_split([1, 2], 5, keys=["a", "a"])


def test_a_channel_model_is_a_function_of_its_trials_not_of_their_ids_or_order():
    trials = channel_trials(SURGE, noise=np.array([0.002, 1e-4, 1e-4]))
    renamed = [ChannelTrial(1000 - k, t.du, t.dy, t.ua, t.at_rest)
               for k, t in enumerate(trials)][::-1]
    a = identify_channel_model(trials, PLANT, "n", dt_s=DT, input_map="identity")
    b = identify_channel_model(renamed, PLANT, "n", dt_s=DT, input_map="identity")
    for name in ("A", "B", "C", "D"):
        assert np.array_equal(getattr(a, name), getattr(b, name))  # bit for bit
    assert a.identification["holdout_keys"] == b.identification["holdout_keys"]
    assert a.identification["holdout_rule"] == "content-key-v1"


def test_structured_surge_channel_has_an_exact_integrator_and_the_true_lag():
    trials = channel_trials(SURGE, noise=np.array([0.002, 1e-4, 1e-4]))
    m = identify_channel_model(trials, PLANT, "n", dt_s=DT, input_map="identity")
    assert m.excited == (True, False, False)  # dy, dpsi: noise only
    assert np.all(m.C[1:] == 0) and m.channel == "n"
    assert m.integrator_states == (0,) and m.A[0, 0] == 1.0  # exactly, by construction
    rate = np.linalg.eigvals(m.A[1:, 1:])
    np.testing.assert_allclose(np.sort(rate.real), [np.exp(-1 / 40)], atol=2e-3)
    rec = m.identification
    assert rec["method"] == "structured" and rec["order"] == 1
    assert "forward selection" in rec["order_reason"]
    assert len(rec["holdout_ids"]) == 2 and len(rec["estimation_ids"]) == 8  # one in five
    assert m.input_names == ("dn",)


def test_structured_yaw_channel_keeps_the_integrator_pair_and_its_coupling():
    trials = channel_trials(YAW, column=1, period_s=5)
    m = identify_channel_model(trials, PLANT, "delta", dt_s=DT, input_map="identity",
                               not_excited=("dx",))
    assert m.excited == (False, True, True)
    assert m.integrator_states == (0, 1)
    np.testing.assert_allclose(m.A[:2, :2], [[1.0, U0 * math.pi / 180.0], [0.0, 1.0]],
                               atol=1e-15)
    rate = np.linalg.eigvals(m.A[2:, 2:])
    assert np.max(np.abs(rate)) <= 0.995
    np.testing.assert_allclose(np.sort(np.abs(rate))[-1], np.exp(-1 / 12), atol=3e-3)


def test_subspace_method_stays_available_and_says_what_it_estimates():
    trials = channel_trials(SURGE, n_trials=6, noise=0.002)
    m = identify_channel_model(trials, PLANT, "n", dt_s=DT, method="subspace", order=2,
                               input_map="identity")
    assert m.identification["method"] == "subspace" and m.integrator_states == ()
    assert "initial states estimated" in m.identification["note"]
    assert len(m.identification["singular_values"]) > 2


def test_a_trial_that_does_not_start_at_rest_gets_its_initial_state_estimated():
    a, b, c = SURGE.discrete(DT)
    trials = channel_trials(SURGE, n_trials=10)
    # trial 3 starts already moving: a speed deviation of 0.1 m/s decaying over 40 s
    k = trials[2].dy.shape[0]
    x0 = np.array([0.1, 0.0, 0.0, 0.0, 0.0])
    free = np.empty((k, 3))
    x = x0.copy()
    for i in range(k):
        free[i] = c @ x
        x = a @ x
    moved = ChannelTrial(3, trials[2].du, trials[2].dy + free,
                         at_rest=at_rest(trials[2].du, trials[2].dy + free, DT))
    assert not moved.at_rest and at_rest(trials[0].du, trials[0].dy, DT)
    data = trials[:2] + [moved] + trials[3:]
    m = identify_channel_model(data, PLANT, "n", dt_s=DT, input_map="identity")
    assert m.identification["x0_estimated_ids"] == [3]
    rate = np.linalg.eigvals(m.A[1:, 1:]).real
    np.testing.assert_allclose(rate, [np.exp(-1 / 40)], atol=2e-3)
    with pytest.raises(BadInput, match="x0: zero was forced, but trial 3"):
        identify_channel_model(data, PLANT, "n", dt_s=DT, x0="zero")


def test_the_high_pass_weighted_error_keeps_the_deterministic_part_exact():
    """Input and output prefiltered alike (both from rest): on noise-free trials the
    high-pass weighted fit finds the system itself, with the exact integrator and the
    static speed gain, and records the option; bad values and the subspace method are
    refused."""
    trials = channel_trials(SURGE, n_trials=6)
    m = identify_channel_model(trials, PLANT, "n", dt_s=DT, input_map="identity", order=1,
                               highpass_s=60.0)
    assert m.A[0, 0] == 1.0 and m.identification["options"]["highpass_s"] == 60.0
    np.testing.assert_allclose(np.linalg.eigvals(m.A[1:, 1:]).real, [np.exp(-1 / 40)],
                               atol=1e-4)
    speed_gain = m.A[0:1, 1:] @ np.linalg.solve(np.eye(1) - m.A[1:, 1:], m.B[1:]) + m.B[0]
    np.testing.assert_allclose(speed_gain, [[SURGE.k_speed]], rtol=1e-3)
    with pytest.raises(BadInput, match="highpass_s: must be a finite time constant"):
        identify_channel_model(trials, PLANT, "n", dt_s=DT, order=1, highpass_s=1.0)
    with pytest.raises(BadInput, match="highpass_s: the prefiltered error is the structured"):
        identify_channel_model(trials, PLANT, "n", dt_s=DT, method="subspace", order=2,
                               highpass_s=60.0)


def test_bad_requests_are_named():
    trials = channel_trials(SURGE, n_trials=4)
    with pytest.raises(BadInput, match="input_map: unknown map 'square-root'"):
        identify_channel_model(trials, PLANT, "n", dt_s=DT, input_map="square-root")
    with pytest.raises(BadInput, match="channel: plant 'ship-like' has no channel 'rudder'"):
        identify_channel_model(trials, PLANT, "rudder", dt_s=DT)
    with pytest.raises(BadInput, match="no approved trials for channel n"):
        identify_channel_model([], PLANT, "n", dt_s=DT)
    with pytest.raises(BadInput, match="not_excited: unknown output 'dz'"):
        identify_channel_model(trials, PLANT, "n", dt_s=DT, not_excited=("dz",))
    silent = [ChannelTrial(t.trial_id, t.du, np.zeros_like(t.dy)) for t in trials]
    with pytest.raises(LimError, match="excites no output"):
        identify_channel_model(silent, PLANT, "n", dt_s=DT)


def test_the_model_survives_json_with_its_map_structure_and_record():
    trials = channel_trials(SURGE, n_trials=10)
    m = identify_channel_model(trials, PLANT, "n", dt_s=DT, input_map="pair")
    back = model_from_dict(json.loads(json.dumps(model_to_dict(m))))
    for k in ("A", "B", "C", "D"):
        assert np.array_equal(getattr(back, k), getattr(m, k))
    assert back.input_map == m.input_map and back.input_names == ("dn", "dn2")
    assert back.integrator_states == m.integrator_states and back.excited == m.excited
    assert back.identification["order_reason"] == m.identification["order_reason"]
