"""The ``lim-core`` command: a thin layer over :mod:`lim.core` and :mod:`lim.data`.

This package is the only part of ``lim.core`` that writes to the terminal.
"""
