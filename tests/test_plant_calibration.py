"""The default plant meets the calibration targets of SPEC section 3 (tolerances as given)."""

import dataclasses

import numpy as np
import pytest

from lim.core.plants.lng_carrier import LngCarrier, LngCarrierParameters
from lim.core.sim.simulate import simulate_commands

DT = 0.1


@pytest.fixture(scope="module")
def plant():
    return LngCarrier()


@pytest.fixture(scope="module")
def steps(plant):
    """Steps from the operating point held 400 s: n 7->8, n 7->6, delta 0->2 deg."""
    cmd = np.tile(plant.operating_inputs(), (3, 4000, 1))
    cmd[0, :, 0] = 8.0
    cmd[1, :, 0] = 6.0
    cmd[2, :, 1] = 2.0
    sim = simulate_commands(plant, cmd, DT, keep_states=True)
    assert sim.status == ["ok"] * 3
    return sim


def _first(t, mask):
    assert mask.any()
    return float(t[np.argmax(mask)])


def test_operating_point_speed_is_1_1(plant):
    assert plant.operating_point.speed_mps == pytest.approx(1.10, abs=0.02)
    assert plant.steady_speed(7.0) == pytest.approx(1.10, abs=0.02)


def test_slow_and_full_ahead_speeds(plant):
    assert 0.85 <= plant.steady_speed(6.0) <= 1.0
    assert 1.2 <= plant.steady_speed(8.0) <= 1.35


def test_surge_delay_about_10_s(steps):
    t, dx = steps.t_s, steps.deviations[0, :, 0]
    assert 8.0 <= _first(t, np.abs(dx) > 0.1) <= 12.0


def test_speed_change_95_percent_between_100_and_200_s(plant, steps):
    u = steps.state(plant, "u")[0]
    change = plant.steady_speed(8.0) - plant.operating_point.speed_mps
    done = _first(steps.t_s, np.abs(u - u[0]) >= 0.95 * abs(change))
    assert 100.0 <= done <= 200.0


def test_slow_ahead_drives_dx_to_7_m_in_60_to_90_s(steps):
    t, dx = steps.t_s, steps.deviations[1, :, 0]
    assert 60.0 <= _first(t, np.abs(dx) >= 7.0) <= 90.0


def _yaw_rate(plant, steps):
    r = np.degrees(steps.state(plant, "r")[2])
    return r, r[-1]


def test_yaw_rate_responds_within_1_s(plant, steps):
    r, final = _yaw_rate(plant, steps)
    assert final > 0  # positive pod angle turns to starboard
    assert _first(steps.t_s, np.abs(r) > 0.05 * abs(final)) <= 1.0


def test_yaw_rate_95_percent_settled_in_35_to_65_s(plant, steps):
    r, final = _yaw_rate(plant, steps)
    outside = np.flatnonzero(np.abs(r - final) > 0.05 * abs(final))
    settled = steps.t_s[outside[-1] + 1]
    assert 35.0 <= settled <= 65.0


def test_yaw_rate_gain_is_small_enough_for_table_1(plant, steps):
    # heading random walk ~ K sigma sqrt(P T): Table 1 delta cells need K of order 0.03 1/s
    r, final = _yaw_rate(plant, steps)
    assert 0.02 <= final / 2.0 <= 0.04
    assert plant.nomoto()["K_per_s"] == pytest.approx(final / 2.0, rel=0.05)


def test_channel_n_leaves_sway_and_heading_at_zero(plant):
    cmd = np.tile(plant.operating_inputs(), (1, 600, 1))
    cmd[0, :, 0] += np.where(np.arange(600) % 200 < 100, 1.0, -1.0)
    dev = simulate_commands(plant, cmd, DT).deviations[0]
    assert np.max(np.abs(dev[:, 0])) > 0.1
    assert np.max(np.abs(dev[:, 1:])) < 1e-12


def test_every_parameter_names_its_source_and_changes_the_hash(plant):
    sources = plant.params.sources()
    assert all(meta["source"] and "unit" in meta for meta in sources.values())
    assert any("estimate" in m["source"] for m in sources.values())
    other = LngCarrier(dataclasses.replace(LngCarrierParameters(), draught_m=0.5))
    assert other.parameter_hash() != plant.parameter_hash()
    assert LngCarrier().parameter_hash() == plant.parameter_hash()
