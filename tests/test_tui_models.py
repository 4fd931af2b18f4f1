"""The model board (m), the comparison of two models, merging from them, and a model against
a held-out trial; snapshots of the board and the model-against-data screen at 80x24 and
120x40."""

from __future__ import annotations

import asyncio
import sqlite3
import sys
import types

import numpy as np
import pytest
from textual.screen import Screen
from tui_model_testdata import make_model_db
from tui_pilot import open_board, settle

from lim.core.ident.analysis import residual_correlation, trial_prediction
from lim.core.pipeline.workflow import load_trials, model_from_store
from lim.data import Store
from lim.tui.app import LimApp
from lim.tui.screens.model_board_screen import ModelBoardScreen
from lim.tui.screens.model_compare_screen import ModelCompareScreen
from lim.tui.screens.model_data_screen import ModelDataScreen

FIXED_TIME = "2026-01-02T03:04:05+00:00"


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    path = tmp_path_factory.mktemp("models") / "template.db"
    info = make_model_db(path)
    conn = sqlite3.connect(path)  # the board shows when a model was made: fix it
    with conn:
        conn.execute("UPDATE models SET created_at = ?", (FIXED_TIME,))
    conn.close()
    return path, info


@pytest.fixture
def db(template, tmp_path):
    path, info = template
    copy = tmp_path / "models.db"
    copy.write_bytes(path.read_bytes())
    return copy, info


def table_ids(board) -> list[int]:
    table = board.query_one("#board-table")
    return [int(table.coordinate_to_cell_key((r, 0)).row_key.value)
            for r in range(table.row_count)]


def cell(board, model_id: int, column: str) -> str:
    return str(board.query_one("#board-table").get_cell(str(model_id), column))


def run(coro):
    return asyncio.run(coro)


def test_board_lists_every_model_with_its_checks(db):
    path, info = db
    m = info["models"]

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            board = await open_board(pilot, app)
            assert table_ids(board) == sorted(m.values())
            assert cell(board, m["n"], "model") == "n"
            assert cell(board, m["mimo"], "model") == "MIMO"
            assert cell(board, m["n"], "rest") == "98.5"
            assert cell(board, m["n"], "k60") == "94.5"
            assert cell(board, m["n"], "step") == "3.0"
            assert cell(board, m["mimo"], "trials") == "12"
            # the unstable model is flagged in its row and in the line above the table
            assert cell(board, m["n_unstable"], "stability") == "UNSTABLE (1)"
            assert cell(board, m["n_unstable"], "id").endswith("!")
            assert cell(board, m["n"], "stability") == "stable"
            assert "1 unstable" in str(board.query_one("#board-info").render())

    run(flow())


def test_board_sorts_by_column(db):
    path, info = db
    m = info["models"]

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            board = await open_board(pilot, app)
            while board.sort_key != "rest":
                await pilot.press("o")
            await pilot.pause()
            # best from-rest fit (of the weakest output) first; ties by id
            assert table_ids(board) == [m["n"], m["mimo"], m["delta"], m["n_poor"],
                                        m["n_unstable"]]
            assert "sorted by from-rest fit (descending)" in str(
                board.query_one("#board-info").render())
            await pilot.press("O")
            await pilot.pause()
            assert table_ids(board)[0] == m["n_unstable"]
            while board.sort_key != "step":
                await pilot.press("o")
            await pilot.pause()
            # smallest held-step error first, the merge (no held steps stored) last
            assert table_ids(board) == [m["delta"], m["n"], m["n_poor"], m["n_unstable"],
                                        m["mimo"]]
            board.set_sort("stability")
            await pilot.pause()
            assert table_ids(board)[-1] == m["n_unstable"]

    run(flow())


def test_mark_two_and_compare(db):
    path, info = db
    m = info["models"]

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            board = await open_board(pilot, app)
            await pilot.press("c")  # nothing marked: says what to do
            await pilot.pause()
            assert isinstance(app.screen, ModelBoardScreen)
            await pilot.press("space", "down", "down", "space")
            await pilot.pause()
            assert board.marked == [m["n"], m["n_poor"]]
            assert cell(board, m["n"], "mark") == "●"
            await pilot.press("c")
            await pilot.pause()
            cmp_ = app.screen
            assert isinstance(cmp_, ModelCompareScreen)
            table = cmp_.query_one("#cmp-table")
            rows = {str(table.get_row_at(r)[0]): table.get_row_at(r)[1:]
                    for r in range(table.row_count)}
            a, b = rows["from rest, pooled dx"]
            assert (str(a), str(b)) == ("98.5", "57.8")
            assert [str(sp.style) for sp in a.spans] == ["bold"]  # the better one
            assert not b.spans
            assert str(rows["poles"][0]) == "stable"
            assert str(rows["60 s ahead, pooled dx"][1]) == "-69.2"
            await pilot.press("space")  # unmark is on the board; here escape goes back
            await pilot.press("escape")
            await pilot.pause()
            assert app.screen is board

    run(flow())


