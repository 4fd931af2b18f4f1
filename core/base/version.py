"""The version of lim, stamped on every trial, model and export."""

__version__ = "0.1.0"
