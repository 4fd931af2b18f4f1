"""Multi-trial subspace identification of ``x[k+1] = A x[k] + B u[k]``, ``y[k] = C x[k] + D u[k]``.

The trials are never concatenated: each trial gives its own block Hankel matrices of past and
future inputs and outputs, and their columns are stacked. The stacked data matrix is reduced by
one triangular factorisation accumulated trial by trial (the Cholesky factor of the accumulated
Gram matrix by default, or Householder ``R <- qr([R; H_i^T])``), so memory is one trial's Hankel
matrix plus a small square matrix: linear in the total data length.

From the LQ factor (``L = R^T``) the extended observability matrix is estimated by an economy SVD
with the chosen weighting:

- ``"moesp"`` (PO-MOESP, Verhaegen): SVD of ``L32``, the future outputs projected on the past
  data orthogonally to the future inputs;
- ``"n4sid"`` (Van Overschee & De Moor, W1 = W2 = I): SVD of the oblique projection
  ``L32 L22^+ [L21 L22]``;
- ``"cva"`` (canonical variate analysis): SVD of ``(L32 L32^T + L33 L33^T)^(-1/2) L32``.

``A`` and ``C`` follow from the observability matrix by shift invariance (least squares). ``B``
(and ``D`` when asked) and every trial's initial state ``x0_i`` are then ONE linear least-squares
problem on the simulation error over all trials; the initial states are eliminated trial by trial
by projection, so the problem size does not grow with the number of trials. An optional
prediction-error refinement minimises the same multi-trial simulation error over ``(A, C)`` with
``scipy.optimize.least_squares``, ``B``, ``D`` and ``x0_i`` re-solved linearly at each step
(variable projection), so all of ``(A, B, C, x0_i)`` end at the refined optimum.

Stability is never forced: integrators (eigenvalues at 1) are real for ship deviations. Signals
are used as given (deviations from the operating point); nothing is detrended.

Inputs and outputs are scaled by their root mean square inside the algorithm (not detrended), so
outputs in different units (m, deg) weigh alike; the returned matrices are in the data's units.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
import scipy.linalg as sla
from numpy.lib.stride_tricks import sliding_window_view
from scipy.optimize import least_squares

from lim.core.base.errors import BadInput, LimError

METHODS = ("moesp", "n4sid", "cva")
ORDER_RULES = ("floor", "gap")


@dataclass
class SubspaceResult:
    """A model identified from several trials.

    Attributes
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    C : ndarray, shape (p, n)
    D : ndarray, shape (p, m)
        Zero unless ``feedthrough=True``.
    x0 : ndarray, shape (n_trials, n)
        Estimated initial state of each estimation trial, in trial order.
    order : int
    order_reason : str
        Why this order (the automatic rule's numbers, or "manual").
    singular_values : ndarray, shape (horizon * p,)
        Of the weighted projection, largest first, for plotting the order choice.
    max_order : int
        Largest order the horizon and outputs allow: ``(horizon - 1) * p``.
    horizon : int
        Block rows of the past and of the future Hankel matrices.
    method : str
        One of :data:`METHODS`.
    refined : bool
        Whether the prediction-error refinement ran.
    cost : float
        Sum of squared simulation errors over all trials and outputs, outputs scaled by their RMS
        (so comparable between options on the same data).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x0: np.ndarray
    order: int
    order_reason: str
    singular_values: np.ndarray
    max_order: int
    horizon: int
    method: str
    refined: bool
    cost: float


# ---------------------------------------------------------------- checks

def check_trials(us: Sequence[np.ndarray], ys: Sequence[np.ndarray],
                 labels: Sequence | None = None) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Validate multi-trial data and return float 2-D copies.

    Parameters
    ----------
    us : sequence of ndarray, each shape (K_i, m) or (K_i,)
        Input deviations of each trial.
    ys : sequence of ndarray, each shape (K_i, p) or (K_i,)
        Output deviations of each trial (same length as its input).
    labels : sequence, optional
        Trial names for the messages (default: the position in the sequence).

    Raises
    ------
    BadInput
        No trials, different numbers of input and output trials, mismatched lengths or widths,
        or a NaN/inf value (trial, sample and column named).
    """
    if len(us) == 0:
        raise BadInput("identification needs at least one trial, got none", param="us")
    if len(us) != len(ys):
        raise BadInput(f"got {len(us)} input trials but {len(ys)} output trials", param="ys")
    out_u: list[np.ndarray] = []
    out_y: list[np.ndarray] = []
    names = list(range(len(us))) if labels is None else list(labels)
    for i, u, y in zip(names, us, ys, strict=True):
        u = np.array(u, dtype=float)
        y = np.array(y, dtype=float)
        u = u[:, None] if u.ndim == 1 else u
        y = y[:, None] if y.ndim == 1 else y
        if u.ndim != 2 or y.ndim != 2:
            raise BadInput(f"trial {i}: inputs and outputs must be 1-D or 2-D "
                           "(samples x signals)", param="us")
        if u.shape[0] != y.shape[0]:
            raise BadInput(f"trial {i}: {u.shape[0]} input samples but {y.shape[0]} output "
                           "samples", param="ys")
        if out_u and (u.shape[1] != out_u[0].shape[1] or y.shape[1] != out_y[0].shape[1]):
            raise BadInput(f"trial {i}: {u.shape[1]} inputs and {y.shape[1]} outputs, trial "
                           f"{names[0]} has {out_u[0].shape[1]} and {out_y[0].shape[1]}",
                           param="us")
        for name, a in (("input", u), ("output", y)):
            bad = np.argwhere(~np.isfinite(a))
            if bad.size:
                k, j = bad[0]
                raise BadInput(f"trial {i}: {name} column {j} sample {k} is {a[k, j]!r} "
                               "(NaN/inf in identification data)",
                               param="us" if name == "input" else "ys")
        out_u.append(u)
        out_y.append(y)
    return out_u, out_y


def max_order(horizon: int, n_outputs: int) -> int:
    """Largest order a horizon allows: ``(horizon - 1) * n_outputs``.

    Shift invariance needs the observability matrix without its last block row, of
    ``(horizon - 1) * n_outputs`` rows, to have full column rank ``n``.
    """
    return (horizon - 1) * n_outputs


def hankel_columns(lengths: Sequence[int], horizon: int) -> int:
    """Total Hankel columns of trials of these lengths: ``sum(K_i - 2 horizon + 1)`` over trials
    long enough to give any."""
    return int(sum(max(0, k - 2 * horizon + 1) for k in lengths))


def _check_design(lengths: Sequence[int], m: int, p: int, horizon: int,
                  order: int | None) -> None:
    if int(horizon) != horizon or horizon < 2:
        raise BadInput(f"must be a whole number >= 2, got {horizon!r}", param="horizon",
                       value=horizon)
    rows = 2 * horizon * (m + p)
    cols = hankel_columns(lengths, horizon)
    if cols < rows:
        longest = max(lengths)
        raise BadInput(
            f"too little data for horizon {horizon}: the trials give {cols} Hankel columns "
            f"(each trial of K samples gives K - {2 * horizon - 1}; longest trial {longest} "
            f"samples), at least {rows} = 2*horizon*(inputs+outputs) are needed; use more or "
            "longer trials or a smaller horizon", param="horizon", value=horizon)
    nmax = max_order(horizon, p)
    if order is not None:
        if int(order) != order or order < 1:
            raise BadInput(f"must be a whole number >= 1, got {order!r}", param="order",
                           value=order)
        if order > nmax:
            raise BadInput(f"{order} is above the maximum {nmax} for horizon {horizon} and "
                           f"{p} outputs (max order = (horizon-1)*outputs); raise the horizon",
                           param="order", value=order)


# ---------------------------------------------------------------- the factorisation

def _hankel_t(u: np.ndarray, y: np.ndarray, horizon: int) -> np.ndarray:
    """Transposed data matrix of one trial: rows are Hankel columns ``[uf, up, yp, yf]``."""
    s = horizon
    wu = sliding_window_view(u, 2 * s, axis=0).transpose(0, 2, 1)  # (j, 2s, m)
    wy = sliding_window_view(y, 2 * s, axis=0).transpose(0, 2, 1)
    j = wu.shape[0]
    return np.hstack([wu[:, s:].reshape(j, -1), wu[:, :s].reshape(j, -1),
                      wy[:, :s].reshape(j, -1), wy[:, s:].reshape(j, -1)])


FACTORISATIONS = ("gram", "qr")


def data_r_factor(us: Sequence[np.ndarray], ys: Sequence[np.ndarray], horizon: int,
                  factorisation: str = "gram") -> np.ndarray:
    """Upper-triangular R of the stacked transposed Hankel data of all trials (``H^T = Q R``).

    Accumulated trial by trial: never more than one trial's Hankel matrix in memory.

    ``"gram"`` (default): ``G <- G + H_i H_i^T`` (BLAS-3, about 20 times faster than
    Householder QR here), then ``R = chol(G)``; a tiny diagonal jitter (from 1e-13 of the mean
    diagonal, raised until it works) is added only when ``G`` is singular, as for noise-free
    data. ``R`` equals the QR factor up to row signs; it squares the condition number, so
    directions below about 1e-8 of the largest singular value are lost: far below the noise
    floor of any simulated or measured trial.
    ``"qr"``: Householder QR accumulated as ``R <- qr([R; H_i^T])``, exact to rounding.

    Returns
    -------
    ndarray, shape (2 horizon (m + p), 2 horizon (m + p))
        ``R^T`` is the LQ factor ``L`` of the stacked data ``[Uf; Up; Yp; Yf]``.
    """
    if factorisation not in FACTORISATIONS:
        raise BadInput(f"unknown {factorisation!r} (expected one of "
                       f"{', '.join(FACTORISATIONS)})", param="factorisation",
                       value=factorisation)
    acc = None
    for u, y in zip(us, ys, strict=True):
        if u.shape[0] < 2 * horizon:
            continue  # too short to give a Hankel column; its data still enter B and x0
        h = _hankel_t(u, y, horizon)
        if factorisation == "gram":
            acc = h.T @ h if acc is None else acc + h.T @ h
        else:
            block = h if acc is None else np.vstack([acc, h])
            acc = sla.qr(block, mode="r", overwrite_a=True, check_finite=False)[0]
            acc = acc[:block.shape[1]]
    if acc is None:
        raise BadInput(f"too little data for horizon {horizon}: no trial has the {2 * horizon} "
                       "samples of one Hankel column", param="horizon", value=horizon)
    if factorisation == "qr":
        return acc
    return _cholesky_upper(acc)


def _cholesky_upper(g: np.ndarray) -> np.ndarray:
    jitter = 0.0
    scale = float(np.mean(np.diag(g))) or 1.0
    while True:
        try:
            return sla.cholesky(g + jitter * np.eye(g.shape[0]), lower=False,
                                check_finite=False)
        except np.linalg.LinAlgError:
            jitter = 1e-13 * scale if jitter == 0.0 else jitter * 100.0
            if jitter > 1e-3 * scale:
                raise LimError("the identification data matrix is not positive definite "
                               "even with regularisation (constant input?)") from None


def _blocks(r: np.ndarray, horizon: int, m: int, p: int) -> dict[str, np.ndarray]:
    L = r.T
    a, b = horizon * m, horizon * (2 * m + p)
    return {"L21": L[a:b, :a], "L22": L[a:b, a:b], "L32": L[b:, a:b], "L33": L[b:, b:]}


def observability(r: np.ndarray, horizon: int, m: int, p: int, method: str
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Left singular vectors, singular values and the un-weighting of the chosen projection.

    Returns
    -------
    U : ndarray, shape (horizon p, horizon p)
    sv : ndarray, shape (horizon p,)
    w1_inv : ndarray, shape (horizon p, horizon p) or None
        ``Gamma = w1_inv @ U[:, :n] * sqrt(sv[:n])``; ``None`` means identity.
    """
    if method not in METHODS:
        raise BadInput(f"unknown method {method!r} (expected one of {', '.join(METHODS)})",
                       param="method", value=method)
    bl = _blocks(r, horizon, m, p)
    w1_inv = None
    if method == "moesp":
        target = bl["L32"]
    elif method == "n4sid":
        oblique = bl["L32"] @ sla.pinv(bl["L22"])
        target = oblique @ np.hstack([bl["L21"], bl["L22"]])
    else:
        sigma = bl["L32"] @ bl["L32"].T + bl["L33"] @ bl["L33"].T
        w, v = np.linalg.eigh(sigma)
        w = np.maximum(w, 1e-12 * w.max())
        target = (v / np.sqrt(w)) @ v.T @ bl["L32"]
        w1_inv = (v * np.sqrt(w)) @ v.T
    U, sv, _ = sla.svd(target, full_matrices=False, check_finite=False)
    return U, sv, w1_inv


def select_order(sv: np.ndarray, nmax: int, rule: str = "gap", snr: float = 20.0,
                 rel_tol: float = 1e-8) -> tuple[int, str]:
    """Automatic order from singular values.

    Rules
    -----
    ``"gap"`` (default): the order ``n <= nmax`` with the largest drop ``log10(sv[n-1] /
    sv[n])`` (values below ``rel_tol * sv[0]`` count as ``rel_tol * sv[0]``). Robust to the
    coloured floor that decimation filters and plant nonlinearity leave; it may stop before a
    weak mode whose drop is smaller than a stronger one's, so look at the singular values and
    override when the plot shows a later knee.
    ``"floor"``: the noise floor is the median of the lower half of the singular values; the
    order is the number of leading singular values above ``max(snr * floor, rel_tol *
    sv[0])`` (every mode that stands out of a white noise floor), at most ``nmax``, at least 1.

    Returns
    -------
    order : int
    reason : str
        The rule and its numbers, for the analyst.
    """
    sv = np.asarray(sv, dtype=float)
    if rule not in ORDER_RULES:
        raise BadInput(f"unknown rule {rule!r} (expected one of {', '.join(ORDER_RULES)})",
                       param="order_rule", value=rule)
    nmax = max(1, min(nmax, sv.size - 1))
    if sv[0] <= 0:
        raise LimError("all singular values are zero: the data carry no input-output "
                       "information (is the input constant?)")
    if rule == "floor":
        floor = float(np.median(sv[sv.size // 2:]))
        threshold = max(snr * floor, rel_tol * sv[0])
        above = sv[:nmax] > threshold
        n = int(np.argmin(above)) if not above.all() else nmax
        n = max(n, 1)
        nxt = f"{sv[n]:.3g}" if n < sv.size else "none"
        return n, (f"floor rule: {n} singular values above {threshold:.3g} = max({snr:g} x noise "
                   f"floor {floor:.3g} (median of the lower half), {rel_tol:g} x largest); "
                   f"sv[{n}] = {sv[n - 1]:.3g}, next {nxt}; max order {nmax}")
    top = sv[: nmax + 1]
    positive = top > rel_tol * sv[0]
    gaps = np.full(nmax, -np.inf)
    for k in range(nmax):
        if positive[k]:
            gaps[k] = np.log10(top[k] / max(top[k + 1], rel_tol * sv[0]))
    n = int(np.argmax(gaps)) + 1
    return n, (f"gap rule: largest drop between sv[{n}] = {sv[n - 1]:.3g} and sv[{n + 1}] = "
               f"{sv[n]:.3g} ({gaps[n - 1]:.2f} decades); max order {nmax}")


def a_c_from_observability(gamma: np.ndarray, p: int) -> tuple[np.ndarray, np.ndarray]:
    """``C`` = first block row, ``A`` = least-squares shift ``Gamma_up A = Gamma_down``."""
    C = gamma[:p].copy()
    A = sla.lstsq(gamma[:-p], gamma[p:], check_finite=False)[0]
    return A, C


# ---------------------------------------------------------------- B, D and x0 by least squares

def _regressors(A: np.ndarray, C: np.ndarray, u: np.ndarray, feedthrough: bool) -> np.ndarray:
    """Output response to each entry of ``vec(B)`` (and ``vec(D)``) for a batch of trials.

    Parameters
    ----------
    u : ndarray, shape (T, K, m)

    Returns
    -------
    ndarray, shape (T, K, p, n m [+ p m])
        ``y[t, k] = phi[t, k] @ [vec_F(B); vec_F(D)]`` for zero initial state.
    """
    T, K, m = u.shape
    n, p = A.shape[0], C.shape[0]
    eye = np.eye(n)
    # Z[k+1] = A Z[k] + kron(u[k]^T, I_n): the state response to each entry of vec_F(B).
    inject = (u[:, :, :, None, None] * eye[None, None, None]).transpose(0, 1, 3, 2, 4)
    inject = inject.reshape(T, K, n, m * n)
    z = np.zeros((T, K, n, n * m))
    for k in range(1, K):
        z[:, k] = A @ z[:, k - 1] + inject[:, k - 1]
    phi = C @ z
    if feedthrough:
        # y += D u[k] = kron(u[k]^T, I_p) vec_F(D)
        ip = np.eye(p)
        dpart = (u[:, :, :, None, None] * ip[None, None, None]).transpose(0, 1, 3, 2, 4)
        phi = np.concatenate([phi, dpart.reshape(T, K, p, m * p)], axis=3)
    return phi


def _free_response(A: np.ndarray, C: np.ndarray, K: int) -> np.ndarray:
    """``C A^k`` for k = 0..K-1, shape (K, p, n)."""
    n = A.shape[0]
    out = np.empty((K, C.shape[0], n))
    ak = np.eye(n)
    for k in range(K):
        out[k] = C @ ak
        ak = A @ ak
    return out


def _groups(lengths: Sequence[int]) -> dict[int, list[int]]:
    groups: dict[int, list[int]] = {}
    for i, k in enumerate(lengths):
        groups.setdefault(k, []).append(i)
    return groups


def solve_b_x0(A: np.ndarray, C: np.ndarray, us: Sequence[np.ndarray], ys: Sequence[np.ndarray],
               feedthrough: bool = False
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``B``, ``D`` and every trial's ``x0`` minimising the multi-trial simulation error.

    One linear least-squares problem in ``(vec B, vec D, x0_1 .. x0_T)``; each trial's ``x0_i``
    is eliminated by projecting its data on the orthogonal complement of ``C A^k``.

    Returns
    -------
    B : ndarray, shape (n, m)
    D : ndarray, shape (p, m)
    x0 : ndarray, shape (T, n)
    residual : ndarray, shape (sum K_i * p,)
        Simulation errors at the optimum, trials in order, sample-major.
    """
    n, p, m = A.shape[0], C.shape[0], us[0].shape[1]
    lengths = [u.shape[0] for u in us]
    free = _free_response(A, C, max(lengths))
    nb = n * m + (p * m if feedthrough else 0)
    r_acc: np.ndarray | None = None
    cache: dict[int, tuple] = {}
    for K, idx in _groups(lengths).items():
        g = free[:K].reshape(K * p, n)
        q, rg = sla.qr(g, mode="economic", check_finite=False)
        phi = _regressors(A, C, np.stack([us[i] for i in idx]), feedthrough)
        phi = phi.reshape(len(idx), K * p, nb)
        yv = np.stack([ys[i].reshape(-1) for i in idx])
        data = np.concatenate([phi, yv[:, :, None]], axis=2)  # (t, Kp, nb+1)
        data = data - q @ (q.T @ data)
        block = data.reshape(-1, nb + 1)
        stacked = block if r_acc is None else np.vstack([r_acc, block])
        if not np.all(np.isfinite(block)):
            raise LimError("the model's simulation overflows on the data (A far outside the "
                           "unit circle): try a lower order")
        r_acc = sla.qr(stacked, mode="r", check_finite=False)[0][: nb + 1]
        cache[K] = (q, rg, phi, yv, idx)
    assert r_acc is not None  # us has a trial (us[0] above), so a group
    theta = sla.lstsq(r_acc[:nb, :nb], r_acc[:nb, nb], check_finite=False)[0]
    B = theta[: n * m].reshape(m, n).T
    D = theta[n * m:].reshape(m, p).T if feedthrough else np.zeros((p, m))
    x0 = np.zeros((len(us), n))
    residual: list[np.ndarray] = [np.empty(0)] * len(us)  # each trial's, filled below
    for _K, (q, rg, phi, yv, idx) in cache.items():
        err = yv - phi @ theta  # (t, Kp): output minus forced response
        coef = q.T @ err.T
        x0[idx] = sla.lstsq(rg, coef, check_finite=False)[0].T
        res = err - (q @ coef).T
        for j, i in enumerate(idx):
            residual[i] = res[j]
    return B, D, x0, np.concatenate(residual)


# ---------------------------------------------------------------- simulation

def simulate(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, u: np.ndarray,
             x0: np.ndarray | None = None) -> np.ndarray:
    """Output of ``x[k+1] = A x[k] + B u[k]``, ``y[k] = C x[k] + D u[k]``.

    Parameters
    ----------
    u : ndarray, shape (K, m)
    x0 : ndarray, shape (n,), optional
        Initial state (zero when omitted).

    Returns
    -------
    ndarray, shape (K, p)
    """
    u = np.asarray(u, dtype=float)
    u = u[:, None] if u.ndim == 1 else u
    n = A.shape[0]
    x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).reshape(n)
    x = _state_recursion(np.ascontiguousarray(A, dtype=float),
                         np.ascontiguousarray(u @ B.T), x0)
    return x @ C.T + u @ D.T


@numba.njit(cache=True, nogil=True)
def _state_recursion(A: np.ndarray, bu: np.ndarray, x0: np.ndarray
                     ) -> np.ndarray:  # pragma: no cover
    """``x[0] = x0``, ``x[k] = A x[k-1] + bu[k-1]`` (compiled: the loop is per sample)."""
    K, n = bu.shape[0], A.shape[0]
    x = np.zeros((K, n))
    if K == 0:
        return x
    x[0] = x0
    for k in range(1, K):
        for i in range(n):
            acc = bu[k - 1, i]
            for j in range(n):
                acc += A[i, j] * x[k - 1, j]
            x[k, i] = acc
    return x


def estimate_x0(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, u: np.ndarray,
                y: np.ndarray) -> np.ndarray:
    """Initial state minimising the simulation error of one trial (as MATLAB ``compare`` with
    ``InitialCondition='estimate'``).

    Parameters
    ----------
    u : ndarray, shape (K, m)
    y : ndarray, shape (K, p)

    Returns
    -------
    ndarray, shape (n,)
    """
    y = np.asarray(y, dtype=float)
    y = y[:, None] if y.ndim == 1 else y
    forced = simulate(A, B, C, D, u)
    free = _free_response(A, C, y.shape[0]).reshape(-1, A.shape[0])
    return sla.lstsq(free, (y - forced).reshape(-1), check_finite=False)[0]


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> np.ndarray:
    """MATLAB ``compare`` fit per output: ``100 (1 - ||y - yhat|| / ||y - mean(y)||)``.

    Parameters
    ----------
    y, yhat : ndarray, shape (K, p)

    Returns
    -------
    ndarray, shape (p,)
        Percent; NaN for an output that is constant (its denominator is zero).
    """
    y = np.asarray(y, dtype=float)
    yhat = np.asarray(yhat, dtype=float)
    y = y[:, None] if y.ndim == 1 else y
    yhat = yhat[:, None] if yhat.ndim == 1 else yhat
    num = np.linalg.norm(y - yhat, axis=0)
    den = np.linalg.norm(y - y.mean(axis=0), axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, 100.0 * (1.0 - num / den), np.nan)


# ---------------------------------------------------------------- refinement

def refine_model(result: SubspaceResult, us: Sequence[np.ndarray], ys: Sequence[np.ndarray],
           max_nfev: int | None = None) -> SubspaceResult:
    """Prediction-error refinement of a model on the multi-trial simulation error.

    ``scipy.optimize.least_squares`` (Levenberg-Marquardt) over ``(A, C)``; at every step
    ``B``, ``D`` and each trial's ``x0`` are the linear least-squares optimum
    (:func:`solve_b_x0`, variable projection), so the result minimises the simulation error over
    all of ``(A, B, C, D, x0_i)``. No stability constraint. The data are scaled by their RMS
    as in :func:`identify`; ``us``, ``ys`` must be the trials ``result`` was identified from.

    Parameters
    ----------
    max_nfev : int, optional
        Residual evaluations allowed (default ``20 * (n^2 + n p + 1)``).

    Returns
    -------
    SubspaceResult
        With ``refined=True``; kept unchanged (but ``refined=True``) if refinement did not
        lower the cost.
    """
    us, ys = check_trials(us, ys)
    su, sy = _rms(us), _rms(ys)
    us_s = [u / su for u in us]
    ys_s = [y / sy for y in ys]
    feedthrough = bool(np.any(result.D != 0))
    n, p = result.order, ys[0].shape[1]
    a0, c0 = result.A, result.C / sy[:, None]

    def unpack(theta):
        return theta[: n * n].reshape(n, n), theta[n * n:].reshape(p, n)

    size = sum(y.size for y in ys_s)

    def residual(theta):
        # a step to a wildly unstable A overflows: a huge finite cost makes LM step back
        with np.errstate(all="ignore"):
            try:
                res = solve_b_x0(*unpack(theta), us_s, ys_s, feedthrough)[3]
            except (LimError, np.linalg.LinAlgError):
                return np.full(size, 1e6)
        return res if np.all(np.isfinite(res)) else np.full(size, 1e6)

    theta0 = np.concatenate([a0.ravel(), c0.ravel()])
    sol = least_squares(residual, theta0, method="lm",
                        max_nfev=max_nfev or 20 * (theta0.size + 1))
    A, C = unpack(sol.x)
    B, D, x0, res = solve_b_x0(A, C, us_s, ys_s, feedthrough)
    cost = float(res @ res)
    if not np.isfinite(cost) or cost >= result.cost:
        return _replace(result, refined=True)
    return _replace(result, A=A, B=B / su[None, :], C=C * sy[:, None],
                    D=D * sy[:, None] / su[None, :], x0=x0, refined=True, cost=cost)


def _replace(result: SubspaceResult, **changes) -> SubspaceResult:
    return SubspaceResult(**{**vars(result), **changes})


# ---------------------------------------------------------------- the whole identification

def _rms(arrays: Sequence[np.ndarray]) -> np.ndarray:
    total = sum(np.sum(a * a, axis=0) for a in arrays)
    count = sum(a.shape[0] for a in arrays)
    rms = np.sqrt(total / count)
    return np.where(rms > 0, rms, 1.0)


def identify(us: Sequence[np.ndarray], ys: Sequence[np.ndarray], order: int | None = None,
             horizon: int = 20, method: str = "moesp", order_rule: str = "gap",
             snr: float = 20.0, feedthrough: bool = False, refine: bool = False,
             max_nfev: int | None = None, factorisation: str = "gram") -> SubspaceResult:
    """Identify one state-space model from several trials.

    Parameters
    ----------
    us : sequence of ndarray, each shape (K_i, m)
        Input deviations from the operating point of each trial.
    ys : sequence of ndarray, each shape (K_i, p)
        Output deviations of each trial, same sample time; integrating outputs welcome.
    order : int, optional
        Model order; automatic (:func:`select_order`) when omitted.
    horizon : int
        Block rows of the past and future Hankel matrices; the maximum order is
        ``(horizon - 1) * p`` and each trial gives ``K_i - 2 horizon + 1`` columns.
    method : {"moesp", "n4sid", "cva"}
    order_rule : {"gap", "floor"}
        Rule of the automatic order (see :func:`select_order`).
    snr : float
        Factor above the noise floor for the ``"floor"`` rule.
    feedthrough : bool
        Estimate ``D`` (default: ``D = 0``).
    refine : bool
        Run the prediction-error refinement on the multi-trial simulation error.
    max_nfev : int, optional
        Evaluation budget of the refinement.
    factorisation : {"gram", "qr"}
        How the stacked data are factorised (see :func:`data_r_factor`).

    Raises
    ------
    BadInput
        Bad shapes or values, too little data for the horizon, order above the maximum.
    """
    us, ys = check_trials(us, ys)
    m, p = us[0].shape[1], ys[0].shape[1]
    lengths = [u.shape[0] for u in us]
    _check_design(lengths, m, p, horizon, order)
    su, sy = _rms(us), _rms(ys)
    us_s = [u / su for u in us]
    ys_s = [y / sy for y in ys]

    r = data_r_factor(us_s, ys_s, horizon, factorisation)
    U, sv, w1_inv = observability(r, horizon, m, p, method)
    nmax = max_order(horizon, p)
    if order is None:
        order, reason = select_order(sv, nmax, order_rule, snr)
    else:
        reason = f"manual order {order} (max order {nmax})"
    gamma = U[:, :order] * np.sqrt(sv[:order])
    if w1_inv is not None:
        gamma = w1_inv @ gamma
    A, C = a_c_from_observability(gamma, p)
    B, D, x0, res = solve_b_x0(A, C, us_s, ys_s, feedthrough)
    if not np.all(np.isfinite(res)):
        raise LimError(f"identification diverged (order {order}, horizon {horizon}): the "
                       "simulation error is not finite; try a lower order")
    result = SubspaceResult(A=A, B=B / su[None, :], C=C * sy[:, None],
                            D=D * sy[:, None] / su[None, :], x0=x0, order=int(order),
                            order_reason=reason, singular_values=sv, max_order=nmax,
                            horizon=int(horizon), method=method, refined=False,
                            cost=float(res @ res))
    return refine_model(result, us, ys, max_nfev) if refine else result
