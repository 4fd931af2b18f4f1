"""The right-hand side of the default plant, written once in scalar-friendly numpy so that
the batch path (numpy arrays) and the compiled kernels (:mod:`lim.core.plants._lng_kernel`,
:mod:`lim.core.plants._lng_step`) evaluate the very same expressions
(:mod:`lim.core.plants.lng_carrier` holds the parameters, their sources and the plant)."""

from __future__ import annotations

import numpy as np

P_NAMES = ("m_u", "m_v", "i_r", "L", "fR0", "fXvv", "fXvr", "fXrr", "fXvvvv",
           "fYv", "fYr", "fYvvv", "fYvvr", "fYvrr", "fYrrr",
           "fNv", "fNr", "fNvvv", "fNvvr", "fNvrr", "fNrrr",
           "D", "kt0", "kt1", "kt2", "one_w", "one_t", "xP", "yP", "fH", "gH", "jet", "kap",
           "Tn", "Td", "rate", "cx", "cy")
"""Layout of :meth:`LngCarrierParameters.vector` (dimensional, SI)."""



def force_rates(psi, fx, fy, nz, p):
    """Surge [m/s^2], sway [m/s^2] and yaw [rad/s^2] accelerations of external forces.

    Parameters
    ----------
    psi : heading [rad] (scalar or array)
    fx, fy : earth-frame force towards x (north) and y (east) [N]
    nz : yaw moment [N m]
    p : ndarray
        :meth:`LngCarrierParameters.vector` (its added masses ``m_u``, ``m_v``, ``i_r``).
    """
    c = np.cos(psi)
    s = np.sin(psi)
    return (fx * c + fy * s) / p[0], (fy * c - fx * s) / p[1], nz / p[2]


def lng_rhs(psi, u, v, r, n, dl, n_cmd, dl_cmd, p):
    """Right-hand side of the default plant, for scalars or same-shape arrays.

    Parameters
    ----------
    psi : heading [rad]; u, v : surge and sway speed [m/s]; r : yaw rate [rad/s]
    n : propeller rate [rev/s]; dl : pod angle [rad]
    n_cmd : commanded rate [rev/s]; dl_cmd : commanded angle [rad]
    p : ndarray, shape (len(P_NAMES),)
        :meth:`LngCarrierParameters.vector`.

    Returns
    -------
    tuple of 8
        Derivatives of x [m/s], y [m/s], psi [rad/s], u, v [m/s^2], r [rad/s^2],
        n [rev/s^2], delta [rad/s]. sin/cos of the heading and of the pod angle are taken
        once per call (once per RK4 stage).
    """
    (m_u, m_v, i_r, _L, fR0, fXvv, fXvr, fXrr, fXvvvv, fYv, fYr, fYvvv, fYvvr, fYvrr, fYrrr,
     fNv, fNr, fNvvv, fNvvr, fNvrr, fNrrr, _D, kt0, kt1, kt2, one_w, one_t, xP, yP, fH, gH,
     jet, kap, Tn, Td, rate, cx, cy) = (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8],
                                         p[9], p[10], p[11], p[12], p[13], p[14], p[15], p[16],
                                         p[17], p[18], p[19], p[20], p[21], p[22], p[23], p[24],
                                         p[25], p[26], p[27], p[28], p[29], p[30], p[31], p[32],
                                         p[33], p[34], p[35], p[36], p[37])
    cpsi = np.cos(psi)
    spsi = np.sin(psi)
    cd = np.cos(dl)
    sd = np.sin(dl)
    U = np.sqrt(u * u + v * v + 1e-12)
    iU = 1.0 / U
    # hull (MMG, dimensional): linear terms ~U, cubic ones ~1/U
    vv = v * v
    vr = v * r
    rr = r * r
    X = -fR0 * u * np.abs(u) + fXvv * vv + fXvr * vr + fXrr * rr + fXvvvv * vv * vv * iU * iU
    Y = (fYv * v + fYr * r) * U + (fYvvv * vv * v + fYvvr * vv * r + fYvrr * vr * r
                                   + fYrrr * rr * r) * iU
    N = (fNv * v + fNr * r) * U + (fNvvv * vv * v + fNvvr * vv * r + fNvrr * vr * r
                                   + fNrrr * rr * r) * iU
    # pods: inflow along each pod's axis (cos dl, -sin dl), thrust from K_T(J) as a
    # polynomial in n so that n = 0 is regular
    vP = v + xP * r
    ua_c = one_w * (u * cd - vP * sd)
    da = one_w * yP * r * cd            # the port/starboard pods see u -/+ yP r
    ua1 = ua_c - da
    ua2 = ua_c + da
    T1 = kt0 * n * n + kt1 * n * ua1 + kt2 * ua1 * ua1
    T2 = kt0 * n * n + kt1 * n * ua2 + kt2 * ua2 * ua2
    Tsum = one_t * (T1 + T2)
    Tdif = one_t * (T2 - T1)            # starboard minus port
    # housing lift: slipstream speed (momentum theory, share kap of the jet) times the cross
    # flow seen by the housing; force normal to the pods, towards port for a positive angle
    T_mean = 0.5 * (T1 + T2)
    T_pos = 0.5 * (T_mean + np.abs(T_mean))   # max(T_mean, 0): a braking pod has no jet
    ua_m = 0.5 * (ua1 + ua2)
    u_jet = np.sqrt(ua_m * ua_m + jet * T_pos)
    u_s = ua_m + kap * (u_jet - np.abs(ua_m))
    FN = fH * u_s * (one_w * u * sd + gH * vP * cd)
    X = X + Tsum * cd - FN * sd
    Fy = -(Tsum * sd + FN * cd)
    Y = Y + Fy
    N = N + xP * Fy - yP * Tdif * cd
    du = (X + m_v * v * r) / m_u
    dv = (Y - m_u * u * r) / m_v
    dr = N / i_r
    dn = (n_cmd - n) / Tn
    ddl = np.minimum(np.maximum((dl_cmd - dl) / Td, -rate), rate)
    dx = u * cpsi - v * spsi + cx
    dy = u * spsi + v * cpsi + cy
    return dx, dy, r, du, dv, dr, dn, ddl
