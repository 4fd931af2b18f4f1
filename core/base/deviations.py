"""Output deviations from the reference trajectory (SPEC section 2).

The reference is where the ship would be had it kept the operating point from its
initial pose: ``x_ref = x0 + u0 t`` along the initial heading, ``y_ref = y0``,
``psi_ref = psi0``. Deviations are the position minus the reference, in the reference
(initial-heading) frame, and the unwrapped heading minus the initial heading.

Earth frame: x north, y east, heading psi from x towards y (NED, z down).
"""

from __future__ import annotations

import numpy as np


def deviations(t_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray, psi_rad: np.ndarray,
               u0_mps: float) -> np.ndarray:
    """Deviations of an absolute trajectory from its reference.

    Parameters
    ----------
    t_s : ndarray, shape (K,)
        Times [s]; the reference starts at ``t_s[0]``.
    x_m, y_m : ndarray, shape (..., K)
        Earth-frame position [m]; leading axes are trials.
    psi_rad : ndarray, shape (..., K)
        Heading [rad], wrapped or not (it is unwrapped here).
    u0_mps : float
        Speed at the operating point [m/s].

    Returns
    -------
    ndarray, shape (..., K, 3)
        ``dx`` [m], ``dy`` [m], ``dpsi`` [deg].
    """
    t = np.asarray(t_s, dtype=float) - float(np.asarray(t_s)[0])
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    psi = np.unwrap(np.asarray(psi_rad, dtype=float), axis=-1)
    x0, y0, psi0 = x[..., :1], y[..., :1], psi[..., :1]
    c, s = np.cos(psi0), np.sin(psi0)
    ex = x - x0 - u0_mps * t * c
    ey = y - y0 - u0_mps * t * s
    out = np.empty(x.shape + (3,))
    out[..., 0] = c * ex + s * ey
    out[..., 1] = -s * ex + c * ey
    out[..., 2] = np.degrees(psi - psi0)
    return out


def trajectory(t_s: np.ndarray, dev: np.ndarray, u0_mps: float,
               pose0: tuple[float, float, float] = (0.0, 0.0, 0.0)
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Absolute trajectory and its reference, recovered from deviations.

    Parameters
    ----------
    t_s : ndarray, shape (K,)
    dev : ndarray, shape (K, 3)
        ``dx`` [m], ``dy`` [m], ``dpsi`` [deg] as returned by :func:`deviations`.
    u0_mps : float
        Speed at the operating point [m/s].
    pose0 : (x0_m, y0_m, psi0_deg)

    Returns
    -------
    x_m, y_m, x_ref_m, y_ref_m : ndarray, shape (K,)
    """
    x0, y0, psi0 = pose0[0], pose0[1], np.radians(pose0[2])
    t = np.asarray(t_s, dtype=float) - float(t_s[0])
    c, s = np.cos(psi0), np.sin(psi0)
    x_ref = x0 + u0_mps * t * c
    y_ref = y0 + u0_mps * t * s
    dx, dy = dev[:, 0], dev[:, 1]
    return x_ref + c * dx - s * dy, y_ref + s * dx + c * dy, x_ref, y_ref
