"""Screens of lim-tui: home, review, dynamics, sweep, identification, help and modals."""
