"""Screening trials against the paper's criteria (its "first condition"), as data.

The criteria of each channel live in a TOML document declared by the plant
(:attr:`lim.core.plant.info.PlantInfo.criteria`; the built-in ship's are A. Miller's,
SPEC section 2, in ``lim/core/plants/lng_carrier_criteria.toml``). A user file given to
:func:`load_criteria` is merged onto them key by key; its channel tables must be the plant's
channels and its output tables the plant's outputs. The shape measures (zero crossings, sign
balance, monotonic share, circulation) are defined in :mod:`lim.core.screening.criteria`.

Criteria of a channel, in this order (names are stable identifiers):

* ``circulation``: ``max |heading deviation|`` [deg] at most ``circulation_deg``.
* per output ``o`` of the plant:

  - ``max_abs_o``: ``max |o|`` within ``min_abs..max_abs`` (the output's unit);
  - when ``oscillates``: ``o_zero_crossings`` (>= ``min_crossings``), ``o_sign_balance``
    (<= ``max_sign_balance``) and ``o_monotonic_share`` (<= ``max_monotonic_share``); with
    ``quiet_abs`` set, a signal with ``max |o| <= quiet_abs`` passes these three.

Every result carries its limits as numbers (``low``, ``high``, ``quiet``) and as text.
Deviations have shape (N, K, 3): trials, samples, the plant's three output deviations.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from lim.core.base.errors import BadInput, Source, not_toml
from lim.core.base.input_file import read_bounded_text
from lim.core.base.trial import TrialResult
from lim.core.base.verdict import CriterionResult, Verdict
from lim.core.plant import load_plant
from lim.core.plant.info import PlantInfo
from lim.core.screening.criteria import OscillationTest, peak_abs, shape_measures

_OSC_KEYS = ("min_crossings", "max_sign_balance", "max_monotonic_share",
             "hysteresis_fraction", "dead_band_fraction")
_OUTPUT_KEYS = ("min_abs", "max_abs", "oscillates", "quiet_abs", "oscillation")


@dataclass(frozen=True)
class OutputCriteria:
    """Criteria on one output deviation of a channel.

    Attributes
    ----------
    output : str
        The output's name.
    unit : str
    min_abs, max_abs : float
        Bounds of ``max |o|`` (output unit); 0 and ``inf`` mean no bound.
    oscillates : bool
        Whether the output must oscillate around 0.
    quiet_abs : float or None
        A signal with ``max |o|`` at most this passes the oscillation tests.
    oscillation : OscillationTest
        The thresholds of "oscillates around 0".
    """
    output: str
    unit: str = ""
    min_abs: float = 0.0
    max_abs: float = math.inf
    oscillates: bool = False
    quiet_abs: float | None = None
    oscillation: OscillationTest = field(default_factory=OscillationTest)

    @property
    def has_magnitude(self) -> bool:
        return self.min_abs > 0 or math.isfinite(self.max_abs)


@dataclass(frozen=True)
class ChannelCriteria:
    """All criteria of one channel: circulation, then per output."""
    channel: str
    circulation_deg: float
    outputs: tuple[OutputCriteria, ...]
    heading: int = 2
    """Index of the heading deviation among the outputs (circulation is judged on it)."""
    def names(self) -> tuple[str, ...]:
        """Criterion names in the order :func:`screen` reports them."""
        return tuple(spec.name for spec in _criterion_specs(self))

    def output(self, name: str) -> OutputCriteria:
        for oc in self.outputs:
            if oc.output == name:
                return oc
        raise BadInput(f"channel {self.channel!r} has no criteria of an output {name!r}",
                       value=name)


@dataclass(frozen=True)
class CriteriaConfig:
    """Criteria of every channel of a plant, and where they came from.

    Attributes
    ----------
    channels : dict of str to ChannelCriteria
        One entry per channel of the plant (its inputs and the combined channel).
    source : str
        ``"plant PLANT"``, or ``"plant PLANT + PATH"`` when a user file was merged.
    document : dict
        The merged TOML document (stored with campaigns, re-screening compares them).
    """
    channels: dict[str, ChannelCriteria]
    source: str = "defaults"
    document: dict = field(default_factory=dict)
    prefilter_s: float = 0.0
    """Window [s] of the centred moving average every criterion sees (0: the raw signals).
    For noisy (measured) trials: white position noise of 0.02 m breaks "max |dy| <= 0.1 m"
    and the shape tests' legs; the dynamics the criteria judge are much slower."""
    def channel(self, name: str) -> ChannelCriteria:
        try:
            return self.channels[name]
        except KeyError:
            raise BadInput(f"no screening criteria for channel {name!r} (known: "
                           f"{', '.join(self.channels)})", param="channel", value=name) from None

    def to_dict(self) -> dict:
        """JSON-serialisable form (``inf`` kept as a float), e.g. to store with a campaign."""
        return {"source": self.source,
                "channels": {k: asdict(v) for k, v in self.channels.items()}}


