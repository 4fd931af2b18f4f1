"""Signal-shape measures on synthetic signals: what "oscillates", "monotonic" and
"circulates" mean."""

import numpy as np
import pytest

from lim.core.base.errors import BadInput
from lim.core.screening.criteria import (
    OscillationTest,
    circulates,
    monotonic_share,
    oscillates,
    sign_balance,
    zero_crossings,
)

T = np.arange(6001) * 0.1  # 600 s at 0.1 s
STRICT = OscillationTest(min_crossings=2, max_sign_balance=0.6, max_monotonic_share=0.5)


def sine(period_s=60.0, amp=3.0):
    return amp * np.sin(2 * np.pi * T / period_s)


def test_sine_oscillates_and_its_measures_match_the_formulas():
    x = sine(60.0)
    assert zero_crossings(x) == 19  # 10 periods: a flip every half period after the first
    assert sign_balance(x) < 1e-9
    assert monotonic_share(x) == pytest.approx(30 / 600, abs=2e-3)  # half a period
    assert oscillates(x) and oscillates(x, STRICT)


def test_ramp_and_one_sided_drift_fail():
    for x in (T / 60.0, -T / 60.0, 5 * (1 - np.exp(-T / 100.0))):
        assert zero_crossings(x) == 0
        assert sign_balance(x) == pytest.approx(1.0)
        assert monotonic_share(x) == pytest.approx(1.0)
        assert not oscillates(x)


def test_noise_around_zero_passes_and_small_noise_on_a_ramp_does_not_break_it():
    rng = np.random.default_rng(1)
    noise = rng.normal(size=T.size)
    assert oscillates(noise, STRICT)
    ramp = T / 60.0 + 0.01 * rng.normal(size=T.size)  # noise within the dead band
    assert monotonic_share(ramp) > 0.99


def test_sine_riding_on_a_drift_fails():
    x = sine(60.0, 1.0) + T / 200.0
    assert sign_balance(x) > 0.8
    assert not oscillates(x)


def test_hysteresis_ignores_wiggles_near_zero():
    x = sine(300.0, 1.0)
    x[:50] = 0.05 * np.sin(np.arange(50))  # wiggles far inside the 10 % band
    assert zero_crossings(x) == zero_crossings(sine(300.0, 1.0))
    assert zero_crossings(x, 0.0) > zero_crossings(x, 0.1)


def test_signal_within_its_small_limit_passes():
    tiny = 1e-6 * T / 600  # dy of channel n on a symmetric plant: ~0, and monotonic
    assert not oscillates(tiny)
    assert oscillates(tiny, quiet_abs=0.1)
    assert not oscillates(T / 60.0, quiet_abs=0.1)


def test_measures_are_batched_and_unit_free():
    x = np.stack([sine(60.0), T / 60.0])
    assert zero_crossings(x).tolist() == [19, 0]
    np.testing.assert_allclose(monotonic_share(1000 * x), monotonic_share(x))
    assert zero_crossings(x[None]).shape == (1, 2)


def test_circulation():
    dpsi = np.stack([np.linspace(0, 89, 100), np.linspace(0, -120, 100)])
    assert circulates(dpsi).tolist() == [False, True]
    assert circulates(dpsi, limit_deg=150).tolist() == [False, False]


def test_bad_thresholds_are_named():
    with pytest.raises(BadInput, match="max_sign_balance"):
        OscillationTest(max_sign_balance=1.5)
    with pytest.raises(BadInput, match="hysteresis_fraction"):
        zero_crossings(sine(), 1.0)
    with pytest.raises(BadInput, match="2 samples"):
        monotonic_share(np.array([1.0]))
