"""lim-tui app-wide fixes of issue 10 (items 1, 4, 6, 9, 11), each driven through the pilot as
an analyst would: quitting during a sweep, the quit key in text fields, export from the file
field and before overwriting, the status line at 80x24, keyboard-only use, the wording."""

from __future__ import annotations

import asyncio
import sqlite3

import numpy as np
import pytest
from textual.binding import Binding
from textual.screen import Screen
from textual.widgets import DataTable, Input, ProgressBar, Select
from tui_testdata import make_db

from lim.tui.app import LimApp
from lim.tui.screens.error_screen import ErrorScreen
from lim.tui.screens.help_screen import HelpScreen, help_rows
from lim.tui.screens.identify_screen import IdentifyScreen
from lim.tui.screens.modals import ConfirmScreen
from lim.tui.screens.review_screen import ReviewScreen
from lim.tui.screens.sweep_screen import SweepScreen
from lim.tui.widgets.lim_footer import LimFooterKey


@pytest.fixture
def db(tmp_path):
    path = tmp_path / "t.db"
    make_db(path)  # 6 channel-n trials; odd seeds fail screening
    return path


def count(db, sql="SELECT count(*) FROM trials"):
    with sqlite3.connect(db) as c:
        return c.execute(sql).fetchone()[0]


async def until(pilot, condition, tries=600, step=0.02):
    for _ in range(tries):
        if condition():
            return True
        await asyncio.sleep(step)
    await pilot.pause()
    return condition()


def footer_keys(app) -> dict[str, LimFooterKey]:
    """The footer's keys as shown (key display -> widget)."""
    return {k.key_display: k for k in app.screen.query(LimFooterKey)}


async def start_big_sweep(app, pilot, seeds: int) -> SweepScreen:
    await pilot.press("s")
    await pilot.pause()
    screen = app.screen
    assert isinstance(screen, SweepScreen)
    screen.query_one("#sweep-std").value = "0.6, 0.8, 1"
    screen.query_one("#sweep-periods").value = "10, 15, 20, 30"
    screen.query_one("#sweep-seeds").value = str(seeds)
    screen.query_one("#acceptance").focus()
    await pilot.press("ctrl+r")
    assert await until(pilot, lambda: screen.running)
    bar = screen.query_one(ProgressBar)
    assert await until(pilot, lambda: bar.progress > 0, tries=3000), "no batch stored"
    return screen


# -- 1. quitting ---------------------------------------------------------------------------

def test_quit_during_a_sweep_asks_cancels_keeps_batches_and_quits(db):
    total = 3 * 4 * 2000  # far more than runs in the test's time: only a cancel stops it

    async def run():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.pause()
            sweep = await start_big_sweep(app, pilot, seeds=2000)
            await pilot.press("q")
            await pilot.pause()
            assert isinstance(app.screen, ConfirmScreen), "q quit without asking"
            assert "sweep is running" in str(app.screen.query_one(".question").render())
            await pilot.press("n")  # keep sweeping
            await pilot.pause()
            assert app.screen is sweep and sweep.running and app.return_code is None
            await pilot.press("q")
            await pilot.pause()
            await pilot.press("y")
            assert await until(pilot, lambda: app.return_code is not None, tries=1500), \
                "the app did not quit after the sweep was cancelled"
            # the app quits once the worker stopped, not before (no blank screen meanwhile)
            assert all(w.is_finished for w in sweep.workers)

    asyncio.run(run())  # waits for the worker threads: before the fix, the whole sweep
    stored = count(db) - 6
    assert 0 < stored < total, stored  # the finished batches are kept, the rest never ran


def test_quit_during_the_first_start_campaign_asks_and_stops_it(tmp_path, monkeypatch):
    from lim.tui import sweeping
    from lim.tui.screens import campaign_screen

    grids = sweeping.default_grids
    # patched where the campaign reads it: it imports the name, so once another test has
    # loaded the screen, patching lim.tui.sweeping alone left the 105-trial campaign, which
    # finished before the first look (the whole suite failed here, the test alone passed)
    monkeypatch.setattr(campaign_screen, "default_grids",
                        lambda plant, seeds=400: grids(plant, seeds))
    path = tmp_path / "new.db"

    async def run():
        from lim.tui.screens.campaign_screen import CampaignScreen

        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(100, 30)) as pilot:
            assert await until(pilot, lambda: isinstance(app.screen, ConfirmScreen)), \
                app.screen_stack
            await pilot.press("y")  # create it and run the (here 8,400-trial) campaign
            assert await until(pilot, lambda: isinstance(app.screen, CampaignScreen)), \
                app.screen_stack
            campaign = app.screen
            bar = campaign.query_one(ProgressBar)
            assert bar.total == 8400  # known from the start: no animated bar
            assert await until(pilot, lambda: bar.progress > 0, tries=3000)
            await pilot.press("q")
            await pilot.pause()
            assert isinstance(app.screen, ConfirmScreen), app.screen
            await pilot.press("y")
            assert await until(pilot, lambda: app.return_code is not None, tries=1500)
            assert all(w.is_finished for w in campaign.workers)

    asyncio.run(run())
    assert 0 < count(path) < 8400


