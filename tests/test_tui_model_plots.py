"""The model plots screen: held steps against the plant, Bode magnitude, pole map, the flag of
an unstable model; opened from the identification screen with ``p``.

Snapshots at 80x24 and 120x40 (regenerate with ``--snapshot-update`` after an intended
change and review the SVGs)."""

from __future__ import annotations

import asyncio

import pytest
from textual.widgets import DataTable, Static
from textual_plotext import PlotextPlot
from tui_modeldata import UNSTABLE_POLE, model_db

from lim.tui.app import LimApp
from lim.tui.screens.model_plots_screen import ModelPlotsScreen
from lim.tui.widgets.pole_map import equal_limits
from lim.tui.widgets.titles import AXIS_COLUMNS, fit_title


async def wait_plots(pilot, screen, timeout_s: float = 120.0):
    """Until the screen's worker has finished (model, poles, Bode, then the held steps)."""
    for _ in range(int(timeout_s / 0.05)):
        await asyncio.sleep(0.05)
        if screen.is_mounted and not [w for w in screen.workers if w.is_running]:
            break
    await pilot.pause()
    await pilot.pause()


async def open_plots(app, pilot, model_id):
    await pilot.pause()
    app.push_screen(ModelPlotsScreen(model_id))
    await pilot.pause()
    screen = app.screen
    assert isinstance(screen, ModelPlotsScreen)
    await wait_plots(pilot, screen)
    return screen


def _text(screen, selector) -> str:
    return str(screen.query_one(selector, Static).render())


def test_stable_model_steps_bode_poles(tmp_path):
    db = tmp_path / "m.db"
    model_id = model_db(db)

    async def flow():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_plots(app, pilot, model_id)
            flag = screen.query_one("#mp-flag", Static)
            assert not flag.has_class("unstable")
            assert _text(screen, "#mp-flag").startswith("stable: 3 integrator(s)")
            assert "order 8" in _text(screen, "#mp-info")
            # one plot per output a channel drives: n -> along-track, delta -> the other two
            assert [(p.channel, p.output) for p in screen.panels] == [
                ("n", "dx"), ("delta", "dy"), ("delta", "dpsi")]
            grid = screen.query_one("#mp-step-grid")
            assert len(grid.query(PlotextPlot)) == 3
            # the plant linearised at its operating point follows the plant's held steps
            # within 10 % up to the last check time, up and down
            for panel in screen.panels:
                assert len(panel.responses) == 2
                for _amp, errs in panel.errors():
                    assert all(e is not None and abs(e) < 10.0 for e in errs), (panel, errs)
            errors = screen.query_one("#mp-step-errors", DataTable)
            assert errors.row_count == 6
            await pilot.press("2")
            await pilot.pause()
            assert len(screen.query_one("#mp-bode-grid").query(PlotextPlot)) == 2
            assert "not drawn" in _text(screen, "#mp-bode-note")
            await pilot.press("3")
            await pilot.pause()
            poles = screen.query_one("#mp-pole-table", DataTable)
            assert poles.row_count == 8
            classes = [str(poles.get_row_at(r)[2]) for r in range(poles.row_count)]
            assert classes.count("integrator") == 3 and "unstable" not in classes
            await pilot.press("escape")
            await pilot.pause()
            assert not isinstance(app.screen, ModelPlotsScreen)

    asyncio.run(flow())


def test_unstable_model_is_flagged(tmp_path):
    db = tmp_path / "u.db"
    model_id = model_db(db, unstable=True)

    async def flow():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(80, 24)) as pilot:
            screen = await open_plots(app, pilot, model_id)
            flag = screen.query_one("#mp-flag", Static)
            assert flag.has_class("unstable")
            assert _text(screen, "#mp-flag").startswith("UNSTABLE: 1 pole(s) outside")
            assert screen.unstable
            poles = screen.query_one("#mp-pole-table", DataTable)
            first = poles.get_row_at(0)  # sorted by modulus: the growing mode first
            assert str(first[2]) == "unstable" and float(first[1]) == pytest.approx(
                UNSTABLE_POLE, abs=1e-4)
            # the growing mode (in the along-track response) leaves the plant's scale there
            # and there only: that plot is clipped to the plant's, and says so
            assert [p.off_scale() for p in screen.panels] == [True, False, False]

    asyncio.run(flow())


