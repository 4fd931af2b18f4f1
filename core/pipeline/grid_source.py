"""Where each channel's batch grid comes from: ``declared``, ``design`` or ``derived``.

A channel whose defaults the plant declares (or whose grid the batch's config file gives)
keeps that grid: ``declared``. A channel whose defaults were derived at load
(:mod:`lim.core.plant.derived`: a first grid from ±step runs) gets the design's grid
proposal instead (:func:`lim.core.study.design.propose_grid`, the cheap part of
``lim-core design``: its stds and its default periods, from the dynamics and the paper's
latest-switch bounds): ``design``. The ranking sweep (:func:`lim.core.study.design.
design_channel`) is not run: it simulates hundreds of trials a cell, more than the batch's
own campaign. When the proposal cannot be made (the criteria limit no output of the
channel, so nothing bounds a hold, or no period fits under the bound) the derived grid is
kept, with a note saying why: ``derived``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from lim.core.base.errors import BadInput
from lim.core.pipeline.batch_config import BatchConfig, ChannelGrid
from lim.core.plant import Plant
from lim.core.screening.screen import load_criteria
from lim.core.study.design import propose_grid

DECLARED, DESIGN, DERIVED = "declared", "design", "derived"
"""The sources of a channel's grid."""


@dataclass(frozen=True)
class GridSource:
    """Where one channel's grid came from, and why when the design could not give it.

    Attributes
    ----------
    channel : str
    source : str
        ``declared`` (the plant's declaration or the config file), ``design`` (the design's
        proposal) or ``derived`` (the derived first grid, the design could not run).
    note : str or None
        Why the design could not run (``derived`` only).
    """
    channel: str
    source: str
    note: str | None = None

    def to_dict(self) -> dict:
        return {"channel": self.channel, "source": self.source, "note": self.note}


def design_first(plant: Plant, config: BatchConfig
                 ) -> tuple[BatchConfig, dict[str, GridSource]]:
    """``config`` with the design's proposal as the grid of each derived channel (module
    docstring), and where every channel's grid came from.

    Parameters
    ----------
    plant : Plant
        The loaded plant (its ``derived_channels`` say which channels were derived).
    config : BatchConfig
        The batch settings; a channel in ``config.file_grids`` keeps its grid.

    Returns
    -------
    config : BatchConfig
    sources : dict of str to GridSource
        Per channel, in the config's order.

    Raises
    ------
    BadInput
        The criteria file of the config cannot be read.
    LimError
        A step run of the design diverged.
    """
    derived = set(getattr(plant, "derived_channels", {}) or {})
    criteria = None
    channels = dict(config.channels)
    sources: dict[str, GridSource] = {}
    for channel, grid in config.channels.items():
        if channel in config.file_grids or channel not in derived:
            sources[channel] = GridSource(channel, DECLARED)
            continue
        if criteria is None:  # loaded once, and only when a channel needs the design
            criteria = load_criteria(config.criteria_file, plant.info())
        try:
            proposal = propose_grid(plant, channel, criteria=criteria,
                                    duration_s=grid.duration_s, dt_s=config.dt_s,
                                    ts_s=config.identification.ts_s)
        except BadInput as exc:
            sources[channel] = GridSource(channel, DERIVED, _note(channel, exc.message,
                                                                  exc.param))
            continue
        if not proposal.default_periods_s:
            sources[channel] = GridSource(channel, DERIVED, _note(
                channel, f"no period of the series lies between the delay "
                f"{proposal.delay_s:g} s and half the tightest switch bound"))
            continue
        channels[channel] = ChannelGrid(proposal.stds, proposal.default_periods_s,
                                        grid.duration_s)
        sources[channel] = GridSource(channel, DESIGN)
    not_declared = {c: s.source for c, s in sources.items() if s.source != DECLARED}
    return replace(config, channels=channels, grid_sources=not_declared), sources


def _note(channel: str, why: str, param: str | None = None) -> str:
    where = f"{param} " if param and param != "criteria" else ""
    return (f"channel {channel}: the design cannot propose a grid ({where}{why}); the "
            "derived grid is kept")
