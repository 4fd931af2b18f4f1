"""What a trial is: its design (:class:`TrialSpec`) and its signals (:class:`TrialResult`).

Units: input and output deviations in the plant's units (its declaration,
:class:`lim.core.plant.info.PlantInfo`); time [s]. A trial's channel is the name of the
input it varies, or :data:`~lim.core.plant.info.COMBINED` when every input varies.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field

import numpy as np

from lim.core.base.errors import BadInput
from lim.core.base.names import COMBINED, check_name

SIGNAL_KINDS = ("blwn", "rbs", "prbs")
"""Band-limited white noise (Simulink), random binary and pseudo-random binary (idinput)."""

MAX_SEED = 2**63
"""Seeds and ids are stored as SQLite integers: 0 <= seed < 2**63."""



MAX_PERIOD_S = 1e6
"""Longest change period a trial may have [s] (11.6 days: beyond any trial a ship sails; a
period longer than its trial holds one value throughout, which short test trials use)."""

@dataclass(frozen=True)
class InputDesign:
    """The designed sequence on one input.

    Parameters
    ----------
    input : str
        Plant input name.
    std : float
        Standard deviation (``blwn``) or amplitude (``rbs``/``prbs``) of the deviation,
        in the input's unit.
    period_s : float
        Change period: the value is held this long [s].
    kind : str
        One of :data:`SIGNAL_KINDS`.
    """

    input: str
    std: float
    period_s: float
    kind: str = "blwn"

    def __post_init__(self) -> None:
        check_name("input", self.input)
        if self.kind not in SIGNAL_KINDS:
            raise BadInput(f"unknown signal kind {self.kind!r} (expected one of "
                           f"{', '.join(SIGNAL_KINDS)})", param="kind", value=self.kind)
        if not np.isfinite(self.std) or self.std < 0:
            raise BadInput(f"must be a finite number >= 0, got {self.std!r}", param="std",
                           value=self.std)
        if not np.isfinite(self.period_s) or self.period_s <= 0:
            raise BadInput(f"must be a finite number > 0, got {self.period_s!r}",
                           param="period_s", value=self.period_s)


@dataclass(frozen=True)
class TrialSpec:
    """A trial = (plant, channel, designs, seed, duration, dt); the plant is given apart.

    ``designs`` holds one :class:`InputDesign` per varied input: one for a channel named
    after its input, several for the combined channel. Inputs not named are held at the
    operating point.
    The input of index ``k`` in the plant draws from ``numpy.random.default_rng([seed, k])``
    so a trial's inputs never depend on what else is simulated with it.

    Examples
    --------
    >>> from lim.core import TrialSpec
    >>> spec = TrialSpec.single("delta", std=2.0, period_s=2.0, seed=1, duration_s=200.0)
    >>> spec.n_steps, spec.std, spec.period_s
    (2000, 2.0, 2.0)
    """

    channel: str
    designs: tuple[InputDesign, ...]
    seed: int
    duration_s: float
    dt_s: float = 0.1

    def __post_init__(self) -> None:
        check_name("channel", self.channel)
        if not self.designs:
            raise BadInput("a trial needs at least one input design", param="designs")
        inputs = [d.input for d in self.designs]
        if len(set(inputs)) != len(inputs):
            raise BadInput(f"one design per input, got {inputs}", param="designs",
                           value=inputs)
        if self.channel != COMBINED and inputs != [self.channel]:
            raise BadInput(f"trial of channel {self.channel!r} varies {inputs} (a channel "
                           f"varies its own input alone; {COMBINED!r} varies several)",
                           param="channel", value=self.channel)
        if not np.isfinite(self.dt_s) or self.dt_s <= 0:
            raise BadInput(f"must be a finite number > 0, got {self.dt_s!r}", param="dt_s",
                           value=self.dt_s)
        if not np.isfinite(self.duration_s) or self.duration_s <= 0:
            raise BadInput(f"must be a finite number > 0, got {self.duration_s!r}",
                           param="duration_s", value=self.duration_s)
        steps = self.duration_s / self.dt_s
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
            raise BadInput(f"{self.duration_s!r} s is not a multiple of the step "
                           f"{self.dt_s!r} s", param="duration_s", value=self.duration_s)
        for d in self.designs:
            if d.period_s < self.dt_s * (1 - 1e-9):
                raise BadInput(f"{d.period_s!r} s is shorter than the step {self.dt_s!r} s",
                               param="period_s", value=d.period_s)
            if d.period_s > MAX_PERIOD_S:
                raise BadInput(f"{d.period_s:g} s is not a period of a trial: give one in "
                               f"[{self.dt_s:g}, {MAX_PERIOD_S:g}] s", param="period_s",
                               value=d.period_s)
        if int(self.seed) != self.seed or not 0 <= self.seed < MAX_SEED:
            raise BadInput(f"must be a whole number from 0 to 2**63 - 1 (SQLite's integer "
                           f"range), got {self.seed!r}", param="seed", value=self.seed)

    @classmethod
    def single(cls, channel: str, std: float, period_s: float, seed: int,
               duration_s: float, dt_s: float = 0.1, kind: str = "blwn") -> TrialSpec:
        """A one-input trial: the channel is the name of the input it varies."""
        if channel == COMBINED:
            raise BadInput(f"{COMBINED!r} varies several inputs; give their designs",
                           param="channel", value=channel)
        return cls(channel, (InputDesign(channel, float(std), float(period_s), kind),),
                   int(seed), float(duration_s), float(dt_s))

    @property
    def n_steps(self) -> int:
        """Number of integration steps; the trial has ``n_steps + 1`` samples."""
        return int(round(self.duration_s / self.dt_s))

    @property
    def std(self) -> float:
        """Std of the channel's own input (of the first design for the combined channel)."""
        return self.designs[0].std

    @property
    def period_s(self) -> float:
        """Change period of the channel's own input (of the first design when combined)."""
        return self.designs[0].period_s

    def to_dict(self) -> dict:
        d = asdict(self)
        d["designs"] = [asdict(x) for x in self.designs]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> TrialSpec:
        designs = tuple(InputDesign(**x) for x in d["designs"])
        return cls(d["channel"], designs, int(d["seed"]), float(d["duration_s"]),
                   float(d["dt_s"]))

    def key(self, plant_hash: str) -> str:
        """Stable identity of this trial on a given plant: resumable sweeps skip known keys."""
        text = json.dumps({"plant": plant_hash, **self.to_dict()}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:32]


