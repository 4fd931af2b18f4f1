"""Issue 19 (lim-tui for an analyst's whole day, and for a team), through Textual's pilot:
one test per numbered defect (N1, N4-N15) and the live screens (another process's
decisions appear without a key press)."""

from __future__ import annotations

import asyncio
import subprocess
import sys

import pytest
from tui_testdata import PLANT_NAME, make_db, synthetic_trial, verdict

pytest.importorskip("textual")

from lim.data import Store  # noqa: E402
from lim.tui.app import LimApp  # noqa: E402
from lim.tui.screens.modals import CommentScreen  # noqa: E402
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


# -- N5, N8 and the live screens: another process's decisions, without a key press ---------

def _decide_elsewhere(db, *targets: str, reviewer: str = "bob", comment: str = "seen"):
    """``lim-core decide`` in a real second process."""
    out = subprocess.run([sys.executable, "-m", "lim.core", "decide", "--db", str(db),
                          *targets, "--reviewer", reviewer, "--comment", comment],
                         capture_output=True, text=True, timeout=60, check=False)
    assert out.returncode == 0, out.stderr


async def _until(pilot, condition, timeout_s: float = 10.0) -> bool:
    for _ in range(int(timeout_s / 0.05)):
        if condition():
            return True
        await pilot.pause(0.05)
    return condition()


def test_live_screens_show_another_process_s_decisions(db40):
    run(_live(db40))


async def _live(db):
    app = LimApp(db, reviewer="anna")
    app.live_poll_s = 0.2
    notices: list[str] = []
    async with app.run_test(size=(120, 40)) as pilot:
        app.notify = lambda message, **kw: notices.append(str(message))
        await pilot.pause()
        home = app.screen
        counts = home.query_one("#counts")
        assert counts.counts["n"]["pending"] == 40
        _decide_elsewhere(db, "3", "5", "7", "reject")
        # counts, rows and the notice, with no key pressed
        assert await _until(pilot, lambda: any("3 decisions by another reviewer" in n
                                               for n in notices))
        assert "trial 7 rejected by bob" in notices[-1]
        assert counts.counts["n"]["pending"] == 37
        row = home.query_one("#trials").get_row("3")
        assert "rejected" in str(row[7]) and "bob" in str(row[8])
        # N5: a channel stored by another process appears among the filter's options
        with Store.open(db) as other:
            other.trials.add([synthetic_trial("delta", 2.0, 5.0, 99, duration_s=20.0)],
                             [verdict(True)], PLANT_NAME, "synthetic")
        select = home.query_one("#f-channel")
        assert await _until(pilot, lambda: "delta" in [v for _l, v in select._options])
        # the trial shown in the review updates too
        await pilot.press("enter")  # trial 1
        await pilot.pause()
        review = app.screen
        _decide_elsewhere(db, "1", "approve", reviewer="carol")
        assert await _until(pilot, lambda: "approved by carol"
                            in plain(review.query_one("#trial-info")))
        assert "carol approved" in plain(review.query_one("#history"))


def test_a_decision_on_a_trial_decided_meanwhile_asks_first(db40):
    run(_meanwhile(db40))


async def _meanwhile(db):
    app = LimApp(db, reviewer="anna")
    app.live_poll_s = 3600  # no live refresh: the decision must find out by itself
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        await pilot.press("enter")  # trial 1 (passed screening)
        await pilot.pause()
        with Store.open(db) as other:
            other.decisions.decide(1, "reject", "bob", comment="drifts")
        await pilot.press("a")
        await pilot.pause()
        assert app.screen.id == "confirm-meanwhile"
        assert "bob has rejected it" in str(app.screen.question)
        await pilot.press("n")  # kept: bob's rejection stands
        await pilot.pause()
        with Store.open(db) as other:
            assert other.decisions.current(1).reviewer == "bob"
        await pilot.press("a", "y")
        await pilot.pause()
        with Store.open(db) as other:
            assert other.decisions.current(1).reviewer == "anna"


# -- N6: a file name with markup is shown as typed in a question ---------------------------

def test_n6_a_file_name_with_markup_is_shown_as_typed_in_the_replace_question(db40):
    run(_markup_name(db40))


async def _markup_name(db):
    from lim.tui.screens.modals import ConfirmScreen

    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        app.push_screen(ConfirmScreen("[b]report[/b].html exists.\n\nReplace it?"))
        await pilot.pause()
        label = app.screen.query_one(".question")
        assert "[b]report[/b].html exists." in str(label.render())


# -- N7: a MIMO model's fit on an output the trial's channel does not excite ---------------

def test_n7_a_mimo_model_on_a_rudder_trial_marks_dx_not_excited(tmp_path):
    from tui_model_testdata import make_model_db

    path = tmp_path / "models.db"
    info = make_model_db(path)
    run(_mimo_on_a_channel_trial(path, info))


