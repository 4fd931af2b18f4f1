"""SIMO identification of one channel from its approved trials (SPEC sections 2 and 4).

Pipeline of :func:`identify_simo`:

1. **Decimation** (:func:`decimate`) of every trial from the simulation step ``dt_s`` to the
   identification sample time ``ts_s`` (an integer ratio ``q``):

   - inputs are piecewise-constant holds, so each identification sample is the mean of the
     input over its hold interval ``[k ts, (k+1) ts)`` (the zero-order-hold equivalent; exact when
     the holds change on multiples of ``ts``, the boxcar is the anti-aliasing filter);
   - outputs go through a zero-phase FIR low-pass (``scipy.signal.firwin``, Hamming window,
     ``8 q + 1`` taps, cutoff 0.8 of the new Nyquist frequency, unit gain at 0 Hz), with the
     signal extended at both ends by odd reflection, then every ``q``-th sample is kept. A
     symmetric kernel of unit DC gain with odd-reflected ends passes a ramp unchanged, so an
     integrating output keeps its trend up to the last sample (no detrending, no edge droop;
     ``scipy.signal.decimate`` would either pad with zeros or, with its Chebyshev filter, scale
     the signal by the ripple at 0 Hz).

2. **Not-excited outputs** (:func:`excited_outputs`): output ``j`` is excited by the channel when
   its RMS over all the channel's trials exceeds ``excitation_factor * noise_floor[j]`` (defaults
   3 x (1e-3 m, 1e-3 m, 1e-3 deg)); below it the output is noise or numerically zero (``dy``,
   ``dpsi`` in channel ``n`` of a symmetric ship). A not-excited output is left out of the
   estimation, its ``C`` row is zero and its fit is ``None``.

3. **Hold-out split** (:func:`holdout_split`): trials sorted by id; every ``holdout_every``-th
   (positions ``k-1, 2k-1, ...``, default ``k = 5``: 20 %) is held out; with fewer than ``k``
   trials but at least 2, the last one is held out. ``holdout_every=0`` holds none out (the fit
   is then on the estimation trials, and says so).

4. **Estimation** on the rest by :func:`lim.core.subspace.identify`, **fit** on the held-out
   trials as MATLAB ``compare``: ``100 (1 - ||y - yhat|| / ||y - mean(y)||)`` per output, the
   initial state of each trial estimated by least squares; the pooled fit stacks the held-out
   trials (each centred on its own mean).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.signal import firwin

from lim.core import subspace
from lim.core.errors import BadInput, LimError

DEFAULT_NOISE_FLOOR = (1e-3, 1e-3, 1e-3)
"""Noise floor of dx [m], dy [m], dpsi [deg] for the not-excited rule."""


@dataclass(frozen=True)
class ChannelTrial:
    """One trial of a channel, as identification takes it.

    Attributes
    ----------
    trial_id : int or str
        Store id; sorts the hold-out split.
    du : ndarray, shape (K, 1)
        Deviation of the channel's input from the operating point (dn [-] or ddelta [deg]).
    dy : ndarray, shape (K, 3)
        Output deviations dx [m], dy [m], dpsi [deg].
    """

    trial_id: int | str
    du: np.ndarray
    dy: np.ndarray


@dataclass
class SimoModel:
    """A channel's model ``x[k+1] = A x[k] + B du[k]``, ``dy[k] = C x[k] + D du[k]``.

    Attributes
    ----------
    A, B, C, D : ndarray, shapes (n, n), (n, 1), (3, n), (3, 1)
        ``C`` rows of not-excited outputs are zero.
    ts_s : float
        Sample time [s].
    input_name : str
        ``"dn"`` or ``"ddelta"`` (the channel's input deviation).
    order, horizon : int
    method : str
    singular_values : ndarray, shape (horizon * p_excited,)
    order_reason : str
    excited : tuple of bool, length 3
    fit : dict
        Output name -> fit [%] on the held-out trials (pooled); ``None`` when not excited.
    fit_per_trial : dict
        Trial id -> list of 3 fits [%] (``None`` when not excited).
    fit_on : str
        ``"holdout"`` or ``"estimation"`` (when nothing was held out).
    fit_subspace : dict or None
        With refinement: the fit of the subspace model before it, for comparison.
    estimation_ids, holdout_ids : list
        Trial ids used to estimate and to validate.
    refined : bool
    options : dict
        The options identification ran with (for provenance).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    ts_s: float
    input_name: str
    order: int
    horizon: int
    method: str
    singular_values: np.ndarray
    order_reason: str
    excited: tuple[bool, ...]
    fit: dict
    fit_per_trial: dict
    fit_on: str
    estimation_ids: list
    holdout_ids: list
    refined: bool = False
    fit_subspace: dict | None = None
    options: dict = field(default_factory=dict)
    output_names: tuple[str, ...] = ("y0", "y1", "y2")
    output_units: tuple[str, ...] = ("", "", "")
    input_unit: str = ""

    def to_dict(self) -> dict:
        """JSON-serialisable form (matrices as nested lists, exact float round trip)."""
        d = asdict(self)
        for k in ("A", "B", "C", "D", "singular_values"):
            d[k] = np.asarray(getattr(self, k)).tolist()
        d["excited"] = list(self.excited)
        d["output_names"] = list(self.output_names)
        d["output_units"] = list(self.output_units)
        d["fit_per_trial"] = [[k, v] for k, v in self.fit_per_trial.items()]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> SimoModel:
        d = dict(d)
        for k in ("A", "B", "C", "D", "singular_values"):
            d[k] = np.array(d[k], dtype=float)
        n = d["A"].shape[0] if d["A"].ndim == 2 else 0
        d["A"] = d["A"].reshape(n, n)
        d["B"] = d["B"].reshape(n, -1)
        d["C"] = d["C"].reshape(-1, n)
        d["excited"] = tuple(d["excited"])
        d["output_names"] = tuple(d["output_names"])
        d["output_units"] = tuple(d["output_units"])
        d["fit_per_trial"] = {k: v for k, v in d["fit_per_trial"]}
        return cls(**d)


# ---------------------------------------------------------------- decimation

def decimation_factor(dt_s: float, ts_s: float) -> int:
    """``q = ts_s / dt_s`` as a whole number; raises :class:`BadInput` otherwise."""
    if not np.isfinite(dt_s) or dt_s <= 0:
        raise BadInput(f"dt: must be a finite number > 0, got {dt_s!r}")
    if not np.isfinite(ts_s) or ts_s <= 0:
        raise BadInput(f"ts_s: must be a finite number > 0, got {ts_s!r}")
    q = ts_s / dt_s
    if abs(q - round(q)) > 1e-9 * max(1.0, q) or round(q) < 1:
        raise BadInput(f"ts_s: {ts_s!r} s is not a whole multiple of the trial step "
                       f"{dt_s!r} s")
    return int(round(q))


def antialias_kernel(q: int) -> np.ndarray:
    """Zero-phase FIR low-pass for decimation by ``q``: ``8 q + 1`` taps, unit DC gain."""
    return firwin(8 * q + 1, 0.8 / q, window="hamming")


def decimate_outputs(y: np.ndarray, q: int) -> np.ndarray:
    """Anti-aliased decimation of output signals (see the module docstring).

    Parameters
    ----------
    y : ndarray, shape (K, p)
    q : int

    Returns
    -------
    ndarray, shape ((K - 1) // q + 1, p)
        Filtered signal at samples ``0, q, 2q, ...``.
    """
    y = np.asarray(y, dtype=float)
    if q == 1:
        return y.copy()
    h = antialias_kernel(q)
    pad = h.size // 2
    if y.shape[0] <= pad:
        raise BadInput(f"trial of {y.shape[0]} samples is shorter than the anti-aliasing "
                       f"filter ({pad + 1} samples for decimation by {q})")
    left = 2.0 * y[:1] - y[pad:0:-1]
    right = 2.0 * y[-1:] - y[-2:-pad - 2:-1]
    ext = np.concatenate([left, y, right])
    windows = sliding_window_view(ext, h.size, axis=0)[::q]  # (M, p, taps)
    return windows @ h


def decimate_inputs(u: np.ndarray, q: int) -> np.ndarray:
    """Hold-interval means of piecewise-constant inputs: sample ``k`` is the mean of
    ``u[kq:(k+1)q]`` (the last sample is ``u[-1]`` when no full interval is left).

    Parameters
    ----------
    u : ndarray, shape (K, m)

    Returns
    -------
    ndarray, shape ((K - 1) // q + 1, m)
    """
    u = np.asarray(u, dtype=float)
    if q == 1:
        return u.copy()
    n_out = (u.shape[0] - 1) // q + 1
    full = min(n_out, u.shape[0] // q)
    out = np.empty((n_out, u.shape[1]))
    out[:full] = u[: full * q].reshape(full, q, -1).mean(axis=1)
    out[full:] = u[full * q:].mean(axis=0) if full < n_out else 0.0
    return out


def decimate(du: np.ndarray, dy: np.ndarray, dt_s: float, ts_s: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """A trial at the identification sample time ``ts_s`` [s] from its step ``dt_s`` [s].

    Returns
    -------
    du : ndarray, shape (M, m)
    dy : ndarray, shape (M, p)
        With ``M = (K - 1) // q + 1`` and ``q = ts_s / dt_s``.
    """
    q = decimation_factor(dt_s, ts_s)
    if 8 * q + 1 > len(dy):  # the anti-alias filter needs more samples than the trial has
        raise BadInput(f"ts_s: {ts_s:g} s is too long for a {dt_s * (len(dy) - 1):g}-s trial "
                       f"(at most {dt_s * ((len(dy) - 1) // 8):g} s)")
    return decimate_inputs(du, q), decimate_outputs(dy, q)


def check_options(duration_s: float, dt_s: float, ts_s: float = 1.0, horizon: int = 20,
                  order: int | None = None, holdout_every: int = 5, method: str = "moesp",
                  n_outputs: int = 3) -> None:
    """Refuse identification options no data set of such trials could satisfy.

    What can be known before any trial exists: ``ts_s`` a whole multiple of ``dt_s`` and
    short enough for the trials, at least one Hankel column per trial for ``horizon``, an
    order the horizon allows, a valid hold-out rule and method. Used by ``lim-core batch``
    before it sweeps, so a bad setting never costs a campaign.

    Raises
    ------
    BadInput
        Naming the option (``ts_s``, ``horizon``, ``order``, ``holdout_every``, ``method``).
    """
    q = decimation_factor(dt_s, ts_s)
    n_samples = int(round(duration_s / dt_s)) + 1
    if 8 * q + 1 > n_samples:
        raise BadInput(f"ts_s: {ts_s:g} s is too long for {duration_s:g}-s trials (at most "
                       f"{dt_s * ((n_samples - 1) // 8):g} s)")
    m_samples = (n_samples - 1) // q + 1
    if int(horizon) != horizon or horizon < 2:
        raise BadInput(f"horizon: must be a whole number >= 2, got {horizon!r}")
    if m_samples < 2 * horizon:
        raise BadInput(f"horizon: {horizon} needs trials of at least {2 * horizon} samples at "
                       f"ts {ts_s:g} s; {duration_s:g}-s trials give {m_samples}")
    nmax = subspace.max_order(horizon, n_outputs)
    if order is not None and (int(order) != order or not 1 <= order <= nmax):
        raise BadInput(f"order: must be a whole number from 1 to {nmax} (max order = "
                       f"(horizon - 1) x outputs for horizon {horizon}), got {order!r}")
    if int(holdout_every) != holdout_every or holdout_every < 0 or holdout_every == 1:
        raise BadInput(f"holdout_every: must be 0 (none) or a whole number >= 2, got "
                       f"{holdout_every!r}")
    if method not in subspace.METHODS:
        raise BadInput(f"method: unknown {method!r} (expected one of "
                       f"{', '.join(subspace.METHODS)})")


# ---------------------------------------------------------------- split, excitation, fit

def holdout_split(trial_ids: Sequence, holdout_every: int = 5) -> tuple[list, list]:
    """Deterministic hold-out split by trial id (see the module docstring).

    Returns
    -------
    estimation_ids, holdout_ids : list
    """
    ids = sorted(trial_ids)
    if len(set(ids)) != len(ids):
        raise BadInput("trial ids must be unique for the hold-out split")
    if int(holdout_every) != holdout_every or holdout_every < 0 or holdout_every == 1:
        raise BadInput(f"holdout_every: must be 0 (none) or a whole number >= 2, got "
                       f"{holdout_every!r}")
    if holdout_every == 0:
        return ids, []
    if len(ids) < 2:
        raise BadInput(f"a hold-out split needs at least 2 approved trials, got {len(ids)} "
                       "(use --holdout-every 0 to validate on the estimation trials)")
    held = [t for i, t in enumerate(ids) if i % holdout_every == holdout_every - 1]
    if not held:
        held = [ids[-1]]
    return [t for t in ids if t not in held], held


def excited_outputs(dys: Sequence[np.ndarray], noise_floor: Sequence[float],
                    excitation_factor: float = 3.0) -> tuple[bool, ...]:
    """Which outputs the channel excites: RMS over all trials above ``factor * floor``.

    Parameters
    ----------
    dys : sequence of ndarray, each shape (K_i, p)
    noise_floor : sequence of float, length p
        Per output, in its unit.
    """
    total = sum(np.sum(np.square(y), axis=0) for y in dys)
    count = sum(y.shape[0] for y in dys)
    rms = np.sqrt(total / count)
    floor = np.asarray(noise_floor, dtype=float)
    if floor.shape != rms.shape:
        raise BadInput(f"noise floor needs {rms.size} values, got {floor.size}")
    return tuple(bool(r > excitation_factor * f) for r, f in zip(rms, floor, strict=True))


def fit_trials(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
               dus: Sequence[np.ndarray], dys: Sequence[np.ndarray]
               ) -> tuple[np.ndarray, list[np.ndarray]]:
    """Fit [%] per output, pooled over trials and per trial, initial states estimated.

    Returns
    -------
    pooled : ndarray, shape (p,)
        ``100 (1 - ||stacked errors|| / ||stacked (y_i - mean(y_i))||)``; NaN when constant.
    per_trial : list of ndarray, each shape (p,)
    """
    num = 0.0
    den = 0.0
    per = []
    for u, y in zip(dus, dys, strict=True):
        x0 = subspace.estimate_x0(A, B, C, D, u, y)
        yhat = subspace.simulate(A, B, C, D, u, x0)
        per.append(subspace.fit_percent(y, yhat))
        num = num + np.sum((y - yhat) ** 2, axis=0)
        den = den + np.sum((y - y.mean(axis=0)) ** 2, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        pooled = np.where(den > 0, 100.0 * (1.0 - np.sqrt(num) / np.sqrt(den)), np.nan)
    return pooled, per


def _named(values: np.ndarray, excited: Sequence[bool], names: Sequence[str]) -> dict:
    return {n: (float(v) if e and np.isfinite(v) else None)
            for n, v, e in zip(names, values, excited, strict=True)}


# ---------------------------------------------------------------- the channel

def identify_simo(trials: Sequence[ChannelTrial], input_name: str, dt_s: float = 0.1,
                  output_names: Sequence[str] = ("y0", "y1", "y2"),
                  output_units: Sequence[str] = ("", "", ""), input_unit: str = "",
                  ts_s: float = 1.0, order: int | None = None, horizon: int = 20,
                  method: str = "moesp", order_rule: str = "gap", snr: float = 20.0,
                  refine: bool = False, holdout_every: int = 5,
                  noise_floor: Sequence[float] = DEFAULT_NOISE_FLOOR,
                  excitation_factor: float = 3.0, excited: Sequence[bool] | None = None,
                  max_nfev: int | None = None) -> SimoModel:
    """Identify a channel's SIMO model from its approved trials.

    Parameters
    ----------
    trials : sequence of ChannelTrial
        The channel's approved trials at step ``dt_s``; du (K, 1), dy (K, 3).
    input_name : str
        Name of the channel's input deviation (``"dn"`` or ``"ddelta"``).
    dt_s, ts_s : float
        Trial step and identification sample time [s]; ``ts_s`` a whole multiple of ``dt_s``.
    order, horizon, method, order_rule, snr, refine, max_nfev
        As :func:`lim.core.subspace.identify`.
    holdout_every : int
        See :func:`holdout_split`.
    noise_floor, excitation_factor
        The not-excited rule (:func:`excited_outputs`), floor in output units.
    excited : sequence of bool, optional
        Overrides the rule: which outputs to identify.

    Raises
    ------
    BadInput
        No trials, bad shapes, NaN, bad options, too little data for the horizon or order.
    LimError
        No output excited above its noise floor.
    """
    if not trials:
        raise BadInput(f"no approved trials for channel {input_name}")
    est_ids, held_ids = holdout_split([t.trial_id for t in trials], holdout_every)
    by_id = {t.trial_id: t for t in trials}
    order_ids = est_ids + held_ids
    us_raw, ys_raw = subspace.check_trials([by_id[i].du for i in order_ids],
                                           [by_id[i].dy for i in order_ids], labels=order_ids)
    data = [decimate(u, y, dt_s, ts_s) for u, y in zip(us_raw, ys_raw, strict=True)]
    dus = [d[0] for d in data]
    dys = [d[1] for d in data]
    p = dys[0].shape[1]
    if excited is None:
        excited = excited_outputs(dys, noise_floor, excitation_factor)
    excited = tuple(bool(e) for e in excited)
    if len(excited) != p:
        raise BadInput(f"excited: needs {p} values, got {len(excited)}")
    if not any(excited):
        raise LimError(f"channel {input_name} excites no output above its noise floor "
                       f"({excitation_factor:g} x {list(noise_floor)}): nothing to identify")
    cols = np.flatnonzero(excited)
    ne = len(est_ids)
    result = subspace.identify(dus[:ne], [y[:, cols] for y in dys[:ne]], order=order,
                               horizon=horizon, method=method, order_rule=order_rule, snr=snr)
    val_u, val_y = (dus[ne:], dys[ne:]) if held_ids else (dus[:ne], dys[:ne])
    val_ids = held_ids if held_ids else est_ids
    fit_sub = None
    if refine:
        fit_sub = _named(_fits(result, cols, p, val_u, val_y, excited)[0], excited,
                         output_names)
        result = subspace.refine_model(result, dus[:ne], [y[:, cols] for y in dys[:ne]],
                                       max_nfev)
    pooled, per, C, D = _fits(result, cols, p, val_u, val_y, excited)
    fit = _named(pooled, excited, output_names)
    return SimoModel(
        A=result.A, B=result.B, C=C, D=D, ts_s=float(ts_s), input_name=input_name,
        order=result.order, horizon=result.horizon, method=method,
        singular_values=result.singular_values, order_reason=result.order_reason,
        excited=excited, fit=fit,
        fit_per_trial={i: list(_named(f, excited, output_names).values())
                       for i, f in zip(val_ids, per, strict=True)},
        fit_on="holdout" if held_ids else "estimation", estimation_ids=est_ids,
        holdout_ids=held_ids, refined=result.refined, fit_subspace=fit_sub,
        output_names=tuple(output_names), output_units=tuple(output_units),
        input_unit=input_unit,
        options={"dt_s": dt_s, "ts_s": ts_s, "order": order, "horizon": horizon,
                 "method": method, "order_rule": order_rule, "snr": snr, "refine": refine,
                 "holdout_every": holdout_every, "noise_floor": list(noise_floor),
                 "excitation_factor": excitation_factor})


def _fits(result: subspace.SubspaceResult, cols: np.ndarray, p: int,
          val_u: list[np.ndarray], val_y: list[np.ndarray], excited: tuple[bool, ...]):
    C = np.zeros((p, result.order))
    C[cols] = result.C
    D = np.zeros((p, result.B.shape[1]))
    D[cols] = result.D
    pooled, per = fit_trials(result.A, result.B, result.C, result.D, val_u,
                             [y[:, cols] for y in val_y])
    full = np.full(p, np.nan)
    full[cols] = pooled
    per_full = []
    for f in per:
        row = np.full(p, np.nan)
        row[cols] = f
        per_full.append(row)
    return full, per_full, C, D