def test_q_types_into_a_text_field_where_the_footer_shows_ctrl_q(db):
    async def run():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            assert "q" in footer_keys(app) and "^q" not in footer_keys(app)
            await pilot.press("s")
            await pilot.pause()
            seeds = app.screen.query_one("#sweep-std", Input)
            seeds.focus()
            seeds.value = ""
            await pilot.pause()
            await pilot.press("q")
            await pilot.pause()
            assert app.return_code is None and seeds.value == "q"
            keys = footer_keys(app)
            assert "^q" in keys and keys["^q"].description == "Quit", list(keys)
            assert "q" not in keys  # q does not quit here: never shown as if it did
            app.screen.query_one("#acceptance").focus()
            await pilot.pause()
            keys = footer_keys(app)
            assert "q" in keys and "^q" not in keys
            seeds.focus()
            await pilot.pause()
            await pilot.press("ctrl+q")
            assert await until(pilot, lambda: app.return_code is not None)

    asyncio.run(run())


# -- 4. export -----------------------------------------------------------------------------

def small_model():
    from synthetic import ShipLikeSystem

    from lim.core.ident.model import LimModel, discrete_form

    ac, bc, c = ShipLikeSystem().continuous()
    a, b = discrete_form(ac, bc, 1.0)
    return LimModel(A=a, B=np.hstack([b, 0.5 * b]), C=c, D=np.zeros((3, 2)), ts_s=1.0,
                    input_names=("dn", "ddelta"), input_units=("-", "deg"),
                    output_names=("dx", "dy", "dpsi"), output_units=("m", "m", "deg"),
                    operating_point={}, provenance={})


async def open_identify(app, pilot) -> IdentifyScreen:
    await pilot.press("i")
    await pilot.pause()
    ident = app.screen
    assert isinstance(ident, IdentifyScreen)
    from lim.core.ident.export import model_to_dict

    model = small_model()  # stored, as after ctrl+g
    ident.mimo, ident.mimo_id = model, app.store.models.save(
        "mimo", None, model.order, model.ts_s, model_to_dict(model))
    return ident


async def wait_export(pilot, screen):
    await until(pilot, lambda: not [w for w in screen.workers
                                    if w.group == "export" and not w.is_finished])
    await pilot.pause()


def test_ctrl_e_exports_from_the_file_field_and_asks_before_replacing(db, tmp_path):
    out = tmp_path / "m.json"

    async def run():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            ident = await open_identify(app, pilot)
            field = ident.query_one("#ident-path", Input)
            field.value = str(out)
            field.focus()
            await pilot.pause()
            await pilot.press("ctrl+e")  # the field would take it as "end of line"
            await wait_export(pilot, ident)
            assert out.exists(), str(ident.query_one("#ident-status").render())
            out.write_text("the analyst's own file")
            await pilot.press("ctrl+e")
            await pilot.pause()
            assert isinstance(app.screen, ConfirmScreen)
            assert "exists" in str(app.screen.query_one(".question").render())
            await pilot.press("n")
            await wait_export(pilot, ident)
            assert out.read_text() == "the analyst's own file"
            assert "kept" in str(ident.query_one("#ident-status").render())
            await pilot.press("ctrl+e")
            await pilot.pause()
            await pilot.press("y")
            await wait_export(pilot, ident)
            assert out.read_text().startswith("{")  # replaced by the model, as asked

    asyncio.run(run())


def test_export_errors_name_the_field_not_the_cli_option(db, tmp_path):
    async def run():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            ident = await open_identify(app, pilot)
            ident.query_one("#ident-path", Input).value = str(tmp_path / "missing" / "m.json")
            await pilot.press("ctrl+e")
            await wait_export(pilot, ident)
            status = str(ident.query_one("#ident-status").render())
            assert "file:" in status and "does not exist" in status, status
            assert "-o:" not in status and "--" not in status

    asyncio.run(run())


