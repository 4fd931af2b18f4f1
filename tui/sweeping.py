"""Running sweeps from the UI: the body of the sweep workers (runs in a worker thread).

The worker hands the app's one store (one connection per process, shared by its threads
under the store's lock) to :func:`lim.core.study.sweep.run_sweep` as the trial sink, and reports
progress through a callback; the UI thread is never blocked for longer than one batch's
insert and a batch process may write to the same database meanwhile (WAL, fair write
retries in the store).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

from textual.message import Message

from lim.core.base.usertext import clean
from lim.core.plant import load_plant


class SweepProgress(Message):
    """Trials done of a sweep running in a worker (posted from the worker thread)."""

    def __init__(self, done: int, total: int) -> None:
        super().__init__()
        self.done, self.total = done, total


class SweepFinished(Message):
    """A sweep worker ended: its summary (see :func:`run_grids`), or the error text."""

    def __init__(self, summary: dict | None, error: str | None = None) -> None:
        super().__init__()
        self.summary, self.error = summary, error


def sweep_worker_body(screen, grids: Sequence, stop: Callable[[], bool]) -> None:
    """Run ``grids`` and post ``screen.Progress`` / ``screen.Finished``; call in a worker."""
    try:
        app = screen.lim
        summary = run_grids(app.store, grids,
                            lambda d, t: screen.post_message(screen.Progress(d, t)), stop,
                            plant=app.plant, plant_ref=app.plant_ref)
    except Exception as exc:  # shown on the screen, never a traceback
        screen.post_message(screen.Finished(None, f"{type(exc).__name__}: {clean(exc)}"))
        return
    screen.post_message(screen.Finished(summary))

DEFAULT_CAMPAIGN_SEEDS = 5
"""Seeds per cell of the plant's declared grids in the campaign offered for a new database
(105 trials for the built-in ship's Table 1)."""


UI_BATCH_TRIALS = 32
"""Trials per batch of the app's sweeps (the command line's 64 halved): a cancel, or quitting
during a sweep, waits for at most one batch, and progress moves twice as often."""

SWEEP_START_S = 0.7
"""Fixed cost of a sweep in the app [s] (campaign rows, first batch), measured with the
default campaign on a 2-core machine."""

SWEEP_SAMPLES_PER_S = 1.5e6
"""Trial samples simulated, screened and stored per second in the app's worker (one process;
1,200 400-s trials in 3.2 s on a 2-core machine; ``bench/sweep.py`` measures the
multi-process rate)."""

FIRST_COMPILE_S = 10.0
"""The simulator's one-time compilation on a machine that never ran lim [s] (cached after)."""


def machine_busy_factor() -> float:
    """How many times slower than on an idle machine work runs now: the 1-minute load
    average over the cores, at least 1 (1 where the platform has no load average)."""
    try:
        load = os.getloadavg()[0]
    except (OSError, AttributeError):
        return 1.0
    return max(1.0, load / (os.cpu_count() or 1))


def estimate_sweep_s(grids: Sequence, busy: float | None = None) -> float:
    """About how long the app takes to simulate, screen and store ``grids`` [s]
    (the simulator already compiled; see :data:`FIRST_COMPILE_S`), on this machine as busy
    as it is now (``busy``: :func:`machine_busy_factor` by default).

    The default campaign (105 trials) took 1.0 s on an idle 2-core machine and 6.1 s in
    the app with a load average of 11 on the same machine (estimate then: 5.1 s)."""
    samples = sum(len(g.specs()) * (int(round(g.duration_s / g.dt_s)) + 1) for g in grids)
    factor = machine_busy_factor() if busy is None else busy
    return (SWEEP_START_S + samples / SWEEP_SAMPLES_PER_S) * factor


def about(seconds: float) -> str:
    """``"about 1 s"``, ``"about 40 s"``, ``"about 3 min"``."""
    if seconds < 90:
        return f"about {max(1, round(seconds)):.0f} s"
    if seconds < 5400:
        return f"about {seconds / 60:.0f} min"
    return f"about {seconds / 3600:.1f} h"


def describe_default_campaign(plant, seeds: int = DEFAULT_CAMPAIGN_SEEDS) -> str:
    """How many trials the default campaign of ``plant`` (a PlantInfo) runs, and about how
    long it takes: the first-start question."""
    grids = default_grids(plant, seeds)
    counts = [(g.channel, len(g.specs())) for g in grids]
    total = sum(n for _, n in counts)
    per = ", ".join(f"{n} on channel {ch}" for ch, n in counts)
    return (f"{total} trials ({per}; the declared grid of {plant.name}, {seeds} seeds per "
            f"cell), {about(estimate_sweep_s(grids))} on this machine now (the first run "
            f"on a machine also compiles the simulator, {about(FIRST_COMPILE_S)} more)")


def default_grids(plant, seeds: int = DEFAULT_CAMPAIGN_SEEDS):
    """The declared grid of every channel of ``plant`` (a PlantInfo), default durations
    (the paper's Table 1 for the built-in ship, SPEC sections 2-3)."""
    # the app imports this module to start, and asks for the grids for a new database only
    # lazy: lim.core.study loads SciPy and the simulator (about 1 s)
    from lim.core.study.sweep import SweepGrid

    return [SweepGrid(ch, plant.channels[ch].stds, plant.channels[ch].periods_s, seeds,
                      plant.channels[ch].duration_s, plant.dt_s)
            for ch in plant.channel_names]


def run_grids(store, grids: Sequence, progress: Callable[[int, int], None],
              cancelled: Callable[[], bool], plant=None, plant_ref: str | None = None) -> dict:
    """Simulate, screen and store every grid; returns a summary dict.

    Parameters
    ----------
    store : lim.data.store.Store
        The app's store (thread-safe; not closed here).
    grids : sequence of lim.core.study.sweep.SweepGrid
    progress : callable(done, total)
        Trials simulated (or failed) over those the grids still need: trials already
        stored count in neither, so a resumed sweep starts at 0 % (it started at 58 %).
    cancelled : callable() -> bool
        Polled between batches.
    plant : lim.core.plant.Plant, optional
        The plant (default: the built-in one); ``plant_ref`` loads it in workers.

    Returns
    -------
    dict
        ``simulated``, ``skipped``, ``failed``, ``cancelled``, ``elapsed_s``.
    """
    # lazy: scipy.signal, 0.9 s of lim-tui's cold start (lim.tui.app imports this module)
    from lim.core.sim.simulate import check_designs

    # lazy: lim.core.study loads SciPy and the simulator (about 1 s), in the sweep's worker
    from lim.core.study.sweep import pending_specs, run_sweep

    plant = plant or load_plant(plant_ref)
    specs_per_grid = [g.specs() for g in grids]
    for specs in specs_per_grid:  # before any campaign is stored
        check_designs(plant.info(), specs)
    stored = [pending_specs(specs, store, plant.parameter_hash())[1]
              for specs in specs_per_grid]
    total = sum(len(s) for s in specs_per_grid) - sum(stored)
    summary = {"simulated": 0, "skipped": 0, "failed": 0, "cancelled": False, "elapsed_s": 0.0}
    offset = 0
    for grid, specs, skip in zip(grids, specs_per_grid, stored, strict=True):
        campaign_id = store.campaigns.create(f"tui sweep {grid.channel}", grid.settings(),
                                             plant.name, plant.parameter_hash())
        # run_sweep counts the trials it skipped as done: they are taken off again
        report = run_sweep(specs, store, plant_ref=plant_ref, campaign_id=campaign_id,
                           batch_size=UI_BATCH_TRIALS,
                           progress=lambda d, _t, o=offset, k=skip: progress(
                               min(total, o + max(0, d - k)), total),
                           cancelled=cancelled)
        offset += len(specs) - skip
        summary["simulated"] += report.simulated
        summary["skipped"] += report.skipped
        summary["failed"] += report.failed
        summary["elapsed_s"] += report.elapsed_s
        if report.cancelled or cancelled():
            summary["cancelled"] = True
            break
    return summary