# --- loading -----------------------------------------------------------------------------

def _default_plant_info() -> PlantInfo:

    return load_plant(None).info()


def load_criteria(path: str | Path | None = None, plant: PlantInfo | None = None
                  ) -> CriteriaConfig:
    """The plant's default criteria, with the TOML file ``path`` (if given) merged onto them.

    Parameters
    ----------
    path : str or Path, optional
        A criteria file (same form as the plant's defaults; only the keys it gives change).
    plant : PlantInfo, optional
        Whose channels and outputs the criteria are for (default: the built-in plant).

    Raises
    ------
    BadInput
        The file cannot be read or is not TOML, or a key is unknown for this plant (another
        plant's channel or output) or its value bad: ``source`` the file, ``param`` the
        dotted key.

    Examples
    --------
    >>> from lim.core import load_criteria, load_plant
    >>> criteria = load_criteria(None, load_plant(None).info())
    >>> criteria.channel("n").outputs[0].max_abs   # max |dx| of channel n [m]
    7.0
    """
    plant = plant or _default_plant_info()
    defaults = plant.criteria or {}
    label = f"plant {plant.name}"
    if path is None:
        return criteria_from_dict(defaults, plant, label)
    name = str(path)
    try:
        text = read_bounded_text(path)
    except (OSError, UnicodeDecodeError) as exc:
        raise BadInput(f"cannot read criteria file: {exc}", source=Source(name)) from None
    try:
        user = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise not_toml(exc, name) from None
    _check_keys(user, name, plant)
    return criteria_from_dict(_merge(defaults, user), plant, name,
                              source=f"{label} + {name}")


def criteria_from_dict(doc: dict, plant: PlantInfo | None = None, file: str = "<criteria>",
                       source: str | None = None) -> CriteriaConfig:
    """Build a :class:`CriteriaConfig` for ``plant`` from a complete TOML document (dict);
    ``file`` names the document in errors (their ``source``)."""
    plant = plant or _default_plant_info()
    _check_keys(doc, file, plant)
    base = _oscillation(doc.get("oscillation", {}), OscillationTest(), file, "oscillation")
    heading = plant.output_index(plant.heading_output)
    channels = {}
    for ch in plant.all_channels:
        table = doc.get(ch, {})
        osc = _oscillation(table.get("oscillation", {}), base, file, f"{ch}.oscillation")
        circ = _number(table.get("circulation_deg", math.inf), file, f"{ch}.circulation_deg",
                       allow_inf=True)
        outputs = tuple(_output(table.get(o.name, {}), o.name, o.unit, osc, file,
                                f"{ch}.{o.name}") for o in plant.outputs)
        channels[ch] = ChannelCriteria(ch, circ, outputs, heading)
    prefilter = _number(doc.get("prefilter_s", 0.0), file, "prefilter_s")
    return CriteriaConfig(channels, source or file, doc, prefilter)


def with_overrides(config: CriteriaConfig, overrides: dict, plant: PlantInfo | None = None,
                   label: str = "overrides") -> CriteriaConfig:
    """``config`` with a criteria document (same form as a criteria file) merged onto it."""
    plant = plant or _default_plant_info()
    _check_keys(overrides, label, plant)
    return criteria_from_dict(_merge(config.document, overrides), plant, label,
                              source=f"{config.source} + {label}")


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(base[k], v) if isinstance(v, dict) and isinstance(base.get(k), dict) \
            else v
    return out


def _check_keys(doc: dict, file: str, plant: PlantInfo) -> None:
    channels = plant.all_channels
    outputs = plant.output_names
    _expect_keys(doc, ("oscillation", "prefilter_s", *channels), file, "")
    _expect_keys(doc.get("oscillation", {}), _OSC_KEYS, file, "oscillation.")
    for ch in channels:
        table = doc.get(ch, {})
        _expect_keys(table, ("circulation_deg", "oscillation", *outputs), file, f"{ch}.")
        _expect_keys(table.get("oscillation", {}), _OSC_KEYS, file, f"{ch}.oscillation.")
        for o in outputs:
            _expect_keys(table.get(o, {}), _OUTPUT_KEYS, file, f"{ch}.{o}.")
            _expect_keys(table.get(o, {}).get("oscillation", {}), _OSC_KEYS, file,
                         f"{ch}.{o}.oscillation.")


