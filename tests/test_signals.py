"""Input signals: held Gaussian noise, RBS, PRBS, and trial inputs from their own seeds."""

import numpy as np
import pytest

from lim.core.base.errors import BadInput
from lim.core.base.signals import band_limited_white_noise, design_inputs, prbs, rbs
from lim.core.base.trial import InputDesign, TrialSpec
from lim.core.plants.lng_carrier import LngCarrier


def rng(seed=0):
    return np.random.default_rng(seed)


def test_blwn_holds_each_value_for_one_period():
    u = band_limited_white_noise(1001, 0.1, 2.0, 5.0, rng())
    changes = np.flatnonzero(np.diff(u)) + 1
    assert np.array_equal(changes, np.arange(50, 1001, 50))


def test_blwn_has_the_requested_std():
    u = band_limited_white_noise(200_001, 0.1, 1.5, 1.0, rng())
    values = u[::10]
    assert values.std() == pytest.approx(1.5, rel=0.03)
    assert abs(values.mean()) < 0.05


def test_same_seed_same_sequence_bit_for_bit():
    for gen in (band_limited_white_noise, rbs, prbs):
        a = gen(3000, 0.1, 1.0, 2.0, rng(7))
        b = gen(3000, 0.1, 1.0, 2.0, rng(7))
        c = gen(3000, 0.1, 1.0, 2.0, rng(8))
        assert np.array_equal(a, b)
        assert not np.array_equal(a, c)


def test_rbs_is_binary_and_band_limited():
    u = rbs(20_000, 0.1, 0.5, 5.0, rng())
    assert set(np.unique(u)) == {-0.5, 0.5}
    switches = np.count_nonzero(np.diff(u))
    mean_hold_s = 20_000 * 0.1 / switches
    # cut-off 1/(2 P): the sign changes every few seconds, not every sample
    assert 1.5 <= mean_hold_s <= 10.0
    fast = rbs(20_000, 0.1, 0.5, 0.1, rng())
    assert np.count_nonzero(np.diff(fast)) > 5 * switches


def test_prbs_is_a_maximum_length_sequence_of_clock_periods():
    nbits = 6
    period = 2**nbits - 1
    u = prbs(period * 20, 0.1, 1.0, 2.0, rng(3), nbits=nbits)
    clocks = u[::20]
    assert np.array_equal(u, np.repeat(clocks, 20))
    assert np.count_nonzero(clocks > 0) == 2 ** (nbits - 1)  # m-sequence balance
    # periodic autocorrelation of an m-sequence: N at lag 0, -1 elsewhere
    acf = [int(np.dot(clocks, np.roll(clocks, k))) for k in range(period)]
    assert acf[0] == period and set(acf[1:]) == {-1}


def test_prbs_default_register_covers_the_trial_without_repeating():
    u = prbs(6001, 0.1, 1.0, 10.0, rng())
    clocks = u[::100]
    assert clocks.size == 61
    assert set(np.unique(u)) == {-1.0, 1.0}


@pytest.mark.parametrize("kwargs, option", [
    ({"std": -1.0}, "std"), ({"period_s": 0.05}, "period_s"), ({"dt_s": 0.0}, "dt_s"),
])
def test_bad_signal_parameters_name_the_option(kwargs, option):
    args = {"n_samples": 100, "dt_s": 0.1, "std": 1.0, "period_s": 1.0} | kwargs
    with pytest.raises(BadInput, match=option):
        band_limited_white_noise(args["n_samples"], args["dt_s"], args["std"],
                                 args["period_s"], rng())


@pytest.fixture(scope="module")
def plant():
    return LngCarrier()


def test_design_inputs_draws_input_k_from_seed_and_k(plant):
    spec = TrialSpec.single("delta", 2.0, 2.0, seed=11, duration_s=20.0)
    cmd, clipped = design_inputs(plant, spec)
    assert cmd.shape == (201, 2)
    assert clipped == 0.0
    assert np.all(cmd[:, 0] == 7.0)
    k = plant.input_index("delta")
    expected = band_limited_white_noise(201, 0.1, 2.0, 2.0, np.random.default_rng([11, k]))
    assert np.array_equal(cmd[:, 1], expected)


def test_both_channel_inputs_are_independent_of_each_other(plant):
    both = TrialSpec("both", (InputDesign("n", 0.8, 20.0), InputDesign("delta", 2.0, 2.0)),
                     5, 60.0)
    cmd, _ = design_inputs(plant, both)
    n_only, _ = design_inputs(plant, TrialSpec.single("n", 0.8, 20.0, 5, 60.0))
    d_only, _ = design_inputs(plant, TrialSpec.single("delta", 2.0, 2.0, 5, 60.0))
    assert np.array_equal(cmd[:, 0], n_only[:, 0])
    assert np.array_equal(cmd[:, 1], d_only[:, 1])


def test_clipping_to_the_actuator_limits_is_reported(plant):
    spec = TrialSpec.single("delta", 40.0, 1.0, seed=2, duration_s=100.0)
    cmd, clipped = design_inputs(plant, spec)
    assert np.all(np.abs(cmd[:, 1]) <= 35.0)
    assert np.any(np.abs(cmd[:, 1]) == 35.0)
    expected = np.mean(np.abs(cmd[:, 1]) == 35.0)
    assert clipped == pytest.approx(expected)
    assert 0.2 < clipped < 0.6
