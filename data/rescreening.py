"""Re-screening stored trials into a new screening version: what ``lim-core rescreen`` and
the TUI's re-screen key both run.

:func:`prepare_rescreen` checks everything (the selection, its plant, the criteria file)
without storing anything; :func:`run_rescreen` screens batch by batch, staging the verdicts
outside the database, and stores the screening and makes it current in one last transaction:
a run that fails (a damaged trial met half-way), is cancelled or killed stores nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import suppress
from dataclasses import dataclass

from lim.core.base.errors import BadInput
from lim.core.plant.stored import plant_info_of
from lim.core.screening.rescreen import DEFAULT_BATCH, rescreen_batches, rescreen_criteria
from lim.core.screening.screen import CriteriaConfig
from lim.data.trial_filter import TrialFilter


@dataclass(frozen=True)
class RescreenJob:
    """A checked re-screening, ready to run: the trials, their plant and the criteria."""
    where: TrialFilter
    config: CriteriaConfig
    plant_hash: str | None
    plant_name: str | None
    channels: dict[int, str]
    old_passed: dict[int, bool]
    description: str

    @property
    def count(self) -> int:
        return len(self.channels)


def prepare_rescreen(store, criteria_path: str, where: TrialFilter | None = None,
                     description: str | None = None) -> RescreenJob:
    """Check a re-screening of the trials ``where`` selects against ``criteria_path``.

    Raises
    ------
    BadInput
        No trial selected (``param`` ``where``), trials of several plants, a criteria file
        that cannot be read or names another plant's channels or outputs, or a trial channel
        the criteria do not cover. Nothing is stored.
    """
    where = where or TrialFilter()
    if description is not None and not description.strip():
        raise BadInput("must not be empty", param="description", value=description)
    rows = store.trials.list(where=where)
    if not rows:
        what = ("the database holds no trials" if where.is_empty()
                else f"no trial matches {where.describe()!r}")
        raise BadInput(f"{what}; nothing screened", param="where", value=where)
    plants = store.trials.plants(where)
    if len(plants) > 1:
        names = ", ".join(f"{p['name']} ({p['hash']}, {p['trials']} trials)" for p in plants)
        raise BadInput(f"the trials belong to several plants ({names}); re-screen one "
                       "plant's trials at a time (select one campaign)", param="where",
                       value=where)
    plant = plants[0]
    info = plant_info_of(store, plant["hash"], plant["name"])
    config = rescreen_criteria(criteria_path, info)
    channels = {r["id"]: r["channel"] for r in rows}
    for ch in sorted(set(channels.values())):
        config.channel(ch)
    text = description or (str(criteria_path) + ("" if where.is_empty()
                                                 else f" on {where.describe()}"))
    return RescreenJob(where, config, plant["hash"], plant["name"], channels,
                       {r["id"]: r["passed"] for r in rows}, text)


def run_rescreen(store, job: RescreenJob, batch_size: int = DEFAULT_BATCH,
                 progress: Callable[[int, int], None] | None = None,
                 cancelled: Callable[[], bool] | None = None) -> dict:
    """Screen ``job``'s trials again and make the new screening current.

    Returns
    -------
    dict
        ``screening`` (id, at, description, source, plant_hash, trials, changed),
        ``trials``, ``changed``, ``now_pass`` and ``now_fail`` (trial ids),
        ``decisions_touched`` (always 0), ``cancelled`` (``True``: stopped before the end,
        nothing stored, ``screening`` ``None``).
    """
    pending = store.screenings.begin(job.config.document, job.description,
                                     job.config.source, job.plant_hash)
    try:
        for batch in rescreen_batches(store.trials.results, list(job.channels), job.config,
                                      job.channels, batch_size, cancelled):
            store.screenings.add_verdicts(pending, list(zip(batch.trial_ids, batch.verdicts,
                                                            strict=True)))
            if progress is not None:
                progress(batch.done, batch.total)
        if cancelled is not None and cancelled():
            store.screenings.discard(pending)
            return {"cancelled": True, "screening": None, "trials": 0, "changed": 0,
                    "now_pass": [], "now_fail": [], "decisions_touched": 0}
        done = store.screenings.complete(pending)
    except BaseException:  # a damaged trial, Ctrl-C: the staged verdicts go, none was stored
        with suppress(Exception):  # the failure in flight is the one to report
            store.screenings.discard(pending)
        raise
    now = {r["id"]: r["passed"] for r in store.trials.list(where=TrialFilter(changed=True))}
    screening = store.screenings.current()
    old = job.old_passed
    return {"cancelled": False,
            "screening": {k: screening[k] for k in ("id", "at", "description", "source",
                                                    "plant_hash", "trials", "changed")},
            "trials": done["trials"], "changed": done["changed"],
            "now_pass": sorted(t for t, p in now.items() if p and t in old and not old[t]),
            "now_fail": sorted(t for t, p in now.items() if not p and t in old and old[t]),
            "decisions_touched": 0}
