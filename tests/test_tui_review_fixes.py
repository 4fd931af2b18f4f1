"""Issue 10 on the review screen, through Textual's pilot: scales and failed bounds (fix 2),
the whole filtered set (3), combined trials and whole ids and seeds (5), undo on the trial
shown (7), the decision history (8), the track plot and tick labels (10), go to and search
(add 5), zoom and pan (add 6); snapshots at 80x24 and 120x40."""

from __future__ import annotations

import asyncio
import re

import numpy as np
import pytest
from tui_testdata import PLANT_NAME, make_db, synthetic_trial, verdict

pytest.importorskip("textual")

from lim.core.base.names import COMBINED
from lim.core.base.trial import InputDesign, TrialResult, TrialSpec  # noqa: E402
from lim.core.base.verdict import CriterionResult, Verdict  # noqa: E402
from lim.data import Store  # noqa: E402
from lim.tui.app import LimApp  # noqa: E402
from lim.tui.plotting import nice_ticks, tick_label, track  # noqa: E402
from lim.tui.review_session import ReviewList, TrialQuery, search_trials  # noqa: E402
from lim.tui.screens.review_screen import ReviewScreen  # noqa: E402

INPUTS = ("n", "delta")  # the built-in ship's inputs (the synthetic trials' plant)


def plain(widget) -> str:
    """The text a Static (or any widget) renders, without styles."""
    rendered = widget.render()
    return getattr(rendered, "plain", None) or str(rendered)


def small_signal_verdict() -> Verdict:
    """Fails because dy is too SMALL: below its lower limit 0.5 m."""
    return Verdict((
        CriterionResult("max_abs_dx", 3.0, "0.5..7", True, "m", low=0.5, high=7.0,
                        output="dx"),
        CriterionResult("max_abs_dy", 0.05, "0.5..9", False, "m", low=0.5, high=9.0,
                        output="dy"),
        CriterionResult("max_abs_dpsi", 9.5, "0.5..7", False, "deg", low=0.5, high=7.0,
                        output="dpsi"),
    ))


def combined_trial(seed: int) -> TrialResult:
    designs = (InputDesign(INPUTS[0], 0.8, 20.0), InputDesign(INPUTS[1], 5.0, 10.0))
    spec = TrialSpec(COMBINED, designs, seed, 100.0, 0.1)
    t = np.arange(spec.n_steps + 1) * 0.1
    du = np.column_stack([0.8 * np.sign(np.sin(t / 7)), 5.0 * np.sign(np.cos(t / 3))])
    dy = np.column_stack([2.0 * np.sin(t / 9), 0.3 * np.sin(t / 5), 0.2 * np.cos(t / 4)])
    return TrialResult(t, du, dy, (0.0, 0.0, 0.0), spec)


@pytest.fixture
def db(tmp_path):
    """Trials 1-6 (tui_testdata), 7 too small in dy, 8 combined with seed 1000015."""
    path = tmp_path / "fixes.db"
    make_db(path)
    with Store.open(path) as store:
        small = synthetic_trial("n", 1.0, 10.0, 7)
        small.dy[:, 1] *= 1.0  # 0.05 m peak: under the 0.5 m lower limit
        store.trials.add([small, combined_trial(1000015)],
                         [small_signal_verdict(), verdict(True)], PLANT_NAME, "synthetic")
    return path


@pytest.fixture
def big_db(tmp_path):
    """230 trials: more than one page (200) of the trials screen."""
    path = tmp_path / "big.db"
    make_db(path, n_trials=230, duration_s=20.0)
    return path


def run(coro):
    return asyncio.run(coro)


async def _open(pilot, app, trial_id, ids=None):
    await pilot.pause()
    app.open_review(trial_id, ids or [trial_id])
    await pilot.pause()
    review = app.screen
    assert isinstance(review, ReviewScreen)
    return review


# -- fix 2: scales and failed bounds ---------------------------------------------------------

