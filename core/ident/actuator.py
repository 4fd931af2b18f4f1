"""The actuator of a command-driven LIM: a first-order lag from the command to the achieved input.

An MPC decides commands, but a servo delivers them late: the built-in ship's pods follow their
angle command through a 0.5-s lag, rate-limited at 15 deg/s, so in the first second after a
step the pod has delivered only about 57 % of it. A LIM fed the achieved angle fits the ship
well and the MPC badly. The ``servo`` input map (:mod:`lim.core.ident.input_map`) identifies
the ship from the achieved input (as ``actuated``), identifies the actuator's lag from the
trials that record both command and achieved input (:func:`fit_lag`), and prepends the lag to
the model as one more state (:func:`with_actuator`): the model's input is the command.

**The lag** ``a' = (c - a) / T`` is estimated at the trials' step ``dt`` by least squares on
the one-step equation ``a[k+1] - a[k] = (1 - exp(-dt / T)) (c[k] - a[k])``, leaving out the
samples where the actuator moves at its largest observed rate (the rate limit, reported as
``rate_limit_per_s`` when samples sit on it): exact for a linear lag without noise. Without a
recorded achieved input, the plant's declared time constant
(:attr:`~lim.core.plant.info.ChannelInfo.actuator_time_constant_s`) stands in
(``source = "declared"``), and the ship part is estimated from the declared lag's response.

**The augmented model.** The ship part's input ``v[k]`` is the mean of the achieved input over
the hold interval ``[k ts, (k+1) ts)`` (:func:`lim.core.ident.data.decimate_inputs`: the mean
of its ``q = ts / dt`` samples). Under a command ``c`` held over the interval, from the
actuator state ``a[k]`` at its start, that mean is ``v = (1 - b) c + b a[k]`` with
``b = (1 - alpha) / (q (1 - alpha_dt))``, ``alpha = exp(-ts / T)``, ``alpha_dt = exp(-dt / T)``,
and ``a[k+1] = alpha a[k] + (1 - alpha) c``. So, for the column ``B_j`` of that input::

    [x; a][k+1] = [[A, b B_j], [0, alpha]] [x; a][k] + [(1 - b) B_j; 1 - alpha] c[k]
    y[k]        = [C, b D_j] [x; a][k] + (1 - b) D_j c[k]

exact for commands that change on multiples of ``ts``, the identified ship part unchanged.
The actuator state is appended last (the integrators stay first); the model's
``identification["actuator"]`` names it.

**The rate limit** is not linear: a command jump larger than ``rate T`` (the ship: 7.5 deg)
from where the actuator stands saturates it, and the model then leads the plant. The design
range where command-fed models hold is in the docs (``docs/actuator.md``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace

import numpy as np
from scipy.signal import lfilter

from lim.core.base.errors import BadInput

SOURCES = ("identified", "declared")

RATE_MARGIN = 0.9
"""Samples moving at more than this share of the largest observed rate are left out of the
lag's fit (the actuator may be rate-limited there)."""

AT_LIMIT = 0.999
"""A sample moving at more than this share of the largest observed rate sits on the limit."""

MIN_AT_LIMIT = 5
"""Samples on the limit before a rate limit is reported (a few largest steps are not one)."""


@dataclass(frozen=True)
class ActuatorLag:
    """A first-order lag from one plant input's command to its achieved value.

    Attributes
    ----------
    input : str
        The plant input.
    time_constant_s : float
        ``T`` of ``a' = (c - a) / T`` [s].
    source : str
        ``"identified"`` (from trials recording both) or ``"declared"`` (by the plant).
    rate_limit_per_s : float or None
        The largest rate observed when samples sit on it [input unit / s]; ``None``: no rate
        limit seen (or declared lag).
    saturated_share : float
        Share of the moving samples that sit on the rate limit (0 when none is seen).
    samples : int
        Samples the fit used.
    """

    input: str
    time_constant_s: float
    source: str = "identified"
    rate_limit_per_s: float | None = None
    saturated_share: float = 0.0
    samples: int = 0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.time_constant_s) and self.time_constant_s > 0):
            raise BadInput(f"must be a finite number > 0, got {self.time_constant_s!r}",
                           param="actuator_time_constant_s", value=self.time_constant_s)
        if self.source not in SOURCES:
            raise BadInput(f"unknown source {self.source!r} (expected one of "
                           f"{', '.join(SOURCES)})", param="actuator", value=self.source)

    def to_dict(self) -> dict:
        return asdict(self)

    def respond(self, command: np.ndarray, dt_s: float) -> np.ndarray:
        """The achieved input (K,) of the lag from rest for commands (K,) held over steps of
        ``dt_s`` [s], sampled at the start of each step (as a trial records it)."""
        alpha = np.exp(-dt_s / self.time_constant_s)
        # a[k+1] = alpha a[k] + (1 - alpha) c[k], a[0] = 0
        return lfilter([0.0, 1.0 - alpha], [1.0, -alpha], np.asarray(command, dtype=float))


