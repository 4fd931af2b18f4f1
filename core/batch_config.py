"""Settings of ``lim-core batch``: the campaign grid, validation trials, criteria, identification.

Defaults are the paper's Table 1 campaign on the default plant. A TOML file
(``lim-core batch --config FILE``) overrides any of them; every key is checked, and a wrong
one is reported with the file and the key::

    [campaign]
    seeds = 20            # seeds per (std, period) cell
    first_seed = 0
    signal = "blwn"       # blwn, rbs or prbs
    dt_s = 0.1

    [channel.n]           # and [channel.delta]
    stds = [0.6, 0.8, 1.0]
    periods_s = [10, 15, 20, 30]
    duration_s = 400

    [validation]          # combined trials: both inputs vary at once (channel "both")
    seeds = 20            # seeds from 1,000,000 on: inputs never repeat the channel trials
    duration_s = 200
    n = { std = 0.8, period_s = 20 }
    delta = { std = 2.0, period_s = 2 }

    [criteria]
    file = "my-criteria.toml"   # optional; default: the paper's criteria

    [identification]
    ts_s = 1.0
    horizon = 20
    method = "moesp"            # moesp, n4sid or cva
    holdout_every = 5
    order = { n = 4, delta = 6 }        # per channel; "auto" for the automatic order
    refine = { n = true, delta = false }  # prediction-error refinement per channel
    not_excited = { delta = ["dx"] }      # outputs not fitted in a channel (see below)

The defaults were chosen on the default plant with the singular-value plot and the hold-out
fit (README, "Identification"): channel n is actuator lag + surge + position integrator (order
3; the automatic gap rule picks 2, missing the 3-s lag, and fits 72 %); with the refinement
order 3 fits 95.1 % and order 4 96.2 % (the 4th mode absorbs part of the speed-dependent surge
dynamics), so the batch takes 4 for a margin over the 95 % target; channel delta fits dy and
dpsi best at order 6. ``dx`` in channel delta is the speed lost in
turns, even in ``ddelta`` on a port/starboard-symmetric ship: its linear sensitivity at the
operating point is zero, so the LIM reports it as not excited instead of fitting a linear model
to a quadratic effect.

    [output]
    model = "lim-model.json"
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

from lim.core.errors import BadInput
from lim.core.table1 import DEFAULT_DT_S, DEFAULT_DURATION_S, TABLE1_PERIOD_S, TABLE1_STD


@dataclass(frozen=True)
class ChannelGrid:
    """The grid of one channel: stds (input unit), periods [s], trial duration [s]."""

    stds: tuple[float, ...]
    periods_s: tuple[float, ...]
    duration_s: float


@dataclass(frozen=True)
class ValidationDesign:
    """Combined trials where both inputs vary: n and delta designs, seeds, duration [s]."""

    seeds: int = 20
    duration_s: float = DEFAULT_DURATION_S["both"]
    n_std: float = 0.8
    n_period_s: float = 20.0
    delta_std_deg: float = 2.0
    delta_period_s: float = 2.0


@dataclass(frozen=True)
class IdentificationOptions:
    """Options of :func:`lim.core.identification.identify_simo` used by the batch."""

    ts_s: float = 1.0
    horizon: int = 20
    method: str = "moesp"
    holdout_every: int = 5
    order: dict = field(default_factory=lambda: {"n": 4, "delta": 6})
    refine: dict = field(default_factory=lambda: {"n": True, "delta": False})
    not_excited: dict = field(default_factory=lambda: {"delta": ("dx",)})

    def for_channel(self, channel: str) -> dict:
        """Keyword arguments of :func:`lim.core.workflow.identify_trials` for ``channel``."""
        return {"ts_s": self.ts_s, "horizon": self.horizon, "method": self.method,
                "refine": bool(self.refine.get(channel, False)),
                "holdout_every": self.holdout_every, "order": self.order.get(channel),
                "not_excited": tuple(self.not_excited.get(channel, ()))}


@dataclass(frozen=True)
class BatchConfig:
    """Everything ``lim-core batch`` runs; see the module docstring for the TOML form."""

    channels: dict = field(default_factory=lambda: {
        c: ChannelGrid(TABLE1_STD[c], TABLE1_PERIOD_S[c], DEFAULT_DURATION_S[c])
        for c in ("n", "delta")})
    seeds: int = 20
    first_seed: int = 0
    signal: str = "blwn"
    dt_s: float = DEFAULT_DT_S
    validation: ValidationDesign = ValidationDesign()
    criteria_file: str | None = None
    identification: IdentificationOptions = IdentificationOptions()
    model_path: str = "lim-model.json"
    config_dir: str | None = None
    """Folder of the config file the settings came from (``None``: the defaults)."""

    def settings(self) -> dict:
        """JSON-serialisable form, stored with the campaign for provenance."""
        return {"channels": {c: vars(g) | {"stds": list(g.stds), "periods_s": list(g.periods_s)}
                             for c, g in self.channels.items()},
                "seeds": self.seeds, "first_seed": self.first_seed, "signal": self.signal,
                "dt_s": self.dt_s, "validation": vars(self.validation),
                "criteria_file": self.criteria_file,
                "identification": vars(self.identification)}


_SECTIONS = {"campaign": {"seeds", "first_seed", "signal", "dt_s"},
             "channel": {"n", "delta"},
             "validation": {"seeds", "duration_s", "n", "delta"},
             "criteria": {"file"},
             "identification": {"ts_s", "horizon", "method", "refine", "holdout_every",
                                "order", "not_excited"},
             "output": {"model"}}


def load_batch_config(path: str | Path | None) -> BatchConfig:
    """The batch settings: defaults, overridden by the TOML file at ``path`` if given.

    Raises
    ------
    BadInput
        The file is missing or not TOML, or a key is unknown or has a bad value (the
        message names the file and the key).
    """
    config = BatchConfig()
    if path is None:
        return config
    name = str(path)
    try:
        doc = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise BadInput(f"--config: {name}: no such file") from None
    except UnicodeDecodeError as exc:
        raise BadInput(f"--config: {name}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise BadInput(f"--config: {name}: cannot read it: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise BadInput(f"--config: {name}: not valid TOML: {exc}") from None
    _known(doc, set(_SECTIONS), name, "")
    for section, keys in _SECTIONS.items():
        if section in doc:
            if not isinstance(doc[section], dict):
                raise BadInput(f"{name}: [{section}] must be a table")
            _known(doc[section], keys, name, section + ".")
    camp = doc.get("campaign", {})
    config = replace(config,
                     seeds=_int(camp, "seeds", config.seeds, name, "campaign", 1),
                     first_seed=_int(camp, "first_seed", config.first_seed, name, "campaign", 0),
                     signal=_choice(camp, "signal", config.signal, ("blwn", "rbs", "prbs"),
                                    name, "campaign"),
                     dt_s=_pos(camp, "dt_s", config.dt_s, name, "campaign"))
    channels = dict(config.channels)
    for ch, table in doc.get("channel", {}).items():
        _known(table, {"stds", "periods_s", "duration_s"}, name, f"channel.{ch}.")
        base = channels[ch]
        channels[ch] = ChannelGrid(
            _list(table, "stds", base.stds, name, f"channel.{ch}"),
            _list(table, "periods_s", base.periods_s, name, f"channel.{ch}"),
            _pos(table, "duration_s", base.duration_s, name, f"channel.{ch}"))
    val = doc.get("validation", {})
    v = config.validation
    n_tab, d_tab = val.get("n", {}), val.get("delta", {})
    for key, tab in (("n", n_tab), ("delta", d_tab)):
        _known(tab, {"std", "period_s"}, name, f"validation.{key}.")
    validation = ValidationDesign(
        seeds=_int(val, "seeds", v.seeds, name, "validation", 0),
        duration_s=_pos(val, "duration_s", v.duration_s, name, "validation"),
        n_std=_pos(n_tab, "std", v.n_std, name, "validation.n"),
        n_period_s=_pos(n_tab, "period_s", v.n_period_s, name, "validation.n"),
        delta_std_deg=_pos(d_tab, "std", v.delta_std_deg, name, "validation.delta"),
        delta_period_s=_pos(d_tab, "period_s", v.delta_period_s, name, "validation.delta"))
    ident = doc.get("identification", {})
    i = config.identification
    orders = _per_channel(ident, "order", i.order, name)
    refine = _per_channel(ident, "refine", i.refine, name)
    not_excited = _per_channel(ident, "not_excited", i.not_excited, name)
    identification = IdentificationOptions(
        ts_s=_pos(ident, "ts_s", i.ts_s, name, "identification"),
        horizon=_int(ident, "horizon", i.horizon, name, "identification", 2),
        method=_choice(ident, "method", i.method, ("moesp", "n4sid", "cva"), name,
                       "identification"),
        holdout_every=_int(ident, "holdout_every", i.holdout_every, name, "identification", 0),
        order={k: None if orders[k] in (None, "auto") else
               _int(orders, k, None, name, "identification.order", 1) for k in orders},
        refine={k: _bool(refine, k, None, name, "identification.refine") for k in refine},
        not_excited={k: _outputs(not_excited[k], name, f"identification.not_excited.{k}")
                     for k in not_excited})
    crit = doc.get("criteria", {}).get("file")
    if crit is not None and (not isinstance(crit, str) or not crit):
        raise BadInput(f"{name}: criteria.file must be a file name, got {crit!r}")
    if crit is not None:
        crit_path = Path(crit)
        if not crit_path.is_absolute():  # relative to the config file, as a user expects
            crit_path = Path(path).parent / crit_path
        crit = str(crit_path)
    model = doc.get("output", {}).get("model", config.model_path)
    if not isinstance(model, str) or not model:
        raise BadInput(f"{name}: output.model must be a file name")
    if not Path(model).is_absolute():  # relative to the config file, as criteria.file is
        model = str(Path(path).parent / model)
    return replace(config, channels=channels, validation=validation, criteria_file=crit,
                   identification=identification, model_path=model,
                   config_dir=str(Path(path).parent))


def _per_channel(table: dict, key: str, default: dict, file: str) -> dict:
    """A per-channel table ``{n = ..., delta = ...}``; keys given replace the defaults."""
    value = table.get(key, {})
    if not isinstance(value, dict) or set(value) - {"n", "delta"}:
        raise BadInput(f"{file}: identification.{key} must be a table with keys n, delta, "
                       f"got {value!r}")
    return {**default, **value}


def _outputs(value, file: str, key: str) -> tuple[str, ...]:
    from lim.core.trial import OUTPUT_NAMES

    if not isinstance(value, list | tuple) or not all(v in OUTPUT_NAMES for v in value):
        raise BadInput(f"{file}: {key} must be a list of outputs among "
                       f"{', '.join(OUTPUT_NAMES)}, got {value!r}")
    return tuple(value)


def _known(table, allowed: set, file: str, prefix: str) -> None:
    if not isinstance(table, dict):
        where = prefix.rstrip(".") or "the file"
        raise BadInput(f"{file}: {where} must be a table, got {table!r}")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise BadInput(f"{file}: unknown key {prefix}{unknown[0]} (expected one of "
                       f"{', '.join(sorted(prefix + a for a in allowed))})")


def _number(table, key, default, file, section):
    v = table.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise BadInput(f"{file}: {section}.{key} must be a number, got {v!r}")
    return v


def _pos(table, key, default, file, section) -> float:
    v = float(_number(table, key, default, file, section))
    if not v > 0 or v == float("inf"):
        raise BadInput(f"{file}: {section}.{key} must be a finite number > 0, got {v!r}")
    return v


def _int(table, key, default, file, section, minimum) -> int:
    v = table.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise BadInput(f"{file}: {section}.{key} must be a whole number >= {minimum}, got {v!r}")
    return v


def _bool(table, key, default, file, section) -> bool:
    v = table.get(key, default)
    if not isinstance(v, bool):
        raise BadInput(f"{file}: {section}.{key} must be true or false, got {v!r}")
    return v


def _choice(table, key, default, choices, file, section) -> str:
    v = table.get(key, default)
    if v not in choices:
        raise BadInput(f"{file}: {section}.{key} must be one of {', '.join(choices)}, got {v!r}")
    return v


def _list(table, key, default, file, section) -> tuple[float, ...]:
    v = table.get(key, list(default))
    if not isinstance(v, list) or not v:
        raise BadInput(f"{file}: {section}.{key} must be a non-empty list of numbers")
    return tuple(_pos({key: x}, key, None, file, section) for x in v)
