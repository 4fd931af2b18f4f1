"""The coupled merge from the model board (G): the refinement of ``lim-core merge --coupled``
in a dialog with its progress, stored and validated as the CLI and the batch store it, shown
on the board; Escape cancels it with nothing stored."""

from __future__ import annotations

import asyncio
import json
import time

import numpy as np
import pytest
from tui_pilot import open_board, settle

from lim.core.cli.main import main
from lim.core.pipeline.batch import run_batch
from lim.core.pipeline.batch_config import load_batch_config
from lim.data import Store
from lim.tui.app import LimApp
from lim.tui.screens.coupled_merge_screen import CoupledMergeScreen

TINY = """
[campaign]
seeds = 4
[validation]
seeds = 4
refine_seeds = 8
"""


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    folder = tmp_path_factory.mktemp("coupled-board")
    cfg = folder / "tiny.toml"
    cfg.write_text(TINY)
    with Store.open(folder / "lim.db") as store:
        result = run_batch(store, load_batch_config(cfg))
    return folder / "lim.db", {ch: result.models[ch]["model_id"] for ch in ("n", "delta")}


@pytest.fixture
def db(template, tmp_path):
    path, ids = template
    copy = tmp_path / "lim.db"
    copy.write_bytes(path.read_bytes())
    return copy, ids


def test_coupled_merge_from_the_board_is_the_clis(db, capsys):
    path, ids = db

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            board = await open_board(pilot, app, timeout_s=60.0)
            before = len(board.summaries)
            board.marked = [ids["n"]]  # one model: refused, nothing stored
            await pilot.press("G")
            await pilot.pause()
            assert app.screen is board and len(board.summaries) == before
            board.marked = [ids["n"], ids["delta"]]
            await pilot.press("G")  # a dialog with the progress (see the next test)
            await pilot.pause()
            for _ in range(600):  # it closes with the result
                if app.screen is board and len(board.summaries) > before:
                    break
                await pilot.pause(0.05)
            await settle(pilot, board, timeout_s=60.0)
            new = board.summaries[-1]
            assert len(board.summaries) == before + 1 and new["coupled"]
            assert board.current_id() == new["id"] and board.marked == []
            assert str(board.query_one("#board-table").get_cell(str(new["id"]), "model")) \
                == "MIMO coupled"
            info = str(board.query_one("#board-info").render())
            assert f"model #{new['id']} merged coupled from #{ids['n']} (n) + " \
                   f"#{ids['delta']} (delta)" in info and "refined on" in info
            assert "--" not in info
            return new["id"]

    board_id = asyncio.run(flow())
    # the same refinement as lim-core merge --coupled (the newest channel models: the same)
    assert main(["merge", "--coupled", "--db", str(path), "--json"]) == 0
    cli_id = json.loads(capsys.readouterr().out)["model_id"]
    with Store.open(path, create=False) as store:
        board_row, cli_row = store.models.get(board_id), store.models.get(cli_id)
        checks = {v["label"]: v["trial_ids"] for v in store.models.validations(board_id)}
    assert board_row["options"] == cli_row["options"] == {"reduce_tol": None, "coupled": True}
    for key in ("coupled_trial_ids", "simo_model_ids", "plant_hash"):
        assert board_row["provenance"][key] == cli_row["provenance"][key], key
    np.testing.assert_allclose(board_row["payload"]["A"], cli_row["payload"]["A"])
    np.testing.assert_allclose(board_row["payload"]["B"], cli_row["payload"]["B"])
    # validated as the batch validates its refined model: never on what it was fitted on
    assert {"holdout n", "holdout delta"} <= set(checks)
    combined = [t for label, t in checks.items() if label.startswith("combined")]
    assert combined and not set(combined[0]) & set(board_row["provenance"]["coupled_trial_ids"])


def test_escape_cancels_the_coupled_merge_with_nothing_stored(db, monkeypatch):
    path, ids = db
    import lim.core.pipeline.workflow as workflow

    load = workflow.load_trials

    def slow_load(*args, **kwargs):  # time to press Escape while the trials load
        time.sleep(1.0)
        return load(*args, **kwargs)

    monkeypatch.setattr(workflow, "load_trials", slow_load)

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(80, 24)) as pilot:
            board = await open_board(pilot, app, timeout_s=60.0)
            before = len(board.summaries)
            board.marked = [ids["n"], ids["delta"]]
            await pilot.press("G")
            await pilot.pause(0.3)
            dialog = app.screen
            assert isinstance(dialog, CoupledMergeScreen)
            assert "combined trials" in str(dialog.query_one("#coupled-stage").render())
            await pilot.press("escape")

            def said() -> bool:
                return any("coupled merge cancelled: nothing stored" in n.message
                           for n in app._notifications)

            for _ in range(200):  # the refinement stops at its next step, the dialog closes
                if app.screen is board and said():
                    break
                await pilot.pause(0.05)
            assert app.screen is board and said()
            board.action_reload()
            await pilot.pause()
            assert len(board.summaries) == before
        with Store.open(path, create=False) as store:
            assert len(store.models.list()) == before  # nothing stored

    asyncio.run(flow())
