"""Trials as identification takes them: one trial's signals, whether it starts at rest, and
the trial set at the identification sample time.

**Decimation** (:func:`decimate`) from the simulation step ``dt_s`` to the identification
sample time ``ts_s`` (an integer ratio ``q``):

- inputs are piecewise-constant holds, so each identification sample is the mean of the
  input over its hold interval ``[k ts, (k+1) ts)`` (the zero-order-hold equivalent; exact when
  the holds change on multiples of ``ts``, the boxcar is the anti-aliasing filter);
- outputs go through a zero-phase FIR low-pass (``scipy.signal.firwin``, Hamming window,
  ``8 q + 1`` taps, cutoff 0.8 of the new Nyquist frequency, unit gain at 0 Hz), with the
  signal extended at both ends by odd reflection, then every ``q``-th sample is kept. A
  symmetric kernel of unit DC gain with odd-reflected ends passes a ramp unchanged, so an
  integrating output keeps its trend up to the last sample (no detrending, no edge droop).

:func:`model_data` applies a channel's input map, then decimates: what estimation and every
model check take.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.signal import firwin

from lim.core.base.errors import BadInput
from lim.core.ident.input_map import InputMap

REST_RATE_TOLERANCE = (0.02, 0.02, 0.05)
"""A trial starts at rest when the initial rate of each output deviation (least-squares slope
over its first :data:`REST_WINDOW_S`) stays within this [output unit / s]: a ship 0.1 m/s off
its reference speed moves 0.1 m/s; an input applied at the start moves it far less in that
time (the actuators and the hull lag)."""

REST_WINDOW_S = 2.0


@dataclass(frozen=True)
class ChannelTrial:
    """One trial as identification takes it.

    Attributes
    ----------
    trial_id : int or str
        Store id: names the trial in records and messages, and decides nothing (storage
        order is the order trials finished in, not a property of the trials).
    du : ndarray, shape (K, n_plant_inputs)
        Command deviations of every plant input (the channel's input varies, the others
        are held at the operating point).
    dy : ndarray, shape (K, p)
        Output deviations.
    ua : ndarray, shape (K, n_plant_inputs), or None
        Achieved input deviations (actuator positions), when recorded.
    at_rest : bool
        Whether the trial starts at rest (``x0 = 0``).
    key : str
        The trial's content key, what the hold-out split and the order of the trials in
        every fit and check derive from: the store's key (a hash of the plant's hash, the
        design and the seed, :meth:`lim.core.base.trial.TrialSpec.key`), or, when none is
        given, a hash of the signals (:func:`signal_key`; ``dataclasses.replace`` keeps the
        key it is given: pass ``key=""`` with new signals to derive it again).

    Examples
    --------
    >>> from lim.core import ChannelTrial, TrialSpec, load_plant, simulate_trials
    >>> [r] = simulate_trials(load_plant(None), [TrialSpec.single("n", 1.0, 20.0, 3, 400.0)])
    >>> trial = ChannelTrial(r.spec.seed, r.du, r.dy, r.ua)
    >>> trial.du.shape, trial.at_rest, len(trial.key)
    ((4001, 2), True, 32)
    """

    trial_id: int | str
    du: np.ndarray
    dy: np.ndarray
    ua: np.ndarray | None = None
    at_rest: bool = True
    key: str = ""

    def __post_init__(self) -> None:
        if not self.key:  # frozen: the derived key is set once, here
            object.__setattr__(self, "key", signal_key(self.du, self.dy, self.ua))


def signal_key(du: np.ndarray, dy: np.ndarray, ua: np.ndarray | None = None) -> str:
    """Content key of a trial given by its signals alone: SHA-256 of their shapes and
    float64 bytes (32 hex digits, as a stored trial's key). Two trials with the same
    signals get the same key, whatever they are called."""
    h = hashlib.sha256(b"lim-signals-v1")
    for x in (du, dy, ua):
        if x is None:
            h.update(b"none")
            continue
        a = np.ascontiguousarray(x, dtype=np.float64)
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:32]


def content_order(trials: Sequence[ChannelTrial]) -> list[ChannelTrial]:
    """``trials`` sorted by their content key: the order every fit and check takes them
    in, so floating-point sums over trials are the same whichever order they were stored.

    Raises
    ------
    BadInput
        Two trials with the same key (the same trial twice).
    """
    ordered = sorted(trials, key=lambda t: t.key)
    for a, b in zip(ordered, ordered[1:], strict=False):
        if a.key == b.key:
            raise BadInput(f"trials {a.trial_id} and {b.trial_id} are the same trial "
                           f"(content key {a.key})", param="trials", value=b.trial_id)
    return ordered


def at_rest(du: np.ndarray, dy: np.ndarray, dt_s: float,
            tolerance: Sequence[float] = REST_RATE_TOLERANCE,
            window_s: float = REST_WINDOW_S) -> bool:
    """Whether a trial starts at rest: the initial rate of every output deviation (slope of
    a straight line fitted to its first ``window_s``) within ``tolerance`` [unit/s].

    Noisy positions (GPS) can read as motion; the initial state is then estimated, which
    costs little. ``du`` is accepted for symmetry with the trial and not used.
    """
    k = max(3, int(round(window_s / dt_s)) + 1)
    head = np.asarray(dy, dtype=float)[:k]
    t = np.arange(head.shape[0]) * dt_s
    slope = np.polyfit(t, head, 1)[0] if head.shape[0] >= 2 else np.zeros(head.shape[1])
    tol = np.asarray(tolerance, dtype=float)
    tol = np.resize(tol, np.shape(slope))
    return bool(np.all(np.abs(slope) <= tol))


# ---------------------------------------------------------------- decimation

def decimation_factor(dt_s: float, ts_s: float) -> int:
    """``q = ts_s / dt_s`` as a whole number; raises :class:`BadInput` otherwise."""
    if not np.isfinite(dt_s) or dt_s <= 0:
        raise BadInput(f"must be a finite number > 0, got {dt_s!r}", param="dt_s", value=dt_s)
    if not np.isfinite(ts_s) or ts_s <= 0:
        raise BadInput(f"must be a finite number > 0, got {ts_s!r}", param="ts_s", value=ts_s)
    q = ts_s / dt_s
    if abs(q - round(q)) > 1e-9 * max(1.0, q) or round(q) < 1:
        raise BadInput(f"{ts_s!r} s is not a whole multiple of the trial step {dt_s!r} s",
                       param="ts_s", value=ts_s)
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
                       f"filter ({pad + 1} samples for decimation by {q})", param="y")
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
        raise BadInput(f"{ts_s:g} s is too long for a {dt_s * (len(dy) - 1):g}-s trial (at "
                       f"most {dt_s * ((len(dy) - 1) // 8):g} s)", param="ts_s", value=ts_s)
    return decimate_inputs(du, q), decimate_outputs(dy, q)


def model_data(trials: Sequence[ChannelTrial], imap: InputMap, dt_s: float, ts_s: float
               ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Model inputs and outputs of trials at the identification sample time: the input map
    applied at ``dt_s``, then :func:`decimate`."""
    vs, ys = [], []
    for t in trials:
        v = imap.model_inputs(t.du, t.ua)
        bad = np.argwhere(~np.isfinite(v))
        if bad.size or not np.all(np.isfinite(t.dy)):
            raise BadInput(f"trial {t.trial_id}: NaN/inf in its inputs or outputs",
                           param="trials")
        vd, yd = decimate(v, t.dy, dt_s, ts_s)
        vs.append(vd)
        ys.append(yd)
    return vs, ys