def test_small_signals_are_drawn_on_their_own_scale_and_l_toggles_the_limits(db):
    run(_small_signals(db))


async def _small_signals(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(120, 40)) as pilot:
        review = await _open(pilot, app, 7)
        # dy peaks at 0.05 m: its scale fits the data, not the 9 m outer limit
        assert review.spans["p-out1"] == pytest.approx(1.1 * 0.05, rel=0.02)
        title = plain(review.query_one("#p-out1"))
        assert "off scale" in title or "off)" in title
        # the criteria table says which bound failed
        table = review.query_one("#criteria")
        marks = {row[1]: row[0] for row in table.rows}
        assert marks["max_abs_dy"] == "✘ below" and marks["max_abs_dpsi"] == "✘ above"
        assert marks["max_abs_dx"] == "✔"
        assert "max_abs_dy below 0.5" in plain(review.query_one("#trial-info"))
        await pilot.press("l")  # the limits' scale: every limit line in view
        await pilot.pause()
        assert review.spans["p-out1"] == pytest.approx(1.1 * 9.0)
        assert "limits' scale" in plain(review.query_one("#review-status"))
        await pilot.press("l")
        await pilot.pause()
        assert review.spans["p-out1"] == pytest.approx(1.1 * 0.05, rel=0.02)


# -- fix 3: the whole filtered set -----------------------------------------------------------

def test_navigation_walks_the_whole_filtered_set_past_the_loaded_page(big_db):
    run(_whole_set(big_db))


