"""Re-screening stored trials against another criteria set (issue 12.5), as a library.

The trials' signals are screened again with the screening code the sweep uses
(:func:`lim.core.screening.screen.screen_batch`), in batches, so that a caller writing each batch
(the store, through ``lim-core rescreen``) holds no long transaction and can make the new
screening current only once every batch is screened. This module never imports lim.data:
the caller hands it a loader of :class:`~lim.core.base.trial.TrialResult` by trial id.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lim.core.base.errors import BadInput
from lim.core.base.trial import TrialResult
from lim.core.base.verdict import Verdict
from lim.core.plant.info import PlantInfo
from lim.core.screening.screen import CriteriaConfig, load_criteria, screen_batch, trial_channel

DEFAULT_BATCH = 200
"""Trials decoded, screened and handed back at a time (about 10 MB of 6,001-sample signals)."""


@dataclass(frozen=True)
class RescreenBatch:
    """One batch of a re-screening: ``verdicts[i]`` is the new verdict of ``trial_ids[i]``;
    ``done`` trials of ``total`` are screened once this batch is."""

    trial_ids: list[int]
    verdicts: list[Verdict]
    done: int
    total: int


def rescreen_criteria(path: str | Path, plant: PlantInfo) -> CriteriaConfig:
    """The criteria of ``path`` merged onto ``plant``'s defaults, for a re-screening.

    Raises
    ------
    BadInput
        The file cannot be read, is not TOML, or names a channel or output ``plant`` does not
        have (a criteria file of another plant): ``source`` the file, ``param`` the key.
    """
    if path is None or not str(path).strip():
        raise BadInput("give a criteria file", param="path", value=path)
    return load_criteria(path, plant)


def screen_again(results: Sequence[TrialResult], config: CriteriaConfig,
                 channels: Sequence[str] | None = None) -> list[Verdict]:
    """New verdicts of ``results`` under ``config``, batched by channel and length.

    Parameters
    ----------
    results : sequence of TrialResult
    config : CriteriaConfig
    channels : sequence of str, optional
        The channel of each trial as stored (default: from its spec or ``meta``).

    Returns
    -------
    list of Verdict
        A trial that failed to simulate keeps failing with its reason; one whose channel
        has no criteria in ``config`` raises :class:`BadInput`.
    """
    if channels is not None and len(channels) != len(results):
        raise BadInput(f"{len(channels)} given for {len(results)} trials", param="channels")
    verdicts: list[Verdict | None] = [None] * len(results)
    groups: dict[tuple[str, int], list[int]] = {}
    for i, r in enumerate(results):
        if not r.ok:
            verdicts[i] = Verdict((), failure=r.reason or "trial failed")
            continue
        channel = channels[i] if channels is not None else trial_channel(r)
        config.channel(channel)  # BadInput naming the channel when the criteria lack it
        groups.setdefault((channel, len(r.t_s)), []).append(i)
    for (channel, _), idx in groups.items():
        dev = np.stack([np.asarray(results[i].dy, dtype=float) for i in idx])
        t = np.asarray(results[idx[0]].t_s, dtype=float)
        batch = screen_batch(dev, channel, config,
                             dt_s=float(t[1] - t[0]) if t.size > 1 else None)
        for j, i in enumerate(idx):
            verdicts[i] = batch.verdict(j)
    return verdicts  # type: ignore[return-value]  # every slot filled: failed or grouped


def rescreen_batches(load: Callable[[Sequence[int]], Sequence[TrialResult]],
                     trial_ids: Sequence[int], config: CriteriaConfig,
                     channels: Mapping[int, str] | None = None,
                     batch_size: int = DEFAULT_BATCH,
                     cancelled: Callable[[], bool] | None = None) -> Iterator[RescreenBatch]:
    """Screen the trials ``trial_ids`` again, ``batch_size`` at a time.

    Parameters
    ----------
    load : callable
        ``load(ids)`` returns the :class:`TrialResult` of each id, in order (e.g.
        ``store.trials.results``).
    trial_ids : sequence of int
    config : CriteriaConfig
    channels : mapping of int to str, optional
        Each trial's stored channel.
    batch_size : int
    cancelled : callable, optional
        Checked before each batch; when it returns true the iteration stops.

    Yields
    ------
    RescreenBatch
    """
    if int(batch_size) != batch_size or batch_size < 1:
        raise BadInput(f"expected a whole number >= 1, got {batch_size!r}", param="batch_size",
                       value=batch_size)
    ids = [int(i) for i in trial_ids]
    for start in range(0, len(ids), int(batch_size)):
        if cancelled is not None and cancelled():
            return
        chunk = ids[start:start + int(batch_size)]
        results = load(chunk)
        chans = None if channels is None else [channels[i] for i in chunk]
        yield RescreenBatch(chunk, screen_again(results, config, chans),
                            start + len(chunk), len(ids))


def verdict_changed(old_passed: bool, new: Verdict) -> bool:
    """Whether the pass/fail verdict flipped (the failed criteria alone may differ)."""
    return bool(old_passed) != new.passed
