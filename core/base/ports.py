"""What the library needs from a store: one Protocol per repository, and per caller the
repositories it uses.

``lim.data.Store`` implements them (its repositories are the attributes ``store.trials``,
``store.plants``, ...); the library types its ``store`` parameters with them and never
imports ``lim.data``. Each Protocol lists only what the library calls. They live in the
lowest layer because the plant layer (:mod:`lim.core.plant.stored`) and the layers above
it type against them; a plant's declaration (:class:`lim.core.plant.info.PlantInfo`) is
therefore ``Any`` here.
"""

from __future__ import annotations

import builtins
import os
from collections.abc import Iterable, Sequence
from typing import Any, Protocol

from lim.core.base.trial import TrialResult
from lim.core.base.verdict import Verdict

# ----------------------------------------------------------------- records read back


class StoredTrialRecord(Protocol):
    """A trial read back (``lim.data.StoredTrial``): its signals, verdict and decision."""

    @property
    def id(self) -> int: ...

    @property
    def key(self) -> str:
        """The content key (plant hash, design, seed): what identification orders by."""
        ...

    @property
    def channel(self) -> str: ...

    @property
    def std(self) -> float | None: ...

    @property
    def period_s(self) -> float | None: ...

    @property
    def seed(self) -> int | None: ...

    @property
    def plant_name(self) -> str | None: ...

    @property
    def plant_hash(self) -> str | None: ...

    @property
    def result(self) -> TrialResult: ...

    @property
    def verdict(self) -> Verdict: ...

    @property
    def passed(self) -> bool: ...

    @property
    def decision(self) -> str | None: ...

    @property
    def reviewer(self) -> str | None: ...


class DecisionEventRecord(Protocol):
    """One event of a trial's decision history (``lim.data.DecisionEvent``)."""

    @property
    def id(self) -> int: ...

    @property
    def event(self) -> str: ...

    @property
    def verdict(self) -> str | None: ...

    @property
    def cancels(self) -> int | None: ...

    @property
    def reviewer(self) -> str: ...

    @property
    def at(self) -> str: ...

    @property
    def comment(self) -> str | None: ...


class AddedTrials(Protocol):
    """What storing a batch returns (``lim.data.AddResult``): each input's trial id."""

    @property
    def ids(self) -> builtins.list[int]: ...


# ----------------------------------------------------------------- repositories


class CampaignRecords(Protocol):
    """``store.campaigns``."""

    def create(self, name: str, settings: dict, plant_name: str | None,
               plant_hash: str | None) -> int: ...

    def discard_empty(self, campaign_id: int) -> bool: ...

    def list(self) -> builtins.list[dict]: ...


class PlantRecords(Protocol):
    """``store.plants``: the declarations kept beside the trials."""

    def register(self, info: Any, ref: str | None = None) -> None: ...

    def info(self, plant_hash: str | None) -> Any:
        """The stored ``PlantInfo`` of ``plant_hash``, or ``None``."""
        ...

    def list(self) -> builtins.list[dict]: ...


class TrialRecords(Protocol):
    """``store.trials``: reading trials back, and storing a sweep's batches.

    ``prepare_batch(results, verdicts, plant_name, plant_hash)`` turns a screened batch into
    the rows :meth:`add_prepared` inserts; it is a module-level function (a sweep's workers
    in other processes receive it by reference).
    """

    def get(self, trial_id: int) -> StoredTrialRecord: ...

    def list(self, channel: str | None = None, passed: bool | None = None,
             decision: str | None = None) -> builtins.list[dict]: ...

    def approved(self, channel: str, any_decision: bool = False) -> builtins.list[int]: ...

    def existing_keys(self, keys: Iterable[str]) -> set[str]: ...

    def prepare_batch(self, results: builtins.list, verdicts: builtins.list,
                      plant_name: str | None, plant_hash: str | None) -> builtins.list: ...

    def add_prepared(self, prepared: Sequence[Any], campaign_id: int | None = None
                     ) -> AddedTrials: ...


class DecisionRecords(Protocol):
    """``store.decisions``."""

    def history(self, trial_id: int) -> Sequence[DecisionEventRecord]:
        """Every event of the trial, oldest first."""
        ...

    def reviewed_trials(self, campaign_id: int | None = None) -> Sequence[Any]:
        """The trials of four-eyes campaigns as their two reviewers left them
        (:class:`lim.core.screening.agreement.ReviewedTrial`)."""
        ...


class ModelRecords(Protocol):
    """``store.models``: models, their validations and exports."""

    def save(self, kind: str, channel: str | None, order: int, ts_s: float, payload: dict,
             options: dict | None = None, provenance: dict | None = None,
             fit: dict | None = None) -> int: ...

    def get(self, model_id: int) -> dict: ...

    def latest(self, kind: str, channel: str | None = None) -> dict | None: ...

    def list(self, kind: str | None = None) -> builtins.list[dict]: ...

    def save_validation(self, model_id: int, fit: dict, trial_ids: Sequence[int],
                        label: str | None = None) -> int: ...

    def validations(self, model_id: int) -> builtins.list[dict]: ...

    def record_export(self, model_id: int, path: str | os.PathLike, fmt: str, who: str,
                      via: str) -> int: ...


# ----------------------------------------------------------------- stores, per caller


class PlantStore(Protocol):
    """What :mod:`lim.core.plant.stored` reads: the stored plants."""

    @property
    def plants(self) -> PlantRecords: ...


class SweepStore(PlantStore, Protocol):
    """Where a sweep or a design stores its trials (:mod:`lim.core.study.sweep`,
    :mod:`lim.core.study.design`): written only from the main process."""

    @property
    def trials(self) -> TrialRecords: ...


class WorkflowStore(PlantStore, Protocol):
    """What the method's steps over a store read and write (:mod:`lim.core.pipeline.workflow`):
    trials, plants and models; ``path`` is the database file (named in messages, never
    overwritten by an export)."""

    @property
    def path(self) -> str: ...

    @property
    def trials(self) -> TrialRecords: ...

    @property
    def models(self) -> ModelRecords: ...


class ReportStore(WorkflowStore, Protocol):
    """What a campaign report reads (:mod:`lim.core.report.gather`): the workflow's parts, the
    decision histories and the campaigns."""

    @property
    def decisions(self) -> DecisionRecords: ...

    @property
    def campaigns(self) -> CampaignRecords: ...
