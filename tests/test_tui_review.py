"""The review flow through Textual's pilot: every decision lands in SQLite at once."""

from __future__ import annotations

import asyncio
import sqlite3

import pytest
from tui_testdata import make_db

pytest.importorskip("textual")

from lim.tui.app import LimApp  # noqa: E402
from lim.tui.screens.modals import CommentScreen, ConfirmScreen  # noqa: E402
from lim.tui.screens.review_screen import ReviewScreen  # noqa: E402


def rows(db, sql, params=()):
    with sqlite3.connect(db) as c:
        return c.execute(sql, params).fetchall()


def decision(db, trial_id):
    return rows(db, "SELECT decision, reviewer FROM trials WHERE id = ?", (trial_id,))[0]


@pytest.fixture
def db(tmp_path):
    path = tmp_path / "review.db"
    make_db(path)
    return path


def test_approve_reject_undo_are_written_at_once(db):
    asyncio.run(_test_approve_reject_undo_are_written_at_once(db))


async def _test_approve_reject_undo_are_written_at_once(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        await pilot.press("enter")  # review trial 1 (passed screening)
        await pilot.pause()
        assert isinstance(app.screen, ReviewScreen) and app.screen.trial_id == 1

        await pilot.press("a")  # agrees with the verdict: no confirmation
        await pilot.pause()
        assert decision(db, 1) == ("approve", "anna")
        assert app.screen.trial_id == 2  # moved on to the next trial

        await pilot.press("a")  # trial 2 failed screening: approving asks first
        await pilot.pause()
        assert isinstance(app.screen, ConfirmScreen)
        await pilot.press("n")  # cancelled: nothing written
        await pilot.pause()
        assert decision(db, 2) == (None, None)

        await pilot.press("r")  # rejecting a failed trial: straight to the comment
        await pilot.pause()
        assert isinstance(app.screen, CommentScreen)
        await pilot.press(*"dx drifts", "enter")
        await pilot.pause()
        assert decision(db, 2) == ("reject", "anna")
        assert rows(db, "SELECT event, verdict, comment FROM decisions WHERE trial_id = 2") == [
            ("decide", "reject", "dx drifts")]

        assert app.screen.trial_id == 3
        await pilot.press("u")  # u acts on the trial shown: trial 3 has no decision
        await pilot.pause()
        assert decision(db, 2) == ("reject", "anna")
        await pilot.press("p", "u")  # back to trial 2: its rejection is undone
        await pilot.pause()
        assert app.screen.trial_id == 2
        assert decision(db, 2) == (None, None)
        assert [r[0] for r in rows(db, "SELECT event FROM decisions WHERE trial_id = 2 "
                                       "ORDER BY id")] == ["decide", "undo"]
        await pilot.press("p", "u")  # and then the approval of trial 1
        await pilot.pause()
        assert decision(db, 1) == (None, None)


def test_decision_against_verdict_after_confirmation(db):
    asyncio.run(_test_decision_against_verdict_after_confirmation(db))


async def _test_decision_against_verdict_after_confirmation(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        app.open_review(1, [1, 2, 3])
        await pilot.pause()
        await pilot.press("r")  # trial 1 passed: rejecting it needs a yes
        await pilot.pause()
        assert isinstance(app.screen, ConfirmScreen)
        await pilot.press("y")
        await pilot.pause()
        await pilot.press("enter")  # no comment
        await pilot.pause()
        assert decision(db, 1) == ("reject", "anna")
        assert rows(db, "SELECT comment FROM decisions WHERE trial_id = 1") == [(None,)]


def test_navigation_and_next_pending(db):
    asyncio.run(_test_navigation_and_next_pending(db))


async def _test_navigation_and_next_pending(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        await pilot.press("j")  # next pending from the home screen: trial 1
        await pilot.pause()
        review = app.screen
        assert isinstance(review, ReviewScreen) and review.trial_id == 1
        await pilot.press("n", "n", "p")
        await pilot.pause()
        assert review.trial_id == 2
        app.decide(3, "approve")
        await pilot.press("j")  # skips trial 3, which has a decision
        await pilot.pause()
        assert review.trial_id == 4
        await pilot.press("c", *"look again", "enter")
        await pilot.pause()
        assert rows(db, "SELECT event, comment FROM decisions WHERE trial_id = 4") == [
            ("comment", "look again")]
        assert decision(db, 4) == (None, None)
        await pilot.press("escape")
        await pilot.pause()
        assert app.screen.__class__.__name__ == "HomeScreen"


def test_home_filters_and_counts(db):
    asyncio.run(_test_home_filters_and_counts(db))


async def _test_home_filters_and_counts(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        home = app.screen
        assert app.session.total == 6
        home.set_filters(verdict="failed")
        await pilot.pause()
        assert home.loaded_ids() == [2, 4, 6]
        home.set_filters(channel="n", std=0.6, period_s=10.0)
        await pilot.pause()
        assert home.loaded_ids() == [5, 6]
        home.set_filters()
        app.session.descending = True
        home.reload()
        await pilot.pause()
        assert home.loaded_ids()[0] == 6


def test_deciding_the_last_trial_of_a_list_moves_to_the_next_pending(db):
    asyncio.run(_test_deciding_the_last_trial_of_a_list_moves_to_the_next_pending(db))


async def _test_deciding_the_last_trial_of_a_list_moves_to_the_next_pending(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        app.open_review(5, [5])  # a one-trial list (e.g. one cell of a sweep)
        await pilot.pause()
        review = app.screen
        await pilot.press("a")  # trial 5 passed: approved, then on to a pending trial
        await pilot.pause()
        assert decision(db, 5) == ("approve", "anna")
        assert review.trial_id == 6  # the next pending trial of the channel
        for tid in (1, 2, 3, 4):
            app.decide(tid, "reject", "done elsewhere")
        app.session.walk([6])
        await pilot.press("r", *"noisy", "enter")  # nothing pending left: stays, says so
        await pilot.pause()
        assert review.trial_id == 6
        assert decision(db, 6) == ("reject", "anna")
        assert len(rows(db, "SELECT 1 FROM decisions WHERE trial_id = 6")) == 1


def test_the_mouse_opens_screens_and_trials(db):
    asyncio.run(_test_the_mouse_opens_screens_and_trials(db))


async def _test_the_mouse_opens_screens_and_trials(db):
    from textual.widgets import DataTable

    from lim.tui.widgets.lim_footer import LimFooterKey

    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        table = app.screen.query_one(DataTable)
        await pilot.click(table, offset=(2, 3))  # a row of the trials table
        await pilot.click(table, offset=(2, 3))  # clicking the highlighted row opens it
        await pilot.pause()
        assert isinstance(app.screen, ReviewScreen)
        await pilot.press("escape")
        await pilot.pause()
        sweep_key = next(k for k in app.screen.query(LimFooterKey) if k.key == "s")
        await pilot.click(sweep_key)
        await pilot.pause()
        assert app.screen.__class__.__name__ == "SweepScreen"


def test_undo_never_cancels_a_later_decision_by_someone_else(db):
    asyncio.run(_test_undo_never_cancels_a_later_decision_by_someone_else(db))


async def _test_undo_never_cancels_a_later_decision_by_someone_else(db):
    from lim.data import Store

    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        app.open_review(1, [1, 2])
        await pilot.pause()
        await pilot.press("a")  # anna approves trial 1
        await pilot.pause()
        with Store.open(db) as other:  # bob, in another process, rejects it afterwards
            other.decisions.decide(1, "reject", "bob")
        await pilot.press("p", "u")  # anna's undo on trial 1 must not cancel bob's decision
        await pilot.pause()
        assert decision(db, 1) == ("reject", "bob")


def test_a_locked_database_reports_the_decision_as_not_recorded(db):
    asyncio.run(_test_a_locked_database_reports_the_decision_as_not_recorded(db))


async def _test_a_locked_database_reports_the_decision_as_not_recorded(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        app.open_review(1, [1, 2])
        await pilot.pause()
        app.store.busy_timeout_s = 0.2
        app.store._conn.execute("PRAGMA busy_timeout = 200")
        blocker = sqlite3.connect(db, isolation_level=None)
        blocker.execute("BEGIN IMMEDIATE")  # another process holds the write lock
        try:
            await pilot.press("a")
            await pilot.pause()
            assert app.screen.trial_id == 1  # still here: nothing was written
        finally:
            blocker.execute("ROLLBACK")
            blocker.close()
        assert decision(db, 1) == (None, None)
        await pilot.press("a")  # the lock is gone: now it is written
        await pilot.pause()
        assert decision(db, 1) == ("approve", "anna")
