"""The Linear Incremental Model (LIM): the one model type of lim, its merge and continuous form.

The LIM is ``x[k+1] = A x[k] + B v[k]``, ``dy[k] = C x[k] + D v[k]`` at sample time ``ts_s``:
its inputs ``v`` are functions of the plant's input deviations (its :class:`InputMap`: the
plain deviations, a thrust map, the angle an actuator achieved), its outputs the deviations
from the reference trajectory (SPEC section 2), named and in the units of the plant it was
identified on. A channel's model (one varied input) and the merged MIMO model are both a
:class:`LimModel`; conversions happen at the edges (:mod:`lim.core.ident.export` for files,
python-control through :meth:`LimModel.to_ss`, the MPC's own form in :mod:`lim.core.control.mpc`).

:func:`merge` builds the MIMO LIM from one model per channel with python-control:
``control.append`` (block-diagonal ``A``, ``B`` and ``C``) followed in series by the static
gain ``[I I ...]`` that adds the channels' outputs, so ``C = [C_1 C_2 ...]`` (a channel's
rows of outputs it does not excite are zero). The input maps are concatenated and the
integrator states keep their place, as do the actuator states of command-driven channels
(``provenance["actuator_states"]``, :mod:`lim.core.ident.actuator`). The optional reduction
(:func:`minimal_realisation`) removes modes that are uncontrollable or unobservable within a
tolerance (``control.minreal`` needs slycot, which lim does not depend on).

:func:`continuous_form` is the paper's equations (1)-(2): ``[[Ac, Bc], [0, 0]] =
logm([[A, B], [0, I]]) / ts`` (the exact inverse of the zero-order-hold discretisation; the
augmented matrix handles integrators, eigenvalue 1 of ``A``, without inverting ``A - I``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg as sla

from lim.core.base import version
from lim.core.base.errors import BadInput, LimError
from lim.core.ident import subspace
from lim.core.ident.actuator import actuator_states
from lim.core.ident.input_map import InputMap, concat

if TYPE_CHECKING:
    import control


@dataclass
class LimModel:
    """A discrete LIM with names, units, input map, operating point and provenance.

    Attributes
    ----------
    A, B, C, D : ndarray, shapes (n, n), (n, m), (p, n), (p, m)
    ts_s : float
        Sample time [s].
    input_names, input_units, output_names, output_units : tuple of str
        ``input_names`` name the model inputs (the input map's terms).
    operating_point : dict
        The plant's inputs at the operating point and ``u_mps``, its speed there.
    provenance : dict
        Campaign, trial ids per channel, plant name and hash, options, ``software`` and
        ``software_commit`` (the lim that made the model; ``None``: unknown).
    input_map : InputMap or None
        How the model inputs follow from the plant's input deviations; ``None``: each model
        input is the deviation of the plant input of the same name without its leading
        ``d`` (the paper's plain LIM).
    integrator_states : tuple of int
        States that are exact integrators (poles exactly 1 by construction).
    excited : tuple of bool
        Per output: does the model fit it (a channel reports the outputs it does not excite
        as not excited; their ``C`` rows are zero).
    channel : str or None
        The channel of a channel model (``None``: merged).
    identification : dict
        How the model was identified: method, order and why, estimation and hold-out trial
        ids, timings, the initial-state policy, the order scan or singular values.
    checks : dict
        The model checks (:func:`lim.core.ident.checks.check_model`) it was stored with.
    turn_geometry : dict or None
        A merged model's along-track loss of a turn (:func:`turn_loss`): ``heading`` and
        ``along`` (output names), ``speed_mps`` (the operating speed ``u0``) and
        ``heading_unit`` ("deg" or "rad"); ``None``: none.

    Examples
    --------
    >>> import numpy as np
    >>> from lim.core import LimModel
    >>> m = LimModel(A=np.eye(1), B=np.ones((1, 1)), C=np.ones((1, 1)), D=np.zeros((1, 1)),
    ...              ts_s=1.0, input_names=("du",), output_names=("y",), channel="u",
    ...              integrator_states=(0,))
    >>> m.order, m.to_ss().dt
    (1, 1.0)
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
    input_map: InputMap | None = None
    integrator_states: tuple[int, ...] = ()
    excited: tuple[bool, ...] = ()
    channel: str | None = None
    identification: dict = field(default_factory=dict)
    checks: dict = field(default_factory=dict)
    turn_geometry: dict | None = None

    def __post_init__(self) -> None:
        self.A = np.atleast_2d(np.asarray(self.A, dtype=float))
        n = self.A.shape[0]
        self.B = np.asarray(self.B, dtype=float).reshape(n, -1)
        self.C = np.asarray(self.C, dtype=float).reshape(-1, n)
        self.D = np.asarray(self.D, dtype=float).reshape(self.C.shape[0], self.B.shape[1])
        if self.A.shape != (n, n):
            raise BadInput(f"must be square, got shape {self.A.shape}", param="A")
        m, p = self.B.shape[1], self.C.shape[0]
        if self.input_map is not None and not self.input_names:
            self.input_names, self.input_units = self.input_map.names, self.input_map.units
        # unnamed signals get placeholder names (u0.., y0..) and no unit
        self.input_names = tuple(self.input_names) or tuple(f"u{k}" for k in range(m))
        self.output_names = tuple(self.output_names) or tuple(f"y{k}" for k in range(p))
        self.input_units = tuple(self.input_units) or ("",) * len(self.input_names)
        self.output_units = tuple(self.output_units) or ("",) * len(self.output_names)
        self.excited = tuple(bool(e) for e in self.excited) or (True,) * p
        self.integrator_states = tuple(int(i) for i in self.integrator_states)
        if len(self.input_names) != m or len(self.output_names) != p:
            raise BadInput(f"{len(self.input_names)} input names and {len(self.output_names)} "
                           f"output names for a model with {m} inputs and {p} outputs",
                           param="input_names" if len(self.input_names) != m
                           else "output_names")
        if len(self.excited) != p:
            raise BadInput(f"{len(self.excited)} flags for {p} outputs", param="excited")
        if self.input_map is not None and self.input_map.width != m:
            raise BadInput(f"gives {self.input_map.width} inputs, the model has {m}",
                           param="input_map")
        if any(not 0 <= i < n for i in self.integrator_states):
            raise BadInput(f"indices must be within 0..{n - 1}", param="integrator_states",
                           value=self.integrator_states)
        if not np.isfinite(self.ts_s) or self.ts_s <= 0:
            raise BadInput(f"the sample time must be a finite number > 0, got {self.ts_s!r}",
                           param="ts_s", value=self.ts_s)
        # the lim that made the model; a model read back keeps its own (see model_from_dict)
        self.provenance = {"software": f"lim {version.__version__}",
                           "software_commit": version.commit(), **self.provenance}

    @property
    def order(self) -> int:
        return int(self.A.shape[0])

    @property
    def fitted_outputs(self) -> tuple[str, ...]:
        """The outputs the model fits (excited)."""
        return tuple(o for o, e in zip(self.output_names, self.excited, strict=True) if e)

    def to_ss(self) -> control.StateSpace:
        """The python-control discrete state-space system (``dt = ts_s``)."""
        import control  # lazy: python-control loads matplotlib.pyplot, 1.5 s of import

        return control.ss(self.A, self.B, self.C, self.D, self.ts_s,
                          inputs=list(self.input_names), outputs=list(self.output_names))

    def continuous(self) -> tuple[np.ndarray, np.ndarray]:
        """``(Ac, Bc)`` of ``x' = Ac x + Bc v`` (see :func:`continuous_form`); C, D unchanged."""
        return continuous_form(self.A, self.B, self.ts_s)

    def model_inputs(self, du: np.ndarray, ua: np.ndarray | None = None) -> np.ndarray:
        """The model inputs (K, m) of plant input deviations ``du`` (K, n_plant_inputs) and
        achieved ones ``ua`` (the plain deviations when the model has no input map)."""
        if self.input_map is None:
            return _as_columns(du, self.B.shape[1], "du")
        return self.input_map.model_inputs(du, ua)

    def simulate(self, v: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
        """Outputs for model inputs ``v`` (K, m) at ``ts_s``, initial state ``x0`` (n,),
        the turn's along-track loss included (:meth:`with_turn_loss`)."""
        v = _as_columns(v, self.B.shape[1], "du")
        return self.with_turn_loss(subspace.simulate(self.A, self.B, self.C, self.D, v, x0))

    def with_turn_loss(self, y: np.ndarray) -> np.ndarray:
        """Outputs ``y`` (K, p) of the linear part with the along-track loss of the turn
        added (:func:`turn_loss` of the heading column; ``y`` itself without
        ``turn_geometry``)."""
        g = self.turn_geometry
        if not g:
            return y
        names = list(self.output_names)
        out = np.array(y, dtype=float, copy=True)
        out[:, names.index(g["along"])] -= turn_loss(out[:, names.index(g["heading"])],
                                                     g["speed_mps"], self.ts_s,
                                                     g.get("heading_unit", "deg"))
        return out

    def estimate_x0(self, v: np.ndarray, dy: np.ndarray) -> np.ndarray:
        """Least-squares initial state (n,) for one record ``v`` (K, m), ``dy`` (K, p)."""
        v = _as_columns(v, self.B.shape[1], "du")
        dy = _as_columns(dy, self.C.shape[0], "outputs")
        return subspace.estimate_x0(self.A, self.B, self.C, self.D, v, dy)


def turn_loss(heading: np.ndarray, speed_mps: float, ts_s: float,
              heading_unit: str = "deg") -> np.ndarray:
    """The along-track distance a heading deviation costs [m], sample by sample from 0.

    Sailing at ``u0`` with the heading ``dpsi`` off the track, the along-track deviation
    grows by ``u cos(dpsi) - u0``: a held turn loses ``u0 (1 - cos dpsi)`` per second, which
    grows like ``t^3`` for a held pod angle (the heading like ``t``) and which no linear term
    carries. It depends on the heading alone, and the heading not on the along-track
    deviation, so it is added to a linear model's along-track output after its simulation
    (an MPC evaluates it along its previous plan, as it does a map's secondary inputs).

    Parameters
    ----------
    heading : ndarray, shape (K,)
        Heading deviation at the model's samples (``heading_unit``).
    speed_mps, ts_s : float
        Operating speed [m/s] and sample time [s].

    Returns
    -------
    ndarray, shape (K,)
        ``u0 ts sum_{j<k} (1 - cos dpsi_j)``, 0 at the first sample.

    Examples
    --------
    >>> import numpy as np
    >>> turn_loss(np.array([0.0, 60.0, 60.0]), 2.0, 1.0).round(6).tolist()
    [0.0, 0.0, 1.0]
    """
    psi = np.asarray(heading, dtype=float)
    psi = np.radians(psi) if heading_unit == "deg" else psi
    loss = np.zeros(psi.shape[0])
    loss[1:] = np.cumsum(1.0 - np.cos(psi[:-1])) * speed_mps * ts_s
    return loss


def _as_columns(a: np.ndarray, width: int, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    a = a[:, None] if a.ndim == 1 else a
    if a.ndim != 2 or a.shape[1] != width:
        raise BadInput(f"expected shape (K, {width}), got {a.shape}", param=name)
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

def merge(models: Sequence[LimModel], operating_point: dict | None = None,
          provenance: dict | None = None, reduce_tol: float | None = None) -> LimModel:
    """Merge one channel model per input into the MIMO LIM (inputs in the given order).

    Parameters
    ----------
    models : sequence of LimModel
        Channel models of one plant: same sample time and outputs.
    operating_point : dict, optional
    provenance : dict, optional
        Merged with each channel's identification summary (``channels``).
    reduce_tol : float, optional
        When given, remove modes uncontrollable or unobservable within this relative
        tolerance (:func:`minimal_realisation`; the integrator states are then no longer
        tracked); ``None`` keeps the block-diagonal merge.

    Examples
    --------
    Two one-state channel models of the same output merge block-diagonally:

    >>> import numpy as np
    >>> from lim.core import LimModel, merge
    >>> def channel(name, pole):
    ...     return LimModel(A=pole * np.eye(1), B=np.ones((1, 1)), C=np.ones((1, 1)),
    ...                     D=np.zeros((1, 1)), ts_s=1.0, input_names=(f"d{name}",),
    ...                     output_names=("y",), channel=name)
    >>> mimo = merge([channel("u1", 1.0), channel("u2", 0.5)])
    >>> mimo.A.tolist(), mimo.C.tolist(), mimo.input_names
    ([[1.0, 0.0], [0.0, 0.5]], [[1.0, 1.0]], ('du1', 'du2'))
    """
    if not models:
        raise BadInput("merge needs at least one channel model", param="models")
    ts = models[0].ts_s
    for s in models:
        if not np.isclose(s.ts_s, ts, rtol=1e-12):
            raise BadInput(f"cannot merge models of sample times {ts} s and {s.ts_s} s",
                           param="models")
        if tuple(s.output_names) != tuple(models[0].output_names):
            raise BadInput(f"cannot merge models with outputs {models[0].output_names} and "
                           f"{s.output_names}", param="models")
    channels = [s.channel or s.input_names[0] for s in models]
    if len(set(channels)) != len(channels):
        raise BadInput(f"merge needs one model per channel, got channels {channels}",
                       param="models")
    names = [n for s in models for n in s.input_names]
    if len(set(names)) != len(names):
        raise BadInput(f"the models' inputs repeat: {names}", param="models")
    p = models[0].C.shape[0]
    import control  # lazy: python-control loads matplotlib.pyplot, 1.5 s of import

    systems = [control.ss(s.A, s.B, s.C, s.D, ts) for s in models]
    stacked = control.append(*systems)
    summing = control.ss([], [], [], np.hstack([np.eye(p)] * len(models)), ts)
    merged = control.series(stacked, summing)
    A, B, C, D = (np.asarray(merged.A), np.asarray(merged.B), np.asarray(merged.C),
                  np.asarray(merged.D))
    offsets = np.cumsum([0] + [s.order for s in models])
    integrators = tuple(int(o + i) for s, o in zip(models, offsets, strict=False)
                        for i in s.integrator_states)
    actuators = {inp: int(o + i) for s, o in zip(models, offsets, strict=False)
                 for inp, i in actuator_states(s).items()}
    if reduce_tol is not None:
        A, B, C = minimal_realisation(A, B, C, reduce_tol)
        integrators, actuators = (), {}
    maps = [s.input_map for s in models]
    input_map = concat(maps) if all(m is not None for m in maps) else None
    prov = dict(provenance or {})
    prov["channels"] = {ch: {"order": s.order, "identification": s.identification,
                             "excited": list(s.excited), "checks": s.checks,
                             "model_inputs": list(s.input_names)}
                        for ch, s in zip(channels, models, strict=True)}
    prov["reduce_tol"] = reduce_tol
    prov["actuator_states"] = actuators
    excited = tuple(any(s.excited[j] for s in models) for j in range(p))
    return LimModel(A=A, B=B, C=C, D=D, ts_s=ts, input_names=tuple(names),
                    input_units=tuple(u for s in models for u in s.input_units),
                    output_names=tuple(models[0].output_names),
                    output_units=tuple(models[0].output_units),
                    operating_point=dict(operating_point or {}), provenance=prov,
                    input_map=input_map, integrator_states=integrators, excited=excited)


def _reachable_basis(A: np.ndarray, B: np.ndarray, tol: float) -> np.ndarray:
    """Orthonormal basis (n, r) of the reachable subspace, by staircase steps."""
    n = A.shape[0]
    basis = np.zeros((n, 0))
    step = B
    scale = max(float(np.linalg.norm(A, 2)), float(np.linalg.norm(B, 2)), 1e-300)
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
        raise BadInput(f"must be a finite number > 0, got {tol!r}", param="reduce_tol",
                       value=tol)
    v = _reachable_basis(A, B, tol)
    A, B, C = v.T @ A @ v, v.T @ B, C @ v
    w = _reachable_basis(A.T, C.T, tol)
    return w.T @ A @ w, w.T @ B, C @ w
