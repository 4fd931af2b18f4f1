"""lim.core: plants, input design, simulation, screening and identification of LIMs.

A library: it never prints, never imports Textual and keeps no global state. The
command line (:mod:`lim.core.cli`) and the terminal UI (:mod:`lim.tui`) are thin
layers over it.
"""

from lim.core.base.version import __version__

__all__ = ["__version__"]