def fit_lag(commands: Sequence[np.ndarray], achieved: Sequence[np.ndarray], dt_s: float,
            input_name: str) -> ActuatorLag:
    """Estimate the lag of one input from trials recording its command and achieved value.

    Parameters
    ----------
    commands, achieved : sequence of ndarray, each shape (K_i,)
        Command and achieved deviations of the input per trial, at step ``dt_s`` [s].
    input_name : str

    Returns
    -------
    ActuatorLag

    Raises
    ------
    BadInput
        The input never moves, or it moves faster than a lag allows (``param``
        ``input_map``).

    Examples
    --------
    A lag of 0.5 s recovered from its own response:

    >>> import numpy as np
    >>> c = np.repeat([0.0, 2.0, -1.0, 3.0], 20)
    >>> a = ActuatorLag("delta", 0.5).respond(c, 0.1)
    >>> round(fit_lag([c], [a], 0.1, "delta").time_constant_s, 6)
    0.5
    """
    steps, gaps = [], []
    for c, a in zip(commands, achieved, strict=True):
        c = np.asarray(c, dtype=float)
        a = np.asarray(a, dtype=float)
        steps.append(np.diff(a))
        gaps.append(c[:-1] - a[:-1])
    step = np.concatenate(steps) if steps else np.zeros(0)
    gap = np.concatenate(gaps) if gaps else np.zeros(0)
    if not (np.all(np.isfinite(step)) and np.all(np.isfinite(gap))):
        raise BadInput(f"{input_name}: NaN/inf in its command or achieved values",
                       param="trials")
    fastest = float(np.max(np.abs(step))) if step.size else 0.0
    if fastest == 0.0:
        raise BadInput(f"{input_name} never moves in the trials: no actuator lag to estimate",
                       param="input_map", value="servo")
    moving = np.abs(step) > 1e-9 * fastest
    on_limit = np.abs(step) >= AT_LIMIT * fastest
    keep = (np.abs(step) < RATE_MARGIN * fastest) & (np.abs(gap) > 0)
    if not keep.any():  # every sample at the largest rate: the fastest steps are all we have
        keep = np.abs(gap) > 0
    gain = float(np.dot(step[keep], gap[keep]) / np.dot(gap[keep], gap[keep]))
    if not 0.0 < gain < 1.0:
        raise BadInput(f"{input_name}: the achieved input does not follow its command as a "
                       f"lag (one-step gain {gain:.3g}, expected within 0..1)",
                       param="input_map", value="servo")
    # on the limit: at the largest rate where the lag alone would have moved faster (the
    # largest steps of a signal that never saturates do not count)
    held_back = on_limit & (np.abs(gain * gap) > (1.0 + 1e-2) * np.abs(step))
    limited = int(held_back.sum()) >= MIN_AT_LIMIT
    return ActuatorLag(input_name, float(-dt_s / np.log1p(-gain)), "identified",
                       fastest / dt_s if limited else None,
                       float(held_back.sum() / max(int(moving.sum()), 1)) if limited else 0.0,
                       int(keep.sum()))


def rate_limited_share(achieved: Sequence[np.ndarray], dt_s: float, rate_limit_per_s: float
                       ) -> float:
    """Share of the samples (all trials) where the achieved input moves at its rate limit
    [input unit / s] (within 0.1 %)."""
    steps = np.concatenate([np.abs(np.diff(np.asarray(a, dtype=float))) for a in achieved])
    return float(np.mean(steps >= AT_LIMIT * rate_limit_per_s * dt_s)) if steps.size else 0.0


def hold_mean_weight(lag: ActuatorLag, ts_s: float, dt_s: float) -> float:
    """``b`` of the module docstring: the weight of the actuator state in the hold-interval
    mean of the achieved input."""
    q = int(round(ts_s / dt_s))
    alpha_dt = np.exp(-dt_s / lag.time_constant_s)
    return float((1.0 - alpha_dt**q) / (q * (1.0 - alpha_dt)))


def with_actuator(model, lag: ActuatorLag, dt_s: float, column: int | None = None):
    """The model with the actuator's lag prepended to one input: its input is the command.

    Parameters
    ----------
    model : LimModel
        Identified from the achieved input (the hold-interval means of its ``dt_s`` samples).
    lag : ActuatorLag
    dt_s : float
        The trials' step [s] (the hold-interval mean is over ``ts / dt`` samples).
    column : int, optional
        The model input the lag drives (default: the input map's term of ``lag.input``).

    Returns
    -------
    LimModel
        One more state (the last: the actuator's), the term's source ``command``,
        ``identification["actuator"]`` the lag, its state and its weights.
    """
    imap = model.input_map
    if column is None:
        if imap is None:
            raise BadInput("a model without an input map has no term to prepend a lag to",
                           param="model")
        column = next((j for j, t in enumerate(imap.terms) if t.input == lag.input), None)
        if column is None:
            raise BadInput(f"the model has no input of {lag.input!r}", param="model",
                           value=lag.input)
    n, m = model.B.shape
    alpha = float(np.exp(-model.ts_s / lag.time_constant_s))
    b = hold_mean_weight(lag, model.ts_s, dt_s)
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = model.A
    A[:n, n] = b * model.B[:, column]
    A[n, n] = alpha
    B = np.vstack([model.B, np.zeros((1, m))])
    B[:n, column] = (1.0 - b) * model.B[:, column]
    B[n, column] = 1.0 - alpha
    C = np.hstack([model.C, b * model.D[:, [column]]])
    D = model.D.copy()
    D[:, column] *= 1.0 - b
    record = {**model.identification,
              "actuator": {**lag.to_dict(), "state": n, "state_name": f"{lag.input}_actuator",
                           "pole": alpha, "hold_mean_weight": b, "dt_s": float(dt_s)}}
    if imap is None:
        return replace(model, A=A, B=B, C=C, D=D, identification=record)
    commanded = replace(imap, terms=tuple(replace(t, source="command")
                                          if t.input == lag.input else t for t in imap.terms))
    record["estimation_input_map"] = record.get("input_map")
    record["input_map"] = commanded.to_dict()
    return replace(model, A=A, B=B, C=C, D=D, input_map=commanded, identification=record)


def actuator_states(model) -> dict[str, int]:
    """Input -> the index of its actuator state, for a channel or a merged model."""
    act = (model.identification or {}).get("actuator")
    if act:
        return {act["input"]: int(act["state"])}
    return {k: int(v) for k, v in (model.provenance.get("actuator_states") or {}).items()}
