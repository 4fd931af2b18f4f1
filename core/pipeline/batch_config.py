"""Settings of ``lim-core batch``: the campaign grid, validation trials, criteria, identification.

Defaults are the plant's declaration (:class:`lim.core.plant.info.PlantInfo`): its channels'
design grids and trial lengths (the paper's Table 1 campaign for the built-in ship), its
combined validation design and each channel's identification defaults. A TOML file
(``lim-core batch --config FILE``) overrides any of them; every key is checked against the
plant (a channel or output it does not have is an unknown key), and a wrong one is reported
with the file and the key. For the built-in ship::

    [campaign]
    seeds = 20            # seeds per (std, period) cell
    first_seed = 0
    signal = "blwn"       # blwn, rbs or prbs
    dt_s = 0.1
    operating_points = [{ n = 6.5 }, { n = 7.5 }]  # optional: a family of LIMs, one
                          # campaign and model per point (gain scheduling)

    [channel.n]           # one table per channel of the plant ([channel.delta], ...)
    stds = [0.6, 0.8, 1.0]
    periods_s = [10, 15, 20, 30]
    duration_s = 400

    [validation]          # combined trials: every input varies at once
    seeds = 60            # seeds from 1,000,000 on: inputs never repeat the channel trials;
                          # the ship's default (at least 40 pass screening)
    duration_s = 200
    n = { std = 0.8, period_s = 20 }      # one table per input
    delta = { std = 2.0, period_s = 2 }
    refine_seeds = 40     # more combined trials (seeds from 2,000,000 on) to refine the
                          # merged LIM with the plant's scheduled inputs (0: plain merge only)

    [criteria]
    file = "my-criteria.toml"   # optional; default: the plant's criteria

    [identification]
    method = "structured"       # structured (exact integrators, stable) or subspace
    ts_s = 1.0
    holdout_every = 5
    horizons_s = [10, 30, 60]   # k-step horizons of the model checks
    x0 = "auto"                 # auto (from the rest test), zero or estimate
    order = { n = "auto" }                # per channel; "auto": chosen by the 60-s fit
    input_map = { n = "pair", delta = "servo" }  # identity, thrust, pair, servo, actuated
    not_excited = { delta = ["dx"] }      # outputs not fitted in a channel
    drift = false               # a constant drift per trial (current, mean wind) as nuisance
    # subspace method only:
    horizon = 20
    subspace_method = "moesp"   # moesp, n4sid or cva
    refine = { n = true }       # prediction-error refinement per channel

    [output]
    model = "lim-model.json"    # relative to the config file, and inside its folder
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

from lim.core.base.errors import BadInput, Source, not_toml
from lim.core.base.input_file import read_bounded_text
from lim.core.ident.input_map import PRESETS
from lim.core.plant import load_plant
from lim.core.plant.info import PlantInfo


@dataclass(frozen=True)
class ChannelGrid:
    """The grid of one channel: stds (input unit), periods [s], trial duration [s]."""
    stds: tuple[float, ...]
    periods_s: tuple[float, ...]
    duration_s: float


@dataclass(frozen=True)
class ValidationDesign:
    """Combined trials where every input varies: per input std and period, seeds, length."""
    seeds: int
    duration_s: float
    stds: dict
    periods_s: dict
    refine_seeds: int = 0
    """More combined trials (seeds after the validation ones) to refine the merged LIM on
    (:mod:`lim.core.ident.coupled`); 0: the plain block-diagonal merge only."""


@dataclass(frozen=True)
class IdentificationOptions:
    """Options of :func:`lim.core.pipeline.workflow.identify_trials` used by the batch."""
    method: str = "structured"
    ts_s: float = 1.0
    holdout_every: int = 5
    horizons_s: tuple[float, ...] = (10.0, 30.0, 60.0)
    x0: str = "auto"
    order: dict = field(default_factory=dict)
    input_map: dict = field(default_factory=dict)
    not_excited: dict = field(default_factory=dict)
    horizon: int = 20
    subspace_method: str = "moesp"
    refine: dict = field(default_factory=dict)
    drift: bool = False

    def for_channel(self, channel: str) -> dict:
        """Keyword arguments of :func:`lim.core.pipeline.workflow.identify_trials` for
        ``channel``."""
        return {"method": self.method, "ts_s": self.ts_s, "holdout_every": self.holdout_every,
                "horizons_s": tuple(self.horizons_s), "x0": self.x0,
                "order": self.order.get(channel), "input_map": self.input_map.get(channel),
                "not_excited": tuple(self.not_excited[channel]) if channel in self.not_excited
                else None, "horizon": self.horizon, "subspace_method": self.subspace_method,
                "refine": bool(self.refine.get(channel, False)), "drift": self.drift}


@dataclass(frozen=True)
class BatchConfig:
    """Everything ``lim-core batch`` runs; see the module docstring for the TOML form."""
    channels: dict
    validation: ValidationDesign
    identification: IdentificationOptions
    seeds: int = 20
    first_seed: int = 0
    signal: str = "blwn"
    dt_s: float = 0.1
    criteria_file: str | None = None
    model_path: str = "lim-model.json"
    config_dir: str | None = None
    """Folder of the config file the settings came from (``None``: the defaults)."""
    operating_points: tuple[dict, ...] = ()
    """A family of LIMs for gain scheduling: the campaign runs once per operating point
    (input name -> value), each model with its point; empty: the plant's own point."""
    file_grids: frozenset = frozenset()
    """Channels whose grid the config file gives (stds or periods): never replaced by the
    design (:func:`lim.core.pipeline.grid_source.design_first`)."""
    grid_sources: dict = field(default_factory=dict)
    """Channel -> ``design`` or ``derived`` for the grids not declared (set by
    :func:`lim.core.pipeline.grid_source.design_first`); empty: every grid declared."""

    def settings(self) -> dict:
        """JSON-serialisable form, stored with the campaign for provenance."""
        doc = {"channels": {c: vars(g) | {"stds": list(g.stds), "periods_s": list(g.periods_s)}
                            for c, g in self.channels.items()},
               "seeds": self.seeds, "first_seed": self.first_seed, "signal": self.signal,
               "dt_s": self.dt_s, "validation": vars(self.validation),
               "criteria_file": self.criteria_file,
               "identification": vars(self.identification)}
        if self.grid_sources:  # only then: a declared plant's campaign settings stay as before
            doc["grid_sources"] = dict(self.grid_sources)
        return doc