def _expect_keys(table, allowed: tuple[str, ...], file: str, prefix: str) -> None:
    if not isinstance(table, dict):
        raise BadInput(f"expected a table, got {table!r}", param=prefix.rstrip(".") or None,
                       value=table, source=Source(file))
    for key in table:
        if key not in allowed:
            raise BadInput(f"unknown key (expected one of {', '.join(allowed)})",
                           param=f"{prefix}{key}", source=Source(file))


def _number(value, file: str, key: str, allow_inf: bool = False) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not ok or math.isnan(value) or value < 0 or (math.isinf(value) and not allow_inf):
        bound = "a number >= 0 (inf allowed)" if allow_inf else "a finite number >= 0"
        raise BadInput(f"must be {bound}, got {value!r}", param=key, value=value,
                       source=Source(file))
    return float(value)


def _oscillation(table: dict, base: OscillationTest, file: str, key: str) -> OscillationTest:
    values = {k: _number(v, file, f"{key}.{k}") for k, v in table.items()}
    try:
        return replace(base, **values)
    except BadInput as exc:  # a field of OscillationTest: the key within the table
        raise exc.replace(param=f"{key}.{exc.param}", source=Source(file)) from None


def _output(table: dict, output: str, unit: str, osc: OscillationTest, file: str, key: str
            ) -> OutputCriteria:
    min_abs = _number(table.get("min_abs", 0.0), file, f"{key}.min_abs")
    max_abs = _number(table.get("max_abs", math.inf), file, f"{key}.max_abs", allow_inf=True)
    if min_abs > max_abs:
        raise BadInput(f"min_abs {min_abs:g} is above max_abs {max_abs:g}", param=key,
                       value=(min_abs, max_abs), source=Source(file))
    flag = table.get("oscillates", False)
    if not isinstance(flag, bool):
        raise BadInput(f"must be true or false, got {flag!r}", param=f"{key}.oscillates",
                       value=flag, source=Source(file))
    quiet = table.get("quiet_abs")
    quiet = None if quiet is None else _number(quiet, file, f"{key}.quiet_abs")
    osc = _oscillation(table.get("oscillation", {}), osc, file, f"{key}.oscillation")
    return OutputCriteria(output, unit, min_abs, max_abs, flag, quiet, osc)


# --- screening ---------------------------------------------------------------------------

@dataclass(frozen=True)
class _Spec:
    """One criterion: how to measure it on (N, K, 3) deviations and its bounds."""
    name: str
    output: int
    output_name: str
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
            text += f" or max|{self.output_name}| <= {self.quiet_abs:g}"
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
        heading = ch.outputs[ch.heading].output
        specs.append(_Spec("circulation", ch.heading, heading, "peak", 0.0, ch.circulation_deg,
                           ch.outputs[ch.heading].unit,
                           f"no circulation: max |{heading}| stays at or below the limit"))
    for i, oc in enumerate(ch.outputs):
        o = oc.output
        if oc.has_magnitude:
            specs.append(_Spec(f"max_abs_{o}", i, o, "peak", oc.min_abs, oc.max_abs, oc.unit,
                               f"largest |{o}| over the trial"))
        if oc.oscillates:
            specs += _shape_specs(i, o, oc.oscillation, oc.quiet_abs)
    return specs


def _shape_specs(i: int, o: str, t: OscillationTest, q: float | None) -> list[_Spec]:
    """The oscillation criteria of one output; a threshold that cannot fail is left out."""
    specs = []
    if t.min_crossings > 0:
        specs.append(_Spec(f"{o}_zero_crossings", i, o, "crossings", t.min_crossings,
                           math.inf, "", f"{o} crosses 0 (hysteresis "
                           f"{t.hysteresis_fraction:g} of max|{o}|)", q))
    if t.max_sign_balance < 1:
        specs.append(_Spec(f"{o}_sign_balance", i, o, "balance", 0.0, t.max_sign_balance, "",
                           f"{o} is balanced around 0: |sum {o}| / sum |{o}|", q))
    if t.max_monotonic_share < 1:
        specs.append(_Spec(f"{o}_monotonic_share", i, o, "monotonic", 0.0,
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
    bounds: tuple[tuple[float, float, float | None, str], ...] = ()
    """Per criterion ``(low, high, quiet, output)``: the limits as numbers."""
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
            CriterionResult(n, float(v), lim, bool(p), u, d, low, high, quiet, output)
            for n, v, lim, p, u, d, (low, high, quiet, output) in zip(
                self.names, self.values[i], self.limits, self.passed_criteria[i], self.units,
                self.descriptions, self.bounds, strict=True)))

    def verdicts(self) -> list[Verdict]:
        return [self.verdict(i) for i in range(len(self))]