async def _mimo_on_a_channel_trial(path, info):
    from tui_pilot import settle

    from lim.tui.screens.model_data_screen import ModelDataScreen

    app = LimApp(path, reviewer="anna")
    delta = set(info["trials"]["delta"])
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        app.push_screen(ModelDataScreen(info["models"]["mimo"]))
        await pilot.pause()
        screen = app.screen
        await settle(pilot, screen)
        for _ in range(len(screen.choices)):
            if screen.trial_id in delta:
                break
            await pilot.press("n")
            await settle(pilot, screen)
        assert screen.trial_id in delta
        names = list(screen.prediction["output_names"])
        assert not screen.prediction["excited"][names.index("dx")]
        text = str(screen.query_one("#md-info").render())
        assert "fit [%]" in text and " dx " not in text  # no fit claimed for dx


# -- N10: at 80x24 a combined trial's plots keep rows to read -------------------------------

def test_n10_a_combined_trial_s_plots_at_80x24_are_not_two_rows_high(tmp_path):
    from test_tui_review_fixes import combined_trial

    path = tmp_path / "combined.db"
    make_db(path, n_trials=2)
    with Store.open(path) as store:
        store.trials.add([combined_trial(1000015)], [verdict(True)], PLANT_NAME, "synthetic")
    run(_combined_at_80x24(path))


async def _combined_at_80x24(path):
    app = LimApp(path, reviewer="anna")
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.pause()
        app.open_review(3, [3])
        await pilot.pause()
        await pilot.pause()
        review = app.screen
        heights = [review.query_one(f"#{w}").size.height
                   for w in ("p-in0", "p-in1", "p-out0", "p-out1", "p-out2")]
        assert min(heights) >= 8, heights  # frame, axis and labels leave 5 rows of data


# -- N9: a failing trial's limits are never cut ---------------------------------------------

@pytest.mark.parametrize("size", [(80, 24), (100, 30)])
def test_n9_a_failing_trial_s_criteria_show_every_limit_whole(tmp_path, size):
    from test_tui_review_fixes import small_signal_verdict

    path = tmp_path / "failing.db"
    make_db(path, n_trials=1)
    with Store.open(path) as store:
        store.trials.add([synthetic_trial("n", 1.0, 10.0, 7, duration_s=20.0)],
                         [small_signal_verdict()], PLANT_NAME, "synthetic")
    run(_limits_whole(path, size))


async def _limits_whole(path, size):
    app = LimApp(path, reviewer="anna")
    async with app.run_test(size=size) as pilot:
        await pilot.pause()
        app.open_review(2, [2])
        await pilot.pause()
        await pilot.pause()
        table = app.screen.query_one("#criteria")
        panel = table.scrollable_content_region.width
        lines = table.query_one("CriteriaLines").render().plain.split("\n")
        for line, row in zip(lines[1:], table.rows, strict=True):
            assert line.rstrip().endswith(row[3]) and len(line.rstrip()) <= panel, line
        names = [line.split()[2 if "✘" in line else 1] for line in lines[1:]]
        assert len(set(names)) == len(names)  # cut names still tell the criteria apart


# -- N11: a status message keeps its actionable end ----------------------------------------

def test_n11_the_review_status_keeps_what_to_do_next_at_120_columns(db40):
    run(_status_end(db40))