# -- 6. the status line ----------------------------------------------------------------------

def test_the_review_notice_stays_visible_at_80x24_when_the_header_wraps(db):
    async def run():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.pause()
            await pilot.press("enter")
            await pilot.pause()
            await pilot.press("a")  # trial 1 passed: approved at once, trial 2 shown
            await pilot.pause()
            review = app.screen
            assert isinstance(review, ReviewScreen) and review.trial_id == 2
            # the trial's lines, then the status line of its own (counter and feedback)
            text = ""
            for wid in ("#trial-info", "#review-status"):
                w = review.query_one(wid)
                assert w.region.height > 0 and w.region.bottom <= 24  # on screen
                text += "\n".join(s.text for s in w.render_lines(w.region.reset_offset))
            assert "trial 2" in text and "trial 1 approved" in text, text

    asyncio.run(run())


# -- 9. keyboard-only use --------------------------------------------------------------------

def test_enter_on_home_opens_the_trial_under_the_cursor_not_the_last_filter(db):
    async def run():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.pause()
            home = app.screen
            home.query_one("#f-verdict", Select).focus()
            await pilot.pause()
            await pilot.press("enter", "down", "down", "enter")  # choose "failed"
            await pilot.pause()
            assert app.session.filters["verdict"] == "failed"
            await pilot.press("down", "enter")
            await pilot.pause()
            assert isinstance(app.screen, ReviewScreen), app.screen
            assert app.screen.trial_id == 4  # failed trials 2, 4, 6: the second row

    asyncio.run(run())


def test_coming_back_from_review_puts_the_cursor_on_the_trial_last_reviewed(db):
    async def run():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.pause()
            await pilot.press("enter", "n", "n", "n")
            await pilot.pause()
            assert app.screen.trial_id == 4
            await pilot.press("escape")
            await pilot.pause()
            table = app.screen.query_one("#trials", DataTable)
            assert table.has_focus
            assert table.coordinate_to_cell_key(table.cursor_coordinate).row_key.value == "4"

    asyncio.run(run())


def test_enter_in_a_sweep_field_moves_on_and_never_starts_a_sweep(db):
    async def run():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.pause()
            await pilot.press("s")
            await pilot.pause()
            sweep = app.screen
            sweep.query_one("#sweep-std", Input).focus()
            for expected in ("sweep-periods", "sweep-seeds", "sweep-run"):
                await pilot.press("enter")
                await pilot.pause()
                assert app.focused.id == expected
                assert not sweep.running
            await asyncio.sleep(0.3)
        assert count(db) == 6

    asyncio.run(run())


def reading_order(screen: Screen) -> list:
    return sorted(screen.focus_chain, key=lambda w: (w.region.y, w.region.x))


def test_tab_walks_every_screen_in_reading_order_and_focus_is_visible(db):
    """One Tab order everywhere: top to bottom, left to right, wrapping; and the focused
    widget looks different from the same widget blurred (compact fields included)."""

    def looks(app, widget):
        """(character, style) of every cell of the widget as drawn."""
        region = widget.region
        strips = app.screen._compositor.render_strips()
        return [(ch, seg.style) for y in range(region.y, region.bottom)
                for seg in strips[y].crop(region.x, region.right) for ch in seg.text]

    async def run():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            for key in ("h", "s", "i", "d"):
                await pilot.press(key)
                await pilot.pause(0.3)
                screen = app.screen
                chain = reading_order(screen)
                assert screen.focus_chain == chain, (key, screen.focus_chain)
                chain[0].focus()
                await pilot.pause()
                for widget in [*chain[1:], chain[0]]:
                    await pilot.press("tab")
                    await pilot.pause()
                    assert app.focused is widget, (key, app.focused, widget)
                for widget in chain:
                    if isinstance(widget, Input):
                        widget.cursor_blink = False
                    widget.focus()
                    await pilot.pause()
                    focused = looks(app, widget)
                    app.set_focus(None)
                    await pilot.pause()
                    blurred = looks(app, widget)
                    changed = sum(a != b for a, b in zip(focused, blurred, strict=True))
                    # more than a text cursor: at least a cell per row and 3 in all
                    assert changed >= max(3, widget.region.height), (key, widget, changed)

    asyncio.run(run())


