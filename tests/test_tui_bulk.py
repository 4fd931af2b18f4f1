"""The trials screen's decisions at scale and re-screening through Textual's pilot: B decides
every trial of the filter after a modal with the counts, U undoes the last group, C
re-screens with a criteria file; a backup is written beside the database first."""

from __future__ import annotations

import asyncio
import sqlite3
from datetime import UTC, datetime

import pytest
from tui_testdata import make_db

pytest.importorskip("textual")

from textual.widgets import Input, Label  # noqa: E402

from lim.tui.app import LimApp  # noqa: E402
from lim.tui.commands import _home_action  # noqa: E402
from lim.tui.screens.bulk_screen import (  # noqa: E402
    BulkDecisionScreen,
    RescreenScreen,
    backup_path,
)
from lim.tui.screens.home_screen import HomeScreen  # noqa: E402
from lim.tui.screens.modals import ConfirmScreen  # noqa: E402


def rows(db, sql, params=()):
    with sqlite3.connect(db) as c:
        return c.execute(sql, params).fetchall()


@pytest.fixture
def db(tmp_path):
    path = tmp_path / "bulk.db"
    make_db(path, n_trials=8, duration_s=40.0)  # odd seeds (ids 2, 4, 6, 8) fail screening
    return path


def backups(db):
    return sorted(p.name for p in db.parent.glob("bulk-backup-*.db"))


def test_backup_names_carry_the_time_and_never_collide(tmp_path):
    now = datetime(2026, 3, 4, 5, 6, 7, tzinfo=UTC)
    first = backup_path(tmp_path / "lim.db", now)
    assert first == tmp_path / "lim-backup-20260304T050607Z.db"
    first.write_text("x")
    assert backup_path(tmp_path / "lim.db", now).name == "lim-backup-20260304T050607Z-2.db"


async def _home(app, pilot) -> HomeScreen:
    await pilot.pause()
    assert isinstance(app.screen, HomeScreen)
    return app.screen


def test_b_decides_the_filter_after_a_modal_with_the_counts(db):
    asyncio.run(_test_b(db))


async def _test_b(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(120, 40)) as pilot:
        home = await _home(app, pilot)
        home.set_filters(decision="pending")
        await pilot.pause()
        await pilot.press("B")
        await pilot.pause()
        assert isinstance(app.screen, BulkDecisionScreen)
        text = str(app.screen.query_one("#bulk-question", Label).render())
        assert "Decide all 8 trials (pending)" in text
        assert "Approve all: 4 of them against the screening" in text
        assert "Reject all: 4 of them against the screening" in text
        await pilot.press("escape")  # cancelled: nothing written, no backup
        await pilot.pause()
        assert rows(db, "SELECT count(*) FROM decisions") == [(0,)] and backups(db) == []

        home.set_filters(verdict="failed")
        await pilot.pause()
        await pilot.press("B")
        await pilot.pause()
        assert "Decide all 4 trials (failed the screening)" in str(
            app.screen.query_one("#bulk-question", Label).render())
        await pilot.press("r")
        await pilot.pause()  # the reason, stored with each decision
        await pilot.press(*"too noisy", "enter")
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert rows(db, "SELECT trial_id, verdict, reviewer, group_id, comment FROM "
                        "decisions ORDER BY id") == [(t, "reject", "anna", 1, "too noisy")
                                                     for t in (2, 4, 6, 8)]
        assert rows(db, "SELECT count, against_screening, description FROM decision_groups"
                    ) == [(4, 0, "failed the screening")]
        (name,) = backups(db)
        backup = db.parent / name
        assert rows(backup, "SELECT count(*) FROM trials") == [(8,)]
        assert rows(backup, "SELECT count(*) FROM decisions") == [(0,)]  # taken before
        status = str(home.query_one("#table-status").render())
        assert "group 1: rejected 4 trials" in status and name in status


def test_u_undoes_the_last_group_after_confirmation(db):
    asyncio.run(_test_u(db))


async def _test_u(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(120, 40)) as pilot:
        home = await _home(app, pilot)
        await pilot.press("U")  # nothing to undo yet
        await pilot.pause()
        assert isinstance(app.screen, HomeScreen)
        await pilot.press("B", "a")
        await pilot.pause()
        await pilot.press("enter")  # no reason given
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert rows(db, "SELECT count(*) FROM trials WHERE decision = 'approve'") == [(8,)]
        # someone decides one of them again meanwhile
        app.store.decisions.decide(3, "reject", "bob")
        await pilot.press("U")
        await pilot.pause()
        assert isinstance(app.screen, ConfirmScreen)
        assert "Undo group 1: approve of 8 trials" in app.screen.question
        await pilot.press("y")
        await pilot.pause()
        assert rows(db, "SELECT id, decision FROM trials ORDER BY id") == [
            (t, "reject" if t == 3 else None) for t in range(1, 9)]
        status = str(home.query_one("#table-status").render())
        assert "group 1 undone: 7 decisions taken back; 1 kept" in status


