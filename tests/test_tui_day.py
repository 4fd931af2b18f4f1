"""Issue 19 (lim-tui for an analyst's whole day, and for a team), through Textual's pilot:
one test per numbered defect (N1, N4-N15) and the live screens (another process's
decisions appear without a key press)."""

from __future__ import annotations

import asyncio

import pytest
from tui_testdata import make_db

pytest.importorskip("textual")

from lim.data import Store  # noqa: E402
from lim.tui.app import LimApp  # noqa: E402
from lim.tui.screens.review_screen import ReviewScreen  # noqa: E402


def plain(widget) -> str:
    """The text a Static (or any widget) renders, without styles."""
    rendered = widget.render()
    return getattr(rendered, "plain", None) or str(rendered)


def run(coro):
    return asyncio.run(coro)


@pytest.fixture
def db40(tmp_path):
    """40 short channel-n trials (odd seeds fail screening)."""
    path = tmp_path / "day.db"
    make_db(path, n_trials=40, duration_s=20.0)
    return path


# -- N1: j follows the list as sorted, and wraps to its start -----------------------------

def test_n1_j_follows_the_table_as_sorted_and_wraps_with_a_note(db40):
    run(_j_follows_the_sort(db40))


async def _j_follows_the_sort(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        await pilot.press("O")  # descending ids: 40, 39, ...
        await pilot.pause()
        await pilot.press("j")  # the first pending row of the table as sorted
        await pilot.pause()
        review = app.screen
        assert isinstance(review, ReviewScreen)
        seen = [review.trial_id]
        for _ in range(5):
            await pilot.press("j")
            await pilot.pause()
            seen.append(review.trial_id)
        assert seen == [40, 39, 38, 37, 36, 35]  # never back and forth between two ids
        with Store.open(db) as other:  # everything after the trial shown is decided
            for tid in range(1, 35):
                other.decisions.decide(tid, "reject", "bob", comment="elsewhere")
        await pilot.press("j")  # none pending after 35 in this order: back to the start
        await pilot.pause()
        assert review.trial_id == 40
        assert "first pending" in plain(review.query_one("#review-status"))


# -- N4: the history can be read: every event, whole comments, focused and scrolled -------

LONG = ("the heading drifts to port after the second hold, look at dpsi around 300 s and "
        "compare with trial 12")


def test_n4_the_history_shows_every_event_in_full_and_scrolls(db40):
    with Store.open(db40) as other:
        for k in range(8):
            other.decisions.comment(1, "bob", f"note {k}: {LONG}")
        other.decisions.decide(1, "reject", "carol", comment="drift beyond the model")
    run(_history_reads(db40))


async def _history_reads(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(200, 60)) as pilot:
        await pilot.pause()
        await pilot.press("enter")
        await pilot.pause()
        review = app.screen
        text = plain(review.query_one("#history"))
        assert "history (9 events, newest first)" in text
        assert all(f"note {k}: {LONG}" in text.replace("\n", " ") for k in range(8))
        panel = review.query_one("#history-panel")
        assert panel.size.width > 60  # grows with the terminal (was 46 at every size)
        await pilot.press("H")
        await pilot.pause()
        assert panel.has_focus and panel.max_scroll_y > 0
        await pilot.press("pagedown")
        await pilot.pause()
        assert panel.scroll_y > 0
