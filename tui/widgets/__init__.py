"""Widgets of lim-tui: channel counts, trial table, criteria table, signal plots."""
