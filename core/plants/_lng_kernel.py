"""Compiled RK4 for the default plant: one scalar loop per trial, trials in parallel.

The right-hand side is :func:`lim.core.plants.lng_dynamics.lng_rhs` itself, compiled by
numba (the same expressions the numpy path evaluates). Deviations are computed inline
with the formula of :func:`lim.core.base.deviations.deviations`; no allocation happens inside
the loop. ``cache=True`` keeps the machine code in ``__pycache__`` so a second process does
not recompile. fastmath is restricted to flags that keep NaN and inf semantics, since
divergence detection relies on them.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from lim.core.plants.lng_dynamics import force_rates, lng_rhs

# no 'nnan'/'ninf': a diverging trial must still be seen as NaN or inf
_FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}

# error_model="numpy": float division by zero gives inf/NaN (caught below), no Python checks
_rhs = numba.njit(inline="always", fastmath=_FASTMATH, error_model="numpy", cache=True)(lng_rhs)

CODE_OK, CODE_NAN, CODE_INF, CODE_ENVELOPE = 0, 1, 2, 3


_frc = numba.njit(inline="always", fastmath=_FASTMATH, error_model="numpy",
                  cache=True)(force_rates)


@numba.njit(parallel=True, nogil=True, fastmath=_FASTMATH, error_model="numpy", cache=True)
def _rk4_trials(cmd, dt, s0, u0, p, bounds, dev, act, code, fail_step, fail_state, states,
                keep, frc, has_frc):
    n_trials, n_steps = cmd.shape[0], cmd.shape[1]
    umin, umax, vmax, rmax = bounds[0], bounds[1], bounds[2], bounds[3]
    c0 = math.cos(s0[2])
    sn0 = math.sin(s0[2])
    deg = 180.0 / math.pi
    h2 = 0.5 * dt
    h6 = dt / 6.0
    for i in numba.prange(n_trials):
        x, y, psi, u, v, r, n, dl = s0[0], s0[1], s0[2], s0[3], s0[4], s0[5], s0[6], s0[7]
        dev[i, 0, 0] = 0.0
        dev[i, 0, 1] = 0.0
        dev[i, 0, 2] = 0.0
        act[i, 0, 0] = n
        act[i, 0, 1] = dl * deg
        if keep:
            for j in range(8):
                states[i, 0, j] = s0[j]
        code[i] = 0
        fail_step[i] = -1
        for k in range(n_steps):
            nc = cmd[i, k, 0]
            dc = cmd[i, k, 1] / deg
            a0, a1, a2, a3, a4, a5, a6, a7 = _rhs(psi, u, v, r, n, dl, nc, dc, p)
            if has_frc:  # external forces (wind), rotated by each stage's heading
                fx, fy, fn = frc[i, k, 0], frc[i, k, 1], frc[i, k, 2]
                e3, e4, e5 = _frc(psi, fx, fy, fn, p)
                a3 += e3
                a4 += e4
                a5 += e5
            b0, b1, b2, b3, b4, b5, b6, b7 = _rhs(psi + h2 * a2, u + h2 * a3, v + h2 * a4,
                                                  r + h2 * a5, n + h2 * a6, dl + h2 * a7,
                                                  nc, dc, p)
            if has_frc:
                e3, e4, e5 = _frc(psi + h2 * a2, fx, fy, fn, p)
                b3 += e3
                b4 += e4
                b5 += e5
            c0_, c1, c2, c3, c4, c5, c6, c7 = _rhs(psi + h2 * b2, u + h2 * b3, v + h2 * b4,
                                                   r + h2 * b5, n + h2 * b6, dl + h2 * b7,
                                                   nc, dc, p)
            if has_frc:
                e3, e4, e5 = _frc(psi + h2 * b2, fx, fy, fn, p)
                c3 += e3
                c4 += e4
                c5 += e5
            d0, d1, d2, d3, d4, d5, d6, d7 = _rhs(psi + dt * c2, u + dt * c3, v + dt * c4,
                                                  r + dt * c5, n + dt * c6, dl + dt * c7,
                                                  nc, dc, p)
            if has_frc:
                e3, e4, e5 = _frc(psi + dt * c2, fx, fy, fn, p)
                d3 += e3
                d4 += e4
                d5 += e5
            x += h6 * (a0 + 2.0 * (b0 + c0_) + d0)
            y += h6 * (a1 + 2.0 * (b1 + c1) + d1)
            psi += h6 * (a2 + 2.0 * (b2 + c2) + d2)
            u += h6 * (a3 + 2.0 * (b3 + c3) + d3)
            v += h6 * (a4 + 2.0 * (b4 + c4) + d4)
            r += h6 * (a5 + 2.0 * (b5 + c5) + d5)
            n += h6 * (a6 + 2.0 * (b6 + c6) + d6)
            dl += h6 * (a7 + 2.0 * (b7 + c7) + d7)
            t = (k + 1) * dt
            ex = x - s0[0] - u0 * t * c0
            ey = y - s0[1] - u0 * t * sn0
            dev[i, k + 1, 0] = c0 * ex + sn0 * ey
            dev[i, k + 1, 1] = -sn0 * ex + c0 * ey
            dev[i, k + 1, 2] = (psi - s0[2]) * deg
            act[i, k + 1, 0] = n
            act[i, k + 1, 1] = dl * deg
            if keep:
                states[i, k + 1, 0] = x
                states[i, k + 1, 1] = y
                states[i, k + 1, 2] = psi
                states[i, k + 1, 3] = u
                states[i, k + 1, 4] = v
                states[i, k + 1, 5] = r
                states[i, k + 1, 6] = n
                states[i, k + 1, 7] = dl
            # comparisons with NaN are false: a NaN state fails the envelope test too
            if not (u >= umin and u <= umax and abs(v) <= vmax and abs(r) <= rmax
                    and abs(x) < 1e300 and abs(y) < 1e300 and abs(psi) < 1e300
                    and abs(n) < 1e300 and abs(dl) < 1e300):
                total = x + y + psi + u + v + r + n + dl
                if total != total:
                    code[i] = CODE_NAN
                elif abs(total) > 1e300 or math.isinf(total):
                    code[i] = CODE_INF
                else:
                    code[i] = CODE_ENVELOPE
                fail_step[i] = k + 1
                fail_state[i, 0] = x
                fail_state[i, 1] = y
                fail_state[i, 2] = psi
                fail_state[i, 3] = u
                fail_state[i, 4] = v
                fail_state[i, 5] = r
                fail_state[i, 6] = n
                fail_state[i, 7] = dl
                for kk in range(k + 1, n_steps + 1):
                    dev[i, kk, 0] = np.nan
                    dev[i, kk, 1] = np.nan
                    dev[i, kk, 2] = np.nan
                    act[i, kk, 0] = np.nan
                    act[i, kk, 1] = np.nan
                break


def simulate_lng(commands, dt_s, state0, u0_mps, p, params, keep_states, forces=None):
    """Run the compiled RK4 (see :meth:`lim.core.plant.Plant.compiled_simulator`).

    Parameters
    ----------
    commands : ndarray, shape (N, K, 2)
        Absolute commands n [rev/s], delta [deg], held over each step.
    dt_s : float
    state0 : ndarray, shape (8,)
    u0_mps : float
        Reference speed.
    p : ndarray
        :meth:`LngCarrierParameters.vector`.
    params : LngCarrierParameters
        For the valid envelope.
    keep_states : bool
    forces : ndarray, shape (N, K, 3), optional
        Earth-frame external forces ``[X N, Y N, N N m]`` held over each step.

    Returns
    -------
    dev : ndarray, shape (N, K+1, 3)
    code : ndarray of int8, shape (N,)
    fail_step : ndarray of int64, shape (N,), -1 when the trial did not fail
    fail_state : ndarray, shape (N, 8), the first invalid state (NaN rows if none)
    states : ndarray, shape (N, K+1, 8), or None
    actuated : ndarray, shape (N, K+1, 2)
        Propeller rate n [rev/s] and pod angle [deg] as the actuators reached them.
    """
    cmd = np.ascontiguousarray(commands, dtype=np.float64)
    n_trials, n_steps = cmd.shape[0], cmd.shape[1]
    dev = np.empty((n_trials, n_steps + 1, 3))
    act = np.empty((n_trials, n_steps + 1, 2))
    code = np.zeros(n_trials, dtype=np.int8)
    fail_step = np.full(n_trials, -1, dtype=np.int64)
    fail_state = np.full((n_trials, 8), np.nan)
    states = np.empty((n_trials, n_steps + 1, 8) if keep_states else (1, 1, 8))
    bounds = np.array([params.u_min_mps, params.u_max_mps, params.v_max_mps,
                       params.r_max_rad_s])
    has_frc = forces is not None
    frc = (np.ascontiguousarray(forces, dtype=np.float64) if has_frc
           else np.zeros((1, 1, 3)))
    _rk4_trials(cmd, float(dt_s), np.asarray(state0, dtype=np.float64), float(u0_mps),
                np.asarray(p, dtype=np.float64), bounds, dev, act, code, fail_step, fail_state,
                states, bool(keep_states), frc, has_frc)
    return dev, code, fail_step, fail_state, (states if keep_states else None), act