def default_config(plant: PlantInfo) -> BatchConfig:
    """The plant's own campaign: its channels' grids, its validation design, its
    identification defaults."""
    channels = {c: ChannelGrid(plant.channels[c].stds, plant.channels[c].periods_s,
                               plant.channels[c].duration_s) for c in plant.channel_names}
    if not channels:
        raise BadInput(f"plant {plant.name!r} declares no channel defaults: give the grid "
                       f"in a config file, or derive one with lim-core design", param="plant",
                       value=plant.name)
    comb = plant.combined
    validation = ValidationDesign(
        comb.seeds if comb else 0, comb.duration_s if comb else 200.0,
        dict(comb.stds) if comb else {}, dict(comb.periods_s) if comb else {},
        comb.refine_seeds if comb and comb.scheduled else 0)
    ident = IdentificationOptions(
        order={c: plant.channels[c].order for c in channels},
        input_map={c: plant.channels[c].input_map for c in channels},
        refine={c: plant.channels[c].refine for c in channels},
        not_excited={c: plant.channels[c].not_excited for c in channels})
    return BatchConfig(channels, validation, ident, dt_s=plant.dt_s)


def load_batch_config(path: str | Path | None, plant: PlantInfo | None = None) -> BatchConfig:
    """The batch settings: the plant's defaults, overridden by the TOML file at ``path``.

    Raises
    ------
    BadInput
        The file is missing or not TOML, or a key is unknown (for this plant) or has a bad
        value (``source`` the file, ``param`` the key).
    """
    if plant is None:

        plant = load_plant(None).info()
    config = default_config(plant)
    if path is None:
        return config
    name = str(path)
    try:
        doc = tomllib.loads(read_bounded_text(path))
    except FileNotFoundError:
        raise BadInput("no such file", source=Source(name)) from None
    except IsADirectoryError:
        raise BadInput("is a directory, give a TOML file", source=Source(name)) from None
    except UnicodeDecodeError as exc:
        raise BadInput(f"not UTF-8 text (byte {exc.start})", source=Source(name)) from None
    except OSError as exc:
        raise BadInput(f"cannot read it: {exc.strerror or exc}", source=Source(name)) from None
    except tomllib.TOMLDecodeError as exc:
        raise not_toml(exc, name) from None
    channels_known = set(plant.channel_names)
    inputs = set(plant.input_names)
    sections = {"campaign": {"seeds", "first_seed", "signal", "dt_s", "operating_points"},
                "channel": channels_known,
                "validation": {"seeds", "duration_s", "refine_seeds", *inputs},
                "criteria": {"file"},
                "identification": {"method", "ts_s", "holdout_every", "horizons_s", "x0",
                                   "order", "input_map", "not_excited", "horizon",
                                   "subspace_method", "refine", "drift"},
                "output": {"model"}}
    _known(doc, set(sections), name, "")
    for section, keys in sections.items():
        if section in doc:
            if not isinstance(doc[section], dict):
                raise BadInput("must be a table", param=section, value=doc[section],
                               source=Source(name))
            _known(doc[section], keys, name, section + ".")
    camp = doc.get("campaign", {})
    config = replace(config,
                     seeds=_int(camp, "seeds", config.seeds, name, "campaign", 1),
                     first_seed=_int(camp, "first_seed", config.first_seed, name, "campaign", 0),
                     signal=_choice(camp, "signal", config.signal, ("blwn", "rbs", "prbs"),
                                    name, "campaign"),
                     dt_s=_pos(camp, "dt_s", config.dt_s, name, "campaign"),
                     operating_points=_points(camp, plant, name))
    channels = dict(config.channels)
    file_grids = frozenset(ch for ch, table in doc.get("channel", {}).items()
                           if isinstance(table, dict) and {"stds", "periods_s"} & set(table))
    for ch, table in doc.get("channel", {}).items():
        _known(table, {"stds", "periods_s", "duration_s"}, name, f"channel.{ch}.")
        base = channels[ch]
        channels[ch] = ChannelGrid(
            _list(table, "stds", base.stds, name, f"channel.{ch}"),
            _list(table, "periods_s", base.periods_s, name, f"channel.{ch}"),
            _pos(table, "duration_s", base.duration_s, name, f"channel.{ch}"))
    validation = _validation(doc.get("validation", {}), config.validation, plant, name)
    identification = _identification(doc.get("identification", {}), config.identification,
                                     plant, name)
    crit = doc.get("criteria", {}).get("file")
    if crit is not None and (not isinstance(crit, str) or not crit):
        raise BadInput(f"must be a file name, got {crit!r}", param="criteria.file",
                       value=crit, source=Source(name))
    if crit is not None:
        crit_path = Path(crit)
        if not crit_path.is_absolute():  # relative to the config file, as a user expects
            crit_path = Path(path).parent / crit_path
        crit = str(crit_path)
    model = doc.get("output", {}).get("model", config.model_path)
    if not isinstance(model, str) or not model:
        raise BadInput(f"must be a file name, got {model!r}", param="output.model",
                       value=model, source=Source(name))
    if not Path(model).is_absolute():  # relative to the config file, as criteria.file is
        model = str(Path(path).parent / model)
    return replace(config, channels=channels, validation=validation, criteria_file=crit,
                   identification=identification, model_path=model,
                   config_dir=str(Path(path).parent), file_grids=file_grids)