# -- 11. wording -------------------------------------------------------------------------------

def test_the_sort_status_uses_the_column_names(db):
    async def run():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            home = app.screen
            seen = []
            for _ in range(10):
                await pilot.press("o")
                await pilot.pause()
                seen.append(str(home.query_one("#table-status").render()))
            text = " | ".join(seen)
            for internal in ("period_s", "failed_criteria", "decided_at", "passed"):
                assert f"by {internal}" not in text, text
            assert "by period s" in text and "by failed criteria" in text

    asyncio.run(run())


def test_help_lists_every_binding_of_every_screen_including_new_ones(db, monkeypatch):
    import sys
    import types

    from lim.tui.screens import help_screen

    class ModelBoardScreen(Screen):  # as another engineer would add one
        BINDINGS = [Binding("ctrl+b", "board", "Compare two models", id="board.compare")]

    module = types.ModuleType("lim.tui.screens.model_board")
    module.ModelBoardScreen = ModelBoardScreen
    ModelBoardScreen.__module__ = module.__name__
    monkeypatch.setitem(sys.modules, module.__name__, module)
    rows = help_rows(LimApp)
    ids = {r[3] for r in rows}
    assert ("model board", "ctrl+b", "Compare two models", "board.compare") in rows
    for cls in help_screen.binding_classes(LimApp):
        for b in cls.__dict__["BINDINGS"]:
            assert b.id and b.description, (cls, b)
            assert b.id in ids
    for must in ("app.quit", "app.quit_from_field", "review.approve", "sweep.run",
                 "identify.export", "confirm.yes", "error.check", "home.review"):
        assert must in ids, must

    async def run():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            await pilot.press("question_mark")
            await pilot.pause()
            assert isinstance(app.screen, HelpScreen)
            assert app.screen.query_one(DataTable).row_count == len(help_rows(LimApp))

    asyncio.run(run())


@pytest.mark.parametrize("key", ["h", "s", "i"])
def test_the_footer_keeps_help_and_quit_at_80x24(db, key):
    async def run():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.pause()
            await pilot.press(key)
            await pilot.pause()
            keys = footer_keys(app)
            for shown in ("?", "q"):
                assert shown in keys, list(keys)
                region = keys[shown].region
                assert region.width > 0 and region.right <= 80, (shown, region)

    asyncio.run(run())


def test_the_first_start_dialog_says_how_many_trials_and_how_long(tmp_path):
    async def run():
        app = LimApp(tmp_path / "new.db", reviewer="anna")
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.pause()
            assert isinstance(app.screen, ConfirmScreen)
            text = str(app.screen.query_one(".question").render())
            assert "105 trials" in text and "about" in text and " s" in text, text

    asyncio.run(run())
    assert not (tmp_path / "new.db").exists()


def test_a_missing_folder_is_refused_before_create_is_offered(tmp_path, capsys):
    from lim.tui.main import main as tui_main

    path = tmp_path / "no" / "such" / "x.db"

    async def run():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(80, 24)) as pilot:
            await pilot.pause()
            assert isinstance(app.screen, ErrorScreen), app.screen
            assert "does not exist" in str(app.screen.query_one("#error-message").render())

    asyncio.run(run())
    with pytest.raises(SystemExit) as exc:
        tui_main(["--db", str(path)])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and len(err.strip().splitlines()) == 1 and "--db" in err
    assert not (tmp_path / "no").exists()


def test_sweep_screen_no_idle_bar_eta_stops_on_cancel_partial_cells_marked(db):
    async def run():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            await pilot.press("s")
            await pilot.pause()
            sweep = app.screen
            bar = sweep.query_one(ProgressBar)
            assert not bar.display  # idle: no (animated, total-less) bar
            # make_db's cells hold 1 or 2 trials: those with 1 are partial
            table = sweep.query_one("#acceptance", DataTable)
            cells = [str(c) for row in range(table.row_count)
                     for c in table.get_row_at(row)[1:]]
            assert sum(c.endswith("*") for c in cells) == 2, cells
            legend = str(sweep.query_one("#map-legend").render())
            assert "partial" in legend, legend
            sweep = await start_big_sweep(app, pilot, seeds=400)
            assert bar.display and bar.query_one("#eta").display
            await pilot.press("escape")
            await pilot.pause()
            assert not bar.query_one("#eta").display  # no countdown once cancelled
            assert await until(pilot, lambda: not sweep.running, tries=3000)
            assert not bar.query_one("#eta").display
            assert "cancelled" in str(sweep.query_one("#sweep-status").render())
            cells = [str(c) for row in range(table.row_count)
                     for c in table.get_row_at(row)[1:]]
            assert any(c.endswith("*") for c in cells)  # the cells the cancel cut short

    asyncio.run(run())


