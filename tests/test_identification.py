"""SIMO channel identification: decimation, hold-out split, not-excited outputs, fits."""

import json

import numpy as np
import pytest

from lim.core.errors import BadInput, LimError
from lim.core.identification import (
    ChannelTrial,
    SimoModel,
    decimate,
    decimate_inputs,
    decimate_outputs,
    holdout_split,
    identify_simo,
)
from lim.core.synthetic import ShipLikeSystem, simulate_trials

DT = 0.1

SHIP_OUTPUTS = {"output_names": ("dx", "dy", "dpsi"), "output_units": ("m", "m", "deg")}


def channel_trials(system, n_trials=6, duration_s=300, period_s=10, noise=0.0, seed=2,
                   first_id=1):
    a, b, c = system.discrete(DT)
    us, ys = simulate_trials(a, b, c, n_trials, int(duration_s / DT) + 1,
                             int(period_s / DT), 1.0, seed, noise)
    return [ChannelTrial(first_id + i, u, y) for i, (u, y) in enumerate(zip(us, ys,
                                                                          strict=True))]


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
    with pytest.raises(BadInput, match="not a whole multiple"):
        decimate(np.zeros((50, 1)), np.zeros((50, 3)), 0.1, 0.25)


def test_holdout_split_is_deterministic_by_trial_id():
    est, held = holdout_split([9, 3, 12, 1, 7, 4, 10, 2, 8, 5, 11, 6], holdout_every=5)
    assert held == [5, 10]
    assert est == [1, 2, 3, 4, 6, 7, 8, 9, 11, 12]
    assert holdout_split([4, 2, 3], 5) == ([2, 3], [4])
    assert holdout_split([4, 2], 0) == ([2, 4], [])
    with pytest.raises(BadInput, match="at least 2 approved trials"):
        holdout_split([1], 5)
    with pytest.raises(BadInput, match="unique"):
        holdout_split([1, 1, 2], 5)


def test_channel_with_unexcited_outputs():
    trials = channel_trials(ShipLikeSystem(k_yaw=0.0), noise=np.array([0.002, 1e-4, 1e-4]))
    m = identify_simo(trials, "dn", **SHIP_OUTPUTS)
    assert m.excited == (True, False, False)
    assert m.fit["dy"] is None and m.fit["dpsi"] is None
    assert m.fit["dx"] > 99.0
    assert np.all(m.C[1:] == 0) and np.any(m.C[0] != 0)
    assert m.order == 2, m.order_reason  # speed lag and the dx integrator
    assert m.holdout_ids == [5] and m.estimation_ids == [1, 2, 3, 4, 6]
    assert m.fit_on == "holdout" and list(m.fit_per_trial) == [5]


def test_fully_excited_channel_fits_every_output():
    trials = channel_trials(ShipLikeSystem(), n_trials=5, noise=0.002)
    m = identify_simo(trials, "dn", **SHIP_OUTPUTS, ts_s=1.0)
    assert m.excited == (True, True, True)
    assert all(v > 99.0 for v in m.fit.values()), m.fit
    eig = np.sort(np.linalg.eigvals(m.A).real)
    np.testing.assert_allclose(eig, [np.exp(-1 / 12), np.exp(-1 / 40), 1, 1], atol=5e-3)


def test_excited_override_and_no_output_excited():
    trials = channel_trials(ShipLikeSystem(k_yaw=0.0), n_trials=3)
    m = identify_simo(trials, "dn", **SHIP_OUTPUTS, excited=(True, False, False), holdout_every=0)
    assert m.fit_on == "estimation" and m.holdout_ids == []
    silent = [ChannelTrial(t.trial_id, t.du, np.zeros_like(t.dy)) for t in trials]
    with pytest.raises(LimError, match="excites no output"):
        identify_simo(silent, "dn", **SHIP_OUTPUTS)


def test_no_trials_is_bad_input():
    with pytest.raises(BadInput, match="no approved trials for channel n"):
        identify_simo([], "n", **SHIP_OUTPUTS)


def test_simo_model_survives_json():
    trials = channel_trials(ShipLikeSystem(k_yaw=0.0), n_trials=3)
    m = identify_simo(trials, "dn", **SHIP_OUTPUTS)
    back = SimoModel.from_dict(json.loads(json.dumps(m.to_dict())))
    for k in ("A", "B", "C", "D", "singular_values"):
        assert np.array_equal(getattr(back, k), getattr(m, k))
    assert back.fit == m.fit and back.excited == m.excited
    assert back.fit_per_trial == m.fit_per_trial and back.holdout_ids == m.holdout_ids