def test_compare_flags_an_unstable_model(db):
    path, info = db
    m = info["models"]

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            board = await open_board(pilot, app)
            board.marked = [m["n"], m["n_unstable"]]
            await pilot.press("c")
            await pilot.pause()
            cmp_ = app.screen
            info_text = str(cmp_.query_one("#cmp-info").render())
            assert "UNSTABLE: 1 growing pole(s), spectral radius 1.020000" in info_text
            table = cmp_.query_one("#cmp-table")
            poles = [table.get_row_at(r) for r in range(table.row_count)
                     if str(table.get_row_at(r)[0]) == "poles"][0]
            assert str(poles[2]) == "UNSTABLE (1)"

    run(flow())


def test_merge_from_the_board(db):
    path, info = db
    m = info["models"]

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            board = await open_board(pilot, app)
            board.marked = [m["n"], m["n_poor"]]  # two models of one channel: refused
            await pilot.press("g")
            await settle(pilot, board)
            assert len(board.summaries) == len(m)
            board.marked = [m["n_poor"], m["delta"]]
            await pilot.press("g")
            await settle(pilot, board)
            assert len(board.summaries) == len(m) + 1
            new = board.summaries[-1]
            assert new["kind"] == "mimo"
            assert new["simo_model_ids"] == {"n": m["n_poor"], "delta": m["delta"]}
            assert board.current_id() == new["id"]  # the cursor on the new model
            assert board.marked == []
            assert f"model #{new['id']} merged from" in str(
                board.query_one("#board-info").render())
        with Store.open(path, create=False) as store:
            labels = sorted(v["label"] for v in store.models.validations(new["id"]))
            assert store.models.get(new["id"])["provenance"]["simo_model_ids"] == {
                "n": m["n_poor"], "delta": m["delta"]}
        assert labels == ["holdout delta", "holdout n"]  # validated as on identify

    run(flow())


def test_merge_from_the_comparison(db):
    path, info = db
    m = info["models"]

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            board = await open_board(pilot, app)
            board.marked = [m["n"], m["delta"]]
            await pilot.press("c")
            await pilot.pause()
            cmp_ = app.screen
            await pilot.press("g")
            await settle(pilot, cmp_)
            assert cmp_.merged_id is not None
            await pilot.press("escape")
            await settle(pilot, board)
            assert app.screen is board
            assert board.current_id() == cmp_.merged_id
            assert board.by_id[cmp_.merged_id]["simo_model_ids"] == {"n": m["n"],
                                                                     "delta": m["delta"]}

    run(flow())


def test_plots_key_opens_the_plot_screen_or_says_not_available(db, monkeypatch):
    path, info = db
    name = "lim.tui.screens.model_plots_screen"

    class FakePlots(Screen):
        def __init__(self, model_id: int) -> None:
            super().__init__()
            self.model_id = model_id

    async def flow(expect_screen: bool):
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            board = await open_board(pilot, app)
            await pilot.press("p")
            await pilot.pause()
            if expect_screen:
                assert isinstance(app.screen, FakePlots)
                assert app.screen.model_id == board.current_id()
            else:
                assert app.screen is board
                assert any("not available" in n.message for n in app._notifications)

    monkeypatch.setitem(sys.modules, name, None)  # the module missing: an ImportError
    run(flow(False))
    fake = types.ModuleType(name)
    fake.ModelPlotsScreen = FakePlots
    monkeypatch.setitem(sys.modules, name, fake)
    run(flow(True))


def test_model_against_a_held_out_trial(db):
    path, info = db
    m = info["models"]
    held = info["trials"]["n"][4:]

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            board = await open_board(pilot, app)
            board.move_to(m["n"])
            await pilot.press("enter")
            await pilot.pause()
            screen = app.screen
            assert isinstance(screen, ModelDataScreen)
            assert len(app.screen_stack) == 2  # the board and this screen, pushed once
            await settle(pilot, screen)
            # the held-out trials first, then the estimation ones, marked as trained on
            assert [t for t, _ in screen.choices][:2] == held
            assert "trained on" in dict(screen.choices)[info["trials"]["n"][0]]
            assert screen.trial_id == held[0]
            got = screen.prediction, screen.correlation
            await pilot.press("n")
            await settle(pilot, screen)
            assert screen.trial_id == held[1]
            await pilot.press("k")  # 60 s -> 10 s ahead
            await settle(pilot, screen)
            assert screen.prediction["horizon_s"] == 10.0
            text = str(screen.query_one("#md-info").render())
            assert f"trial #{held[1]}" in text and "10 s ahead" in text
            await pilot.press("t", "t")
            await pilot.pause()
            assert screen.query_one("#md-tabs").active == "tab-corr"
            return got

    prediction, correlation = run(flow())
    with Store.open(path, create=False) as store:
        _, model = model_from_store(store, m["n"])
        data = load_trials(store, [held[0]])
    want = trial_prediction(model, data.trials[0], data.dt_s, horizon_s=60.0)
    np.testing.assert_allclose(prediction["simulated"], want["simulated"])
    np.testing.assert_allclose(prediction["fit_predicted"], want["fit_predicted"])
    assert prediction["x0_estimated"] is False  # simulated trials start at rest
    corr = residual_correlation(want["residual"], want["inputs"], max_lag=25)
    assert correlation["band"] == pytest.approx(2.5758 / np.sqrt(201), rel=1e-4)
    np.testing.assert_allclose(correlation["auto"], corr["auto"])


