"""Compiled RK4 steps of the default plant from an arbitrary full state, with external forces.

The closed loop (:mod:`lim.core.control.closed_loop`) advances the plant one controller sample at a
time (e.g. 10 steps of 0.1 s), from whatever state it is in, under a command held over the
sample and an external force series (wind, :mod:`lim.core.base.environment`). The right-hand side is
:func:`lim.core.plants.lng_dynamics.lng_rhs` compiled exactly as the batch kernel
(:mod:`lim.core.plants._lng_kernel`) compiles it, plus :func:`force_rates`, the accelerations
of an external force given in the earth frame and rotated into the body by the heading of the
RK4 stage.

External forces: an array (K, 3) of ``[X N, Y N, N N m]``, ``X`` towards the earth frame's
x (north), ``Y`` towards y (east), ``N`` the yaw moment (positive turning towards starboard),
held over each step (zero-order hold, as the commands). Its surge and sway accelerations are
``X_body / m_u`` and ``Y_body / m_v`` with the added masses (``m_u``, ``m_v``, ``i_r`` of
:meth:`~lim.core.plants.lng_carrier.LngCarrierParameters.vector`), the yaw one ``N / i_r``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from lim.core.plants._lng_kernel import _FASTMATH, CODE_ENVELOPE, CODE_INF, CODE_NAN
from lim.core.plants.lng_dynamics import force_rates, lng_rhs

_rhs = numba.njit(inline="always", fastmath=_FASTMATH, error_model="numpy", cache=True)(lng_rhs)
_frc = numba.njit(inline="always", fastmath=_FASTMATH, error_model="numpy",
                  cache=True)(force_rates)


@numba.njit(nogil=True, fastmath=_FASTMATH, error_model="numpy", cache=True)
def _steps(s0, cmd, forces, dt, p, bounds, out):
    """RK4 steps from ``s0`` (8,), one per row of ``cmd`` (K, 2: n [rev/s], delta [deg]) and
    ``forces`` (K, 3); states after each step into ``out`` (K, 8).

    Returns ``(code, index)``: 0 and -1 when every state stayed valid, else the failure code
    and the row of ``out`` holding the first invalid state (later rows are not written).
    """
    x, y, psi, u, v, r, n, dl = s0[0], s0[1], s0[2], s0[3], s0[4], s0[5], s0[6], s0[7]
    umin, umax, vmax, rmax = bounds[0], bounds[1], bounds[2], bounds[3]
    h2 = 0.5 * dt
    h6 = dt / 6.0
    deg = 180.0 / math.pi
    for k in range(forces.shape[0]):
        nc = cmd[k, 0]
        dc = cmd[k, 1] / deg
        fx, fy, fn = forces[k, 0], forces[k, 1], forces[k, 2]
        a0, a1, a2, a3, a4, a5, a6, a7 = _rhs(psi, u, v, r, n, dl, nc, dc, p)
        e3, e4, e5 = _frc(psi, fx, fy, fn, p)
        a3 += e3
        a4 += e4
        a5 += e5
        p2 = psi + h2 * a2
        b0, b1, b2, b3, b4, b5, b6, b7 = _rhs(p2, u + h2 * a3, v + h2 * a4, r + h2 * a5,
                                              n + h2 * a6, dl + h2 * a7, nc, dc, p)
        e3, e4, e5 = _frc(p2, fx, fy, fn, p)
        b3 += e3
        b4 += e4
        b5 += e5
        p3 = psi + h2 * b2
        c0, c1, c2, c3, c4, c5, c6, c7 = _rhs(p3, u + h2 * b3, v + h2 * b4, r + h2 * b5,
                                              n + h2 * b6, dl + h2 * b7, nc, dc, p)
        e3, e4, e5 = _frc(p3, fx, fy, fn, p)
        c3 += e3
        c4 += e4
        c5 += e5
        p4 = psi + dt * c2
        d0, d1, d2, d3, d4, d5, d6, d7 = _rhs(p4, u + dt * c3, v + dt * c4, r + dt * c5,
                                              n + dt * c6, dl + dt * c7, nc, dc, p)
        e3, e4, e5 = _frc(p4, fx, fy, fn, p)
        d3 += e3
        d4 += e4
        d5 += e5
        x += h6 * (a0 + 2.0 * (b0 + c0) + d0)
        y += h6 * (a1 + 2.0 * (b1 + c1) + d1)
        psi += h6 * (a2 + 2.0 * (b2 + c2) + d2)
        u += h6 * (a3 + 2.0 * (b3 + c3) + d3)
        v += h6 * (a4 + 2.0 * (b4 + c4) + d4)
        r += h6 * (a5 + 2.0 * (b5 + c5) + d5)
        n += h6 * (a6 + 2.0 * (b6 + c6) + d6)
        dl += h6 * (a7 + 2.0 * (b7 + c7) + d7)
        out[k, 0] = x
        out[k, 1] = y
        out[k, 2] = psi
        out[k, 3] = u
        out[k, 4] = v
        out[k, 5] = r
        out[k, 6] = n
        out[k, 7] = dl
        if not (u >= umin and u <= umax and abs(v) <= vmax and abs(r) <= rmax
                and abs(x) < 1e300 and abs(y) < 1e300 and abs(psi) < 1e300
                and abs(n) < 1e300 and abs(dl) < 1e300):
            total = x + y + psi + u + v + r + n + dl
            if total != total:
                return CODE_NAN, k
            if abs(total) > 1e300 or math.isinf(total):
                return CODE_INF, k
            return CODE_ENVELOPE, k
    return 0, -1


def step_lng(state, commands, forces, dt_s, p, bounds, out=None):
    """Advance the default plant ``len(commands)`` RK4 steps from ``state``.

    Parameters
    ----------
    state : ndarray, shape (8,)
        x, y [m], psi [rad], u, v [m/s], r [rad/s], n_act [rev/s], delta_act [rad].
    commands : ndarray, shape (K, 2)
        n [rev/s], delta [deg] of each step (within the actuator limits).
    forces : ndarray, shape (K, 3)
        External forces ``[X N, Y N, N N m]`` in the earth frame (see the module docstring),
        one row per step.
    dt_s : float
        Step [s].
    p : ndarray
        :meth:`~lim.core.plants.lng_carrier.LngCarrierParameters.vector`.
    bounds : ndarray, shape (4,)
        Valid envelope: u_min, u_max [m/s], |v| max [m/s], |r| max [rad/s]
        (:func:`envelope_bounds`).
    out : ndarray, shape (K, 8), optional
        Where the states after each step go (allocated when not given).

    Returns
    -------
    states : ndarray, shape (K, 8)
        Rows after the failing one are unspecified.
    code : int
        0 ok, 1 NaN, 2 inf, 3 envelope.
    index : int
        Row of the first invalid state, -1 if none.
    """
    c = np.ascontiguousarray(commands, dtype=np.float64)
    f = np.ascontiguousarray(forces, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != 2 or f.shape != (c.shape[0], 3):
        raise ValueError(f"commands (K, 2) and forces (K, 3) expected, got {c.shape} and "
                         f"{f.shape}")
    if out is None:
        out = np.empty((c.shape[0], 8))
    code, index = _steps(np.ascontiguousarray(state, dtype=np.float64), c, f, float(dt_s),
                         p, bounds, out)
    return out, int(code), int(index)


def envelope_bounds(params) -> np.ndarray:
    """The valid envelope of :class:`~lim.core.plants.lng_carrier.LngCarrierParameters` as
    the kernel reads it, shape (4,)."""
    return np.array([params.u_min_mps, params.u_max_mps, params.v_max_mps,
                     params.r_max_rad_s], dtype=np.float64)


class LngStepper:
    """The closed loop's stepper of the ship (:meth:`lim.core.plant.Plant.compiled_stepper`):
    :func:`step_lng` from any state with the ship's parameters and envelope."""

    method = "compiled"

    def __init__(self, plant):
        self.plant = plant
        self._p = np.ascontiguousarray(plant.p_vector, dtype=np.float64)
        self._bounds = envelope_bounds(plant.params)

    def step(self, state, commands, forces, dt_s, out):
        """See :meth:`lim.core.control.closed_loop.GenericStepper.step`."""
        return step_lng(state, commands, forces, dt_s, self._p, self._bounds, out)
