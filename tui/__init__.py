"""lim.tui: the analyst's terminal UI, ``lim-tui``."""
