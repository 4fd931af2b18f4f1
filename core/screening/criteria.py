"""Signal-shape measures used by screening: oscillation, monotonicity, circulation.

The paper asks that output deviations "oscillate around 0", are "not monotonic" and that the
ship "does not circulate". Each idea is made a number here, so a screening criterion is a
measured value and a limit. Every function takes a signal of shape (..., K) (leading axes are
trials, the last axis is time, uniformly sampled) and returns one value per signal, shape (...).

Let ``x[0..K-1]`` be one signal and ``A = max_k |x[k]|`` its peak magnitude.

Zero crossings with hysteresis (:func:`zero_crossings`)
    With the band ``h = f_h * A`` (``f_h`` = ``hysteresis_fraction``, default 0.1), each sample
    gets a side ``s[k] = +1`` if ``x[k] > h``, ``-1`` if ``x[k] < -h``, else the side of the
    previous sample (initially none). The measure is the number of times the side flips
    between +1 and -1. Wiggles inside the band (noise, a signal hovering at 0) never count;
    because the band scales with ``A``, the count does not depend on the signal's unit.

Sign balance (:func:`sign_balance`)
    ``B = |sum_k x[k]| / sum_k |x[k]|`` in [0, 1]: the signed area over the absolute area.
    0 when the areas above and below 0 are equal (a sine over whole periods, noise), 1 when the
    signal never changes sign (a ramp, a one-sided drift). 0 for an all-zero signal.

Longest monotonic share (:func:`monotonic_share`)
    The signal is cut into legs at its turning points with a dead band ``d = f_d * A``
    (``f_d`` = ``dead_band_fraction``, default 0.05): a rising leg ends at its running maximum
    once the signal has fallen more than ``d`` below it, a falling leg ends at its running
    minimum once the signal has risen more than ``d`` above it (the first leg starts at sample 0
    and takes the direction of the first move larger than ``d``; the last leg ends at sample
    K-1). Within a leg the signal is monotonic up to reversals of at most ``d``. The measure is
    the longest leg's length over the trial's length, ``max_i (t_{i+1} - t_i) / (K - 1)``, in
    (0, 1]: 1 for a ramp (with or without small noise), about ``P / (2 T)`` for a sine of
    period ``P`` over a trial of length ``T``.

Oscillates around 0 (:func:`oscillates`)
    ``crossings >= c_min`` and ``B <= B_max`` and ``monotonic share <= M_max``; a signal whose
    peak stays within a small "quiet" limit (``A <= quiet_abs``) passes regardless: it is
    indistinguishable from 0 at the resolution the criteria care about.

Circulates (:func:`circulates`)
    ``max_k |dpsi[k]| > limit_deg`` (default 90 deg): the ship has turned away from its
    reference course by more than a right angle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from lim.core.base.errors import BadInput


def _as_2d(x: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    """Signals (..., K) as a contiguous float (M, K) array, and the leading shape."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 0 or a.shape[-1] < 2:
        raise BadInput(f"a signal needs at least 2 samples, got shape {a.shape}", param="x")
    lead = a.shape[:-1]
    return np.ascontiguousarray(a.reshape(-1, a.shape[-1])), lead


def peak_abs(x: np.ndarray) -> np.ndarray:
    """``max_k |x[k]|`` per signal, shape (...)."""
    a, lead = _as_2d(x)
    return _peak_kernel(a).reshape(lead)


@numba.njit(cache=True, nogil=True)
def _crossings_kernel(x: np.ndarray, band: np.ndarray) -> np.ndarray:  # pragma: no cover
    m, k = x.shape
    out = np.zeros(m)
    for i in range(m):
        h = band[i]
        side = 0
        count = 0
        for j in range(k):
            v = x[i, j]
            s = 1 if v > h else (-1 if v < -h else 0)
            if s != 0:
                if side != 0 and s != side:
                    count += 1
                side = s
        out[i] = count
    return out


