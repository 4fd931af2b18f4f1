"""Dynamics analysis: delay, settling and admissible change periods."""

import math

import numpy as np
import pytest

from lim.core.base.errors import BadInput
from lim.core.plant import OperatingPoint, Plant, Variable, load_plant
from lim.core.plant.info import ChannelInfo
from lim.core.study.dynamics import analyse_dynamics


class FirstOrderShip(Plant):
    """Surge speed and yaw rate as first-order lags of n and delta: the answers are known."""

    name = "first-order-ship"
    inputs = (Variable("n", "-"), Variable("delta", "deg"))
    states = tuple(Variable(s, "") for s in ("x", "y", "psi", "u", "r"))
    outputs = (Variable("dx", "m"), Variable("dy", "m"), Variable("dpsi", "deg"))

    def channel_defaults(self):
        return {"n": ChannelInfo("n", (0.6, 0.8, 1.0), (10.0, 20.0), 400.0, 1.0, "dx", "dx",
                                 600.0),
                "delta": ChannelInfo("delta", (1.5, 2.0), (1.0, 2.0), 200.0, 2.0, "dpsi",
                                     "dpsi", 300.0)}

    def default_criteria(self):
        return {"n": {"dx": {"max_abs": 7.0}}, "delta": {"dpsi": {"max_abs": 7.0}}}
    operating_point = OperatingPoint({"n": 7.0, "delta": 0.0}, 1.1)
    input_lower = np.array([0.0, -35.0])
    input_upper = np.array([10.0, 35.0])
    k_u, tau_u = 0.15, 40.0  # m/s per unit n, s
    k_r, tau_r = 0.03, 10.0  # (rad/s) per rad of delta, s

    def parameters(self):
        return {"k_u": self.k_u, "tau_u": self.tau_u, "k_r": self.k_r, "tau_r": self.tau_r}

    def initial_state(self):
        return np.array([0.0, 0.0, 0.0, 1.1, 0.0])

    def derivatives(self, s, c):
        u, r, psi = s[:, 3], s[:, 4], s[:, 2]
        return np.column_stack([
            u * np.cos(psi), u * np.sin(psi), r,
            (1.1 + self.k_u * (c[:, 0] - 7.0) - u) / self.tau_u,
            (self.k_r * np.radians(c[:, 1]) - r) / self.tau_r])

    def pose(self, s):
        return s[..., 0], s[..., 1], s[..., 2]


def test_first_order_surge_gives_the_analytic_delay_settling_and_hold():
    plant = FirstOrderShip()
    r = analyse_dynamics(plant, "n", stds=[1.0, 0.5], duration_s=400.0, dt_s=0.2)
    tau = plant.tau_u
    assert r.delay_s == pytest.approx(-tau * math.log(1 - 0.12), abs=0.5)
    assert r.settling_s == pytest.approx(-tau * math.log(0.05), abs=1.0)
    assert r.final_derivative[0] == pytest.approx(0.15, rel=0.02)
    # dx(t) = k s (t - tau (1 - exp(-t / tau))) reaches 7 m at:
    def hold(s):
        t = np.linspace(0, 400, 400001)
        return t[np.argmax(plant.k_u * s * (t - tau * (1 - np.exp(-t / tau))) > 7)]
    b1, b05 = r.period_bounds
    assert b1.max_period_s == pytest.approx(hold(1.0), abs=0.5)
    assert b05.max_period_s == pytest.approx(hold(0.5), abs=0.5)
    assert b1.min_period_s == r.delay_s
    assert r.derivative.shape == r.deviation.shape == r.step_input.shape == (2, r.t_s.size)
    assert r.step_input[0, 5] == 1.0 and r.step_input[1, 5] == -1.0


def test_hold_not_reached_is_none_and_bad_input_is_named():
    r = analyse_dynamics(FirstOrderShip(), "n", stds=[0.01], duration_s=200.0, dt_s=0.5)
    assert r.period_bounds[0].max_period_s is None
    with pytest.raises(BadInput, match="channel: plant .* has no channel .both."):
        analyse_dynamics(FirstOrderShip(), "both")
    with pytest.raises(BadInput, match="stds: values must be finite"):
        analyse_dynamics(FirstOrderShip(), "n", stds=[-1.0])


def test_default_plant_reproduces_the_papers_dynamics():
    plant = load_plant(None)
    n = analyse_dynamics(plant, "n")
    assert 7.0 <= n.delay_s <= 12.0  # paper: "about 10 s"
    assert 100.0 <= n.settling_s <= 200.0  # paper: fast for 100 s, constant after 200 s
    by_std = {b.std: b for b in n.period_bounds}
    assert 60.0 <= by_std[1.0].max_period_s <= 90.0  # paper: 68 s at std 1
    assert by_std[0.6].max_period_s > by_std[1.0].max_period_s
    d = analyse_dynamics(plant, "delta")
    assert d.delay_s <= 1.0  # paper: under a second
    doc = d.to_dict()
    assert set(doc) >= {"channel", "delay_s", "settling_s", "period_bounds"}
    assert set(doc["period_bounds"][0]) == {"std", "min_period_s", "max_period_s"}
