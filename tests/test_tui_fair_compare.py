"""Fair comparisons (defect N2): every figure on the board names its check set, and two models
compared are scored on the same set, computed and stored when one of them lacks it."""

from __future__ import annotations

import asyncio
import json
import sqlite3

import pytest
from tui_model_testdata import make_model_db
from tui_pilot import open_board, settle

from lim.tui.app import LimApp
from lim.tui.check_sets import describe, set_name
from lim.tui.screens.model_compare_screen import ModelCompareScreen


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    path = tmp_path_factory.mktemp("fair") / "template.db"
    return path, make_model_db(path)


@pytest.fixture
def db(template, tmp_path):
    path, info = template
    copy = tmp_path / "models.db"
    copy.write_bytes(path.read_bytes())
    return copy, info


def board_cell(board, model_id: int, column: str) -> str:
    return str(board.query_one("#board-table").get_cell(str(model_id), column))


def compare_rows(screen) -> dict[str, tuple[str, str]]:
    table = screen.query_one("#cmp-table")
    return {str(table.get_row_at(r)[0]): tuple(str(c) for c in table.get_row_at(r)[1:])
            for r in range(table.row_count)}


def validations(db, model_id: int) -> dict[str, dict]:
    with sqlite3.connect(db) as c:
        rows = c.execute("SELECT label, fit, trial_ids FROM validations WHERE model_id = ? "
                         "ORDER BY id", (model_id,)).fetchall()
    return {label: {"fit": json.loads(fit), "ids": sorted(json.loads(ids))}
            for label, fit, ids in rows}


async def compare(pilot, app, first: int, down: int) -> ModelCompareScreen:
    """Mark the board's row ``first`` and the one ``down`` rows below it, then c."""
    await open_board(pilot, app)
    await pilot.press(*["down"] * first, "space", *["down"] * down, "space", "c")
    await pilot.pause()
    screen = app.screen
    assert isinstance(screen, ModelCompareScreen)
    await settle(pilot, screen, timeout_s=30.0)
    return screen


def test_set_names():
    assert set_name("holdout n") == "held-out n"
    assert set_name("holdout n + holdout delta") == "held-out n, delta"
    assert set_name("holdout n + combined (all)") == "held-out n + combined"
    assert set_name("combined (decided trials)") == "combined"
    assert describe("estimation delta", 1) == "estimation delta, 1 trial"


def test_the_board_names_each_rows_check_set_and_says_they_differ(db):
    path, info = db
    m = info["models"]

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(160, 40)) as pilot:
            board = await open_board(pilot, app)
            # a channel model on its 2 held-out trials; the merge on both channels' (4)
            assert board_cell(board, m["n"], "checkset") == "held-out n · 2"
            assert board_cell(board, m["delta"], "checkset") == "held-out delta · 2"
            assert board_cell(board, m["mimo"], "checkset") == (
                "held-out delta, n · 4")
            info_line = str(board.query_one("#board-info").render())
            assert "different check sets" in info_line

    asyncio.run(flow())


def test_a_channel_model_and_a_merge_are_compared_on_the_same_trials(db):
    path, info = db
    m = info["models"]

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(160, 50)) as pilot:
            screen = await compare(pilot, app, first=0, down=4)  # #1 n and #5 the merge
            rows = compare_rows(screen)
            assert rows["check set (both)"] == ("held-out n, 2 trials",) * 2
            # the merge's figure is its check on n's held-out trials, not the board's
            # average over both channels' sets
            stored = validations(path, m["mimo"])["holdout n"]["fit"]
            shown = float(rows["from rest, pooled dx"][1])
            assert shown == pytest.approx(stored["from_rest"]["pooled"]["dx"], abs=0.05)

    asyncio.run(flow())


def test_a_set_one_model_lacks_is_computed_and_stored(db):
    path, info = db
    m = info["models"]
    assert "holdout delta" not in validations(path, m["n_poor"])

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(160, 50)) as pilot:
            # #2 delta and #3 n (poor): no set in common; the first model's, for both
            screen = await compare(pilot, app, first=1, down=1)
            rows = compare_rows(screen)
            assert rows["check set (both)"] == ("held-out delta, 2 trials",) * 2
            # the n model drives no output of delta's trials: not excited, said as "-"
            assert rows["from rest, pooled dpsi"][1] == "-"
            await pilot.press("s")  # the next set: n's held-out trials, for both
            await settle(pilot, screen, timeout_s=30.0)
            assert compare_rows(screen)["check set (both)"] == ("held-out n, 2 trials",) * 2

    asyncio.run(flow())
    assert validations(path, m["n_poor"])["holdout delta"]["ids"] == sorted(
        info["trials"]["delta"][4:])
    assert validations(path, m["delta"])["holdout n"]["ids"] == sorted(info["trials"]["n"][4:])


def test_a_set_holding_trials_a_model_was_fitted_on_is_not_offered(db):
    from lim.data import Store
    from lim.tui.check_sets import fair_sets, sets_of, union

    path, info = db
    m, n_trials = info["models"], info["trials"]["n"]
    with Store.open(path) as store:
        # the merge checked on two of the n model's estimation trials
        store.models.save_validation(m["mimo"], {"from_rest": {"pooled": {"dx": 99.0}}},
                                     n_trials[:2], label="combined (test)")
        rows = {s["id"]: s for s in store.views.model_summaries()}
        pair = (rows[m["n"]], rows[m["mimo"]])
        offered = [s["label"] for s in union(sets_of(store, pair[0]), sets_of(store, pair[1]))]
        fair = [s["label"] for s in fair_sets(store, pair)]
    assert "combined (test)" in offered and "combined (test)" not in fair
    assert fair[0] == "holdout n"
