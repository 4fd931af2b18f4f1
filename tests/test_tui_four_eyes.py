"""Four-eyes review in lim-tui: the second reviewer sees no other reviewer's decision until
deciding, and the agreement screen (A) shows the kappa and walks the disagreement queue."""

from __future__ import annotations

import asyncio
import re
import sqlite3

import pytest
from tui_testdata import make_db

pytest.importorskip("textual")

from textual.widgets import DataTable, Static  # noqa: E402

from lim.data import Store  # noqa: E402
from lim.tui.app import LimApp  # noqa: E402
from lim.tui.screens.agreement_screen import AgreementScreen  # noqa: E402
from lim.tui.screens.review_screen import ReviewScreen  # noqa: E402


@pytest.fixture
def db(tmp_path):
    """Six trials of a four-eyes campaign; ann approved trial 1 and 3, rejected 5."""
    path = tmp_path / "four.db"
    make_db(path)
    with Store.open(path) as store:
        cid = store.campaigns.create("four eyes", {}, None, "synthetic")
        with sqlite3.connect(path) as conn:
            conn.execute("UPDATE trials SET campaign_id = ?", (cid,))
        store.decisions.require_reviewers(2)
        for tid, verdict in ((1, "approve"), (3, "approve"), (5, "reject")):
            store.decisions.decide(tid, verdict, "ann", comment=f"ann thinks {verdict}")
    return path


def _text(app, selector: str) -> str:
    return str(app.screen.query_one(selector, Static).render())


def test_the_second_reviewer_decides_blind_then_sees_both(db):
    asyncio.run(_blind(db))


async def _blind(db):
    app = LimApp(db, reviewer="bob")
    async with app.run_test(size=(120, 36)) as pilot:
        await pilot.pause()
        app.open_review(1)
        await pilot.pause()
        screen = app.screen
        assert isinstance(screen, ReviewScreen) and screen.trial_id == 1
        assert screen.hidden == 1 and screen.history == []
        assert "hidden until you decide" in _text(app, "#trial-info")
        shown = _text(app, "#history") + _text(app, "#trial-info")
        assert not re.search(r"\bann\b|approved", shown)
        await pilot.press("a")  # trial 1 passed screening: approved at once, on to trial 2
        await pilot.pause()
        with Store.open(db) as store:
            review = store.decisions.review(1)
            assert (review.status, review.second.reviewer) == ("agreed", "bob")
        await pilot.press("p")
        await pilot.pause()
        assert screen.trial_id == 1 and screen.hidden == 0
        assert re.search(r"\bann\b", _text(app, "#history"))
        assert "hidden" not in _text(app, "#trial-info")
        await pilot.press("u")  # bob's own decision, though ann's is the older one
        await pilot.pause()
        with Store.open(db) as store:
            review = store.decisions.review(1)
            assert (review.status, review.first.reviewer, review.second) == ("awaiting",
                                                                            "ann", None)


def test_the_agreement_screen_shows_the_kappa_and_reviews_the_queue(db):
    with Store.open(db) as store:
        store.decisions.decide(1, "approve", "bob")
        store.decisions.decide(3, "reject", "bob")
        store.decisions.decide(5, "reject", "bob")
    asyncio.run(_agreement(db))


async def _agreement(db):
    app = LimApp(db, reviewer="cy")
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        await pilot.press("A")
        await pilot.pause()
        screen = app.screen
        assert isinstance(screen, AgreementScreen)
        summary = _text(app, "#agreement-summary")
        # 1: both approve, 3: ann approves, bob rejects, 5: both reject -> p_o 2/3, p_e 4/9
        assert "6 trials in four-eyes review" in summary and "kappa overall 0.40" in summary
        assert "1 disputed" in summary
        queue = screen.query_one("#queue", DataTable)
        assert queue.row_count == 1
        queue.focus()
        await pilot.press("enter")
        await pilot.pause()
        review = app.screen
        assert isinstance(review, ReviewScreen) and review.trial_id == 3
        assert review.hidden == 0 and "bob" in _text(app, "#history")  # the third sees both
        await pilot.press("a")  # cy's decision on the disputed trial is its resolution
        await pilot.pause()
        with Store.open(db) as store:
            state = store.decisions.review(3)
            assert (state.status, state.verdict, state.resolution.reviewer) == (
                "resolved", "approve", "cy")


def test_live_news_of_the_first_reviewer_does_not_tell_the_second_the_verdict(db):
    asyncio.run(_live_blind(db))


async def _live_blind(db):
    app = LimApp(db, reviewer="bob")
    app.live_poll_s = 0.2
    notices: list[str] = []
    async with app.run_test(size=(120, 36)) as pilot:
        app.notify = lambda message, **kw: notices.append(str(message))
        await pilot.pause()
        app.open_review(2)
        await pilot.pause()
        with Store.open(db) as other:  # ann, on her own connection, decides the trial shown
            other.decisions.decide(2, "reject", "ann", comment="ann rejects")
        for _ in range(40):
            await pilot.pause(0.1)
            if notices:
                break
        assert notices and "trial 2" in notices[-1], notices
        assert not re.search(r"reject|approv", notices[-1]), notices[-1]
        screen = app.screen
        assert screen.trial_id == 2 and screen.hidden == 1
        assert screen._decided_meanwhile(2) is None  # no "ann has rejected it" either


def test_the_second_reviewer_s_table_and_j_treat_the_first_decision_as_not_made(db):
    asyncio.run(_table_blind(db))


async def _table_blind(db):
    app = LimApp(db, reviewer="bob")
    async with app.run_test(size=(120, 36)) as pilot:
        await pilot.pause()
        table = app.screen.query_one(DataTable)
        cells = {int(table.get_row_at(k)[0]): table.get_row_at(k) for k in range(table.row_count)}
        row = [str(c) for c in cells[1]]  # ann approved trial 1: bob sees neither
        assert "hidden" in row and "approved" not in row and "ann" not in row, row
        app.open_review(2)
        await pilot.pause()
        await pilot.press("j")  # trial 3 awaits bob's decision (ann's is the only one)
        await pilot.pause()
        assert app.screen.trial_id == 3
    ann = LimApp(db, reviewer="ann")  # for ann, trial 3 is decided: j goes on to 4
    async with ann.run_test(size=(120, 36)) as pilot:
        await pilot.pause()
        row = [str(c) for c in {int(r[0]): r for r in map(
            ann.screen.query_one(DataTable).get_row_at,
            range(ann.screen.query_one(DataTable).row_count))}[1]]
        assert "approved" in row and "ann" in row, row
        ann.open_review(2)
        await pilot.pause()
        await pilot.press("j")
        await pilot.pause()
        assert ann.screen.trial_id == 4