def _validation(val: dict, v: ValidationDesign, plant: PlantInfo, file: str
                ) -> ValidationDesign:
    stds, periods = dict(v.stds), dict(v.periods_s)
    for inp in plant.input_names:
        tab = val.get(inp, {})
        _known(tab, {"std", "period_s"}, file, f"validation.{inp}.")
        if inp in stds or tab:
            stds[inp] = _pos(tab, "std", stds.get(inp, 1.0), file, f"validation.{inp}")
            periods[inp] = _pos(tab, "period_s", periods.get(inp, 1.0), file,
                                f"validation.{inp}")
    return ValidationDesign(_int(val, "seeds", v.seeds, file, "validation", 0),
                            _pos(val, "duration_s", v.duration_s, file, "validation"),
                            stds, periods,
                            _int(val, "refine_seeds", v.refine_seeds, file, "validation", 0))


def _identification(ident: dict, i: IdentificationOptions, plant: PlantInfo, file: str
                    ) -> IdentificationOptions:

    channels = set(plant.channel_names)
    orders = _per_channel(ident, "order", i.order, channels, file)
    maps = _per_channel(ident, "input_map", i.input_map, channels, file)
    refine = _per_channel(ident, "refine", i.refine, channels, file)
    not_excited = _per_channel(ident, "not_excited", i.not_excited, channels, file)
    horizons = ident.get("horizons_s", list(i.horizons_s))
    if not isinstance(horizons, list) or not horizons:
        raise BadInput(f"must be a non-empty list of numbers, got {horizons!r}",
                       param="identification.horizons_s", value=horizons, source=Source(file))
    return IdentificationOptions(
        method=_choice(ident, "method", i.method, ("structured", "subspace"), file,
                       "identification"),
        ts_s=_pos(ident, "ts_s", i.ts_s, file, "identification"),
        holdout_every=_int(ident, "holdout_every", i.holdout_every, file, "identification", 0),
        horizons_s=_list(ident, "horizons_s", i.horizons_s, file, "identification"),
        x0=_choice(ident, "x0", i.x0, ("auto", "zero", "estimate"), file, "identification"),
        order={k: None if orders[k] in (None, "auto") else
               _int(orders, k, None, file, "identification.order", 1) for k in orders},
        input_map={k: _choice(maps, k, None, (*PRESETS, "none"), file,
                              "identification.input_map") for k in maps},
        not_excited={k: _outputs(not_excited[k], plant, file, f"identification.not_excited.{k}")
                     for k in not_excited},
        horizon=_int(ident, "horizon", i.horizon, file, "identification", 2),
        subspace_method=_choice(ident, "subspace_method", i.subspace_method,
                                ("moesp", "n4sid", "cva"), file, "identification"),
        refine={k: _bool(refine, k, None, file, "identification.refine") for k in refine},
        drift=_bool(ident, "drift", i.drift, file, "identification"))


