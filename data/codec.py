"""Compression of a trial's signals: pure functions, cheap enough for sweep workers.

A sweep encodes in its worker processes (:func:`encode_signals`) and the parent only
inserts the bytes, so the codec must be fast per core. Each array is stored column by
column (one signal contiguous), its bytes *shuffled* (all first bytes of the values, then
all second bytes, ...) so sign/exponent bytes sit together, then zlib level 1.

Measured on 600-s trials of the default plant at dt 0.1 s (6001 samples, du (6001, 2),
dy (6001, 3): 240 kB as float64), one core, machine otherwise idle
(``python bench/store.py`` prints the current figures):

=====================  ============  =============  ======  ========
codec                  size / trial  encode / core  decode  lossless
=====================  ============  =============  ======  ========
``f8-shuffle-zlib1``   70.6 kB       1.70 ms        0.57 ms yes
``f4-shuffle-zlib1``   29.3 kB       0.72 ms        0.39 ms no: float32, rel. error <= 6e-8
=====================  ============  =============  ======  ========

The default is ``f4-shuffle-zlib1``: float32 keeps 7 significant digits (6 um on 100 m,
1e-5 deg on 100 deg), far below any sensor or identification tolerance, at 2.4 times less
disk and encode time than float64 — 1,700 encodes/s on 2 cores would eat most of the
sweep's budget for 500 trials/s end to end. Screening runs on the float64 signals before
encoding, so stored verdicts are those of the simulation itself (same seed, same stored
bytes). Time is never lossy: ``t_s`` is not stored when it equals
``t0 + arange(K) * dt`` bit for bit, otherwise it is stored with the float64 codec.
Every stored row names its codec, so both decode forever.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from lim.core.base.errors import BadInput
from lim.core.base.trial import TrialResult

CODECS = {"f4-shuffle-zlib1": np.float32, "f8-shuffle-zlib1": np.float64}
"""Codec name -> stored dtype."""

DEFAULT_CODEC = "f4-shuffle-zlib1"
LOSSLESS_CODEC = "f8-shuffle-zlib1"


@dataclass(frozen=True)
class EncodedSignals:
    """A trial's signals ready for the ``signals`` table (picklable, for worker processes).

    Attributes
    ----------
    codec : str
        One of :data:`CODECS`.
    n_samples : int
        K, the number of samples.
    n_inputs : int
        Columns of ``du``.
    dt_s : float
        Sample step [s].
    t0_s : float
        First sample time [s].
    du, dy : bytes
        Encoded arrays of shapes (K, n_inputs) and (K, n_outputs).
    t : bytes or None
        Encoded ``t_s`` (float64 codec) when it is not ``t0_s + arange(K) * dt_s`` exactly.
    n_outputs : int
        Columns of ``dy``.
    ua : bytes or None
        Encoded inputs as the actuators achieved them, (K, n_inputs), when recorded.
    """

    codec: str
    n_samples: int
    n_inputs: int
    dt_s: float
    t0_s: float
    du: bytes
    dy: bytes
    t: bytes | None = None
    n_outputs: int = 3
    ua: bytes | None = None

    @property
    def nbytes(self) -> int:
        return len(self.du) + len(self.dy) + len(self.t or b"") + len(self.ua or b"")


def encode_array(a: np.ndarray, codec: str = DEFAULT_CODEC) -> bytes:
    """Encode a 1-D or 2-D float array (shape (K,) or (K, m)) with ``codec``.

    With a float32 codec, values beyond its range (a diverging trial's last samples) are
    stored as +-inf.
    """
    dtype = _dtype(codec)
    with np.errstate(over="ignore"):
        cols = np.ascontiguousarray(np.atleast_2d(np.asarray(a).T), dtype=dtype)
    planes = cols.view(np.uint8).reshape(-1, dtype().itemsize).T
    return zlib.compress(planes.tobytes(), 1)


def decode_array(blob: bytes, codec: str, shape: tuple[int, ...]) -> np.ndarray:
    """Inverse of :func:`encode_array`: a float64 array of ``shape`` ((K,) or (K, m))."""
    dtype = _dtype(codec)
    size = int(np.prod(shape))
    raw = np.frombuffer(zlib.decompress(blob), np.uint8)
    if raw.size != size * dtype().itemsize:
        raise ValueError(f"signal blob holds {raw.size} bytes, expected "
                         f"{size * dtype().itemsize} for shape {shape}")
    values = np.ascontiguousarray(raw.reshape(dtype().itemsize, size).T).view(dtype)
    cols = values.reshape(shape[::-1])
    return np.ascontiguousarray(cols.T, dtype=np.float64)


def encode_signals(result: TrialResult, codec: str = DEFAULT_CODEC) -> EncodedSignals:
    """Encode ``result.du``, ``result.dy``, ``result.ua`` and ``result.t_s``; a pure function.

    Raises :class:`BadInput` when the shapes disagree (``t_s`` (K,), ``du`` (K, m),
    ``dy`` (K, p), ``ua`` (K, m)) or ``t_s`` is not increasing with a uniform step.
    """
    _dtype(codec)
    t = np.asarray(result.t_s, dtype=np.float64)
    du = np.asarray(result.du, dtype=np.float64)
    dy = np.asarray(result.dy, dtype=np.float64)
    ua = None if result.ua is None else np.asarray(result.ua, dtype=np.float64)
    k = t.shape[0] if t.ndim == 1 else -1
    if (k < 1 or du.ndim != 2 or dy.ndim != 2 or du.shape[0] != k or dy.shape[0] != k
            or (ua is not None and ua.shape != du.shape)):
        raise BadInput(f"expected t_s (K,), du (K, m), dy (K, p), ua (K, m); got t_s "
                       f"{t.shape}, du {du.shape}, dy {dy.shape}, ua "
                       f"{None if ua is None else ua.shape}", param="result")
    dt = _step(result, t)
    t0 = float(t[0])
    exact = np.array_equal(t0 + np.arange(k) * dt, t)
    return EncodedSignals(codec, k, du.shape[1], dt, t0, encode_array(du, codec),
                          encode_array(dy, codec), None if exact else
                          encode_array(t, LOSSLESS_CODEC), dy.shape[1],
                          None if ua is None else encode_array(ua, codec))


def decode_signals(enc: EncodedSignals
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Inverse of :func:`encode_signals`: ``(t_s (K,), du (K, m), dy (K, p), ua (K, m) or
    None)``, float64."""
    k = enc.n_samples
    if enc.t is None:
        t = enc.t0_s + np.arange(k) * enc.dt_s
    else:
        t = decode_array(enc.t, LOSSLESS_CODEC, (k,))
    du = decode_array(enc.du, enc.codec, (k, enc.n_inputs))
    dy = decode_array(enc.dy, enc.codec, (k, enc.n_outputs))
    ua = None if enc.ua is None else decode_array(enc.ua, enc.codec, (k, enc.n_inputs))
    return t, du, dy, ua


def _step(result: TrialResult, t: np.ndarray) -> float:
    if result.spec is not None:
        dt = float(result.spec.dt_s)
    elif t.size > 1:
        dt = float((t[-1] - t[0]) / (t.size - 1))
    else:
        return 0.0
    if t.size > 1:
        steps = np.diff(t)
        if not np.all(np.isfinite(steps)) or np.any(np.abs(steps - dt) > 1e-6 * abs(dt) + 1e-9):
            raise BadInput(f"t_s must increase with a uniform step of {dt:g} s",
                           param="result")
    return dt


def _dtype(codec: str):
    try:
        return CODECS[codec]
    except KeyError:
        raise BadInput(f"unknown {codec!r} (expected one of {', '.join(CODECS)})",
                       param="codec", value=codec) from None
