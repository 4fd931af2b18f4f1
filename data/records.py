"""Rows of the store as Python values: preparing trials for insert, reading them back.

:func:`prepare_trial` is a pure function (no database) so sweep workers can hash,
serialise and encode a trial before the parent process inserts it in one transaction.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from datetime import UTC, datetime

import numpy as np

from lim.core.base.errors import BadInput
from lim.core.base.names import check_name
from lim.core.base.trial import TrialResult, TrialSpec
from lim.core.base.verdict import CriterionResult, Verdict
from lim.core.base.version import __version__
from lim.data.codec import DEFAULT_CODEC, EncodedSignals, decode_signals, encode_signals

TRIAL_COLUMNS = (
    "key", "source", "channel", "std", "period_s", "seed", "duration_s", "dt_s",
    "signal_kind", "design", "plant_name", "plant_hash", "software_version", "status",
    "reason", "passed", "failed_criteria", "screening_failure", "clipped_fraction", "pose0",
    "meta",
)
"""Columns of ``trials`` filled from a :class:`PreparedTrial`, in ``values`` order."""

NOT_SCREENED = "not screened"
"""``Verdict.failure`` of a trial stored without a verdict."""


@dataclass(frozen=True)
class PreparedTrial:
    """One trial ready to insert (picklable): its key, row values, signals and criteria.

    Attributes
    ----------
    key : str
        Unique identity (see :func:`trial_key`).
    values : tuple
        Values of :data:`TRIAL_COLUMNS`, in order.
    signals : EncodedSignals
    criteria : tuple of tuple
        ``(position, name, value, limit, passed, unit, description, low, high, quiet,
        output)`` per criterion.
    """

    key: str
    values: tuple
    signals: EncodedSignals
    criteria: tuple[tuple, ...]


@dataclass(frozen=True)
class AddResult:
    """Outcome of ``store.trials.add`` (:meth:`lim.data.trials.Trials.add`), aligned with the
    input list.

    ``ids[i]`` is the trial id of input ``i`` — the new row, or the row already stored
    under the same key when ``inserted[i]`` is false (skipped, never duplicated).
    """

    ids: list[int]
    inserted: list[bool]

    @property
    def inserted_ids(self) -> list[int]:
        return [i for i, new in zip(self.ids, self.inserted, strict=True) if new]

    @property
    def skipped_ids(self) -> list[int]:
        return [i for i, new in zip(self.ids, self.inserted, strict=True) if not new]

    @property
    def n_inserted(self) -> int:
        return sum(self.inserted)

    @property
    def n_skipped(self) -> int:
        return len(self.ids) - self.n_inserted


@dataclass(frozen=True)
class DecisionEvent:
    """One event of a trial's append-only decision history.

    ``event`` is ``"decide"`` (``verdict`` approve/reject), ``"undo"`` (``cancels`` is the
    id of the decide event it cancels) or ``"comment"``. ``at`` is UTC ISO 8601 with ms.
    """

    id: int
    trial_id: int
    event: str
    verdict: str | None
    cancels: int | None
    reviewer: str
    at: str
    comment: str | None
    group_id: int | None = None
    """The :class:`DecisionGroup` the event was recorded in (``None``: a single decision)."""
    role: str | None = None
    """The decision's place in a four-eyes review (``first``, ``second``, ``resolution``,
    ``joint``, ``auto``: the batch's approval, no reviewer); ``None`` in a campaign of one
    reviewer."""


@dataclass(frozen=True)
class DecisionGroup:
    """Decisions recorded together (one transaction), undoable together.

    Attributes
    ----------
    id : int
    at : str
        UTC ISO 8601 with ms.
    reviewer : str
    verdict : str
        ``"approve"``, ``"reject"``, or ``"undo"`` for a group that took back another.
    comment, description : str or None
        The reviewer's comment (on every event) and what the selection was (a filter in
        the CLI form, or the ids).
    count : int
        Events recorded in the group.
    against_screening : int
        Approvals of trials that failed the screening and rejections of trials that passed
        it, as the verdicts stood when the group was recorded.
    undoes : int or None
        For an undo group, the group it took back.
    undone_by : int or None
        The undo group that took this group back, if any.
    """

    id: int
    at: str
    reviewer: str
    verdict: str
    comment: str | None
    description: str | None
    count: int
    against_screening: int
    undoes: int | None = None
    undone_by: int | None = None

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class GroupPreview:
    """What a bulk decision would record: ``count`` trials, ``against_screening`` of them
    against their automatic verdict (nothing stored)."""

    count: int
    against_screening: int
    trial_ids: list[int]


@dataclass(frozen=True)
class GroupUndo:
    """Outcome of :meth:`lim.data.decisions.Decisions.undo_group`.

    ``group`` is the new undo group; ``undone`` events were taken back, ``skipped`` were no
    longer the standing decision of their trial (a later decision superseded them) and were
    left alone (``skipped_trials``).
    """

    group: DecisionGroup
    undone: int
    skipped: int
    skipped_trials: list[int]


@dataclass(frozen=True)
class StoredTrial:
    """A trial read back: its row, signals (decoded), screening and current decision.

    ``decision`` is ``"approve"``, ``"reject"`` or ``None`` (pending); ``reviewer`` and
    ``decided_at`` belong to the standing decide event.
    """

    id: int
    key: str
    campaign_id: int | None
    channel: str
    std: float | None
    period_s: float | None
    seed: int | None
    plant_name: str | None
    plant_hash: str | None
    software_version: str | None
    created_at: str
    result: TrialResult
    verdict: Verdict
    decision: str | None
    reviewer: str | None
    decided_at: str | None
    screening_id: int | None = None
    """The screening whose verdict :attr:`verdict` is (``None``: the one stored with the
    trial)."""
    software_commit: str | None = None
    """The git commit of the lim that stored the trial (``None``: unknown, stored before lim
    kept it); :attr:`software_version` is that lim's version."""

    @property
    def spec(self) -> TrialSpec | None:
        return self.result.spec

    @property
    def passed(self) -> bool:
        return self.verdict.passed