def _per_channel(table: dict, key: str, default: dict, channels: set, file: str) -> dict:
    """A per-channel table ``{channel = ...}``; keys given replace the defaults."""
    value = table.get(key, {})
    if not isinstance(value, dict) or set(value) - channels:
        raise BadInput(f"must be a table with keys among {', '.join(sorted(channels))}, got "
                       f"{value!r}", param=f"identification.{key}", value=value,
                       source=Source(file))
    return {**default, **value}


def _outputs(value, plant: PlantInfo, file: str, key: str) -> tuple[str, ...]:
    names = plant.output_names
    if not isinstance(value, list | tuple) or not all(v in names for v in value):
        raise BadInput(f"must be a list of outputs among {', '.join(names)}, got {value!r}",
                       param=key, value=value, source=Source(file))
    if set(value) >= set(names):  # refused here, before the campaign stores any trial
        raise BadInput(f"leaves no output of {', '.join(names)} to fit", param=key,
                       value=value, source=Source(file))
    return tuple(value)


def _known(table, allowed: set, file: str, prefix: str) -> None:
    if not isinstance(table, dict):
        raise BadInput(f"must be a table, got {table!r}", param=prefix.rstrip(".") or None,
                       value=table, source=Source(file))
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise BadInput(f"unknown key (expected one of "
                       f"{', '.join(sorted(prefix + a for a in allowed))})",
                       param=f"{prefix}{unknown[0]}", source=Source(file))


def _number(table, key, default, file, section):
    v = table.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise BadInput(f"must be a number, got {v!r}", param=f"{section}.{key}", value=v,
                       source=Source(file))
    return v


def _pos(table, key, default, file, section) -> float:
    v = float(_number(table, key, default, file, section))
    if not v > 0 or v == float("inf"):
        raise BadInput(f"must be a finite number > 0, got {v!r}", param=f"{section}.{key}",
                       value=v, source=Source(file))
    return v


def _int(table, key, default, file, section, minimum) -> int:
    v = table.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise BadInput(f"must be a whole number >= {minimum}, got {v!r}",
                       param=f"{section}.{key}", value=v, source=Source(file))
    return v


def _points(camp: dict, plant: PlantInfo, file: str) -> tuple[dict, ...]:
    """``campaign.operating_points``: a list of tables ``{input = value}``."""
    value = camp.get("operating_points", [])
    key, at = "campaign.operating_points", Source(file)
    if not isinstance(value, list) or not all(isinstance(p, dict) and p for p in value):
        raise BadInput(f"must be a list of tables like {{ n = 6.5 }}, got {value!r}",
                       param=key, value=value, source=at)
    out = []
    for k, point in enumerate(value):
        for inp, v in point.items():
            if inp not in plant.input_names:
                raise BadInput(f"the plant has no input {inp!r} (inputs: "
                               f"{', '.join(plant.input_names)})", param=f"{key}[{k}]",
                               value=inp, source=at)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise BadInput(f"must be a number, got {v!r}", param=f"{key}[{k}].{inp}",
                               value=v, source=at)
        out.append({inp: float(v) for inp, v in point.items()})
    if len({tuple(sorted(p.items())) for p in out}) != len(out):
        raise BadInput("a point is repeated", param=key, value=value, source=at)
    return tuple(out)


def _bool(table, key, default, file, section) -> bool:
    v = table.get(key, default)
    if not isinstance(v, bool):
        raise BadInput(f"must be true or false, got {v!r}", param=f"{section}.{key}",
                       value=v, source=Source(file))
    return v


def _choice(table, key, default, choices, file, section) -> str:
    v = table.get(key, default)
    if v not in choices:
        raise BadInput(f"must be one of {', '.join(choices)}, got {v!r}",
                       param=f"{section}.{key}", value=v, source=Source(file))
    return v


def _list(table, key, default, file, section) -> tuple[float, ...]:
    v = table.get(key, list(default))
    if not isinstance(v, list) or not v:
        raise BadInput(f"must be a non-empty list of numbers, got {v!r}",
                       param=f"{section}.{key}", value=v, source=Source(file))
    return tuple(_pos({key: x}, key, None, file, section) for x in v)
