"""A small plant written only from docs/plants.md ("Writing a plant"): a skiff with one
propeller and a rudder, no channel defaults, its own names, a 0.5-s step and a heading that
its pose wraps into [0, 2 pi). The page shows this file; the suite imports and checks it
(tests/test_plant_authoring.py)."""

import math

import numpy as np

from lim.core.plant import OperatingPoint, Plant, Variable


class Skiff(Plant):
    """A 6-m skiff: surge with quadratic drag, first-order yaw steered by the rudder."""

    name = "skiff"
    inputs = (Variable("throttle", "%", "propeller thrust command"),
              Variable("rudder", "deg", "rudder angle; + turns from x towards y"))
    states = (Variable("x", "m", "north"), Variable("y", "m", "east"),
              Variable("psi", "rad", "heading"), Variable("u", "m/s", "forward speed"),
              Variable("r", "rad/s", "yaw rate"))
    outputs = (Variable("along", "m", "along-track deviation"),
               Variable("across", "m", "cross-track deviation"),
               Variable("heading", "deg", "heading deviation"))
    input_lower = np.array([0.0, -30.0])
    input_upper = np.array([100.0, 30.0])
    input_bands = {"throttle": (40.0, 60.0), "rudder": (-10.0, 10.0)}
    dt_s = 0.5

    thrust_per_pct = 2.0      # N per % of throttle
    drag = 25.0               # N per (m/s)^2
    mass_kg = 400.0
    yaw_gain = 0.02           # rad/s of yaw rate per m/s of speed and rad of rudder, steady
    yaw_time_constant_s = 4.0

    def __init__(self, throttle_pct: float = 50.0):
        self.operating_point = OperatingPoint(
            {"throttle": throttle_pct, "rudder": 0.0}, self.steady_speed(throttle_pct))

    def steady_speed(self, throttle_pct: float) -> float:
        """Forward speed [m/s] where thrust meets drag."""
        return math.sqrt(self.thrust_per_pct * throttle_pct / self.drag)

    def parameters(self) -> dict:
        return {"thrust_per_pct": self.thrust_per_pct, "drag": self.drag,
                "mass_kg": self.mass_kg, "yaw_gain": self.yaw_gain,
                "yaw_time_constant_s": self.yaw_time_constant_s}

    def initial_state(self) -> np.ndarray:
        return np.array([0.0, 0.0, 0.0, self.operating_point.speed_mps, 0.0])

    def derivatives(self, state: np.ndarray, command: np.ndarray) -> np.ndarray:
        psi, u, r = state[:, 2], state[:, 3], state[:, 4]
        throttle, rudder_rad = command[:, 0], np.radians(command[:, 1])
        out = np.empty_like(state)
        out[:, 0] = u * np.cos(psi)
        out[:, 1] = u * np.sin(psi)
        out[:, 2] = r
        out[:, 3] = (self.thrust_per_pct * throttle - self.drag * u * np.abs(u)) / self.mass_kg
        out[:, 4] = (self.yaw_gain * u * rudder_rad - r) / self.yaw_time_constant_s
        return out

    def pose(self, state: np.ndarray):
        return state[..., 0], state[..., 1], np.mod(state[..., 2], 2 * math.pi)
