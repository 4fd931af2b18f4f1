"""Batch simulation: compiled and generic RK4 agree with each other and with solve_ivp,
deviations follow lim.core.base.deviations, trials never depend on their batch, and a
diverging trial fails alone."""

import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lim.core.base.deviations import deviations
from lim.core.base.signals import design_inputs
from lim.core.base.trial import InputDesign, TrialSpec
from lim.core.plant import OperatingPoint, Plant, Variable
from lim.core.plants.lng_carrier import LngCarrier, LngCarrierParameters
from lim.core.sim.simulate import simulate_commands, simulate_trials

DT = 0.1


@pytest.fixture(scope="module")
def plant():
    return LngCarrier()


def random_commands(plant, n_trials, n_steps, seed=0):
    g = np.random.default_rng(seed)
    cmd = np.tile(plant.operating_inputs(), (n_trials, n_steps, 1))
    cmd[:, :, 0] += np.repeat(g.normal(0, 1.0, (n_trials, n_steps // 50 + 1)), 50, 1)[:, :n_steps]
    cmd[:, :, 1] += np.repeat(g.normal(0, 5.0, (n_trials, n_steps // 20 + 1)), 20, 1)[:, :n_steps]
    return cmd


def test_compiled_kernel_agrees_with_generic_numpy_rk4(plant):
    cmd = random_commands(plant, 3, 400)
    fast = simulate_commands(plant, cmd, DT, pose0=(5.0, -3.0, 40.0), keep_states=True)
    slow = simulate_commands(plant, cmd, DT, pose0=(5.0, -3.0, 40.0), keep_states=True,
                             method="generic")
    assert fast.method == "compiled" and slow.method == "generic"
    assert np.max(np.abs(fast.deviations - slow.deviations)) < 1e-9
    assert np.max(np.abs(fast.states - slow.states)) < 1e-9
    assert np.max(np.abs(fast.deviations[:, :, 2])) > 0.2  # the test does turn the ship


def test_rk4_agrees_with_solve_ivp_on_a_short_trial(plant):
    cmd = random_commands(plant, 1, 300, seed=4)[0]
    sim = simulate_commands(plant, cmd[None], DT)
    t = sim.t_s

    # reference: tight-tolerance solve_ivp over each held interval (no step straddles a
    # change of the command)
    states = [plant.initial_state()]
    for k in range(len(cmd)):
        sol = solve_ivp(lambda _t, s, c=cmd[k]: plant.derivatives(s[None], c[None])[0],
                        (t[k], t[k + 1]), states[-1], rtol=1e-10, atol=1e-12)
        states.append(sol.y[:, -1])
    x, y, psi = plant.pose(np.array(states))
    ref = deviations(t, x, y, psi, plant.operating_point.speed_mps)
    scale = np.max(np.abs(ref), axis=0)
    assert np.all(scale > 0.01)
    assert np.all(np.max(np.abs(sim.deviations[0] - ref), axis=0) < 1e-3 * scale)


def test_inline_deviations_match_the_definition(plant):
    cmd = random_commands(plant, 2, 300, seed=2)
    sim = simulate_commands(plant, cmd, DT, pose0=(100.0, 50.0, -170.0), keep_states=True)
    x, y, psi = plant.pose(sim.states)
    ref = deviations(sim.t_s, x, y, psi, plant.operating_point.speed_mps)
    assert np.max(np.abs(sim.deviations - ref)) < 1e-9


def test_a_trial_does_not_depend_on_its_batch(plant):
    specs = [TrialSpec.single("n", 1.0, 10.0, s, 30.0) for s in range(5)]
    specs += [TrialSpec.single("delta", 5.0, 2.0, 3, 20.0)]
    batch = simulate_trials(plant, specs, chunk_trials=2)
    alone = simulate_trials(plant, [specs[3]])[0]
    assert np.array_equal(batch[3].dy, alone.dy)
    assert np.array_equal(batch[3].du, alone.du)
    assert batch[5].dy.shape == (201, 3)


def test_trial_results_carry_inputs_deviations_and_clipping(plant):
    spec = TrialSpec.single("delta", 30.0, 5.0, 1, 40.0)
    res = simulate_trials(plant, [spec])[0]
    cmd, clipped = design_inputs(plant, spec)
    assert res.t_s.shape == (401,) and res.t_s[-1] == pytest.approx(40.0)
    assert np.array_equal(res.du, cmd - plant.operating_inputs())
    assert np.all(res.du[:, 0] == 0.0)
    assert res.dy.shape == (401, 3) and np.all(res.dy[0] == 0.0)
    assert res.clipped_fraction == clipped > 0 and res.clipped
    assert res.status == "ok" and res.reason is None and res.spec == spec


def test_leaving_the_envelope_fails_only_that_trial(plant):
    strict = LngCarrier(dataclasses.replace(LngCarrierParameters(), u_min_mps=1.0))
    cmd = np.tile(strict.operating_inputs(), (2, 600, 1))
    cmd[0, :, 0] = 6.0  # slows below 1 m/s
    for method in ("compiled", "generic"):
        sim = simulate_commands(strict, cmd, DT, method=method)
        assert sim.status == ["failed", "ok"]
        assert "surge speed" in sim.reason[0] and "t = " in sim.reason[0]
        k = int(np.argmax(np.isnan(sim.deviations[0, :, 0])))
        assert 0 < k and np.all(np.isnan(sim.deviations[0, k:]))
        assert np.isfinite(sim.deviations[1]).all()
        alone = simulate_commands(strict, cmd[1:], DT, method=method)
        assert np.array_equal(alone.deviations[0], sim.deviations[1])


class Unicycle(Plant):
    """A user plant with only ``derivatives``: speed lag and yaw rate from the angle.

    With ``unstable`` its speed grows as u^2 n and overflows to inf, then NaN.
    """

    name = "unicycle"
    inputs = (Variable("n", "-"), Variable("delta", "deg"))
    states = (Variable("x", "m"), Variable("y", "m"), Variable("psi", "rad"),
              Variable("u", "m/s"))

    def __init__(self, unstable=False):
        self.unstable = unstable
        self.operating_point = OperatingPoint({"n": 1.0, "delta": 0.0}, 1.0)
        self.input_lower = np.array([0.0, -30.0])
        self.input_upper = np.array([1e6, 30.0])

    def parameters(self):
        return {"unstable": self.unstable}

    def initial_state(self):
        return np.array([0.0, 0.0, 0.0, 1.0])

    def derivatives(self, state, command):
        psi, u = state[:, 2], state[:, 3]
        n, delta = command[:, 0], np.radians(command[:, 1])
        du = u * u * n if self.unstable else (n - u) / 5.0
        return np.stack([u * np.cos(psi), u * np.sin(psi), 0.1 * delta, du], axis=1)

    def pose(self, state):
        return state[..., 0], state[..., 1], state[..., 2]


def test_user_plant_runs_on_the_generic_path():
    p = Unicycle()
    cmd = np.tile([2.0, 10.0], (1, 100, 1))
    sim = simulate_commands(p, cmd, DT)
    assert sim.method == "generic" and sim.status == ["ok"]
    assert sim.deviations[0, -1, 2] == pytest.approx(np.degrees(0.1 * np.radians(10)) * 10)
    assert sim.deviations[0, -1, 0] > 0  # faster than the reference speed


def test_diverging_user_plant_fails_with_the_reason_and_spares_the_batch():
    p = Unicycle(unstable=True)
    specs = [TrialSpec("n", (InputDesign("n", 0.0, 1.0),), 0, 5.0),
             TrialSpec("n", (InputDesign("n", 0.0, 1.0),), 1, 5.0)]
    # trial 0 at the operating point blows up (u' = u^2); trial 1 with n = 0 stays still
    cmd = np.array([np.tile([1.0, 0.0], (50, 1)), np.tile([0.0, 0.0], (50, 1))])
    sim = simulate_commands(p, cmd, DT)
    assert sim.status == ["failed", "ok"]
    assert ("NaN" in sim.reason[0] or "infinite" in sim.reason[0]
            or "envelope" in sim.reason[0])
    assert np.isfinite(sim.deviations[1]).all()
    results = simulate_trials(p, specs)
    assert [r.status for r in results] == ["failed", "failed"]
    assert all(r.reason for r in results)


def test_measurement_noise_is_off_by_default_and_seeded_when_on(plant):
    spec = TrialSpec.single("n", 1.0, 10.0, 9, 20.0)
    clean = simulate_trials(plant, [spec])[0]
    noisy_plant = LngCarrier(dataclasses.replace(LngCarrierParameters(), noise_dpsi_deg=0.05))
    a = simulate_trials(noisy_plant, [spec])[0]
    b = simulate_trials(noisy_plant, [TrialSpec.single("n", 1.0, 10.0, 3, 20.0), spec])[1]
    assert np.all(clean.dy[:, 2] == 0.0)
    assert np.array_equal(a.dy, b.dy)
    assert np.std(a.dy[:, 2]) == pytest.approx(0.05, rel=0.2)
    assert np.array_equal(a.dy[:, :2], clean.dy[:, :2])


def test_dead_time_on_n_delays_the_response_exactly(plant):
    late = LngCarrier(dataclasses.replace(LngCarrierParameters(), n_dead_time_s=2.0))
    cmd = np.tile(plant.operating_inputs(), (1, 300, 1))
    cmd[0, :, 0] = 8.0
    now = simulate_commands(plant, cmd, DT).deviations[0]
    for method in ("compiled", "generic"):
        shifted = simulate_commands(late, cmd, DT, method=method).deviations[0]
        assert np.all(shifted[:21, 0] == pytest.approx(0.0, abs=1e-12))
        assert np.allclose(shifted[20:, 0], now[:-20, 0], atol=1e-9)


# ----------------------------------------------------------------- wind in the trials

def _windy(**over):
    from dataclasses import replace

    from lim.core.plants.lng_carrier import LngCarrier

    base = dict(wind_speed_mps=0.3, wind_direction_deg=60.0, gust_std_mps=0.1,
                gust_events_per_h=9.0)
    return LngCarrier(replace(LngCarrier().params, **{**base, **over}))


def test_wind_moves_the_ship_seeded_by_the_trial_compiled_as_generic():
    from lim.core.plants.lng_carrier import LngCarrier

    specs = [TrialSpec.single("delta", 2.0, 2.0, seed, 120.0) for seed in (1, 2)]
    calm = simulate_trials(LngCarrier(), specs)
    windy = simulate_trials(_windy(), specs)
    again = simulate_trials(_windy(), specs[::-1])[::-1]   # another batch order
    generic = simulate_trials(_windy(), specs, method="generic")
    for c, w, a, g in zip(calm, windy, again, generic, strict=True):
        assert np.array_equal(w.dy, a.dy)                   # the trial's own seed
        assert np.max(np.abs(w.dy - g.dy)) < 1e-9           # one model, two integrators
        assert np.max(np.abs(w.dy[:, 1] - c.dy[:, 1])) > 0.05  # a side wind pushes dy
    assert not np.array_equal(windy[0].dy - calm[0].dy, windy[1].dy - calm[1].dy)


def test_a_calm_ship_keeps_its_parameter_hash_and_a_windy_one_gets_its_own():
    from lim.core.plants.lng_carrier import WIND_PARAMETERS, LngCarrier

    calm = LngCarrier()
    assert not set(WIND_PARAMETERS) & set(calm.parameters())  # as before the wind existed
    assert _windy().parameter_hash() != calm.parameter_hash()
    assert _windy().parameter_hash() != _windy(wind_direction_deg=90.0).parameter_hash()


def test_gust_events_are_seeded_one_cos_bumps_on_top_of_the_gauss_markov_gust():
    from lim.core.base.environment import WindModel

    base = WindModel(mean_speed_mps=0.3, gust_std_mps=0.1, seed=5)
    with_events = base.with_(event_rate_per_h=20.0, event_peak_mps=0.8, event_length_s=30.0)
    events = with_events.events(3600.0)
    assert events == with_events.events(3600.0) and 5 <= len(events) <= 40
    v0, v1 = base.speed(36000, 0.1), with_events.speed(36000, 0.1)
    start, length, peak = events[0]
    k = int(round((start + 0.5 * length) / 0.1))          # the middle of the first bump
    assert 0.4 <= peak <= 0.8 and v1[k] - v0[k] >= 0.5 * peak
    quiet = [i for i in range(36000) if all(not a <= i * 0.1 < a + b for a, b, _ in events)]
    assert np.array_equal(v0[quiet], v1[quiet])          # the events add, nothing else moves
