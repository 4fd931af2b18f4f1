"""lim.core: plants, input design, simulation, screening and identification of LIMs.

A library: it never prints, never imports Textual and keeps no global state. The
command line (:mod:`lim.core.cli`) and the terminal UI (:mod:`lim.tui`) are thin
layers over it.

The public API is the names in ``__all__``, one per step of the method (each with an example
that runs as a test); everything else is reached through its sub-package
(:mod:`lim.core.ident`, :mod:`lim.core.study`, ...) and may change between versions.

========================  ==========================================================
step                      entry points
========================  ==========================================================
the plant                 :func:`load_plant`, :class:`Plant`
a trial                   :class:`TrialSpec`, :func:`simulate_trials`
screening                 :func:`load_criteria`, :func:`screen`
dynamics and design       :func:`analyse_dynamics`, :func:`design_channel`
identification            :class:`ChannelTrial`, :func:`identify_channel_model`
the LIM                   :class:`LimModel`, :func:`merge`, :func:`check_model`,
                          :func:`export`
in the loop               :func:`run_scenario`
========================  ==========================================================

The names load on first use, so ``import lim.core`` costs nothing until one is used.
"""

from __future__ import annotations

import importlib

from lim.core.base.version import __version__

_PUBLIC = {
    "load_plant": "lim.core.plant.loading",
    "Plant": "lim.core.plant.interface",
    "TrialSpec": "lim.core.base.trial",
    "simulate_trials": "lim.core.sim.simulate",
    "load_criteria": "lim.core.screening.screen",
    "screen": "lim.core.screening.screen",
    "analyse_dynamics": "lim.core.study.dynamics",
    "design_channel": "lim.core.study.design",
    "ChannelTrial": "lim.core.ident.data",
    "identify_channel_model": "lim.core.ident.identification",
    "LimModel": "lim.core.ident.model",
    "merge": "lim.core.ident.model",
    "check_model": "lim.core.ident.checks",
    "export": "lim.core.ident.export",
    "run_scenario": "lim.core.control.closed_loop",
}
"""Public name -> the module that defines it."""

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str):
    if name not in _PUBLIC:
        raise AttributeError(f"module 'lim.core' has no attribute {name!r}")
    value = getattr(importlib.import_module(_PUBLIC[name]), name)
    globals()[name] = value  # once loaded, a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