def test_model_against_data_flags_an_unstable_model(db):
    path, info = db

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            app.push_screen(ModelDataScreen(info["models"]["n_unstable"]))
            await pilot.pause()
            await settle(pilot, app.screen)
            text = str(app.screen.query_one("#md-info").render())
            assert "UNSTABLE: 1 growing pole(s)" in text

    run(flow())


def test_model_against_data_of_a_merge_offers_its_validation_trials(db):
    path, info = db

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            app.push_screen(ModelDataScreen(info["models"]["mimo"]))
            await pilot.pause()
            screen = app.screen
            await settle(pilot, screen)
            ids = [t for t, _ in screen.choices]
            held = info["trials"]["n"][4:] + info["trials"]["delta"][4:]
            assert set(ids[:4]) == set(held)
            assert screen.prediction is not None
            assert len(screen.prediction["input_names"]) == 2  # both inputs' correlations
            assert screen.correlation["cross"].shape[0] == 2

    run(flow())


# -- snapshots ----------------------------------------------------------------------------

@pytest.fixture
def snap_app(template, tmp_path, monkeypatch):
    path, info = template
    monkeypatch.chdir(tmp_path)  # the header shows the path: the same every run
    (tmp_path / "models.db").write_bytes(path.read_bytes())
    return LimApp("models.db", reviewer="anna"), info


async def _to_board(pilot):
    await pilot.press("m")
    await pilot.pause()
    await settle(pilot, pilot.app.screen)


async def _to_data(pilot):
    await _to_board(pilot)
    await pilot.press("enter")
    await pilot.pause()
    await settle(pilot, pilot.app.screen)
    await pilot.pause(0.2)


@pytest.mark.parametrize("size", [(80, 24), (120, 40)])
def test_snapshot_board(snap_compare, snap_app, size):
    app, _ = snap_app
    assert snap_compare(app, run_before=_to_board, terminal_size=size)


@pytest.mark.parametrize("size", [(80, 24), (120, 40)])
def test_snapshot_model_against_data(snap_compare, snap_app, size):
    app, _ = snap_app
    assert snap_compare(app, run_before=_to_data, terminal_size=size)


def test_sorted_board_merge_puts_the_cursor_on_the_new_model(db):
    path, info = db
    m = info["models"]

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            board = await open_board(pilot, app)
            assert table_ids(board) == sorted(m.values())
            board.set_sort("rest")
            await pilot.pause()
            assert table_ids(board)[-1] == m["n_unstable"]
            board.marked = [m["n"], m["delta"]]
            await pilot.press("g")
            await settle(pilot, board)
            await pilot.pause()
            new = board.summaries[-1]["id"]
            assert len(table_ids(board)) == len(m) + 1
            assert board.current_id() == new  # placed once its row is in

    run(flow())


def test_header_click_sorts(db):
    path, info = db
    m = info["models"]

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            board = await open_board(pilot, app)
            table = board.query_one("#board-table")
            x = 0
            for key, column in table.columns.items():
                if key.value == "rest":
                    break
                x += column.get_render_width(table)
            await pilot.click("#board-table", offset=(x + 1, 0))
            await pilot.pause()
            assert board.sort_key == "rest" and board.descending
            assert table_ids(board)[0] == m["n"]
            await pilot.click("#board-table", offset=(x + 1, 0))  # again: reversed
            await pilot.pause()
            assert table_ids(board)[0] == m["n_unstable"]

    run(flow())


def test_a_merge_without_checks_gets_its_poles_from_its_matrices(db):
    from lim.core.pipeline.workflow import merge_models

    path, info = db
    m = info["models"]
    with Store.open(path, create=False) as store:  # merged, never validated
        bare, _ = merge_models(store, {"n": m["n_unstable"], "delta": m["delta"]})

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            board = await open_board(pilot, app)
            await settle(pilot, board)
            assert board.by_id[bare]["headline"] is None
            assert cell(board, bare, "stability") == "UNSTABLE (1)"
            assert cell(board, bare, "rho") == "1.020000"
            assert cell(board, bare, "rest") == "-"

    run(flow())