async def _whole_set(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        home = app.screen
        assert app.session.loaded == 200 and app.session.total == 230
        table = home.query_one("#trials")
        table.move_cursor(row=196, animate=False)  # trial 197
        await pilot.press("enter")
        await pilot.pause()
        review = app.screen
        assert isinstance(review, ReviewScreen) and review.trial_id == 197
        assert "197/230" in plain(review.query_one("#review-status"))
        await pilot.press(*"n" * 8)  # past the 200 loaded rows
        await pilot.pause()
        assert review.trial_id == 205
        assert "205/230" in plain(review.query_one("#review-status"))
        app.decide(206, "approve")
        await pilot.press("j")  # next pending in the list: 207
        await pilot.pause()
        assert review.trial_id == 207
        await pilot.press("escape")
        await pilot.pause()
        # filtered and sorted: failed trials, descending: the list is that set, all of it
        home.set_filters(verdict="failed")
        app.session.descending = True
        home.reload()
        await pilot.pause()
        await pilot.press("enter")
        await pilot.pause()
        review = app.screen
        assert review.trial_id == 230 and len(review.list) == 115
        assert "1/115" in plain(review.query_one("#review-status"))
        await pilot.press("n")
        await pilot.pause()
        assert review.trial_id == 228
        assert review.list.all_ids() == list(range(230, 0, -2))


def test_review_list_pages_in_and_keeps_a_decision_filter_stable(big_db):
    with Store.open(big_db) as store:
        lst = ReviewList(store, TrialQuery())
        assert len(lst) == 230 and lst.loaded == 0
        assert lst.id_at(0) == 1 and lst.loaded == 200
        assert lst.id_at(229) == 230 and lst.id_at(230) is None
        assert lst.index(215) == 214
        pending = ReviewList(store, TrialQuery(decision="pending"))
        # leaves the pending set: the walk must not shift
        store.decisions.decide(2, "approve", "anna")
        assert [pending.id_at(k) for k in range(3)] == [1, 2, 3] and len(pending) == 230


# -- fix 5: combined trials, whole ids and seeds ----------------------------------------------

def test_combined_trial_plots_every_designed_input_and_shows_each_design(db):
    run(_combined(db))


async def _combined(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(120, 40)) as pilot:
        review = await _open(pilot, app, 8)
        assert review.query_one("#p-in0").display and review.query_one("#p-in1").display
        info = plain(review.query_one("#trial-info"))
        assert "seed 1000015" in info
        assert f"{INPUTS[0]}: std 0.8, period 20 s" in info
        assert f"{INPUTS[1]}: std 5 deg, period 10 s" in info
        assert "ddelta" in plain(review.query_one("#p-in1"))
        await pilot.press("p")  # a one-input trial again: one input plot
        await pilot.pause()
        review.show(1)
        await pilot.pause()
        assert review.query_one("#p-in0").display and not review.query_one("#p-in1").display


def test_home_table_never_cuts_ids_and_seeds(db):
    run(_whole_seeds(db))


async def _whole_seeds(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.pause()
        table = app.screen.query_one("#trials")
        assert table.get_row("8")[4] == "1000015"
        seed = table.columns[next(k for k in table.columns if k.value == "seed")]
        assert seed.get_render_width(table) >= len("1000015")


# -- fix 7: undo the trial shown -----------------------------------------------------------

def test_u_undoes_the_decision_on_the_trial_shown_and_says_what(db):
    run(_undo_shown(db))


async def _undo_shown(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        review = await _open(pilot, app, 1, [1, 3, 5])
        await pilot.press("a")  # trial 1 approved, on to 3
        await pilot.pause()
        await pilot.press("a")  # trial 3 (failed): approve anyway
        await pilot.pause()
        await pilot.press("y")
        await pilot.pause()
        assert review.trial_id == 5
        await pilot.press("p", "p")  # back on trial 1: u undoes trial 1, not trial 3
        await pilot.pause()
        assert review.trial_id == 1
        await pilot.press("u")
        await pilot.pause()
        with Store.open(db) as s:
            assert s.decisions.current(1) is None
            assert s.decisions.current(3).verdict == "approve"
        status = plain(review.query_one("#review-status"))
        assert "undid your approval of trial 1" in status and "pending again" in status
        await pilot.press("u")  # nothing left on trial 1: said, nothing written
        await pilot.pause()
        with Store.open(db) as s:
            assert [e.event for e in s.decisions.history(1)] == ["decide", "undo"]


# -- fix 8: the decision history ------------------------------------------------------------

def test_the_decision_history_is_shown_with_user_text_escaped(db):
    run(_history(db))


async def _history(db):
    with Store.open(db) as s:
        s.decisions.decide(2, "reject", "bob", comment="[red]dx[/red] drifts")
        s.decisions.comment(2, "carol", "look at [b]dpsi")
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(120, 40)) as pilot:
        review = await _open(pilot, app, 2)
        text = plain(review.query_one("#history"))
        assert "history (2 events, newest first)" in text
        assert "bob rejected: [red]dx[/red] drifts" in text  # stored text shown as typed
        assert "carol comment: look at [b]dpsi" in text
        assert re.search(r"\d{4}-\d\d-\d\d \d\d:\d\d bob", text)
        await pilot.press("c", *"again", "enter")  # a new comment appears at once
        await pilot.pause()
        assert "anna comment: again" in plain(review.query_one("#history"))


# -- fix 10: track plot, tick labels ---------------------------------------------------------

def test_tick_labels_never_read_minus_zero():
    ticks, labels = nice_ticks(-0.011, 0.011, 4)
    assert "0" in labels and not any(re.fullmatch(r"-0(\.0*)?", v) for v in labels)
    assert tick_label(-1e-17, 0.005) == "0"
    assert tick_label(-0.005, 0.005) == "-0.005"
    assert nice_ticks(0, 600, 5)[1] == ["0", "200", "400", "600"]


def test_track_is_lateral_deviation_against_along_track_distance():
    # heading 90 deg (east): 10 m east along the line, 2 m to starboard (south)
    along, lateral = track(np.array([0.0, -2.0]), np.array([0.0, 10.0]), (0.0, 0.0, 90.0))
    assert along == pytest.approx([0.0, 10.0]) and lateral == pytest.approx([0.0, 2.0])


def test_review_plots_have_no_minus_zero_labels(db):
    run(_no_minus_zero(db))


async def _no_minus_zero(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(120, 40)) as pilot:
        review = await _open(pilot, app, 8)
        for plot_id in ("p-in0", "p-in1", "p-out0", "p-out1", "p-out2", "p-xy"):
            text = plain(review.query_one(f"#{plot_id}"))
            assert not re.search(r"-0(\.0+)?[┤├│ ]", text), (plot_id, text)
        assert "lateral" in plain(review.query_one("#p-xy"))


# -- add 5: go to, search --------------------------------------------------------------------

def test_g_goes_to_a_trial_by_id_and_slash_searches_comments_and_failed_criteria(db):
    run(_goto_search(db))


async def _goto_search(db):
    with Store.open(db) as s:
        s.decisions.comment(5, "bob", "slow DRIFT to port")
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        review = await _open(pilot, app, 1, [1, 2, 3])
        await pilot.press("g", *"8", "enter")
        await pilot.pause()
        assert review.trial_id == 8
        assert "not in the list" in plain(review.query_one("#review-status"))
        await pilot.press("n")  # back to the list, after the trial it was left at
        await pilot.pause()
        assert review.trial_id == 2
        await pilot.press("g", *"999", "enter")  # no such trial: says so, stays
        await pilot.pause()
        assert review.trial_id == 2
        await pilot.press("slash", *"drift", "enter")  # case-insensitive, in comments
        await pilot.pause()
        assert review.trial_id == 5 and review.list.all_ids() == [5]
        assert "1/1" in plain(review.query_one("#review-status"))
        await pilot.press("slash", *"max_abs_dy", "enter")  # failed criteria
        await pilot.pause()
        assert review.list.all_ids() == [7]
        await pilot.press("slash", "enter")  # empty: back to the list it opened on
        await pilot.pause()
        assert review.list.all_ids() == [1, 2, 3]


def test_search_escapes_like_wildcards(db):
    with Store.open(db) as s:
        s.decisions.comment(4, "bob", "100% sure")
        assert search_trials(s, "100%") == [4]
        assert search_trials(s, "%") == [4]
        assert search_trials(s, "max_abs_dx") == [2, 4, 6]
        assert search_trials(s, "  ") == []


# -- add 6: zoom and pan ---------------------------------------------------------------------

def test_z_zooms_the_time_axis_and_brackets_pan_it(db):
    run(_zoom(db))


async def _zoom(db):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        review = await _open(pilot, app, 1)
        assert review.window is None
        await pilot.press("z")  # 100-s trial: the middle 50 s
        await pilot.pause()
        assert review.window == pytest.approx((25.0, 75.0))
        await pilot.press("z")
        await pilot.pause()
        assert review.window == pytest.approx((37.5, 62.5))
        await pilot.press("right_square_bracket")
        await pilot.pause()
        assert review.window == pytest.approx((50.0, 75.0))
        await pilot.press(*["left_square_bracket"] * 6)  # stops at the start
        await pilot.pause()
        assert review.window == pytest.approx((0.0, 25.0))
        assert "zoom 0-25 s of 100 s" in plain(review.query_one("#review-status"))
        x_axis = plain(review.query_one("#p-out0")).splitlines()[-1]
        assert "20" in x_axis and "50" not in x_axis and "100" not in x_axis
        await pilot.press("Z", "Z")
        await pilot.pause()
        assert review.window is None


# -- snapshots ---------------------------------------------------------------------------------

@pytest.fixture
def snap_app(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the header shows the path: keep it the same every run
    make_db("snap.db")
    # a fixed time for the decision: the snapshot shows it
    monkeypatch.setattr("lim.data.decisions.utc_now", lambda: "2026-01-02T03:04:05.000Z")
    with Store.open("snap.db") as store:
        store.trials.add([combined_trial(1000015)], [verdict(True)], PLANT_NAME, "synthetic")
        store.decisions.decide(2, "reject", "bob", comment="dx drifts")
    return LimApp("snap.db", reviewer="anna")


def _settled(*keys):
    """Press ``keys``, then wait as the analyst would look (plots redrawn at their final
    sizes after a layout change, the read-ahead done): the screen as it stays."""
    async def run_before(pilot):
        await pilot.press(*keys)
        await pilot.pause(0.5)
        await pilot.app.workers.wait_for_complete()
        await pilot.pause()
    return run_before


@pytest.mark.parametrize("size", [(80, 24), (120, 40)], ids=["80x24", "120x40"])
def test_review_snapshot(snap_compare, snap_app, size):
    assert snap_compare(snap_app, run_before=_settled("enter", "n"), terminal_size=size)


@pytest.mark.parametrize("size", [(80, 24), (120, 40)], ids=["80x24", "120x40"])
def test_review_combined_snapshot(snap_compare, snap_app, size):
    assert snap_compare(snap_app, run_before=_settled("enter", "g", "7", "enter"),
                        terminal_size=size)


def test_a_reviewer_name_that_looks_like_markup_shows_as_written(db):
    run(_markup_name(db))


async def _markup_name(db):
    with Store.open(db) as store:
        store.decisions.decide(1, "approve", "[$error]")
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(120, 40)) as pilot:
        review = await _open(pilot, app, 1)
        header = str(review.query_one("#trial-info").render())
        assert "approved by [$error]" in header, header


# -- redraw speed: pictures built ahead are the pictures -----------------------------------------

def test_plots_built_ahead_for_the_next_trial_are_what_it_would_draw(db):
    run(_built_ahead(db))


async def _built_ahead(db):
    from textual.content import Content
    from textual_plotext import PlotextPlot

    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(120, 40)) as pilot:
        review = await _open(pilot, app, 1, [1, 2, 3])
        # the read-ahead starts once the trial has been in view, after a timer: on a loaded
        # machine (load 7 in CI) half a second was not always enough, so wait for it, bounded
        for _ in range(600):
            await app.workers.wait_for_complete()
            if any(key[1][1] == 2 for key in review._prebuilt):
                break
            await asyncio.sleep(0.02)
        assert any(key[1][1] == 2 for key in review._prebuilt)  # trial 2's plots, ahead
        await pilot.press("n")
        await pilot.pause()
        used = 0
        for plot_id in ("p-in0", "p-out0", "p-out1", "p-out2", "p-xy"):
            widget = review.query_one(f"#{plot_id}")
            if widget._prebuilt is not None:
                used += 1
                ahead = widget.render()
                assert widget._pending_draw is not None  # the figure waits until needed
                widget._pending_draw(widget.plt)  # what a render at another size would draw
                fresh = Content.from_rich_text(PlotextPlot.render(widget), app.console)
                assert ahead.plain == fresh.plain and ahead.spans == fresh.spans, plot_id
        assert used == 5


def test_criteria_of_a_new_trial_start_at_the_top_and_the_limits_are_in_reach_at_80(db):
    """In a short terminal not every criterion fits: scrolled to the end on one trial, the
    next trial still opens at its first criterion (its failures are never out of view), and
    the limit column, cut at 80 columns, is reached by scrolling sideways."""
    async def flow():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(80, 16)) as pilot:
            review = await _open(pilot, app, 1, [1, 2, 7])
            panel = review.query_one("#criteria")
            assert panel.virtual_size.height > panel.size.height  # it scrolls
            panel.focus()
            await pilot.press("end")
            await pilot.pause()
            assert panel.scroll_y > 0
            await pilot.press("n")
            await pilot.pause()
            assert review.trial_id == 2 and panel.scroll_y == 0
            widest = max(len(" ".join(row)) for row in panel.rows)
            assert panel.virtual_size.width >= widest
            assert panel.virtual_size.width > panel.size.width  # cut at 80 columns
            while panel.scroll_x < panel.max_scroll_x:
                await pilot.press("right")
                await pilot.pause()
            assert review.trial_id == 2  # the arrows scrolled the panel, not the trials
            assert panel.max_scroll_x > 0

    run(flow())