def prefiltered(dev: np.ndarray, window_s: float, dt_s: float | None) -> np.ndarray:
    """``dev`` (N, K, p) smoothed along time by a centred moving average of ``window_s``
    (edges: nearest value); unchanged for a window of 0 or below two samples.

    Raises
    ------
    BadInput
        A window without the trials' step ``dt_s``.
    """
    if window_s <= 0:
        return dev
    if dt_s is None or not dt_s > 0:
        raise BadInput("screening with a prefilter needs the trials' time step", param="dt_s",
                       value=dt_s)
    size = int(round(window_s / dt_s))
    if size < 2:
        return dev
    from scipy.ndimage import uniform_filter1d

    return uniform_filter1d(dev, size, axis=1, mode="nearest")


def screen_batch(dev: np.ndarray, channel: str, config: CriteriaConfig,
                 failures: list[str | None] | None = None, dt_s: float | None = None
                 ) -> BatchScreening:
    """Screen N trials of one channel at once.

    Parameters
    ----------
    dev : ndarray, shape (N, K, 3)
        Output deviations, in the plant's output order and units.
    channel : str
        A channel of the plant the criteria are for.
    config : CriteriaConfig
    failures : list of (str or None), length N, optional
        Trials already known to have failed (e.g. diverged), with the reason.
    dt_s : float, optional
        The trials' step [s]; needed when ``config.prefilter_s`` is set.

    Returns
    -------
    BatchScreening
        Trials with non-finite deviations fail with the reason "non-finite deviations".
    """
    dev = np.asarray(dev, dtype=float)
    if dev.ndim != 3 or dev.shape[2] != 3 or dev.shape[1] < 2:
        raise BadInput(f"must have shape (N, K>=2, 3), got {dev.shape}", param="dev")
    n = dev.shape[0]
    fails = list(failures) if failures is not None else [None] * n
    if len(fails) != n:
        raise BadInput(f"{len(fails)} entries for {n} trials", param="failures")
    finite = np.all(np.isfinite(dev), axis=(1, 2))
    fails = [f if f is not None or finite[i] else "non-finite deviations"
             for i, f in enumerate(fails)]
    good = np.array([f is None for f in fails], dtype=bool)
    specs = _criterion_specs(config.channel(channel))
    values = np.full((n, len(specs)), np.nan)
    passed = np.zeros((n, len(specs)), dtype=bool)
    if good.any():
        ch = config.channel(channel)
        rows = prefiltered(dev if good.all() else dev[good], config.prefilter_s, dt_s)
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
                          values, passed, tuple(fails),
                          tuple((s.low, s.high, s.quiet_abs, s.output_name) for s in specs))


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
    if not isinstance(channel, str) or not channel:
        raise BadInput(f"trial {result.meta.get('trial', '?')!r}: no channel given",
                       param="result")
    return channel


def screen(result: TrialResult, config: CriteriaConfig | None = None,
           channel: str | None = None) -> Verdict:
    """Screen one trial: a :class:`Verdict` with one result per criterion of its channel.

    A failed trial (``result.status != "ok"``) gets a verdict with ``failure`` set to the
    reason and no criteria. ``config`` defaults to :func:`load_criteria` () (the built-in
    plant's criteria).

    Examples
    --------
    >>> from lim.core import TrialSpec, load_criteria, load_plant, screen, simulate_trials
    >>> ship = load_plant(None)
    >>> [trial] = simulate_trials(ship, [TrialSpec.single("delta", 2.0, 2.0, 1, 200.0)])
    >>> verdict = screen(trial, load_criteria(None, ship.info()))
    >>> verdict.passed, [c.name for c in verdict.criteria][:2]
    (True, ['circulation', 'max_abs_dx'])
    """
    config = config or load_criteria()
    if not result.ok:
        return Verdict((), failure=result.reason or "trial failed")
    batch = screen_batch(np.asarray(result.dy)[None], channel or trial_channel(result), config,
                         dt_s=_step(result))
    return batch.verdict(0)


def _step(result: TrialResult) -> float | None:
    t = np.asarray(result.t_s, dtype=float)
    return float(t[1] - t[0]) if t.size > 1 else None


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
        batch = screen_batch(dev, channel, config, dt_s=_step(results[idx[0]]))
        for j, i in enumerate(idx):
            verdicts[i] = batch.verdict(j)
    return verdicts  # type: ignore[return-value]  # every slot filled: failed or grouped
