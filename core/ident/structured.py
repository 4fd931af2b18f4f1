"""Structured identification: stable rate dynamics with the ship's integrators appended exactly.

Model (discrete, sample time ``ts``), for ``p`` integrating outputs ``y = z`` and ``m`` inputs::

    z[k+1]  = J z[k] + Cr xr[k] + Dr u[k]          (p integrator states, y[k] = z[k])
    xr[k+1] = Ar xr[k] + Br u[k]                   (stable rate dynamics, order nr * m)

``J`` is unit upper triangular and known (:class:`Kinematics`, from the plant's declared
coupling between outputs): its eigenvalues are exactly 1. For the built-in ship, channel n:
``z = dx``, ``J = [1]`` (dx integrates the speed deviation); channel delta: ``z = [dy, dpsi]``,
``J = [[1, ts u0 pi/180], [0, 1]]``: dpsi [deg] integrates the yaw rate and dy [m] integrates
the sway speed plus ``u0 sin(dpsi) ~ u0 dpsi pi/180``. The rate part
``H(q) = Cr (qI - Ar)^-1 Br + Dr`` is the transfer from the input to the one-step increments
``z[k+1] - J z[k]``; the full state is ``[z; xr]`` with ``A = [[J, Cr], [0, Ar]]``
(block upper triangular, so its eigenvalues are those of ``J`` (exactly 1) and of ``Ar``).

Parametrisation of ``Ar`` (guaranteed stability): block diagonal, one block per pole pair, each
the companion form of ``q^2 + a1 q + a2`` with ``a2 = rho^2 s``, ``a1 = rho d (1 + s)`` and the
box ``-1 <= s, d <= 1``: the box maps onto the stability triangle of the polynomial scaled by
``rho`` (Jury), so every pole of a block has modulus ``<= rho`` (real or complex pair). An odd
order adds one real pole ``p`` in ``[p_min, rho]``. ``rho = 0.995`` by default (time constants up
to 200 s at ts = 1 s). The bounds are enforced by ``scipy.optimize.least_squares`` (method
"trf"), so the stability margin holds by construction. With several inputs (the ``"pair"`` input
map) each input drives its own copy of the blocks (same poles, own gains).

Given the pole parameters, the outputs are linear in ``(Cr, Dr)`` (``Br`` is fixed to the
companion input ``[1, 0]`` / ``1``), so estimation is a separable least-squares problem
(variable projection): the residual is the multi-trial simulation error from rest (x0 = 0,
trials never concatenated), each output weighted by the inverse of its pooled centred RMS, with
``(Cr, Dr)`` eliminated by linear least squares at every evaluation.

Trials that do not start at rest (measured trials whose first samples show motion) get their
initial rate state estimated: each such trial has a virtual input, an impulse at its first
sample, driving its own copy of the rate blocks, whose gains are that trial's initial state
(linear, so it stays one separable problem); every other trial starts from ``x0 = 0``.

Estimation steps (:func:`fit_structured`):

1. rate data ``w[k] = y[k+1] - J y[k]`` per trial; subspace MOESP
   (``lim.core.ident.subspace``, horizon 10) of order ``nr`` with feedthrough from ``u`` to ``w``
   gives initial poles, projected into the admissible set (a fixed spread of time constants,
   2-60 s, when MOESP fails, or as a second start with ``starts="both"``: the lower cost wins);
2. bounded variable-projection least squares (``least_squares``, "trf", Kaufman's analytic
   Jacobian) on the simulation error from rest;
3. optionally (``drift=True``) a constant increment per trial and output is estimated and
   eliminated (current, mean wind);
4. optionally (``highpass_s``) the simulation error is weighted by a first-order high-pass
   ``L(s) = T s / (T s + 1)`` (``scipy.signal.butter``, order 1, corner ``1 / (2 pi T)``):
   the residual is ``L (y - y_model)``, both simulated from rest, so the model is fitted to
   ``L y`` from ``L u`` (prefiltering input and output with the same filter keeps the
   deterministic part unbiased for a linear model from rest). A prediction-error criterion
   with a noise model ``H ~ 1 / L``: an integrating output (a position) accumulates a slow
   disturbance (a gust's force, a reference speed off by millimetres a second) into a
   random-walk error that dominates the plain simulation error; the high-pass weights it
   down where the input does not excite (periods above ``2 pi T``) without a nuisance per
   trial, so the low-frequency gains keep the information of the trials' run-in reference.

Order (:func:`identify_channel`): rate orders ``nr`` in ``orders`` are estimated on an inner
estimation set and scored by the worst-output k-step-ahead prediction fit (default 60 s,
moving-horizon observer of :mod:`model_checks`) on an inner hold-out set taken from the
estimation trials (every ``inner_every``-th), by forward selection: the order grows while the
next one raises the score by more than ``order_tol`` percentage points; the last order that did
is re-estimated on all estimation trials (warm start). The reason string lists the scores.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from scipy.optimize import least_squares
from scipy.signal import butter, lfilter

from lim.core.base.errors import BadInput, LimError
from lim.core.ident import subspace
from lim.core.ident.checks import kstep_fit, pooled_centred_rms

RHO = 0.995
"""Largest pole modulus of the rate dynamics (time constant 200 s at ts = 1 s)."""

P_MIN = 0.0
"""Smallest real pole of a single real block (negative real poles have no continuous form)."""


# ---------------------------------------------------------------- kinematics

@dataclass(frozen=True)
class Kinematics:
    """The known integrators: ``z[k+1] = J z[k] + (rate increments)``, ``y = z``.

    Attributes
    ----------
    J : ndarray, shape (p, p)
        Unit upper triangular.
    output_names : tuple of str
    """

    J: np.ndarray
    output_names: tuple[str, ...]

    def __post_init__(self) -> None:
        J = np.atleast_2d(np.asarray(self.J, dtype=float))
        p = J.shape[0]
        if J.shape != (p, p) or not np.allclose(np.diag(J), 1.0, rtol=0, atol=0) \
                or np.any(np.tril(J, -1) != 0):
            raise BadInput(f"J must be unit upper triangular, got {J.tolist()}",
                           param="kinematics")
        if len(self.output_names) != p:
            raise BadInput(f"{p} integrators but {len(self.output_names)} output names",
                           param="kinematics")
        object.__setattr__(self, "J", J)

    @property
    def p(self) -> int:
        return self.J.shape[0]

    @classmethod
    def of(cls, outputs: Sequence[str], coupling: Sequence[tuple[str, str, float]],
           ts_s: float) -> Kinematics:
        """The integrators of ``outputs`` and their known coupling, at sample time ``ts_s``.

        ``coupling`` holds ``(source, target, gain)``: ``d(target)/dt`` gains
        ``gain * source`` (:attr:`lim.core.plant.info.PlantInfo.coupling`); only pairs among
        ``outputs`` count. ``J = expm(N ts)`` of the nilpotent coupling matrix ``N``: the
        exact zero-order-hold discretisation.

        Raises
        ------
        BadInput
            The coupling runs against the outputs' order (``J`` would not be upper
            triangular: list the outputs so that each target comes before its source).
        """
        if not (np.isfinite(ts_s) and ts_s > 0):
            raise BadInput(f"must be a finite number > 0, got {ts_s!r}", param="ts_s",
                           value=ts_s)
        outputs = tuple(outputs)
        N = np.zeros((len(outputs), len(outputs)))
        for src, dst, gain in coupling:
            if src in outputs and dst in outputs:
                N[outputs.index(dst), outputs.index(src)] += float(gain)
        if np.any(np.tril(N) != 0):
            raise BadInput(f"coupling {list(coupling)} runs against the output order "
                           f"{list(outputs)}", param="coupling", value=list(coupling))
        return cls(sla.expm(N * ts_s), outputs)

    def increments(self, y: np.ndarray) -> np.ndarray:
        """``w[k] = y[k+1] - J y[k]``, shape (K-1, p), for ``y`` (K, p)."""
        return y[1:] - y[:-1] @ self.J.T


# ---------------------------------------------------------------- the stable rate part

#: Highest rate order: the initial poles come from a MOESP model with horizon 10, and a ship's
#: rate dynamics need 1-3 poles per input (the scan tries 1-5).
MAX_RATE_ORDER = 8

@dataclass(frozen=True)
class RateStructure:
    """Order and bounds of the stable rate dynamics.

    Attributes
    ----------
    order : int
        Poles of the rate part ``nr`` (per input copy).
    rho : float
        Largest pole modulus.
    p_min : float
        Smallest real pole of the odd real block.
    """

    order: int
    rho: float = RHO
    p_min: float = P_MIN

    def __post_init__(self) -> None:
        if int(self.order) != self.order or not 1 <= self.order <= MAX_RATE_ORDER:
            raise BadInput(f"the rate order must be a whole number from 1 to "
                           f"{MAX_RATE_ORDER}, got {self.order!r}", param="order",
                           value=self.order)
        if not 0 < self.rho < 1:
            raise BadInput(f"must be within (0, 1), got {self.rho!r}", param="rho",
                           value=self.rho)
        if not -self.rho <= self.p_min < self.rho:
            raise BadInput(f"must be within [-rho, rho), got {self.p_min!r}", param="p_min",
                           value=self.p_min)

    @property
    def pairs(self) -> int:
        return self.order // 2

    @property
    def has_real(self) -> bool:
        return self.order % 2 == 1

    @property
    def n_params(self) -> int:
        return 2 * self.pairs + (1 if self.has_real else 0)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = [-1.0, -1.0] * self.pairs + ([self.p_min] if self.has_real else [])
        hi = [1.0, 1.0] * self.pairs + ([self.rho] if self.has_real else [])
        return np.array(lo), np.array(hi)

    # -- parameters <-> polynomials
    def polynomials(self, theta: np.ndarray) -> list[np.ndarray]:
        """Denominators ``[1, a1, a2]`` (pairs) and ``[1, -p]`` (real) of the blocks."""
        out = []
        r = self.rho
        for i in range(self.pairs):
            s, d = theta[2 * i], theta[2 * i + 1]
            out.append(np.array([1.0, r * d * (1.0 + s), r * r * s]))
        if self.has_real:
            out.append(np.array([1.0, -theta[-1]]))
        return out

    def from_poles(self, poles: np.ndarray) -> np.ndarray:
        """Parameters whose blocks have these poles (projected into the admissible set).

        Complex pairs form blocks; real poles are paired largest first; an odd one left is
        the real block. Moduli are clipped to ``0.999 rho``.
        """
        poles = np.asarray(poles, dtype=complex)
        if poles.size != self.order:
            raise BadInput(f"{poles.size} poles for order {self.order}", param="poles")
        lim = 0.999 * self.rho
        mod = np.abs(poles)
        poles = np.where(mod > lim, poles / np.maximum(mod, 1e-300) * lim, poles)
        cplx = poles[poles.imag > 1e-9]
        real = np.sort(poles[np.abs(poles.imag) <= 1e-9].real)[::-1]
        blocks = [np.array([-2.0 * c.real, abs(c) ** 2]) for c in cplx]
        real_left = list(real)
        single = None
        if self.has_real:
            # the real block takes the largest real pole (slowest mode: surge)
            if real_left:
                single = max(real_left[0], self.p_min + 1e-6)
                real_left = real_left[1:]
            else:  # cannot happen for a real matrix of odd order; keep a default
                single = 0.5
        while len(real_left) >= 2:
            a, b = real_left[0], real_left[1]
            real_left = real_left[2:]
            blocks.append(np.array([-(a + b), a * b]))
        if real_left:  # one real pole left over with an even order: pair it with 0
            blocks.append(np.array([-real_left[0], 0.0]))
        theta = []
        r = self.rho
        for a1, a2 in blocks[: self.pairs]:
            s = float(np.clip(a2 / (r * r), -1.0, 1.0))
            d = float(np.clip(a1 / (r * (1.0 + s)), -1.0, 1.0)) if 1.0 + s > 1e-12 else 0.0
            theta += [s, d]
        while len(theta) < 2 * self.pairs:
            theta += [0.25, -0.5]
        if self.has_real:
            assert single is not None  # set above whenever has_real
            theta.append(float(np.clip(single, self.p_min, self.rho)))
        return np.array(theta)

    def default_start(self) -> np.ndarray:
        """Real poles with time constants spread from 2 s to 60 s (at ts = 1 s)."""
        taus = np.geomspace(60.0, 2.0, self.order)
        return self.from_poles(np.exp(-1.0 / taus))

    def poles(self, theta: np.ndarray) -> np.ndarray:
        return np.concatenate([np.roots(a) for a in self.polynomials(theta)])

    # -- state-space of the blocks
    def matrices(self, theta: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
        """``Ar`` (order m, order m) and ``Br`` (order m, m): one copy of the blocks per input."""
        blocks, bcols = [], []
        for a in self.polynomials(theta):
            if a.size == 3:
                blocks.append(np.array([[-a[1], -a[2]], [1.0, 0.0]]))
                bcols.append(np.array([1.0, 0.0]))
            else:
                blocks.append(np.array([[-a[1]]]))
                bcols.append(np.array([1.0]))
        a1 = sla.block_diag(*blocks)
        b1 = np.concatenate(bcols)[:, None]
        return np.kron(np.eye(m), a1), np.kron(np.eye(m), b1)

    def states(self, theta: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Rate states ``xr[k]`` from rest for a batch of trials.

        Parameters
        ----------
        u : ndarray, shape (T, K, m)

        Returns
        -------
        ndarray, shape (T, K, order * m)
            Ordered as :meth:`matrices` (input copy, then block, then state in the block).
        """
        T, K, m = u.shape
        cols = []
        for j in range(m):
            uj = u[:, :, j]
            for a in self.polynomials(theta):
                x1 = lfilter([0.0, 1.0], a, uj, axis=1)  # x1[k+1] = -a1 x1 - a2 x2 + u
                cols.append(x1)
                if a.size == 3:
                    x2 = np.zeros_like(x1)
                    x2[:, 1:] = x1[:, :-1]
                    cols.append(x2)
        return np.stack(cols, axis=2)

    def state_derivatives(self, theta: np.ndarray, u: np.ndarray) -> list[np.ndarray]:
        """Derivatives of the rate states with respect to each pole parameter.

        Parameters
        ----------
        u : ndarray, shape (T, K, m)

        Returns
        -------
        list of ndarray, one per parameter, each shape (T, K, order * m)
            ``d xr / d theta_i`` (zero outside the parameter's block).
        """
        T, K, m = u.shape
        polys = self.polynomials(theta)
        sizes = [a.size - 1 for a in polys]
        per_copy = sum(sizes)
        r = self.rho
        out = []
        for b, a in enumerate(polys):
            off = sum(sizes[:b])
            if a.size == 3:
                s_, d_ = theta[2 * b], theta[2 * b + 1]
                ds = np.zeros((T, K, per_copy * m))
                dd = np.zeros((T, K, per_copy * m))
                for j in range(m):
                    x1 = lfilter([0.0, 1.0], a, u[:, :, j], axis=1)
                    d1 = -lfilter([0.0, 1.0], a, x1, axis=1)  # d x1 / d a1
                    d2 = np.zeros_like(d1)
                    d2[:, 1:] = d1[:, :-1]                     # d x1 / d a2
                    gs = r * d_ * d1 + r * r * d2              # chain: a1(s, d), a2(s)
                    gd = r * (1.0 + s_) * d1
                    c = j * per_copy + off
                    ds[:, :, c] = gs
                    ds[:, 1:, c + 1] = gs[:, :-1]
                    dd[:, :, c] = gd
                    dd[:, 1:, c + 1] = gd[:, :-1]
                out += [ds, dd]
            else:
                dp = np.zeros((T, K, per_copy * m))
                for j in range(m):
                    x = lfilter([0.0, 1.0], a, u[:, :, j], axis=1)
                    dp[:, :, j * per_copy + off] = lfilter([0.0, 1.0], a, x, axis=1)
                out.append(dp)
        return out


