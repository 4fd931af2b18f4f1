"""The sweep screen runs its grid in a worker, shows progress, and cancels cleanly."""

from __future__ import annotations

import asyncio
import sqlite3

from tui_testdata import make_db

from lim.tui.app import LimApp
from lim.tui.screens.sweep_screen import SweepScreen, parse_list


def test_parse_list_names_the_bad_value():
    assert parse_list("0.6, 0.8;1", "std") == (0.6, 0.8, 1.0)
    for text, fragment in (("", "at least one"), ("1, x", "'x'"), ("1, -2", "'-2'")):
        try:
            parse_list(text, "std")
        except ValueError as exc:
            assert fragment in str(exc) and "std" in str(exc)
        else:
            raise AssertionError(f"{text!r} accepted")


def count(db, sql):
    with sqlite3.connect(db) as c:
        return c.execute(sql).fetchone()[0]


async def _run_and_cancel(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        await pilot.press("s")
        await pilot.pause()
        screen = app.screen
        assert isinstance(screen, SweepScreen)
        # channel n, 400-s trials: 3 std x 4 periods x 400 seeds = 4,800 trials, 64 a batch
        screen.query_one("#sweep-std").value = "0.6, 0.8, 1"
        screen.query_one("#sweep-periods").value = "10, 15, 20, 30"
        screen.query_one("#sweep-seeds").value = "400"
        bar = screen.query_one("#sweep-progress")
        await pilot.press("ctrl+r")
        for _ in range(300):  # the key reaches the screen's action on a loaded machine too
            if screen.running:
                break
            await asyncio.sleep(0.01)
        assert screen.running
        for _ in range(2000):  # as a user would: Esc once the first trials are stored
            await asyncio.sleep(0.01)
            if bar.progress > 0:
                break
        await pilot.press("escape")
        for _ in range(600):
            await asyncio.sleep(0.05)
            if not screen.running:
                break
        await pilot.pause()
        assert not screen.running, "the sweep did not stop after cancel"
        status = str(screen.query_one("#sweep-status").render())
        assert "cancelled" in status, status
        stored = count(db, "SELECT count(*) FROM trials WHERE channel = 'n'") - 2
        assert 0 < stored < 4800  # stopped after the batch in flight, batches kept
        assert bar.progress == stored
        # the acceptance map shows what was stored
        table = screen.query_one("#acceptance")
        assert table.row_count >= 1


def test_sweep_runs_in_a_worker_and_cancels(tmp_path):
    db = tmp_path / "sweep.db"
    make_db(db, n_trials=2)
    asyncio.run(_run_and_cancel(db))


def test_a_period_below_the_delay_is_warned_about_and_the_sweep_still_runs(tmp_path):
    """As ``lim-core sweep`` does: channel n's delay is about 8 s, so 2 s is warned."""
    db = tmp_path / "w.db"
    make_db(db, n_trials=2)

    async def run():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.pause()
            await pilot.press("s")
            await pilot.pause()
            screen = app.screen
            screen.query_one("#sweep-std").value = "1"
            screen.query_one("#sweep-periods").value = "2, 10"
            screen.query_one("#sweep-seeds").value = "1"
            await pilot.press("ctrl+r")
            for _ in range(1200):
                await asyncio.sleep(0.05)
                if not screen.running and "done" in str(screen.query_one("#sweep-status")
                                                          .render()):
                    break
            await pilot.pause()
            texts = [n.message for n in app._notifications]
            assert any("period 2 s is below the delay" in t for t in texts), texts
            assert not any("period 10 s" in t for t in texts), texts
        return count(db, "SELECT count(*) FROM trials WHERE period_s = 2")

    assert asyncio.run(run()) == 1  # warned, not refused


def test_combined_trials_from_the_design_and_sweep_screen(tmp_path):
    """Channel both: the plant's combined design in the form, trials stored as channel both
    and screened by the plant's combined criteria (as lim-core sweep --channel both)."""
    db = tmp_path / "both.db"
    make_db(db, n_trials=2)

    async def run():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(120, 30)) as pilot:
            await pilot.pause()
            await pilot.press("s")
            await pilot.pause()
            screen = app.screen
            screen.query_one("#sweep-channel").value = "both"
            await pilot.pause()
            assert screen.query_one("#sweep-std").value == "n=0.8, delta=2"
            assert screen.query_one("#sweep-periods").value == "n=20, delta=2"
            screen.query_one("#sweep-seeds").value = "2"
            await pilot.press("ctrl+r")
            for _ in range(1200):
                await asyncio.sleep(0.05)
                if not screen.running and "done" in str(screen.query_one("#sweep-status")
                                                          .render()):
                    break
            await pilot.pause()
            status = str(screen.query_one("#sweep-status").render())
            assert "done" in status, status
            assert screen.query_one("#acceptance").row_count == 1
            screen.query_one("#sweep-std").value = "n=0.8"
            await pilot.press("ctrl+r")
            await pilot.pause()
            texts = [n.message for n in app._notifications]
            assert any("delta missing" in t for t in texts), texts

    asyncio.run(run())
    assert count(db, "SELECT count(*) FROM trials WHERE channel = 'both'") == 2
    assert count(db, "SELECT count(*) FROM trials WHERE channel = 'both' AND seed >= 1000000") \
        == 2