def zero_crossings(x: np.ndarray, hysteresis_fraction: float = 0.1) -> np.ndarray:
    """Zero crossings with a hysteresis band of ``hysteresis_fraction * max|x|``.

    Parameters
    ----------
    x : ndarray, shape (..., K)
        Signals, any unit.
    hysteresis_fraction : float
        Half-width of the band around 0 as a share of each signal's peak magnitude, in [0, 1).

    Returns
    -------
    ndarray, shape (...)
        Number of side flips (float, a whole number).
    """
    if not 0 <= hysteresis_fraction < 1:
        raise BadInput(f"must be in [0, 1), got {hysteresis_fraction!r}",
                       param="hysteresis_fraction", value=hysteresis_fraction)
    a, lead = _as_2d(x)
    return _crossings_kernel(a, hysteresis_fraction * _peak_kernel(a)).reshape(lead)


def sign_balance(x: np.ndarray) -> np.ndarray:
    """``|sum x| / sum |x|`` per signal, in [0, 1]; 0 for an all-zero signal.

    Parameters
    ----------
    x : ndarray, shape (..., K)

    Returns
    -------
    ndarray, shape (...)
    """
    a = np.asarray(x, dtype=float)
    absolute = np.sum(np.abs(a), axis=-1)
    signed = np.abs(np.sum(a, axis=-1))
    return np.divide(signed, absolute, out=np.zeros_like(absolute), where=absolute > 0)


@numba.njit(cache=True, nogil=True)
def _longest_leg_kernel(x: np.ndarray, dead: np.ndarray) -> np.ndarray:  # pragma: no cover
    m, k = x.shape
    out = np.zeros(m)
    for i in range(m):
        d = dead[i]
        start = 0
        trend = 0
        ext = x[i, 0]
        ext_j = 0
        longest = 0
        for j in range(1, k):
            v = x[i, j]
            if trend == 0:
                if v - x[i, 0] > d:
                    trend = 1
                    ext = v
                    ext_j = j
                elif x[i, 0] - v > d:
                    trend = -1
                    ext = v
                    ext_j = j
            elif trend == 1:
                if v >= ext:
                    ext = v
                    ext_j = j
                elif ext - v > d:
                    longest = max(longest, ext_j - start)
                    start = ext_j
                    trend = -1
                    ext = v
                    ext_j = j
            else:
                if v <= ext:
                    ext = v
                    ext_j = j
                elif v - ext > d:
                    longest = max(longest, ext_j - start)
                    start = ext_j
                    trend = 1
                    ext = v
                    ext_j = j
        longest = max(longest, k - 1 - start)
        out[i] = longest / (k - 1)
    return out


def monotonic_share(x: np.ndarray, dead_band_fraction: float = 0.05) -> np.ndarray:
    """Share of the trial covered by the longest monotonic leg (dead band ``f_d * max|x|``).

    Parameters
    ----------
    x : ndarray, shape (..., K)
        Uniformly sampled signals.
    dead_band_fraction : float
        Reversals up to this share of each signal's peak magnitude are ignored, in [0, 1).

    Returns
    -------
    ndarray, shape (...)
        In (0, 1]; 1 means the whole trial is one monotonic leg.
    """
    if not 0 <= dead_band_fraction < 1:
        raise BadInput(f"must be in [0, 1), got {dead_band_fraction!r}",
                       param="dead_band_fraction", value=dead_band_fraction)
    a, lead = _as_2d(x)
    return _longest_leg_kernel(a, dead_band_fraction * _peak_kernel(a)).reshape(lead)


@numba.njit(cache=True, nogil=True)
def _peak_kernel(x: np.ndarray) -> np.ndarray:  # pragma: no cover
    m, k = x.shape
    out = np.zeros(m)
    for i in range(m):
        p = 0.0
        for j in range(k):
            v = abs(x[i, j])
            if v > p:
                p = v
        out[i] = p
    return out