# ---------------------------------------------------------------- the model

@dataclass
class StructuredModel:
    """A channel model with exact integrators and stable rate dynamics.

    Attributes
    ----------
    A, B, C, D : ndarray, shapes (n, n), (n, m), (p, n), (p, m)
        ``x = [z; xr]``, ``y = z`` (``D = 0``).
    ts_s : float
    kinematics : Kinematics
    rate : RateStructure
    theta : ndarray
        Pole parameters (see :class:`RateStructure`).
    gains : ndarray, shape (p, order m + m)
        ``[Cr Dr]`` rows per output.
    order_reason : str
    cost : float
        Weighted sum of squared simulation errors on the estimation trials.
    timings : dict
        Seconds spent: ``subspace``, ``refinement`` (and ``order_selection``).
    info : dict
        Order scan, starts, optimiser status.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    ts_s: float
    kinematics: Kinematics
    rate: RateStructure
    theta: np.ndarray
    gains: np.ndarray
    order_reason: str = ""
    cost: float = float("nan")
    timings: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    @property
    def order(self) -> int:
        return int(self.A.shape[0])

    def simulate(self, u: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
        """Outputs (K, p) for inputs ``u`` (K, m), from ``x0`` (zero: rest)."""
        return subspace.simulate(self.A, self.B, self.C, self.D, u, x0)


def assemble(kin: Kinematics, rate: RateStructure, theta: np.ndarray, gains: np.ndarray,
             m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Full ``(A, B, C, D)`` of the structured model.

    Parameters
    ----------
    gains : ndarray, shape (p, order m + m)
        Per output: ``Cr`` row (rate-state gains) then ``Dr`` row (input gains).
    """
    p = kin.p
    Ar, Br = rate.matrices(theta, m)
    nr = Ar.shape[0]
    Cr, Dr = gains[:, :nr], gains[:, nr:]
    A = np.zeros((p + nr, p + nr))
    A[:p, :p] = kin.J
    A[:p, p:] = Cr
    A[p:, p:] = Ar
    B = np.vstack([Dr, Br])
    C = np.hstack([np.eye(p), np.zeros((p, nr))])
    return A, B, C, np.zeros((p, m))


