"""Pilot helpers shared by the TUI tests: wait for a screen's workers, open the board."""

from __future__ import annotations

from lim.tui.screens.model_board_screen import ModelBoardScreen


async def settle(pilot, screen, groups=None, timeout_s: float = 12.0) -> None:
    """Wait (at most ``timeout_s``) for the screen's workers (of ``groups``) to finish,
    then for the redraw."""
    for _ in range(int(timeout_s / 0.02)):
        await pilot.pause(0.02)
        if not [w for w in screen.workers if w.is_running
                and (groups is None or w.group in groups)]:
            break
    await pilot.pause()


async def open_board(pilot, app, timeout_s: float = 12.0) -> ModelBoardScreen:
    """``m`` from the trials screen; the board once its workers are done."""
    await pilot.pause()
    await pilot.press("m")
    await pilot.pause()
    board = app.screen
    assert isinstance(board, ModelBoardScreen)
    await settle(pilot, board, timeout_s=timeout_s)
    return board
