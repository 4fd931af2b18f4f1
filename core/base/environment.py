"""Environmental disturbances: wind with gusts, measurement noise (closed loop and trials).

The uniform current is a parameter of the default plant already (``current_speed_mps``,
``current_direction_deg``: a drift of the position; a plant takes one through
:meth:`lim.core.plant.Plant.with_current`). Wind is new: a
seeded time series of external forces ``[X N, Y N, N N m]`` (earth-frame ``X`` north, ``Y``
east, yaw moment ``N``; :mod:`lim.core.plants._lng_step` rotates ``X, Y`` into the body by the
heading at every RK4 stage), computed before the run so that the same disturbance can be fed
to any simulator.

Wind model (:class:`WindModel`):

- speed ``V(t) = V_mean + g(t)``, ``g`` a first-order Gauss-Markov gust (Ornstein-Uhlenbeck)
  of std ``gust_std_mps`` and time constant ``gust_time_constant_s``, discretised exactly,
  ``g[k+1] = a g[k] + sqrt(1 - a^2) std e[k]``, ``a = exp(-dt / T)``, started from its
  stationary law; ``e`` from ``numpy.random.default_rng([seed, WIND_STREAM])``;
  discrete gusts (:meth:`WindModel.events`: Poisson arrivals, ``1 - cos`` bumps) are added;
  ``V`` is kept >= 0; the direction (where it comes from, earth frame, 0 = from north) is fixed;
- apparent wind: the true wind minus the ship's nominal velocity (``ship_speed_mps`` along
  ``heading_deg``), seen from the bow at the angle ``gamma`` it comes from (0 = head wind,
  90 deg = from starboard);
- forces (Isherwood-like shapes, simple documented coefficients): ``q = rho_a V_rel^2 / 2``,
  ``X_b = -c_x q A_F cos(gamma)``, ``Y_b = -c_y q A_L sin(gamma)``,
  ``N = -c_n q A_L L sin(2 gamma)``, then ``X, Y`` rotated to the earth frame by the nominal
  heading. Defaults (model scale 1:24, estimates): ``rho_a`` 1.225 kg/m^3, ``A_F`` 2.5 m^2,
  ``A_L`` 10 m^2 (a Moss-type LNG carrier's 1,400 and 6,000 m^2 over 24^2), ``L`` 11.55 m,
  ``c_x`` 0.7, ``c_y`` 0.9, ``c_n`` 0.1. Model-scale wind speeds are full-scale ones over
  sqrt(24) (Froude): 1.5 m/s here is about 7 m/s (14 kn) at sea.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np
from scipy.signal import lfilter

from lim.core.base.errors import BadInput

WIND_STREAM = 2000
"""The gusts of a seed draw from ``default_rng([seed, WIND_STREAM])``."""

NOISE_STREAM = 3000
"""Measurement noise of a closed-loop run draws from ``default_rng([seed, NOISE_STREAM])``."""


@dataclass(frozen=True)
class WindModel:
    """Mean wind with Gauss-Markov gusts and its forces on the ship (module docstring).

    Attributes
    ----------
    mean_speed_mps : float
        Mean true wind speed [m/s] (model scale).
    direction_deg : float
        Where the wind comes from, earth frame [deg] (0 = from north, 90 = from east).
    gust_std_mps : float
        Std of the gust [m/s].
    gust_time_constant_s : float
        Correlation time of the gust [s].
    seed : int
    air_density : float
        [kg/m^3]
    frontal_area_m2, lateral_area_m2 : float
        Projected windage areas [m^2].
    length_m : float
        Lever of the yaw moment [m].
    cx, cy, cn : float
        Force and moment coefficients [-].
    ship_speed_mps : float
        Nominal ship speed for the apparent wind [m/s].
    heading_deg : float
        Nominal heading [deg] (the supply ship's track).
    event_rate_per_h : float
        Discrete gusts per hour (Poisson; 0: none), each a ``1 - cos`` bump (:meth:`events`).
    event_peak_mps : float
        Largest peak of a discrete gust [m/s].
    event_length_s : float
        Typical length of a discrete gust [s].
    """

    mean_speed_mps: float = 0.0
    direction_deg: float = 0.0
    gust_std_mps: float = 0.0
    gust_time_constant_s: float = 15.0
    seed: int = 0
    air_density: float = 1.225
    frontal_area_m2: float = 2.5
    lateral_area_m2: float = 10.0
    length_m: float = 11.55
    cx: float = 0.7
    cy: float = 0.9
    cn: float = 0.1
    ship_speed_mps: float = 0.0
    heading_deg: float = 0.0
    event_rate_per_h: float = 0.0
    event_peak_mps: float = 0.6
    event_length_s: float = 40.0

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "seed":
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise BadInput(f"must be an integer >= 0, got {value!r}", param="wind.seed",
                                   value=value)
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise BadInput(f"must be a finite number, got {value!r}", param=f"wind.{f.name}",
                               value=value)
        for name in ("mean_speed_mps", "gust_std_mps", "air_density", "frontal_area_m2",
                     "lateral_area_m2", "length_m", "event_rate_per_h", "event_peak_mps"):
            if getattr(self, name) < 0:
                raise BadInput(f"must be >= 0, got {getattr(self, name)!r}", param=f"wind.{name}",
                               value=getattr(self, name))
        if self.event_length_s <= 0:
            raise BadInput(f"must be > 0, got {self.event_length_s!r}",
                           param="wind.event_length_s", value=self.event_length_s)
        if self.gust_time_constant_s <= 0:
            raise BadInput(f"must be > 0, got {self.gust_time_constant_s!r}",
                           param="wind.gust_time_constant_s", value=self.gust_time_constant_s)

    @property
    def active(self) -> bool:
        return self.mean_speed_mps > 0 or self.gust_std_mps > 0 or self.event_rate_per_h > 0

    def speed(self, n_steps: int, dt_s: float) -> np.ndarray:
        """True wind speed [m/s] over ``n_steps`` steps of ``dt_s``, shape (n_steps,)."""
        if n_steps < 0 or not (math.isfinite(dt_s) and dt_s > 0):
            raise BadInput(f"need n_steps >= 0 and dt_s > 0, got {n_steps}, {dt_s}",
                           param="n_steps" if n_steps < 0 else "dt_s")
        g = np.zeros(n_steps)
        if self.gust_std_mps > 0 and n_steps:
            rng = np.random.default_rng([self.seed, WIND_STREAM])
            e = rng.standard_normal(n_steps)
            a = math.exp(-dt_s / self.gust_time_constant_s)
            x = math.sqrt(1.0 - a * a) * self.gust_std_mps * e
            x[0] = self.gust_std_mps * e[0]  # started from the stationary law
            g = lfilter([1.0], [1.0, -a], x)  # g[k] = a g[k-1] + x[k]
        t = np.arange(n_steps) * dt_s
        for start, length, peak in self.events(n_steps * dt_s):
            inside = (t >= start) & (t < start + length)
            g[inside] += 0.5 * peak * (1.0 - np.cos(2.0 * math.pi * (t[inside] - start)
                                                    / length))
        return np.maximum(self.mean_speed_mps + g, 0.0)

    def events(self, duration_s: float) -> list[tuple[float, float, float]]:
        """The discrete gusts over ``duration_s``: ``(start_s, length_s, peak_mps)`` each.

        Poisson arrivals at ``event_rate_per_h``, starts uniform over the run, lengths
        uniform in 0.5-1.5 ``event_length_s``, peaks uniform in 0.5-1 ``event_peak_mps``;
        drawn from ``default_rng([seed, WIND_STREAM, 1])`` (the Gauss-Markov part does not
        change when events are switched on).
        """
        if self.event_rate_per_h <= 0 or duration_s <= 0:
            return []
        rng = np.random.default_rng([self.seed, WIND_STREAM, 1])
        count = int(rng.poisson(self.event_rate_per_h * duration_s / 3600.0))
        starts = rng.uniform(0.0, duration_s, count)
        lengths = self.event_length_s * rng.uniform(0.5, 1.5, count)
        peaks = self.event_peak_mps * rng.uniform(0.5, 1.0, count)
        return [(float(a), float(b), float(c)) for a, b, c in
                sorted(zip(starts, lengths, peaks, strict=True))]

    def forces(self, n_steps: int, dt_s: float) -> np.ndarray:
        """Earth-frame forces ``[X N, Y N, N N m]``, shape (n_steps, 3) (zeros if calm)."""
        out = np.zeros((n_steps, 3))
        if not self.active:
            return out
        V = self.speed(n_steps, dt_s)
        psi = math.radians(self.heading_deg)
        beta = math.radians(self.direction_deg)
        # true wind going towards -(cos beta, sin beta); apparent = true - ship velocity
        wx = -V * math.cos(beta) - self.ship_speed_mps * math.cos(psi)
        wy = -V * math.sin(beta) - self.ship_speed_mps * math.sin(psi)
        c, s = math.cos(psi), math.sin(psi)
        bx = c * wx + s * wy                  # body frame, going towards
        by = -s * wx + c * wy
        gamma = np.arctan2(-by, -bx)          # where it comes from, relative to the bow
        q = 0.5 * self.air_density * (bx * bx + by * by)
        X = -self.cx * q * self.frontal_area_m2 * np.cos(gamma)
        Y = -self.cy * q * self.lateral_area_m2 * np.sin(gamma)
        N = -self.cn * q * self.lateral_area_m2 * self.length_m * np.sin(2.0 * gamma)
        out[:, 0] = c * X - s * Y
        out[:, 1] = s * X + c * Y
        out[:, 2] = N
        return out

    def with_(self, **changes) -> WindModel:
        return replace(self, **changes)


def measurement_noise(std: np.ndarray, n_samples: int, seed: int) -> np.ndarray:
    """White measurement noise (n_samples, len(std)) of the given std, seeded."""
    std = np.asarray(std, dtype=float)
    if np.any(std < 0) or not np.all(np.isfinite(std)):
        raise BadInput(f"must be finite and >= 0, got {std.tolist()}", param="std",
                       value=std.tolist())
    if not std.any():
        return np.zeros((n_samples, std.size))
    rng = np.random.default_rng([seed, NOISE_STREAM])
    return std * rng.standard_normal((n_samples, std.size))