# -- snapshots: the home and sweep screens at the smallest and a common size ---------------------

@pytest.fixture
def snap_app(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the header shows the path: keep it the same every run
    make_db("snap.db")
    return LimApp("snap.db", reviewer="anna")


@pytest.mark.parametrize("size", [(80, 24), (120, 40)], ids=["80x24", "120x40"])
def test_snapshot_home(snap_compare, snap_app, size):
    assert snap_compare(snap_app, terminal_size=size)


@pytest.mark.parametrize("size", [(80, 24), (120, 40)], ids=["80x24", "120x40"])
def test_snapshot_sweep(snap_compare, snap_app, size):
    # the map of make_db's cells (two partial), the form focused on the channel
    assert snap_compare(snap_app, press=["s"], terminal_size=size)


def test_a_database_damaged_while_in_use_ends_with_one_line_not_a_traceback(db, capsys):
    """The file turns unreadable after the app opened it: the next read that fails ends
    lim-tui with the store's one-line message and exit code 2 (as lim-core), nothing
    re-raised; the decision made before it is stored."""
    from lim.data import Store
    from lim.data.errors import CorruptDatabase

    async def flow():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            app.store.decisions.decide(1, "approve", "anna")

            def damaged(*_a, **_k):
                raise CorruptDatabase(f"{db}: database disk image is malformed")

            app.store.trials.count_by_channel = damaged
            app.simulate_key("x")  # clear the filters: the trials screen reads again
            for _ in range(200):
                if app.return_code is not None:
                    break
                await asyncio.sleep(0.02)
        return app

    app = asyncio.run(flow())
    assert app.return_code == 2
    message = " ".join(capsys.readouterr().err.split())
    assert message.startswith("lim-tui: ") and "malformed" in message
    assert "lim-core check --full" in message
    assert "Traceback" not in message
    with Store.open(db, create=False) as store:
        assert store.trials.get(1).decision == "approve"


def test_every_mode_looks_the_same_without_textuals_css_reparse_on_first_open(db, monkeypatch):
    """LimApp skips Textual's full CSS re-parse when a mode is first opened: every widget
    of every mode gets the same region and styles as with the re-parse."""
    from textual.app import App

    def looks_of(app):
        return [(type(w).__name__, w.id, tuple(w.region), str(w.styles.background),
                 str(w.styles.color), str(w.styles.border), w.styles.display,
                 str(w.styles.padding)) for w in app.screen.query("*")]

    async def flow():
        app = LimApp(db, reviewer="anna")
        seen = {}
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.pause()
            for key in ("d", "s", "i", "m", "k", "h"):
                await pilot.press(key)
                await pilot.pause()
                seen[key] = looks_of(app)
        return seen

    skipped = asyncio.run(flow())
    # Textual's own mode switch: the whole app restyled on each first open
    monkeypatch.setattr(LimApp, "switch_mode", App.switch_mode)
    monkeypatch.setattr(LimApp, "refresh_css", App.refresh_css)
    reparsed = asyncio.run(flow())
    for key in skipped:
        assert skipped[key] == reparsed[key], key
        assert len(skipped[key]) > 3, key


def test_a_theme_change_restyles_the_screens_of_every_mode(db):
    """A mode's screens are restyled when shown after a theme change (the others'
    too, when they are next shown), as Textual restyles them."""
    async def flow():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.pause()
            await pilot.press("s")  # the sweep screen, styled in the first theme
            await pilot.pause()
            await pilot.press("h")
            await pilot.pause()
            before = str(app.screen.query_one("#trials").styles.background)
            app.theme = "textual-light" if app.theme != "textual-light" else "nord"
            await pilot.pause()
            after = str(app.screen.query_one("#trials").styles.background)
            await pilot.press("s")
            await pilot.pause()
            sweep = app.screen
            return before, after, {str(w.styles.background) for w in sweep.query("DataTable")}

    before, after, sweep_backgrounds = asyncio.run(flow())
    assert before != after
    assert sweep_backgrounds == {after}
