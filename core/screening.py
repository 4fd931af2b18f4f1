"""Screening trials against the paper's criteria (its "first condition"), as data.

The criteria of each channel live in a TOML file; the defaults, shipped as
``lim/core/default_criteria.toml``, are A. Miller's (SPEC section 2). A user file given to
:func:`load_criteria` is merged onto them key by key. The shape measures (zero crossings,
sign balance, monotonic share, circulation) are defined in :mod:`lim.core.criteria`.

Criteria of a channel, in this order (names are stable identifiers):

* ``circulation``: ``max |dpsi|`` [deg] at most ``circulation_deg``.
* per output ``o`` in dx, dy, dpsi:

  - ``max_abs_o``: ``max |o|`` within ``min_abs..max_abs`` (unit m or deg);
  - when ``oscillates``: ``o_zero_crossings`` (>= ``min_crossings``), ``o_sign_balance``
    (<= ``max_sign_balance``) and ``o_monotonic_share`` (<= ``max_monotonic_share``); with
    ``quiet_abs`` set, a signal with ``max |o| <= quiet_abs`` passes these three.

Deviations have shape (N, K, 3): trials, samples, outputs (dx [m], dy [m], dpsi [deg]).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np

from lim.core.criteria import OscillationTest, peak_abs, shape_measures
from lim.core.errors import BadInput
from lim.core.trial import CHANNELS, OUTPUT_NAMES, OUTPUT_UNITS, TrialResult
from lim.core.verdict import CriterionResult, Verdict

DEFAULT_CRITERIA_FILE = "default_criteria.toml"

_OSC_KEYS = ("min_crossings", "max_sign_balance", "max_monotonic_share",
             "hysteresis_fraction", "dead_band_fraction")
_OUTPUT_KEYS = ("min_abs", "max_abs", "oscillates", "quiet_abs", "oscillation")
_CHANNEL_KEYS = ("circulation_deg", "oscillation", *OUTPUT_NAMES)


@dataclass(frozen=True)
class OutputCriteria:
    """Criteria on one output deviation of a channel.

    Attributes
    ----------
    output : str
        ``"dx"``, ``"dy"`` or ``"dpsi"``.
    min_abs, max_abs : float
        Bounds of ``max |o|`` (m or deg); 0 and ``inf`` mean no bound.
    oscillates : bool
        Whether the output must oscillate around 0.
    quiet_abs : float or None
        A signal with ``max |o|`` at most this passes the oscillation tests.
    oscillation : OscillationTest
        The thresholds of "oscillates around 0".
    """

    output: str
    min_abs: float = 0.0
    max_abs: float = math.inf
    oscillates: bool = False
    quiet_abs: float | None = None
    oscillation: OscillationTest = field(default_factory=OscillationTest)

    @property
    def unit(self) -> str:
        return OUTPUT_UNITS[OUTPUT_NAMES.index(self.output)]

    @property
    def has_magnitude(self) -> bool:
        return self.min_abs > 0 or math.isfinite(self.max_abs)


@dataclass(frozen=True)
class ChannelCriteria:
    """All criteria of one channel: circulation, then per output."""

    channel: str
    circulation_deg: float
    outputs: tuple[OutputCriteria, ...]

    def names(self) -> tuple[str, ...]:
        """Criterion names in the order :func:`screen` reports them."""
        return tuple(spec.name for spec in _criterion_specs(self))


@dataclass(frozen=True)
class CriteriaConfig:
    """Criteria of every channel, and where they came from.

    Attributes
    ----------
    channels : dict of str to ChannelCriteria
        One entry per channel of :data:`lim.core.trial.CHANNELS`.
    source : str
        The default file, or ``"defaults + PATH"`` when a user file was merged.
    """

    channels: dict[str, ChannelCriteria]
    source: str = "defaults"

    def channel(self, name: str) -> ChannelCriteria:
        try:
            return self.channels[name]
        except KeyError:
            raise BadInput(f"no screening criteria for channel {name!r} (known: "
                           f"{', '.join(self.channels)})") from None

    def to_dict(self) -> dict:
        """JSON-serialisable form (``inf`` kept as a float), e.g. to store with a campaign."""
        return {"source": self.source,
                "channels": {k: asdict(v) for k, v in self.channels.items()}}


# --- loading -----------------------------------------------------------------------------

def default_criteria_text() -> str:
    """The shipped default criteria file, as TOML text."""
    return resources.files("lim.core").joinpath(DEFAULT_CRITERIA_FILE).read_text("utf-8")


def load_criteria(path: str | Path | None = None) -> CriteriaConfig:
    """The default criteria, with the TOML file ``path`` (if given) merged onto them.

    Raises
    ------
    BadInput
        The file cannot be read or is not TOML, or a key is unknown or its value bad; the
        message names the file and the dotted key.
    """
    defaults = tomllib.loads(default_criteria_text())
    if path is None:
        return criteria_from_dict(defaults, DEFAULT_CRITERIA_FILE)
    name = str(path)
    try:
        text = Path(path).read_text("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise BadInput(f"{name}: cannot read criteria file: {exc}") from None
    try:
        user = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise BadInput(f"{name}: not valid TOML: {exc}") from None
    _check_keys(user, name)
    return criteria_from_dict(_merge(defaults, user), name, source=f"defaults + {name}")


def criteria_from_dict(doc: dict, file: str = "<criteria>", source: str | None = None
                       ) -> CriteriaConfig:
    """Build a :class:`CriteriaConfig` from a complete TOML document (dict)."""
    _check_keys(doc, file)
    base = _oscillation(doc.get("oscillation", {}), OscillationTest(), file, "oscillation")
    channels = {}
    for ch in CHANNELS:
        table = doc.get(ch, {})
        osc = _oscillation(table.get("oscillation", {}), base, file, f"{ch}.oscillation")
        circ = _number(table.get("circulation_deg", math.inf), file, f"{ch}.circulation_deg",
                       allow_inf=True)
        outputs = tuple(_output(table.get(o, {}), o, osc, file, f"{ch}.{o}")
                        for o in OUTPUT_NAMES)
        channels[ch] = ChannelCriteria(ch, circ, outputs)
    return CriteriaConfig(channels, source or file)


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) \
            else v
    return out


def _check_keys(doc: dict, file: str) -> None:
    _expect_keys(doc, ("oscillation", *CHANNELS), file, "")
    _expect_keys(doc.get("oscillation", {}), _OSC_KEYS, file, "oscillation.")
    for ch in CHANNELS:
        table = doc.get(ch, {})
        _expect_keys(table, _CHANNEL_KEYS, file, f"{ch}.")
        _expect_keys(table.get("oscillation", {}), _OSC_KEYS, file, f"{ch}.oscillation.")
        for o in OUTPUT_NAMES:
            _expect_keys(table.get(o, {}), _OUTPUT_KEYS, file, f"{ch}.{o}.")
            _expect_keys(table.get(o, {}).get("oscillation", {}), _OSC_KEYS, file,
                         f"{ch}.{o}.oscillation.")


def _expect_keys(table, allowed: tuple[str, ...], file: str, prefix: str) -> None:
    if not isinstance(table, dict):
        raise BadInput(f"{file}: key {prefix.rstrip('.')}: expected a table, got {table!r}")
    for key in table:
        if key not in allowed:
            raise BadInput(f"{file}: unknown key {prefix}{key!r} (expected one of "
                           f"{', '.join(allowed)})")


def _number(value, file: str, key: str, allow_inf: bool = False) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not ok or math.isnan(value) or value < 0 or (math.isinf(value) and not allow_inf):
        bound = "a number >= 0 (inf allowed)" if allow_inf else "a finite number >= 0"
        raise BadInput(f"{file}: key {key}: must be {bound}, got {value!r}")
    return float(value)


def _oscillation(table: dict, base: OscillationTest, file: str, key: str) -> OscillationTest:
    values = {k: _number(v, file, f"{key}.{k}") for k, v in table.items()}
    try:
        return replace(base, **values)
    except BadInput as exc:
        raise BadInput(f"{file}: key {key}: {exc}") from None


def _output(table: dict, output: str, osc: OscillationTest, file: str, key: str
            ) -> OutputCriteria:
    min_abs = _number(table.get("min_abs", 0.0), file, f"{key}.min_abs")
    max_abs = _number(table.get("max_abs", math.inf), file, f"{key}.max_abs", allow_inf=True)
    if min_abs > max_abs:
        raise BadInput(f"{file}: key {key}: min_abs {min_abs:g} is above max_abs {max_abs:g}")
    flag = table.get("oscillates", False)
    if not isinstance(flag, bool):
        raise BadInput(f"{file}: key {key}.oscillates: must be true or false, got {flag!r}")
    quiet = table.get("quiet_abs")
    quiet = None if quiet is None else _number(quiet, file, f"{key}.quiet_abs")
    osc = _oscillation(table.get("oscillation", {}), osc, file, f"{key}.oscillation")
    return OutputCriteria(output, min_abs, max_abs, flag, quiet, osc)


# --- screening ---------------------------------------------------------------------------

@dataclass(frozen=True)
class _Spec:
    """One criterion: how to measure it on (N, K, 3) deviations and its bounds."""

    name: str
    output: int
    measure: str
    low: float
    high: float
    unit: str
    description: str
    quiet_abs: float | None = None

    @property
    def limit(self) -> str:
        text = _interval(self.low, self.high)
        if self.quiet_abs is not None:
            text += f" or max|{OUTPUT_NAMES[self.output]}| <= {self.quiet_abs:g}"
        return text


def _interval(low: float, high: float) -> str:
    if low > 0 and math.isfinite(high):
        return f"{low:g}..{high:g}"
    if math.isfinite(high):
        return f"<= {high:g}"
    return f">= {low:g}"


def _criterion_specs(ch: ChannelCriteria) -> list[_Spec]:
    specs = []
    if math.isfinite(ch.circulation_deg):
        specs.append(_Spec("circulation", 2, "peak", 0.0, ch.circulation_deg, "deg",
                           "the ship does not circulate: max |dpsi| stays at or below the "
                           "limit"))
    for i, oc in enumerate(ch.outputs):
        o = oc.output
        if oc.has_magnitude:
            specs.append(_Spec(f"max_abs_{o}", i, "peak", oc.min_abs, oc.max_abs, oc.unit,
                               f"largest |{o}| over the trial"))
        if oc.oscillates:
            specs += _shape_specs(i, o, oc.oscillation, oc.quiet_abs)
    return specs


def _shape_specs(i: int, o: str, t: OscillationTest, q: float | None) -> list[_Spec]:
    """The oscillation criteria of one output; a threshold that cannot fail is left out."""
    specs = []
    if t.min_crossings > 0:
        specs.append(_Spec(f"{o}_zero_crossings", i, "crossings", t.min_crossings, math.inf,
                           "", f"{o} crosses 0 (hysteresis {t.hysteresis_fraction:g} of "
                           f"max|{o}|)", q))
    if t.max_sign_balance < 1:
        specs.append(_Spec(f"{o}_sign_balance", i, "balance", 0.0, t.max_sign_balance, "",
                           f"{o} is balanced around 0: |sum {o}| / sum |{o}|", q))
    if t.max_monotonic_share < 1:
        specs.append(_Spec(f"{o}_monotonic_share", i, "monotonic", 0.0,
                           t.max_monotonic_share, "",
                           f"{o} is not monotonic: longest monotonic leg (dead band "
                           f"{t.dead_band_fraction:g} of max|{o}|) / trial length", q))
    return specs


@dataclass(frozen=True)
class BatchScreening:
    """Screening of N trials of one channel, as arrays.

    Attributes
    ----------
    channel : str
    names, limits, units, descriptions : tuple of str, length C
        One entry per criterion, in report order.
    values : ndarray, shape (N, C)
        Measured values (NaN for a failed trial).
    passed_criteria : ndarray of bool, shape (N, C)
    failures : tuple of (str or None), length N
        Why a trial could not be screened, else ``None``.
    """

    channel: str
    names: tuple[str, ...]
    limits: tuple[str, ...]
    units: tuple[str, ...]
    descriptions: tuple[str, ...]
    values: np.ndarray
    passed_criteria: np.ndarray
    failures: tuple[str | None, ...]

    @property
    def passed(self) -> np.ndarray:
        """Overall verdict per trial, shape (N,) bool."""
        ok = np.array([f is None for f in self.failures], dtype=bool)
        return ok & np.all(self.passed_criteria, axis=1)

    def __len__(self) -> int:
        return len(self.failures)

    def verdict(self, i: int) -> Verdict:
        """The :class:`Verdict` of trial ``i``."""
        if self.failures[i] is not None:
            return Verdict((), failure=self.failures[i])
        return Verdict(tuple(
            CriterionResult(n, float(v), lim, bool(p), u, d)
            for n, v, lim, p, u, d in zip(self.names, self.values[i], self.limits,
                                          self.passed_criteria[i], self.units,
                                          self.descriptions, strict=True)))

    def verdicts(self) -> list[Verdict]:
        return [self.verdict(i) for i in range(len(self))]


def screen_batch(dev: np.ndarray, channel: str, config: CriteriaConfig,
                 failures: list[str | None] | None = None) -> BatchScreening:
    """Screen N trials of one channel at once.

    Parameters
    ----------
    dev : ndarray, shape (N, K, 3)
        Output deviations dx [m], dy [m], dpsi [deg].
    channel : str
        ``"n"``, ``"delta"`` or ``"both"``.
    config : CriteriaConfig
    failures : list of (str or None), length N, optional
        Trials already known to have failed (e.g. diverged), with the reason.

    Returns
    -------
    BatchScreening
        Trials with non-finite deviations fail with the reason "non-finite deviations".
    """
    dev = np.asarray(dev, dtype=float)
    if dev.ndim != 3 or dev.shape[2] != 3 or dev.shape[1] < 2:
        raise BadInput(f"deviations must have shape (N, K>=2, 3), got {dev.shape}")
    n = dev.shape[0]
    fails = list(failures) if failures is not None else [None] * n
    if len(fails) != n:
        raise BadInput(f"failures has {len(fails)} entries for {n} trials")
    finite = np.all(np.isfinite(dev), axis=(1, 2))
    fails = [f if f is not None or finite[i] else "non-finite deviations"
             for i, f in enumerate(fails)]
    good = np.array([f is None for f in fails], dtype=bool)
    specs = _criterion_specs(config.channel(channel))
    values = np.full((n, len(specs)), np.nan)
    passed = np.zeros((n, len(specs)), dtype=bool)
    if good.any():
        ch = config.channel(channel)
        rows = dev if good.all() else dev[good]
        sig = np.ascontiguousarray(np.moveaxis(rows, 2, 0))  # (3, M, K): one copy
        measured = [_measures(sig[i], oc) for i, oc in enumerate(ch.outputs)]
        for j, s in enumerate(specs):
            v = measured[s.output][s.measure]
            ok = (v >= s.low) & (v <= s.high)
            if s.quiet_abs is not None:
                ok |= measured[s.output]["peak"] <= s.quiet_abs
            values[good, j] = v
            passed[good, j] = ok
    return BatchScreening(channel, tuple(s.name for s in specs), tuple(s.limit for s in specs),
                          tuple(s.unit for s in specs), tuple(s.description for s in specs),
                          values, passed, tuple(fails))


def _measures(x: np.ndarray, oc: OutputCriteria) -> dict[str, np.ndarray]:
    """Peak (and shape measures when needed) of one output of M trials, x (M, K)."""
    if not oc.oscillates:
        return {"peak": peak_abs(x)}
    t = oc.oscillation
    return shape_measures(x, t.hysteresis_fraction, t.dead_band_fraction)


def trial_channel(result: TrialResult) -> str:
    """The channel of a trial: from its spec, else ``meta["channel"]`` (measured trials)."""
    if result.spec is not None:
        return result.spec.channel
    channel = result.meta.get("channel")
    if channel not in CHANNELS:
        raise BadInput(f"trial {result.meta.get('trial', '?')!r}: unknown channel {channel!r}")
    return channel


def screen(result: TrialResult, config: CriteriaConfig | None = None,
           channel: str | None = None) -> Verdict:
    """Screen one trial: a :class:`Verdict` with one result per criterion of its channel.

    A failed trial (``result.status != "ok"``) gets a verdict with ``failure`` set to the
    reason and no criteria. ``config`` defaults to :func:`load_criteria` ().
    """
    config = config or load_criteria()
    if not result.ok:
        return Verdict((), failure=result.reason or "trial failed")
    batch = screen_batch(np.asarray(result.dy)[None], channel or trial_channel(result), config)
    return batch.verdict(0)


def screen_results(results: list[TrialResult], config: CriteriaConfig | None = None
                   ) -> list[Verdict]:
    """Screen many trials (any channels, equal or unequal lengths), batched where possible."""
    config = config or load_criteria()
    verdicts: list[Verdict | None] = [None] * len(results)
    groups: dict[tuple[str, int], list[int]] = {}
    for i, r in enumerate(results):
        if not r.ok:
            verdicts[i] = Verdict((), failure=r.reason or "trial failed")
        else:
            groups.setdefault((trial_channel(r), len(r.t_s)), []).append(i)
    for (channel, _), idx in groups.items():
        dev = np.stack([np.asarray(results[i].dy, dtype=float) for i in idx])
        batch = screen_batch(dev, channel, config)
        for j, i in enumerate(idx):
            verdicts[i] = batch.verdict(j)
    return verdicts