def test_c_rescreens_the_filter_with_a_criteria_file(db, tmp_path):
    asyncio.run(_test_c(db, tmp_path))


async def _test_c(db, tmp_path):
    bad = tmp_path / "robot.toml"
    bad.write_text("[v_cmd]\ncirculation_deg = 5\n")
    strict = tmp_path / "strict.toml"
    strict.write_text("[n.dx]\nmax_abs = 1\n")   # the passing trials' dx peaks at 3 m
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(120, 40)) as pilot:
        home = await _home(app, pilot)
        app.store.decisions.decide(1, "approve", "anna")
        before = rows(db, "SELECT * FROM decisions")
        await pilot.press("C")
        await pilot.pause()
        assert isinstance(app.screen, RescreenScreen)
        app.screen.query_one(Input).value = str(bad)
        await pilot.press("enter")
        await pilot.pause()
        assert isinstance(app.screen, RescreenScreen)  # refused, said in the dialog
        shown = str(app.screen.query_one("#rescreen-error").render())
        assert "robot.toml: v_cmd: unknown key" in shown  # the file and the key at fault
        assert rows(db, "SELECT count(*) FROM screenings") == [(0,)] and backups(db) == []
        app.screen.query_one(Input).value = str(strict)
        await pilot.press("enter")
        await app.workers.wait_for_complete()
        await pilot.pause()
        assert isinstance(app.screen, HomeScreen)
        assert rows(db, "SELECT id, trials, changed FROM screenings") == [(1, 8, 4)]
        assert rows(db, "SELECT id FROM trials WHERE changed = 1") == [(1,), (3,), (5,),
                                                                       (7,)]
        assert rows(db, "SELECT * FROM decisions") == before  # decisions untouched
        assert len(backups(db)) == 1
        assert "screening 1: 8 trials re-screened, 4 changed verdict" in str(
            home.query_one("#table-status").render())


def test_the_command_palette_entries_reach_the_trials_screen(db):
    asyncio.run(_test_palette(db))


async def _test_palette(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(120, 40)) as pilot:
        await _home(app, pilot)
        names = [name for name, _, _ in __import__("lim.tui.commands", fromlist=["x"])
                 .LimCommands(app.screen)._commands()]
        assert "Re-screen trials with a criteria file" in names
        assert "Decide all trials of the filter" in names
        await pilot.press("d")  # from another screen: the palette goes to the trials first
        await pilot.pause()
        _home_action(app, "rescreen")
        await pilot.pause()
        assert isinstance(app.screen, RescreenScreen)


def test_the_trials_screen_shows_the_screening_and_filters_changed_verdicts(db, tmp_path):
    asyncio.run(_test_changed(db, tmp_path))


async def _test_changed(db, tmp_path):
    from textual.widgets import DataTable, Select

    from lim.tui.screens.review_screen import ReviewScreen

    strict = tmp_path / "strict.toml"
    strict.write_text("[n.dx]\nmax_abs = 1\n")   # flips the passing trials 1, 3, 5, 7
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(120, 40)) as pilot:
        home = await _home(app, pilot)
        assert "screening" not in str(home.query_one("#table-status").render())
        await pilot.press("C")
        await pilot.pause()
        app.screen.query_one(Input).value = str(strict)
        await pilot.press("enter")
        await app.workers.wait_for_complete()
        await pilot.pause()
        home.query_one("#f-verdict", Select).value = "changed"
        await pilot.pause()
        table = home.query_one("#trials", DataTable)
        assert [int(k.value) for k in table.rows] == [1, 3, 5, 7]
        status = str(home.query_one("#table-status").render())
        assert "4 of 4 trials · screening 1 (4 changed)" in status, status
        table.focus()
        await pilot.press("enter")
        await pilot.pause()
        review = app.screen
        assert isinstance(review, ReviewScreen) and review.trial_id == 1
        await pilot.press("n", "n", "n")
        await pilot.pause()
        assert review.trial_id == 7  # the walk stays within the changed trials