def test_unknown_model_says_so(tmp_path):
    db = tmp_path / "m.db"
    model_db(db)

    async def flow():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(80, 24)) as pilot:
            screen = await open_plots(app, pilot, 99)
            assert "model #99" in _text(screen, "#mp-info")
            assert "no such model" in _text(screen, "#mp-info")

    asyncio.run(flow())


def test_identify_screen_opens_the_plots_of_its_model(tmp_path):
    db = tmp_path / "m.db"
    model_id = model_db(db)

    async def flow():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.pause()
            await pilot.press("i")
            await pilot.pause()
            ident = app.screen
            ident.set_focus(None)
            await pilot.press("p")  # nothing identified yet: a notice, no screen
            await pilot.pause()
            assert not isinstance(app.screen, ModelPlotsScreen)
            ident.model_ids["n"] = model_id  # as after ctrl+r on channel n
            await pilot.press("p")
            await pilot.pause()
            assert isinstance(app.screen, ModelPlotsScreen)
            assert app.screen.model_id == model_id
            await wait_plots(pilot, app.screen)

    asyncio.run(flow())


def test_model_of_an_unknown_plant_shows_no_steps_and_says_why(tmp_path):
    from tui_modeldata import reference_model, save_mimo

    from lim.data import Store

    db = tmp_path / "m.db"
    model_db(db)
    model = reference_model()
    model.provenance["plant_hash"] = "0000000000000000"  # a plant lim cannot load
    with Store.open(db) as store:
        model_id = save_mimo(store, model)

    async def flow():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(100, 30)) as pilot:
            screen = await open_plots(app, pilot, model_id)
            assert screen.panels == []
            assert "the plant's code cannot be loaded" in _text(screen, "#mp-step-note")
            assert _text(screen, "#mp-flag").startswith("stable")  # poles need no plant

    asyncio.run(flow())


def test_titles_keep_their_first_part():
    parts = ("dx error [m]", "RMS 0.038", "settles 151 s", "max 0.086")
    assert fit_title(parts, 80) == "dx error [m], RMS 0.038, settles 151 s, max 0.086"
    assert fit_title(parts, 24 + AXIS_COLUMNS) == "dx error [m], RMS 0.038"
    assert fit_title(parts, 12 + AXIS_COLUMNS) == "dx error [m]"
    assert fit_title(parts, 8 + AXIS_COLUMNS) == "dx erro…"
    assert fit_title(("a\x1b[31mb",), 40) == "ab"  # terminal escapes never reach the plot


def test_pole_map_keeps_equal_scales():
    (x0, x1), (y0, y1) = equal_limits([0.5 + 0.5j, 1.0], width_chars=48, height_chars=14)
    # 80 x 40 braille dots: x spans twice y, both cover the unit circle with a margin
    assert (x1 - x0) / (y1 - y0) == pytest.approx(80 / 40)
    assert min(x1, y1) >= 1.15 and x0 == -x1 and y0 == -y1
    (x0, x1), _ = equal_limits([2.0], 48, 14)
    assert x1 >= 2.3


# ------------------------------------------------------------------ snapshots

@pytest.fixture
def plots_app(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the header shows the path: the same every run
    ids = {"stable": model_db("snap.db", unstable=True) - 1}
    ids["unstable"] = ids["stable"] + 1
    return LimApp("snap.db", reviewer="anna"), ids


def _opener(model_id, keys=()):
    async def run_before(pilot):
        await open_plots(pilot.app, pilot, model_id)
        for key in keys:
            await pilot.press(key)
            await pilot.pause()
    return run_before


def test_snapshot_steps_80x24(snap_compare, plots_app):
    app, ids = plots_app
    assert snap_compare(app, terminal_size=(80, 24), run_before=_opener(ids["stable"]))


def test_snapshot_steps_120x40(snap_compare, plots_app):
    app, ids = plots_app
    assert snap_compare(app, terminal_size=(120, 40), run_before=_opener(ids["stable"]))


def test_snapshot_unstable_poles_80x24(snap_compare, plots_app):
    app, ids = plots_app
    assert snap_compare(app, terminal_size=(80, 24),
                        run_before=_opener(ids["unstable"], ["3"]))


def test_snapshot_bode_120x40(snap_compare, plots_app):
    app, ids = plots_app
    assert snap_compare(app, terminal_size=(120, 40),
                        run_before=_opener(ids["stable"], ["2"]))