async def _status_end(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        await pilot.press("enter", "n")  # trial 2 failed screening
        await pilot.pause()
        await pilot.press("r", *("dx drifts " * 10), "enter")
        await pilot.pause()
        status = app.screen.query_one("#review-status")
        text = plain(status)
        assert text.rstrip().endswith("p then u undoes") and len(text) <= status.size.width
        assert text.startswith("3/40")


# -- N12: Home and End in tables ----------------------------------------------------------

def test_n12_home_and_end_go_to_the_first_and_last_row_of_the_whole_table(tmp_path):
    path = tmp_path / "big.db"
    make_db(path, n_trials=230, duration_s=5.0)  # more than the first page of 200 rows
    run(_home_end(path))


async def _home_end(path):
    app = LimApp(path, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        home = app.screen
        await pilot.press("end")
        await pilot.pause()
        assert home.cursor_trial_id() == 230
        await pilot.press("home")
        await pilot.pause()
        assert home.cursor_trial_id() == 1
        app.push_screen(CommentScreen("Go to trial"))  # a text field keeps Home and End
        await pilot.pause()
        await pilot.press(*"123", "home", "9")
        assert app.screen.query_one("Input").value == "9123"


# -- N13: a resumed sweep's progress counts only the trials still to simulate --------------

def test_n13_sweep_progress_starts_at_zero_when_trials_are_already_stored(tmp_path):
    from lim.core.study.sweep import SweepGrid
    from lim.tui.sweeping import run_grids

    path = tmp_path / "sweep.db"
    half = SweepGrid("n", (0.6,), (20.0,), 2, 60.0)
    whole = SweepGrid("n", (0.6,), (20.0,), 4, 60.0)  # the same 2 seeds, and 2 more
    calls: list[tuple[int, int]] = []
    with Store.open(path) as store:
        run_grids(store, [half], lambda d, t: None, lambda: False)
        summary = run_grids(store, [whole], lambda d, t: calls.append((d, t)), lambda: False)
    assert summary["skipped"] == 2 and summary["simulated"] == 2
    assert calls[0] == (0, 2) and calls[-1] == (2, 2)  # was (2, 4) at the start: 50 %


# -- N15: the help shows keys as typed ------------------------------------------------------

def test_n15_the_help_shows_keys_as_typed_not_textual_s_names(db40):
    run(_help_keys(db40))


async def _help_keys(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        await pilot.press("question_mark")
        await pilot.pause()
        table = app.screen.query_one("#help-keys")
        keys = {str(table.get_row_at(r)[1]) for r in range(table.row_count)}
        assert "[" in keys and "]" in keys and "/" in keys
        assert not [k for k in keys if "_bracket" in k or "slash" in k or "question" in k]


# -- reasons: approving against the screening asks why (bulk: tests/test_tui_bulk.py) -------

def test_approving_against_the_screening_records_the_reason(db40):
    run(_approve_against(db40))


async def _approve_against(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        await pilot.press("enter", "n")  # trial 2 failed screening
        await pilot.pause()
        await pilot.press("a", "y")  # approve anyway: then why
        await pilot.pause()
        await pilot.press(*"dx limit too strict", "enter")
        await pilot.pause()
        with Store.open(db) as other:
            standing = other.decisions.current(2)
        assert (standing.verdict, standing.comment) == ("approve", "dx limit too strict")


# -- Esc leaves a text field ------------------------------------------------------------------

def test_escape_leaves_a_screen_s_text_field_and_stays_a_dialog_s_cancel(db40):
    run(_escape_field(db40))


async def _escape_field(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        await pilot.press("s")  # the sweep screen: its fields
        await pilot.pause()
        await pilot.pause()
        field = app.screen.query_one("#sweep-seeds")
        field.focus()
        await pilot.pause()
        await pilot.press("escape")
        await pilot.pause()
        assert not field.has_focus and not app.text_field_focused()
        app.push_screen(CommentScreen("Comment"))
        await pilot.pause()
        await pilot.press("x", "escape")  # in a dialog Esc cancels it
        await pilot.pause()
        assert not isinstance(app.screen, CommentScreen)


# -- N3 (the hint): the coupled merge without combined trials says where they come from ------

def test_n3_the_coupled_merge_without_combined_trials_says_where_they_come_from(tmp_path):
    from tui_model_testdata import make_model_db

    from lim.tui.services import coupled_merge_and_validate

    path = tmp_path / "models.db"
    info = make_model_db(path, merge=False)
    with Store.open(path) as store:
        result = coupled_merge_and_validate(store, {"n": info["models"]["n"],
                                                    "delta": info["models"]["delta"]})
    assert "0 approved combined trials" in result["error"]
    assert "sweep of both channels" in result["error"] and "channel filter: both" in (
        result["error"])


def test_n12_home_and_end_on_the_model_board_move_its_cursor(tmp_path):
    from tui_model_testdata import make_model_db

    path = tmp_path / "models.db"
    make_model_db(path)
    run(_board_home_end(path))


async def _board_home_end(path):
    from tui_pilot import open_board

    app = LimApp(path, reviewer="anna")
    async with app.run_test(size=(120, 40)) as pilot:
        board = await open_board(pilot, app)
        table = board.query_one("#board-table")
        table.focus()
        await pilot.press("end")
        await pilot.pause()
        assert table.cursor_row == table.row_count - 1 > 0
        await pilot.press("home")
        await pilot.pause()
        assert table.cursor_row == 0


# -- N14: the footer after a filter menu closes -------------------------------------------

def test_n14_the_footer_shows_the_screen_s_keys_again_once_a_filter_menu_closes(db40):
    """Not reproduced in tmux or the pilot at 80 and 120 columns (Textual 8): held here as
    it must stay, the menu's keys while it is open, the trials screen's once closed."""
    run(_footer_after_menu(db40))


async def _footer_after_menu(db):
    from textual.widgets import Select

    from lim.tui.widgets.lim_footer import LimFooterKey

    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(120, 30)) as pilot:
        await pilot.pause()

        def keys() -> set[str]:
            return {k.description for k in app.screen.query(LimFooterKey)}

        assert "Next pending" in keys()
        for close in ("escape", "enter"):
            app.screen.query_one("#f-decision", Select).focus()
            await pilot.pause()
            await pilot.press("enter")  # opens the menu
            await pilot.pause()
            assert app.screen.query_one("#f-decision", Select).expanded
            assert "Next pending" not in keys()
            await pilot.press(close)
            await pilot.pause()
            await pilot.pause()
            assert not app.screen.query_one("#f-decision", Select).expanded
            assert "Next pending" in keys(), (close, sorted(keys()))
