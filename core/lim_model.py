"""The Linear Incremental Model (LIM): merge of SIMO channels, simulation, validation, continuous
form.

The LIM is ``x[k+1] = A x[k] + B du[k]``, ``dy[k] = C x[k] + D du[k]`` at sample time ``ts_s``:
input deviations from the operating point and output deviations from the reference
trajectory (SPEC section 2), named and in the units of the plant they were identified on.

:func:`merge` builds it from one SIMO model per input with python-control: ``control.append``
(block-diagonal ``A``, ``B`` and ``C``) followed in series by the static gain ``[I I ...]`` that
adds the channels' outputs, so ``C = [C_n C_delta]``. The optional reduction
(:func:`minimal_realisation`) removes modes that are uncontrollable or unobservable within a
tolerance, which is how a mode duplicated across channels (e.g. the same integrator fed by both
inputs into the same output) shows up in the block-diagonal merge; it is a Kalman decomposition
by orthogonal staircase steps (``control.minreal`` needs slycot, which lim does not depend on).

:func:`continuous_form` is the paper's equations (1)-(2): ``[[Ac, Bc], [0, 0]] =
logm([[A, B], [0, I]]) / ts`` (the exact inverse of the zero-order-hold discretisation; the
augmented matrix handles integrators, eigenvalue 1 of ``A``, without inverting ``A - I``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.linalg as sla

from lim.core import __version__, subspace
from lim.core.errors import BadInput, LimError
from lim.core.identification import ChannelTrial, SimoModel, decimate, fit_trials


@dataclass
class LimModel:
    """A discrete MIMO LIM with names, units, operating point and provenance.

    Attributes
    ----------
    A, B, C, D : ndarray, shapes (n, n), (n, m), (p, n), (p, m)
    ts_s : float
        Sample time [s].
    input_names, input_units, output_names, output_units : tuple of str
    operating_point : dict
        The plant's inputs at the operating point and ``u_mps``, its speed there.
    provenance : dict
        Campaign, trial ids per channel, plant name and hash, options, ``software``.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    ts_s: float
    input_names: tuple[str, ...] = ()
    input_units: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    output_units: tuple[str, ...] = ()
    operating_point: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.A = np.atleast_2d(np.asarray(self.A, dtype=float))
        n = self.A.shape[0]
        self.B = np.asarray(self.B, dtype=float).reshape(n, -1)
        self.C = np.asarray(self.C, dtype=float).reshape(-1, n)
        self.D = np.asarray(self.D, dtype=float).reshape(self.C.shape[0], self.B.shape[1])
        if self.A.shape != (n, n):
            raise BadInput(f"A must be square, got shape {self.A.shape}")
        m, p = self.B.shape[1], self.C.shape[0]
        # unnamed signals get placeholder names (u0.., y0..) and no unit
        self.input_names = tuple(self.input_names) or tuple(f"u{k}" for k in range(m))
        self.output_names = tuple(self.output_names) or tuple(f"y{k}" for k in range(p))
        self.input_units = tuple(self.input_units) or ("",) * len(self.input_names)
        self.output_units = tuple(self.output_units) or ("",) * len(self.output_names)
        if len(self.input_names) != self.B.shape[1] or len(self.output_names) != self.C.shape[0]:
            raise BadInput(f"{len(self.input_names)} input names and {len(self.output_names)} "
                           f"output names for a model with {self.B.shape[1]} inputs and "
                           f"{self.C.shape[0]} outputs")
        if not np.isfinite(self.ts_s) or self.ts_s <= 0:
            raise BadInput(f"sample time must be a finite number > 0, got {self.ts_s!r}")
        self.provenance = {"software": f"lim {__version__}", **self.provenance}

    @property
    def order(self) -> int:
        return int(self.A.shape[0])

    def to_ss(self) -> control.StateSpace:
        """The python-control discrete state-space system (``dt = ts_s``)."""
        return control.ss(self.A, self.B, self.C, self.D, self.ts_s,
                          inputs=list(self.input_names), outputs=list(self.output_names))

    def continuous(self) -> tuple[np.ndarray, np.ndarray]:
        """``(Ac, Bc)`` of ``x' = Ac x + Bc du`` (see :func:`continuous_form`); C, D unchanged."""
        return continuous_form(self.A, self.B, self.ts_s)

    def simulate(self, du: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
        """Outputs for input deviations ``du`` (K, m) at ``ts_s``, initial state ``x0`` (n,)."""
        du = _as_columns(du, self.B.shape[1], "du")
        return subspace.simulate(self.A, self.B, self.C, self.D, du, x0)

    def estimate_x0(self, du: np.ndarray, dy: np.ndarray) -> np.ndarray:
        """Least-squares initial state (n,) for one record ``du`` (K, m), ``dy`` (K, p)."""
        du = _as_columns(du, self.B.shape[1], "du")
        dy = _as_columns(dy, self.C.shape[0], "outputs")
        return subspace.estimate_x0(self.A, self.B, self.C, self.D, du, dy)


def _as_columns(a: np.ndarray, width: int, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    a = a[:, None] if a.ndim == 1 else a
    if a.ndim != 2 or a.shape[1] != width:
        raise BadInput(f"{name}: expected shape (K, {width}), got {a.shape}")
    return a


# ---------------------------------------------------------------- continuous form

def continuous_form(A: np.ndarray, B: np.ndarray, ts_s: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ``(Ac, Bc)`` whose zero-order-hold discretisation at ``ts_s`` is ``(A, B)``.

    ``[[Ac, Bc], [0, 0]] = logm([[A, B], [0, I]]) / ts_s`` (principal real logarithm).

    Raises
    ------
    LimError
        ``A`` has an eigenvalue on the closed negative real axis (0 included): such a discrete
        mode (sign-alternating, or a pure delay) has no real continuous counterpart.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n, m = B.shape
    eig = np.linalg.eigvals(A)
    scale = np.maximum(1.0, np.abs(eig))
    bad = eig[(np.abs(eig.imag) <= 1e-9 * scale) & (eig.real <= 1e-12)]
    if bad.size:
        raise LimError(f"no continuous form: A has the eigenvalue {bad[0].real:.4g} on the "
                       "negative real axis (no real matrix logarithm); identify with a "
                       "different order or sample time")
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:], aug[n:, n:] = A, B, np.eye(m)
    log = sla.logm(aug) / ts_s
    if np.iscomplexobj(log):
        if np.abs(log.imag).max() > 1e-8 * max(1.0, np.abs(log).max()):
            raise LimError("no real continuous form: the matrix logarithm is complex")
        log = log.real
    back = sla.expm(log * ts_s)
    if not np.allclose(back, aug, rtol=1e-8, atol=1e-10 * max(1.0, np.abs(aug).max())):
        raise LimError("the continuous form is inaccurate: expm(logm) differs from the "
                       "discrete model (A is close to singular)")
    return log[:n, :n], log[:n, n:]


def discrete_form(Ac: np.ndarray, Bc: np.ndarray, ts_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation ``(A, B)`` of ``(Ac, Bc)`` at ``ts_s`` (inverse of
    :func:`continuous_form`)."""
    n, m = np.asarray(Bc).reshape(len(Ac), -1).shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = Ac, np.asarray(Bc).reshape(n, m)
    e = sla.expm(aug * ts_s)
    return e[:n, :n], e[:n, n:]


# ---------------------------------------------------------------- merge and reduction

def merge(simos: Sequence[SimoModel], operating_point: dict | None = None,
          provenance: dict | None = None, reduce_tol: float | None = None) -> LimModel:
    """Merge one SIMO model per input into the MIMO LIM (inputs in the given order).

    Parameters
    ----------
    simos : sequence of SimoModel
        Same sample time and outputs; their ``input_name`` become the LIM's inputs.
    operating_point : dict, optional
    provenance : dict, optional
        Merged with each channel's trial ids and options (``channels``).
    reduce_tol : float, optional
        When given, remove modes uncontrollable or unobservable within this relative
        tolerance (:func:`minimal_realisation`); ``None`` keeps the block-diagonal merge.
    """
    if not simos:
        raise BadInput("merge needs at least one SIMO model")
    ts = simos[0].ts_s
    for s in simos:
        if not np.isclose(s.ts_s, ts, rtol=1e-12):
            raise BadInput(f"cannot merge models of sample times {ts} s and {s.ts_s} s")
        if tuple(s.output_names) != tuple(simos[0].output_names):
            raise BadInput(f"cannot merge models with outputs {simos[0].output_names} and "
                           f"{s.output_names}")
    names = [s.input_name for s in simos]
    if len(set(names)) != len(names):
        raise BadInput(f"merge needs one model per input, got inputs {names}")
    p = simos[0].C.shape[0]
    systems = [control.ss(s.A, s.B, s.C, s.D, ts) for s in simos]
    stacked = control.append(*systems)
    summing = control.ss([], [], [], np.hstack([np.eye(p)] * len(simos)), ts)
    merged = control.series(stacked, summing)
    A, B, C, D = (np.asarray(merged.A), np.asarray(merged.B), np.asarray(merged.C),
                  np.asarray(merged.D))
    if reduce_tol is not None:
        A, B, C = minimal_realisation(A, B, C, reduce_tol)
    prov = dict(provenance or {})
    prov["channels"] = {s.input_name: {"order": s.order, "estimation_ids": s.estimation_ids,
                                       "holdout_ids": s.holdout_ids, "fit": s.fit,
                                       "excited": list(s.excited), "options": s.options}
                        for s in simos}
    prov["reduce_tol"] = reduce_tol
    return LimModel(A=A, B=B, C=C, D=D, ts_s=ts, input_names=tuple(names),
                    input_units=tuple(s.input_unit for s in simos),
                    output_names=tuple(simos[0].output_names),
                    output_units=tuple(simos[0].output_units),
                    operating_point=dict(operating_point or {}), provenance=prov)


def _reachable_basis(A: np.ndarray, B: np.ndarray, tol: float) -> np.ndarray:
    """Orthonormal basis (n, r) of the reachable subspace, by staircase steps."""
    n = A.shape[0]
    basis = np.zeros((n, 0))
    step = B
    scale = max(np.linalg.norm(A, 2), np.linalg.norm(B, 2), 1e-300)
    while basis.shape[1] < n:
        step = step - basis @ (basis.T @ step)
        if step.size == 0:
            break
        u, s, _ = np.linalg.svd(step, full_matrices=False)
        r = int(np.sum(s > tol * scale))
        if r == 0:
            break
        basis = np.hstack([basis, u[:, :r]])
        step = A @ u[:, :r]
    return basis


def minimal_realisation(A: np.ndarray, B: np.ndarray, C: np.ndarray, tol: float = 1e-8
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Remove the modes that are unreachable or unobservable within ``tol`` (relative to
    ``||A||``, ``||B||``, ``||C||``): Kalman decomposition by orthogonal staircase steps.

    Returns
    -------
    A, B, C : reduced matrices, the same input-output map (exactly, when ``tol`` only drops
        modes that are exactly uncontrollable or unobservable).
    """
    if not np.isfinite(tol) or tol <= 0:
        raise BadInput(f"reduce_tol: must be a finite number > 0, got {tol!r}")
    v = _reachable_basis(A, B, tol)
    A, B, C = v.T @ A @ v, v.T @ B, C @ v
    w = _reachable_basis(A.T, C.T, tol)
    return w.T @ A @ w, w.T @ B, C @ w


# ---------------------------------------------------------------- validation

@dataclass
class Validation:
    """Fit of a model on validation trials.

    Attributes
    ----------
    fit : dict
        Output name -> pooled fit [%]; ``None`` when the output is constant in the data.
    fit_per_trial : dict
        Trial id -> list of fits [%] per output.
    trial_ids : list
    """

    fit: dict
    fit_per_trial: dict
    trial_ids: list


def validate(model: LimModel, trials: Sequence[ChannelTrial], dt_s: float = 0.1) -> Validation:
    """Fit per output (MATLAB ``compare``, initial state estimated) on trials.

    Parameters
    ----------
    trials : sequence of ChannelTrial
        ``du`` (K, m) in the model's input order (a SIMO model's input alone, or every input),
        ``dy`` (K, p), at step ``dt_s``; decimated to the model's ``ts_s`` as in
        identification.
    """
    if not trials:
        raise BadInput("validation needs at least one trial")
    us, ys = subspace.check_trials([t.du for t in trials], [t.dy for t in trials],
                                   labels=[t.trial_id for t in trials])
    m, p = model.B.shape[1], model.C.shape[0]
    if us[0].shape[1] != m or ys[0].shape[1] != p:
        raise BadInput(f"validation trials have {us[0].shape[1]} inputs and {ys[0].shape[1]} "
                       f"outputs, the model {m} and {p}")
    data = [decimate(u, y, dt_s, model.ts_s) for u, y in zip(us, ys, strict=True)]
    pooled, per = fit_trials(model.A, model.B, model.C, model.D, [d[0] for d in data],
                             [d[1] for d in data])

    def named(values):
        return {n: (float(v) if np.isfinite(v) else None)
                for n, v in zip(model.output_names, values, strict=True)}

    return Validation(fit=named(pooled),
                      fit_per_trial={t.trial_id: list(named(f).values())
                                     for t, f in zip(trials, per, strict=True)},
                      trial_ids=[t.trial_id for t in trials])