# ---------------------------------------------------------------- separable least squares

def _repeated_sums(s: np.ndarray, times: int) -> list[np.ndarray]:
    """``[S^(1) s, ..., S^(times) s]`` with ``S^(1) s[k] = sum_{j<k} s[j]`` along axis 1."""
    out = []
    cur = s
    for _ in range(times):
        nxt = np.zeros_like(cur)
        np.cumsum(cur[:, :-1], axis=1, out=nxt[:, 1:])
        out.append(nxt)
        cur = nxt
    return out


class _Problem:
    """Multi-trial data of one channel, padded to a common length with a mask.

    With ``drift=True`` every trial has its own unknown constant increment per output (a
    constant speed of the water or a constant turn rate: current, mean wind), eliminated by
    projecting each trial's weighted data on the orthogonal complement of the integrators'
    response to constant increments (the same for all trials of one length).

    With ``prefilter = (b, a)`` (a causal filter's coefficients) the data and every response
    are filtered along time from rest before masking, so the residual is the filtered
    simulation error (module docstring, step 4).
    """

    # the last :meth:`solve`'s gains and residual, kept for its next call and the Jacobian
    _g: np.ndarray
    _res: np.ndarray

    def __init__(self, us: Sequence[np.ndarray], ys: Sequence[np.ndarray], kin: Kinematics,
                 weights: np.ndarray | None = None, drift: bool = False,
                 prefilter: tuple[np.ndarray, np.ndarray] | None = None):
        us, ys = subspace.check_trials(us, ys)
        if ys[0].shape[1] != kin.p:
            raise BadInput(f"{ys[0].shape[1]} columns, the kinematics has {kin.p} integrators",
                           param="ys")
        lengths = np.array([u.shape[0] for u in us])
        K = int(lengths.max())
        T, m, p = len(us), us[0].shape[1], kin.p
        self.u = np.zeros((T, K, m))
        self.y = np.zeros((T, K, p))
        self.mask = np.zeros((T, K), dtype=bool)
        for i, (u, y) in enumerate(zip(us, ys, strict=True)):
            self.u[i, : len(u)] = u
            self.y[i, : len(y)] = y
            self.mask[i, : len(u)] = True
        self.kin, self.T, self.K, self.m, self.p = kin, T, K, m, p
        self.full = bool(self.mask.all())  # equal lengths: no masking copies
        if weights is None:
            weights = 1.0 / pooled_centred_rms(ys)
        self.w = np.asarray(weights, dtype=float)
        # powers of the nilpotent part N = J - I: N^i for i < p
        N = kin.J - np.eye(p)
        self.npow = [np.linalg.matrix_power(N, i) for i in range(p)]
        self.prefilter = prefilter
        self.drift = bool(drift)
        if self.drift:
            if not self.full:
                raise BadInput("per-trial drift needs trials of equal length", param="drift")
            ones = np.zeros((p, K, p))
            for o in range(p):
                ones[o, :, o] = 1.0
            resp = self._integrate(ones).reshape(p, K * p).T  # (K p, p), weighted
            self.q_drift = np.linalg.qr(resp)[0]
        self.yw = self._project(self._filter(self.y * self.w)[self.mask])  # (rows, p)

    def _filter(self, x: np.ndarray) -> np.ndarray:
        """The prefilter along time (axis 1) of x (T, K, ...), from rest; x without one."""
        if self.prefilter is None:
            return x
        return lfilter(self.prefilter[0], self.prefilter[1], x, axis=1)

    def _project(self, x: np.ndarray) -> np.ndarray:
        """Remove each trial's drift directions from x of shape (rows, p[, c])."""
        if not self.drift:
            return x
        shape = x.shape
        xt = x.reshape(self.T, self.K * self.p, -1)
        xt = xt - self.q_drift @ np.einsum("kd,tkc->tdc", self.q_drift, xt)
        return xt.reshape(shape)

    def regressors(self, rate: RateStructure, theta: np.ndarray) -> np.ndarray:
        """Phi (rows, p, p * q): weighted output response to each gain, q = order m + m."""
        xr = rate.states(theta, self.u)
        s = np.concatenate([xr, self.u], axis=2)  # (T, K, q)
        q = s.shape[2]
        sums = _repeated_sums(s, self.p)  # S^(i+1) s, i = 0..p-1
        zero = None
        rows_out = []
        for o_out in range(self.p):
            blocks = []
            for o_in in range(self.p):
                acc = None
                for i in range(self.p):
                    c = self.npow[i][o_out, o_in]
                    if c != 0.0:
                        term = sums[i] if c == 1.0 else c * sums[i]
                        acc = term if acc is None else acc + term
                if acc is None:
                    if zero is None:
                        zero = np.zeros_like(s)
                    acc = zero
                blocks.append(acc)
            rows_out.append(np.concatenate(blocks, axis=2) * self.w[o_out])
        phi = self._filter(np.stack(rows_out, axis=2))  # (T, K, p, p q)
        phi = phi.reshape(-1, self.p, self.p * q) if self.full else phi[self.mask]
        return self._project(phi)

    def _integrate(self, w: np.ndarray) -> np.ndarray:
        """Weighted, masked response (rows, p) of the integrators to increments w (T, K, p)."""
        sums = _repeated_sums(w, self.p)
        z = np.zeros_like(w)
        for i in range(self.p):
            z += sums[i] @ self.npow[i].T
        z *= self.w
        z = self._filter(z)
        return z.reshape(-1, self.p) if self.full else z[self.mask]

    def solve(self, rate: RateStructure, theta: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
        """Gains (p, q) and weighted residual (rows * p,) at the linear optimum."""
        key = (rate, np.asarray(theta, dtype=float).tobytes())
        if getattr(self, "_key", None) == key:
            return self._g, self._res
        phi = self.regressors(rate, theta)
        rows, p, nl = phi.shape
        a = phi.reshape(rows * p, nl)
        b = self.yw.reshape(-1)
        # normal equations with column scaling (the Gram matrix is small: nl x nl)
        scale = np.sqrt(np.einsum("ij,ij->j", a, a))
        scale = np.where(scale > 0, scale, 1.0)
        an = a / scale
        gram = an.T @ an
        gram[np.diag_indices_from(gram)] += 1e-12 * max(1.0, float(np.trace(gram)))
        cho = sla.cho_factor(gram, check_finite=False)
        gn = sla.cho_solve(cho, an.T @ b, check_finite=False)
        res = b - an @ gn
        g = (gn / scale).reshape(p, nl // p)
        self._key, self._g, self._res, self._an, self._cho = key, g, res, an, cho
        return g, res

    def jacobian(self, rate: RateStructure, theta: np.ndarray) -> np.ndarray:
        """Kaufman's variable-projection Jacobian of the residual, shape (rows * p, n_params):
        ``-(I - P) (d Phi / d theta_i) g`` with ``P`` the projection on the regressors."""
        g, _ = self.solve(rate, theta)
        an, cho = self._an, self._cho
        nr = g.shape[1] - self.m
        cols = []
        for dx in rate.state_derivatives(theta, self.u):
            w = dx @ g[:, :nr].T  # (T, K, p): increments' derivative
            v = self._project(self._integrate(w)).reshape(-1)
            v = v - an @ sla.cho_solve(cho, an.T @ v, check_finite=False)
            cols.append(-v)
        return np.column_stack(cols)


def initial_poles(us: Sequence[np.ndarray], ys: Sequence[np.ndarray], kin: Kinematics,
                  order: int, horizon: int = 10) -> np.ndarray:
    """Poles of a MOESP model of order ``order`` from the inputs to the increments
    ``w[k] = y[k+1] - J y[k]`` (feedthrough on, initial states estimated)."""
    uw = [u[:-1] for u in us]
    ww = [kin.increments(y) for y in ys]
    res = subspace.identify(uw, ww, order=order, horizon=horizon, feedthrough=True)
    return np.linalg.eigvals(res.A)


def _with_initial_states(us: list[np.ndarray], at_rest: Sequence[bool] | None
                         ) -> tuple[list[np.ndarray], list[int]]:
    """Inputs with two virtual impulse inputs (samples 0 and 1) per trial not at rest."""
    if at_rest is None or all(at_rest):
        return us, []
    if len(at_rest) != len(us):
        raise BadInput(f"{len(at_rest)} flags for {len(us)} trials", param="at_rest")
    moving = [i for i, r in enumerate(at_rest) if not r]
    out = []
    for i, u in enumerate(us):
        extra = np.zeros((len(u), 2 * len(moving)))
        if i in moving:
            j = moving.index(i)
            extra[0, 2 * j] = 1.0
            if len(u) > 1:
                extra[1, 2 * j + 1] = 1.0
        out.append(np.hstack([u, extra]))
    return out, moving


def highpass(highpass_s: float, ts_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The first-order high-pass prefilter of time constant ``highpass_s`` at sample time
    ``ts_s``: ``scipy.signal.butter`` (order 1, corner ``1 / (2 pi highpass_s)`` Hz).

    Returns
    -------
    (b, a) : tuple of ndarray
        Numerator and denominator in ``q^-1`` (``scipy.signal.lfilter``).

    Raises
    ------
    BadInput
        ``highpass_s`` not a finite number of at least two samples.
    """
    if not (isinstance(highpass_s, int | float) and np.isfinite(highpass_s)
            and highpass_s >= 2.0 * ts_s):
        raise BadInput(f"must be a finite time constant of at least two samples "
                       f"({2.0 * ts_s:g} s), got {highpass_s!r}", param="highpass_s",
                       value=highpass_s)
    b, a = butter(1, 1.0 / (2.0 * np.pi * float(highpass_s)), btype="highpass",
                  fs=1.0 / float(ts_s))
    return np.asarray(b, dtype=float), np.asarray(a, dtype=float)


def fit_structured(us: Sequence[np.ndarray], ys: Sequence[np.ndarray], kin: Kinematics,
                   order: int, ts_s: float = 1.0, rho: float = RHO, starts: str = "auto",
                   theta0: np.ndarray | None = None, max_nfev: int = 200,
                   weights: np.ndarray | None = None, drift: bool = False,
                   at_rest: Sequence[bool] | None = None,
                   highpass_s: float | None = None) -> StructuredModel:
    """Estimate a structured model of a given rate order from trials that start at rest.

    Parameters
    ----------
    us : sequence of ndarray, each (K_i, m)
        Inputs (after the input map) at the sample time ``ts_s``.
    ys : sequence of ndarray, each (K_i, p)
        Integrating outputs (``kin.output_names``), zero at the first sample (rest).
    kin : Kinematics
    order : int
        Rate order ``nr`` (poles per input copy).
    rho : float
        Largest pole modulus of the rate part.
    starts : {"auto", "both", "subspace", "default"}
        Initial poles: MOESP on the increments, a fixed spread, or both (best cost wins);
        ``"auto"`` (default): MOESP, the fixed spread only when MOESP fails.
    theta0 : ndarray, optional
        A warm start (replaces ``starts``).
    max_nfev : int
        Budget of residual evaluations per start.
    weights : ndarray, shape (p,), optional
        Output weights of the cost (default: inverse pooled centred RMS).
    drift : bool
        Estimate (and eliminate) a constant increment per trial and output: a current or a
        mean wind that makes positions drift at a constant rate (trials of equal length).
    at_rest : sequence of bool, optional
        Per trial: starts at rest (``x0 = 0``, the default for every trial) or not (its
        initial rate state is estimated, see the module docstring).
    highpass_s : float, optional
        Time constant [s] of the high-pass the simulation error is weighted by (module
        docstring, step 4; :func:`highpass`); default none.

    Returns
    -------
    StructuredModel
    """
    if starts not in ("auto", "both", "subspace", "default"):
        raise BadInput(f"expected auto, both, subspace or default, got {starts!r}",
                       param="starts", value=starts)
    rate = RateStructure(order, rho)
    us, ys = subspace.check_trials(us, ys)
    m = us[0].shape[1]
    real_us = us
    us, moving = _with_initial_states(list(us), at_rest)
    prefilter = None if highpass_s is None else highpass(highpass_s, ts_s)
    prob = _Problem(us, ys, kin, weights, drift, prefilter)
    t0 = time.perf_counter()
    inits = []
    if theta0 is not None:
        inits.append(("warm", np.asarray(theta0, dtype=float)))
    else:
        if starts in ("auto", "both", "subspace"):
            try:
                poles = initial_poles(real_us, ys, kin, order)
                inits.append(("subspace", rate.from_poles(poles)))
            except (LimError, BadInput, np.linalg.LinAlgError):
                pass
        if starts in ("both", "default") or not inits:
            inits.append(("default", rate.default_start()))
    t_sub = time.perf_counter() - t0
    lo, hi = rate.bounds()
    best: tuple[float, np.ndarray, str] | None = None
    tried = []
    t1 = time.perf_counter()
    for name, th in inits:
        th = np.clip(th, lo, hi)

        def fun(x):
            return prob.solve(rate, x)[1]

        def jac(x):
            return prob.jacobian(rate, x)

        sol = least_squares(fun, th, jac=jac, bounds=(lo, hi), method="trf", x_scale=1.0,
                            max_nfev=max_nfev, xtol=1e-8, ftol=1e-8)
        cost = float(sol.fun @ sol.fun)
        tried.append({"start": name, "cost": cost, "nfev": int(sol.nfev),
                      "status": int(sol.status)})
        if best is None or cost < best[0]:
            best = (cost, sol.x, name)
    t_ref = time.perf_counter() - t1
    assert best is not None  # inits is never empty (the default start at the least)
    cost, theta, start = best
    gains, _ = prob.solve(rate, theta)
    if moving:  # keep the real inputs' gains; the virtual ones are the trials' x0
        nr, m_all = rate.order, prob.m
        gains = np.hstack([gains[:, :nr * m], gains[:, nr * m_all:nr * m_all + m]])
    A, B, C, D = assemble(kin, rate, theta, gains, m)
    return StructuredModel(A, B, C, D, ts_s, kin, rate, theta, gains,
                           order_reason=f"manual rate order {order}", cost=cost,
                           timings={"subspace": t_sub, "refinement": t_ref},
                           info={"starts": tried, "chosen_start": start,
                                 "rate_poles": rate.poles(theta).tolist(),
                                 "x0_estimated_trials": moving})


# ---------------------------------------------------------------- order by k-step prediction

def identify_channel(us: Sequence[np.ndarray], ys: Sequence[np.ndarray], kin: Kinematics,
                     ts_s: float = 1.0, order: int | None = None,
                     orders: Sequence[int] = (1, 2, 3, 4, 5), horizon_s: float = 60.0,
                     window_s: float = 60.0, order_tol: float = 0.5, inner_every: int = 4,
                     rho: float = RHO, max_nfev: int = 200, scan_max_trials: int = 48,
                     drift: bool = False, at_rest: Sequence[bool] | None = None,
                     highpass_s: float | None = None,
                     progress: Callable[[str, int, int], None] | None = None
                     ) -> StructuredModel:
    """Identify a channel; the rate order is chosen by the inner hold-out k-step fit.

    Parameters
    ----------
    us, ys : as :func:`fit_structured` (the channel's estimation trials).
    order : int, optional
        Manual rate order (skips the scan).
    orders : sequence of int
        Candidate rate orders of the scan.
    horizon_s, window_s : float
        Prediction horizon and observer window of the score [s].
    order_tol : float
        Percentage points a higher order must gain to be taken (forward selection).
    inner_every : int
        Every ``inner_every``-th estimation trial (by position) is the inner hold-out of the
        scan (fewer than ``2 inner_every`` trials: every ``max(2, n // 2)``-th); the chosen
        order is then re-estimated on all trials.
    scan_max_trials : int
        The scan uses at most this many estimation trials (evenly spaced by position), to
        bound its time; the final fit uses all.
    drift, at_rest, highpass_s
        As :func:`fit_structured` (the scan's score is the unfiltered k-step fit).
    progress : callable(stage, done, total), optional
        Called before each order of the scan is fitted and before the final fit (total: the
        candidate orders and the final fit; the scan may stop early).
    """
    rest = list(at_rest) if at_rest is not None else [True] * len(us)
    if order is not None:
        return fit_structured(us, ys, kin, order, ts_s, rho, max_nfev=max_nfev, drift=drift,
                              at_rest=rest, highpass_s=highpass_s)
    if len(us) < 4:
        raise BadInput(f"the automatic order needs at least 4 estimation trials (two to fit, "
                       f"two to score), got {len(us)}; give an order", param="order")
    t0 = time.perf_counter()
    pool = list(range(len(us)))
    if len(pool) > scan_max_trials:
        pool = sorted({int(round(x)) for x in np.linspace(0, len(us) - 1, scan_max_trials)})
    # few trials: hold out every 2nd or 3rd rather than refuse (the reason states how many)
    inner_every = min(inner_every, max(2, len(pool) // 2))
    inner = [i for j, i in enumerate(pool) if j % inner_every == inner_every - 1]
    fit_on = [i for i in pool if i not in inner]
    scan = []
    models = {}
    chosen, best = None, -np.inf
    for k, nr in enumerate(orders):
        if progress:
            progress(f"scan rate order {nr}", k, len(orders) + 1)
        mdl = fit_structured([us[i] for i in fit_on], [ys[i] for i in fit_on], kin, nr, ts_s,
                             rho, max_nfev=max_nfev, drift=drift,
                             at_rest=[rest[i] for i in fit_on], highpass_s=highpass_s)
        kf = kstep_fit(mdl.A, mdl.B, mdl.C, mdl.D, [us[i] for i in inner],
                       [ys[i] for i in inner], horizons_s=(horizon_s,), window_s=window_s,
                       ts_s=ts_s, drift_states=drift)
        pooled = kf[horizon_s]["pooled"]
        score = float(np.min(pooled)) if np.all(np.isfinite(pooled)) else -np.inf
        scan.append({"order": nr, "score": score, "pooled": [float(v) for v in pooled]})
        models[nr] = mdl
        if chosen is None or score > best + order_tol:
            chosen, best = nr, max(score, best)
        else:
            break  # forward selection: this order did not improve by more than the tolerance
    if chosen is None:
        raise BadInput("no candidate order to scan", param="orders", value=tuple(orders))
    t_scan = time.perf_counter() - t0
    if progress:
        progress(f"fit rate order {chosen} on every trial", len(orders), len(orders) + 1)
    final = fit_structured(us, ys, kin, chosen, ts_s, rho, theta0=models[chosen].theta,
                           max_nfev=max_nfev, drift=drift, at_rest=rest,
                           highpass_s=highpass_s)
    final.order_reason = (
        f"rate order {chosen}: forward selection on the worst-output {horizon_s:g}-s-ahead fit "
        f"(observer window {window_s:g} s) on an inner hold-out of {len(inner)} of "
        f"{len(pool)} estimation trials used by the scan (of {len(us)}); each higher order "
        f"must gain more than {order_tol:g} points; "
        "scores " + ", ".join(f"{s['order']}: {s['score']:.2f}" for s in scan)
        + f"; order {scan[-1]['order']} stopped the scan" * (scan[-1]["order"] != chosen))
    final.timings["order_selection"] = t_scan
    final.timings["scan_subspace"] = sum(m.timings["subspace"] for m in models.values())
    final.timings["scan_refinement"] = sum(m.timings["refinement"] for m in models.values())
    final.info["order_scan"] = scan
    return final