def utc_now() -> str:
    """Current UTC time, ISO 8601 with milliseconds, e.g. ``2025-01-31T12:00:00.123Z``."""
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"


def to_json(obj) -> str | None:
    """Canonical JSON (sorted keys), numpy arrays and scalars as lists and numbers."""
    if obj is None:
        return None
    return json.dumps(obj, sort_keys=True, default=_json_default)


def from_json(text: str | None):
    return None if text is None else json.loads(text)


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if hasattr(obj, "to_dict"):
        return obj.to_dict()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def trial_key(result: TrialResult, plant_hash: str | None) -> str:
    """A trial's unique key: ``TrialSpec.key(plant_hash)`` if simulated, else a content hash.

    A measured trial (``spec is None``) is keyed by ``meta["key"]`` when given, else by
    the SHA-256 of its channel, pose0 and signal bytes, so importing the same data twice
    stores it once.
    """
    if result.spec is not None:
        return result.spec.key(plant_hash or "")
    if result.meta.get("key"):
        return str(result.meta["key"])
    h = hashlib.sha256(b"measured\0")
    h.update(str(result.meta.get("channel")).encode())
    h.update(np.asarray(result.pose0, dtype=np.float64).tobytes())
    for a in (result.t_s, result.du, result.dy):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()[:32]


def prepare_trial(result: TrialResult, verdict: Verdict | None, plant_name: str | None,
                  plant_hash: str | None, codec: str = DEFAULT_CODEC) -> PreparedTrial:
    """Everything ``store.trials.add_prepared`` inserts for one trial; a pure function.

    A simulated trial takes channel, std, period, seed, duration and dt from its spec. A
    measured one (``spec is None``) needs ``meta["channel"]`` (a channel name of its plant)
    and may give ``meta["std"]``, ``meta["period_s"]``, ``meta["seed"]`` and
    ``meta["signal_kind"]``. ``verdict=None`` stores the trial as not screened (failed).
    """
    signals = encode_signals(result, codec)
    spec = result.spec
    channel: str | None
    kind: str | None
    if spec is not None:
        channel, std, period_s, seed = spec.channel, spec.std, spec.period_s, spec.seed
        duration_s, dt_s, kind = spec.duration_s, spec.dt_s, spec.designs[0].kind
        design = to_json(spec.to_dict())
    else:
        meta = result.meta
        channel = meta.get("channel")
        std, period_s, seed = (_opt(meta.get(k), t) for k, t in
                               (("std", float), ("period_s", float), ("seed", int)))
        dt_s = signals.dt_s
        duration_s = dt_s * (signals.n_samples - 1)
        kind, design = meta.get("signal_kind"), None
    if spec is None and not channel:
        raise BadInput("a measured trial needs meta['channel']", param="result")
    check_name("channel", channel)
    if result.source not in ("simulated", "measured"):
        raise BadInput(f"its source must be simulated or measured, got {result.source!r}",
                       param="result", value=result.source)
    if result.status not in ("ok", "failed"):
        raise BadInput(f"its status must be ok or failed, got {result.status!r}",
                       param="result", value=result.status)
    if verdict is None:
        verdict = Verdict((), failure=NOT_SCREENED)
    criteria = tuple((i, c.name, _nan_to_none(c.value), c.limit, int(bool(c.passed)),
                      c.unit, c.description, float(c.low),
                      None if np.isinf(c.high) else float(c.high), c.quiet, c.output)
                     for i, c in enumerate(verdict.criteria))
    values = (
        trial_key(result, plant_hash), result.source, channel, std, period_s, seed,
        float(duration_s), float(dt_s), kind, design, plant_name, plant_hash, __version__,
        result.status, result.reason, int(verdict.passed), ",".join(verdict.failed_names),
        verdict.failure, float(result.clipped_fraction),
        to_json([float(v) for v in result.pose0]), to_json(result.meta or {}),
    )
    return PreparedTrial(values[0], values, signals, criteria)


