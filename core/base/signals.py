"""Identification input signals: band-limited white noise, RBS and PRBS.

All generators return *deviations* from the operating point, one value per sample at
``t_k = k dt_s``, and are pure functions of their seeded generator: the same
``numpy.random.Generator`` state gives the same sequence bit for bit.

Change period semantics (all three kinds): ``period_s`` is how long a value is held.

- ``band_limited_white_noise``: as Simulink's Band-Limited White Noise block is used in the
  paper: a Gaussian value of standard deviation ``std`` drawn every ``period_s`` and held.
- ``rbs``: MATLAB ``idinput(N, 'rbs', [0 B], [-a a])``: Gaussian white noise band-limited to
  ``[0, B]`` (fractions of the Nyquist frequency) by an ideal filter, then its sign. Here
  ``B = dt_s / period_s``, so the cut-off is ``1 / (2 period_s)`` Hz and the sign changes on
  average about once per ``period_s``, not at fixed instants.
- ``prbs``: MATLAB ``idinput(N, 'prbs', [0 B], [-a a])``: a maximum-length binary sequence
  whose value is constant over clock periods of ``1/B`` samples, i.e. ``period_s``. idinput's
  sequence is fixed; here the generator picks the initial shift-register state, so the seed
  selects one of the ``2^nbits - 1`` circular shifts of the m-sequence.

:func:`design_inputs` turns a :class:`~lim.core.base.trial.TrialSpec` into absolute, clipped
commands for a plant.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.signal import max_len_seq

from lim.core.base.errors import BadInput
from lim.core.base.trial import TrialSpec


def _hold_index(n_samples: int, dt_s: float, period_s: float) -> np.ndarray:
    """Index of the held value for each sample: ``floor(k dt / period)``, robust to rounding."""
    k = np.arange(n_samples)
    return np.floor(k * (dt_s / period_s) + 1e-9).astype(np.int64)


def _check(n_samples: int, dt_s: float, level: float, period_s: float, what: str) -> None:
    if int(n_samples) != n_samples or n_samples < 0:
        raise BadInput(f"must be a whole number >= 0, got {n_samples!r}", param="n_samples",
                       value=n_samples)
    if not (math.isfinite(dt_s) and dt_s > 0):
        raise BadInput(f"must be a finite number > 0, got {dt_s!r}", param="dt_s", value=dt_s)
    if not (math.isfinite(level) and level >= 0):
        raise BadInput(f"must be a finite number >= 0, got {level!r}", param=what, value=level)
    if not (math.isfinite(period_s) and period_s >= dt_s * (1 - 1e-9)):
        raise BadInput(f"{period_s!r} s must be finite and not shorter than the step "
                       f"{dt_s!r} s", param="period_s", value=period_s)


def band_limited_white_noise(n_samples: int, dt_s: float, std: float, period_s: float,
                             rng: np.random.Generator) -> np.ndarray:
    """Gaussian values of standard deviation ``std``, each held for ``period_s``.

    Parameters
    ----------
    n_samples : int
        Number of samples (at ``k dt_s``).
    dt_s : float
        Sample time [s].
    std : float
        Standard deviation, in the input's unit.
    period_s : float
        Change period [s], at least ``dt_s``; a value is drawn at every multiple of it.
    rng : numpy.random.Generator

    Returns
    -------
    ndarray, shape (n_samples,)
    """
    _check(n_samples, dt_s, std, period_s, "std")
    idx = _hold_index(n_samples, dt_s, period_s)
    n_values = int(idx[-1]) + 1 if n_samples else 0
    return std * rng.standard_normal(n_values)[idx]


def rbs(n_samples: int, dt_s: float, amplitude: float, period_s: float,
        rng: np.random.Generator) -> np.ndarray:
    """Random binary signal ``+-amplitude``, band-limited as ``idinput('rbs', [0 B])``.

    Parameters
    ----------
    n_samples, dt_s, rng
        As :func:`band_limited_white_noise`.
    amplitude : float
        Level ``a``: the signal takes the values ``-a`` and ``+a``.
    period_s : float
        Change period [s]; the pass band is ``[0, B]`` with ``B = dt_s / period_s``.

    Returns
    -------
    ndarray, shape (n_samples,)
    """
    _check(n_samples, dt_s, amplitude, period_s, "amplitude")
    if n_samples == 0:
        return np.zeros(0)
    band = dt_s / period_s
    noise = rng.standard_normal(n_samples)
    if band < 1:
        spec = np.fft.rfft(noise)
        freq = np.fft.rfftfreq(n_samples)  # cycles per sample; Nyquist is 0.5
        spec[freq > 0.5 * band] = 0.0
        noise = np.fft.irfft(spec, n_samples)
    return amplitude * np.where(noise >= 0, 1.0, -1.0)


def prbs(n_samples: int, dt_s: float, amplitude: float, period_s: float,
         rng: np.random.Generator, nbits: int | None = None) -> np.ndarray:
    """Pseudo-random binary sequence ``+-amplitude`` with clock period ``period_s``.

    Parameters
    ----------
    n_samples, dt_s, rng
        As :func:`band_limited_white_noise`.
    amplitude : float
        Level ``a``: the signal takes the values ``-a`` and ``+a``.
    period_s : float
        Clock period [s]: the value is constant over each ``period_s``.
    nbits : int, optional
        Shift-register length; by default the smallest (at least 2) whose sequence of
        ``2^nbits - 1`` clock periods covers the trial, so no period repeats within it.

    Returns
    -------
    ndarray, shape (n_samples,)
    """
    _check(n_samples, dt_s, amplitude, period_s, "amplitude")
    if n_samples == 0:
        return np.zeros(0)
    idx = _hold_index(n_samples, dt_s, period_s)
    n_clock = int(idx[-1]) + 1
    if nbits is None:
        nbits = max(2, math.ceil(math.log2(n_clock + 1)))
    if not 2 <= nbits <= 32:
        raise BadInput(f"must be within 2..32, got {nbits!r}", param="nbits", value=nbits)
    state = rng.integers(0, 2, size=nbits)
    if not state.any():
        state[0] = 1  # the all-zero register never leaves zero
    seq = max_len_seq(nbits, state=state, length=n_clock)[0]
    return amplitude * (2.0 * seq[idx] - 1.0)


GENERATORS: dict[str, Callable[[int, float, float, float, np.random.Generator], np.ndarray]]
GENERATORS = {"blwn": band_limited_white_noise, "rbs": rbs, "prbs": prbs}
"""Signal kind -> generator ``f(n_samples, dt_s, level, period_s, rng)``."""


def design_inputs(plant, spec: TrialSpec) -> tuple[np.ndarray, float]:
    """Absolute commands of one trial, kept within the plant's design bands and limits.

    Input ``k`` of the plant draws from ``numpy.random.default_rng([spec.seed, k])``, so
    a trial's inputs depend only on its own spec. Inputs without a design stay at the
    operating point. Each designed value is clipped (saturated) to the input's design band,
    when the plant declares one (the paper: "azipod set-points should oscillate between 6
    and 8"), else to its actuator limits: a value within the band is exactly the value the
    same seed gives without one, so trials stay comparable.

    Parameters
    ----------
    plant : lim.core.plant.Plant
    spec : TrialSpec

    Returns
    -------
    commands : ndarray, shape (spec.n_steps + 1, n_inputs)
        Absolute input values at ``t_k = k dt`` (input units); the command of sample ``k``
        is held over step ``k``; the last sample is the value the sequence holds at the
        end of the trial.
    clipped_fraction : float
        Share of samples where at least one input was clipped (to its band or limits).
    """
    n_samples = spec.n_steps + 1
    op = plant.operating_inputs()
    commands = np.tile(op, (n_samples, 1))
    hit = np.zeros(n_samples, dtype=bool)
    bands = getattr(plant, "input_bands", {}) or {}
    for design in spec.designs:
        k = plant.input_index(design.input)
        rng = np.random.default_rng([spec.seed, k])
        col = op[k] + GENERATORS[design.kind](n_samples, spec.dt_s, design.std,
                                              design.period_s, rng)
        lo, hi = bands.get(design.input, (plant.input_lower[k], plant.input_upper[k]))
        hit |= (col < lo) | (col > hi)
        commands[:, k] = np.minimum(np.maximum(col, lo), hi)
    fraction = float(np.count_nonzero(hit)) / n_samples if n_samples else 0.0
    return commands, fraction
