"""Known linear systems shaped like a ship's incremental model, for tests and benchmarks.

The continuous system has one input and the outputs ``[dx, dy, dpsi]``:

- surge: ``T_u du' = -du + k_u v``, ``dx' = du`` (dx integrates a first-order speed response);
- yaw: ``T_r r' = -r + k_r v``, ``dpsi' = r`` [deg], ``dy' = U * dpsi * pi / 180``
  (dpsi integrates a first-order yaw rate, dy integrates the heading).

States ``[du, dx, r, dpsi, dy]``: eigenvalues ``exp(-Ts/T_u)``, ``exp(-Ts/T_r)`` and three at 1
(``dx``, and the chain ``dpsi -> dy``). Setting ``k_r = 0`` (or ``k_u = 0``) gives a channel in
which ``dy`` and ``dpsi`` (or ``dx``) are not excited, as in channel ``n`` of a symmetric ship.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla


@dataclass(frozen=True)
class ShipLikeSystem:
    """Parameters of the continuous system (time constants [s], gains per input unit)."""

    t_speed_s: float = 40.0
    k_speed: float = 0.15
    t_yaw_s: float = 12.0
    k_yaw: float = 0.3
    speed_mps: float = 1.1

    def continuous(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Ac, Bc, C)`` with shapes (5, 5), (5, 1), (3, 5)."""
        ac = np.zeros((5, 5))
        ac[0, 0] = -1.0 / self.t_speed_s
        ac[1, 0] = 1.0
        ac[2, 2] = -1.0 / self.t_yaw_s
        ac[3, 2] = 1.0
        ac[4, 3] = self.speed_mps * np.pi / 180.0
        bc = np.array([[self.k_speed / self.t_speed_s], [0.0], [self.k_yaw / self.t_yaw_s],
                       [0.0], [0.0]])
        c = np.zeros((3, 5))
        c[0, 1] = c[1, 4] = c[2, 3] = 1.0
        return ac, bc, c

    def discrete(self, ts_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Zero-order-hold discretisation ``(A, B, C)`` at sample time ``ts_s`` [s]."""
        ac, bc, c = self.continuous()
        aug = np.zeros((6, 6))
        aug[:5, :5], aug[:5, 5:] = ac, bc
        e = sla.expm(aug * ts_s)
        return e[:5, :5], e[:5, 5:], c


def held_gaussian_input(n_samples: int, period_samples: int, std: float,
                        rng: np.random.Generator) -> np.ndarray:
    """Band-limited-white-noise-like input: a Gaussian value held ``period_samples`` samples.

    Returns
    -------
    ndarray, shape (n_samples, 1)
    """
    n_periods = -(-n_samples // period_samples)
    values = rng.normal(0.0, std, n_periods)
    return np.repeat(values, period_samples)[:n_samples, None]


def simulate_trials(A: np.ndarray, B: np.ndarray, C: np.ndarray, n_trials: int,
                    n_samples: int, period_samples: int, std: float, seed: int,
                    noise_std: float | np.ndarray = 0.0
                    ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Trials from rest at the operating point: held Gaussian inputs, optional white noise.

    Trial ``i`` draws from ``numpy.random.default_rng([seed, i])``: the same seed gives the same
    trials bit for bit, and a trial never depends on how many others are drawn.

    Parameters
    ----------
    noise_std : float or ndarray of shape (p,)
        Standard deviation of white measurement noise added to each output.

    Returns
    -------
    us : list of ndarray, each shape (n_samples, m)
    ys : list of ndarray, each shape (n_samples, p)
    """
    us, ys = [], []
    for i in range(n_trials):
        rng = np.random.default_rng([seed, i])
        u = held_gaussian_input(n_samples, period_samples, std, rng)
        x = np.zeros(A.shape[0])
        y = np.empty((n_samples, C.shape[0]))
        for k in range(n_samples):
            y[k] = C @ x
            x = A @ x + B @ u[k]
        y = y + rng.normal(0.0, 1.0, y.shape) * np.asarray(noise_std, dtype=float)
        us.append(u)
        ys.append(y)
    return us, ys