def prepare_batch(results: list, verdicts: list, plant_name: str | None,
                  plant_hash: str | None) -> list[PreparedTrial]:
    """:func:`prepare_trial` of a screened batch: what a sweep's workers hand the store.

    A plain module-level function, so a sweep running in other processes (or on Dask)
    receives it by reference from the store (``store.trials.prepare_batch``) without lim.core
    ever importing lim.data.
    """
    return [prepare_trial(r, v, plant_name, plant_hash)
            for r, v in zip(results, verdicts, strict=True)]


def stored_trial(row: dict, signals: dict, criteria: list[dict]) -> StoredTrial:
    """Build a :class:`StoredTrial` from its ``trials`` row, ``signals`` row and criteria
    (rows of ``criteria``, or of the current screening's stored criteria: same keys)."""
    enc = EncodedSignals(signals["codec"], signals["n_samples"], signals["n_inputs"],
                         signals["dt_s"], signals["t0_s"], signals["du"], signals["dy"],
                         signals["t"], signals.get("n_outputs") or 3, signals.get("ua"))
    t, du, dy, ua = decode_signals(enc)
    spec = TrialSpec.from_dict(json.loads(row["design"])) if row["design"] else None
    result = TrialResult(t, du, dy, tuple(json.loads(row["pose0"])), spec,
                         row["clipped_fraction"], row["status"], row["reason"], row["source"],
                         json.loads(row["meta"] or "{}"), ua)
    verdict = Verdict(tuple(
        CriterionResult(c["name"], float("nan") if c["value"] is None else c["value"],
                        c["limit_text"], bool(c["passed"]), c["unit"] or "",
                        c["description"] or "", _or(c.get("low"), 0.0),
                        _or(c.get("high"), float("inf")), c.get("quiet"), c.get("output") or "")
        for c in criteria), row["screening_failure"])
    return StoredTrial(row["id"], row["key"], row["campaign_id"], row["channel"], row["std"],
                       row["period_s"], row["seed"], row["plant_name"], row["plant_hash"],
                       row["software_version"], row["created_at"], result, verdict,
                       row["decision"], row["reviewer"], row["decided_at"],
                       row.get("screening_id"), row.get("software_commit"))


def criterion_rows(verdict: Verdict) -> list[dict]:
    """A verdict's criteria as the rows :func:`stored_trial` reads (JSON-ready; NaN and
    ``inf`` as ``None``)."""
    return [{"name": c.name, "value": _nan_to_none(c.value), "limit_text": c.limit,
             "passed": int(bool(c.passed)), "unit": c.unit, "description": c.description,
             "low": float(c.low), "high": None if np.isinf(c.high) else float(c.high),
             "quiet": c.quiet, "output": c.output} for c in verdict.criteria]


def _or(value, default: float) -> float:
    return default if value is None else float(value)


def _opt(value, kind):
    return None if value is None else kind(value)


def _nan_to_none(value) -> float | None:
    v = float(value)
    return None if np.isnan(v) else v  # SQLite stores NaN as NULL anyway; inf is kept