@dataclass
class TrialResult:
    """The signals of one trial, simulated or measured.

    Attributes
    ----------
    t_s : ndarray, shape (K,)
        Sample times [s], uniform step, starting at 0.
    du : ndarray, shape (K, n_inputs)
        Input deviations from the operating point as commanded after clipping, in the
        plant's input order and units.
    dy : ndarray, shape (K, 3)
        Output deviations (along-track, cross-track [m], heading [deg] for a ship) in the
        reference frame, in the plant's output order and units.
    pose0 : tuple of float
        Initial pose x0 [m], y0 [m], psi0 [deg]; with ``dy`` and the operating speed it
        gives back the absolute trajectory (:func:`lim.core.base.deviations.trajectory`).
    spec : TrialSpec or None
        The design, ``None`` for a measured trial.
    clipped_fraction : float
        Share of samples where an input hit its actuator limit (0 when none was clipped).
    status : str
        ``"ok"``, or ``"failed"`` when the simulation diverged.
    reason : str or None
        Why the trial failed (NaN, inf, leaving the plant's envelope), else ``None``.
    source : str
        ``"simulated"`` or ``"measured"``.
    meta : dict
        Anything else (a measured trial's file, label and channel).
    ua : ndarray, shape (K, n_inputs), or None
        The inputs as the actuators achieved them, as deviations from the operating point
        (a lagged, rate-limited pod angle, a propeller rate after its lag); ``None`` when
        not recorded. Identification may use them instead of the commands ``du``.
    """

    t_s: np.ndarray
    du: np.ndarray
    dy: np.ndarray
    pose0: tuple[float, float, float] = (0.0, 0.0, 0.0)
    spec: TrialSpec | None = None
    clipped_fraction: float = 0.0
    status: str = "ok"
    reason: str | None = None
    source: str = "simulated"
    meta: dict = field(default_factory=dict)
    ua: np.ndarray | None = None

    @property
    def clipped(self) -> bool:
        return self.clipped_fraction > 0

    @property
    def ok(self) -> bool:
        return self.status == "ok"