def shape_measures(x: np.ndarray, hysteresis_fraction: float = 0.1,
                   dead_band_fraction: float = 0.05) -> dict[str, np.ndarray]:
    """All measures of signals (..., K) at once, each computed as its function above.

    Returns
    -------
    dict with ``peak`` (max abs, unit of x), ``crossings``, ``balance`` and ``monotonic``,
    each of shape (...). One pass for the peaks, then compiled loops: the fast path of
    batch screening.
    """
    if not 0 <= hysteresis_fraction < 1:
        raise BadInput(f"must be in [0, 1), got {hysteresis_fraction!r}",
                       param="hysteresis_fraction", value=hysteresis_fraction)
    if not 0 <= dead_band_fraction < 1:
        raise BadInput(f"must be in [0, 1), got {dead_band_fraction!r}",
                       param="dead_band_fraction", value=dead_band_fraction)
    a, lead = _as_2d(x)
    peak = _peak_kernel(a)
    return {"peak": peak.reshape(lead),
            "crossings": _crossings_kernel(a, hysteresis_fraction * peak).reshape(lead),
            "balance": sign_balance(a).reshape(lead),
            "monotonic": _longest_leg_kernel(a, dead_band_fraction * peak).reshape(lead)}


@dataclass(frozen=True)
class OscillationTest:
    """Thresholds of "oscillates around 0" (see the module docstring for the formulas).

    Attributes
    ----------
    min_crossings : float
        Fewest zero crossings (with hysteresis) an oscillating signal makes.
    max_sign_balance : float
        Largest ``|sum x| / sum |x|`` of a signal that oscillates around 0, in [0, 1].
    max_monotonic_share : float
        Largest share of the trial its longest monotonic leg may cover, in (0, 1].
    hysteresis_fraction : float
        Crossing band as a share of the peak magnitude.
    dead_band_fraction : float
        Monotonic-leg dead band as a share of the peak magnitude.
    """

    min_crossings: float = 1.0
    max_sign_balance: float = 0.8
    max_monotonic_share: float = 0.6
    hysteresis_fraction: float = 0.1
    dead_band_fraction: float = 0.05

    def __post_init__(self) -> None:
        checks = {
            "min_crossings": self.min_crossings >= 0,
            "max_sign_balance": 0 <= self.max_sign_balance <= 1,
            "max_monotonic_share": 0 < self.max_monotonic_share <= 1,
            "hysteresis_fraction": 0 <= self.hysteresis_fraction < 1,
            "dead_band_fraction": 0 <= self.dead_band_fraction < 1,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not (np.isfinite(value) and ok):
                raise BadInput(f"out of range, got {value!r}", param=name, value=value)

    def measure(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """The three measures of signals (..., K): ``crossings``, ``balance``, ``monotonic``."""
        return {
            "crossings": zero_crossings(x, self.hysteresis_fraction),
            "balance": sign_balance(x),
            "monotonic": monotonic_share(x, self.dead_band_fraction),
        }

    def passes(self, measures: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Which measures pass their threshold, same keys and shapes as ``measures``."""
        return {
            "crossings": measures["crossings"] >= self.min_crossings,
            "balance": measures["balance"] <= self.max_sign_balance,
            "monotonic": measures["monotonic"] <= self.max_monotonic_share,
        }


def oscillates(x: np.ndarray, test: OscillationTest | None = None,
               quiet_abs: float | None = None) -> np.ndarray:
    """Whether each signal oscillates around 0.

    Parameters
    ----------
    x : ndarray, shape (..., K)
    test : OscillationTest, optional
        Thresholds (defaults of :class:`OscillationTest`).
    quiet_abs : float, optional
        A signal whose peak magnitude is at most this passes regardless (same unit as ``x``).

    Returns
    -------
    ndarray of bool, shape (...)
    """
    test = test or OscillationTest()
    ok = test.passes(test.measure(x))
    result = ok["crossings"] & ok["balance"] & ok["monotonic"]
    if quiet_abs is not None:
        result = result | (peak_abs(x) <= quiet_abs)
    return result


def circulates(dpsi_deg: np.ndarray, limit_deg: float = 90.0) -> np.ndarray:
    """Whether the heading deviation ever exceeds ``limit_deg`` in magnitude.

    Parameters
    ----------
    dpsi_deg : ndarray, shape (..., K)
        Unwrapped heading deviation [deg].
    limit_deg : float
        Largest turn away from the reference course that is not circulation [deg].

    Returns
    -------
    ndarray of bool, shape (...)
    """
    return peak_abs(dpsi_deg) > limit_deg
