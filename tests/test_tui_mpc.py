"""The MPC screen (app key k): a short closed-loop scenario run in a worker with progress,
its metrics, cancelling with Esc; the report key (R): the file written, an existing one
kept unless the user confirms."""

from __future__ import annotations

import asyncio

from textual.widgets import DataTable, Input, ProgressBar, Select, Static
from tui_modeldata import model_db
from tui_testdata import make_db

from lim.tui.app import LimApp
from lim.tui.screens.modals import ConfirmScreen
from lim.tui.screens.mpc_screen import IDEAL, MpcScreen, duration_overrides, input_axis
from lim.tui.screens.report_screen import ReportScreen, default_report_path, refuse_path

SHORT_S = "90"
"""A run of 90 s: longer than the MPC's 60-s horizon, a fraction of a second of work."""


async def wait_group(pilot, screen, group: str, timeout_s: float = 120.0) -> None:
    for _ in range(int(timeout_s / 0.05)):
        await asyncio.sleep(0.05)
        if not [w for w in screen.workers if w.group == group and w.is_running]:
            break
    await pilot.pause()
    await pilot.pause()


async def open_mpc(app, pilot) -> MpcScreen:
    await pilot.pause()
    await pilot.press("k")
    await pilot.pause()
    screen = app.screen
    assert isinstance(screen, MpcScreen)
    return screen


def _status(screen) -> str:
    return str(screen.query_one("#mpc-status", Static).render())


def test_mpc_runs_a_short_scenario_and_shows_metrics(tmp_path):
    db = tmp_path / "m.db"
    model_id = model_db(db)

    async def flow():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_mpc(app, pilot)
            # the newest merged model is the default; the plant linearised is offered too
            model = screen.query_one("#mpc-model", Select)
            assert model.value == str(model_id)
            screen.query_one("#mpc-scenario", Select).value = "repositioning"
            screen.query_one("#mpc-duration", Input).value = SHORT_S
            await pilot.press("ctrl+r")
            await wait_group(pilot, screen, "mpc")
            res = screen.result
            assert res is not None, _status(screen)
            assert res.scenario == "repositioning" and res.duration_s == 90.0
            assert res.stable and not res.failed and res.hard_violations == 0
            assert res.simulated_s == 90.0
            assert "tracked" in _status(screen)
            bar = screen.query_one(ProgressBar)
            assert bar.progress == bar.total
            outputs = screen.query_one("#mpc-outputs", DataTable)
            inputs = screen.query_one("#mpc-inputs", DataTable)
            assert outputs.row_count == 3 and inputs.row_count == 2
            assert str(outputs.get_row_at(0)[0]) == "dx [m]"  # units shown, not markup
            assert [str(inputs.get_row_at(r)[6]) for r in range(2)] == ["0", "0"]
            await pilot.press("3")
            await pilot.pause()
            summary = str(screen.query_one("#mpc-summary", Static).render())
            assert "repositioning: tracked" in summary and "QP median" in summary
            assert not screen.query_one("#mpc-summary").has_class("diverged")

    asyncio.run(flow())


def test_mpc_flags_an_unstable_model(tmp_path):
    db = tmp_path / "u.db"
    model_id = model_db(db, unstable=True)

    async def flow():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_mpc(app, pilot)
            select = screen.query_one("#mpc-model", Select)
            labels = {str(v): str(label) for label, v in select._options if v != Select.BLANK}
            assert labels[str(model_id)].endswith("UNSTABLE")
            assert not labels[str(model_id - 1)].endswith("UNSTABLE")
            screen.query_one("#mpc-duration", Input).value = SHORT_S
            await pilot.press("ctrl+r")
            await wait_group(pilot, screen, "mpc")
            assert screen.result.model == f"model {model_id} (UNSTABLE)"
            assert f"with model {model_id} (UNSTABLE)" in _status(screen)
            screen.set_focus(None)
            await pilot.press("p")  # the chosen model's step, Bode and poles
            await pilot.pause()
            from lim.tui.screens.model_plots_screen import ModelPlotsScreen

            assert isinstance(app.screen, ModelPlotsScreen)
            assert app.screen.model_id == model_id
            await wait_group(pilot, app.screen, "model-plots")

    asyncio.run(flow())


def test_mpc_run_is_cancelled_with_escape(tmp_path):
    db = tmp_path / "m.db"
    model_db(db)

    async def flow():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(100, 30)) as pilot:
            screen = await open_mpc(app, pilot)
            screen.query_one("#mpc-duration", Input).value = "3600"
            await pilot.press("ctrl+r")
            bar = screen.query_one(ProgressBar)
            for _ in range(1200):  # until the run reports its first per cent
                await asyncio.sleep(0.05)
                if (bar.progress or 0) > 0:
                    break
            assert screen.running
            screen.set_focus(None)
            await pilot.press("escape")
            await wait_group(pilot, screen, "mpc")
            assert not screen.running
            assert screen.result is None
            assert "run cancelled" in _status(screen)
            assert bar.progress < bar.total

    asyncio.run(flow())


def test_mpc_defaults_to_the_model_exported_last_and_says_why(tmp_path):
    from lim.core.pipeline.workflow import export_model
    from lim.data import Store

    db = tmp_path / "e.db"
    newest = model_db(db, unstable=True)  # two MIMO models: the older one stable

    async def flow(expect: int, why: str, then=None):
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            screen = await open_mpc(app, pilot)
            assert screen.query_one("#mpc-model", Select).value == str(expect)
            assert why in _status(screen), _status(screen)
            if then is not None:  # exported meanwhile, from another program
                then()
                await pilot.press("m")
                await pilot.pause()
                await pilot.press("k")
                await pilot.pause()
                assert screen.query_one("#mpc-model", Select).value == str(newest)
                assert f"model #{newest}: the MIMO model exported last" in _status(screen)

    # no export recorded yet: the newest MIMO model, and the status says so
    asyncio.run(flow(newest, f"model #{newest}: the newest MIMO model (no MIMO model "
                             "exported yet)"))
    with Store.open(db) as store:
        export_model(store, newest - 1, str(tmp_path / "chosen.json"), who="bo", via="lim-tui")
    asyncio.run(flow(newest - 1, f"model #{newest - 1}: the MIMO model exported last"))
    asyncio.run(flow(newest - 1, "by bo, lim-tui, to chosen.json"))

    def export_newest():
        with Store.open(db) as store:
            export_model(store, newest, str(tmp_path / "later.npz"), allow_unstable=True,
                         who="cy")

    asyncio.run(flow(newest - 1, "exported last", then=export_newest))


def test_mpc_without_a_merged_model_offers_the_plant_linearised(tmp_path):
    db = tmp_path / "t.db"
    make_db(db)

    async def flow():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(100, 30)) as pilot:
            screen = await open_mpc(app, pilot)
            assert screen.query_one("#mpc-model", Select).value == IDEAL
            assert "no MIMO model in this database" in _status(screen)
            screen.query_one("#mpc-duration", Input).value = "-5"
            await pilot.press("ctrl+r")  # refused before any work
            await pilot.pause()
            assert not screen.running and not screen.workers

    asyncio.run(flow())


def test_duration_field():
    assert duration_overrides("") == {}
    assert duration_overrides("90") == {"scenario": {"duration_s": 90.0, "transient_s": 45.0}}
    assert duration_overrides("1200")["scenario"]["transient_s"] == 200.0
    for bad in ("abc", "0", "-1", "inf", "nan"):
        try:
            duration_overrides(bad)
        except ValueError as exc:
            assert str(exc).startswith("duration: ")
        else:
            raise AssertionError(bad)


def test_input_axis_keeps_near_limits_only():
    import numpy as np

    lo, hi = input_axis(np.array([7.0, 8.0]), 6.0, 8.0)  # the n band: drawn
    assert lo < 6.0 and hi > 8.0
    lo, hi = input_axis(np.array([-2.0, 3.0]), -35.0, 35.0)  # the angle limits: too far
    assert -3.0 < lo < -2.0 and 3.0 < hi < 4.0


# ------------------------------------------------------------------ the report key

async def _report(pilot, path) -> ReportScreen:
    await pilot.press("R")
    await pilot.pause()
    dialog = pilot.app.screen
    assert isinstance(dialog, ReportScreen)
    dialog.query_one("#report-path", Input).value = str(path)
    await pilot.press("enter")
    await pilot.pause()
    return dialog


def _said(dialog) -> str:
    return str(dialog.query_one("#report-status", Static).render())


def test_report_key_writes_then_asks_before_replacing(tmp_path):
    db = tmp_path / "t.db"
    make_db(db)
    out = tmp_path / "campaign.html"

    async def flow():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.pause()
            dialog = await _report(pilot, out)
            await wait_group(pilot, dialog, "report")
            assert out.exists() and out.stat().st_size > 1000
            assert f"report written to {out.resolve()}" in _said(dialog)
            assert dialog.written == str(out.resolve())
            first = b"<p>an analyst's own page</p>"
            out.write_bytes(first)  # a file of that name that is not this report
            await pilot.press("escape")
            await pilot.pause()
            assert not isinstance(app.screen, ReportScreen)
            # again: the file exists, so it asks; "keep it" writes nothing
            dialog = await _report(pilot, out)
            assert isinstance(app.screen, ConfirmScreen)
            await pilot.press("n")
            await pilot.pause()
            assert "exists and was kept" in _said(dialog)
            assert out.read_bytes() == first and not dialog.workers
            # and "replace" writes it anew
            await pilot.press("enter")
            await pilot.pause()
            assert isinstance(app.screen, ConfirmScreen)
            await pilot.press("y")
            await pilot.pause()
            await wait_group(pilot, dialog, "report")
            assert "report written to" in _said(dialog)
            assert out.read_bytes() != first and out.stat().st_size > 1000

    asyncio.run(flow())


def test_report_path_refusals(tmp_path):
    db = tmp_path / "t.db"
    make_db(db)
    assert default_report_path(db) == tmp_path / "t-report.html"
    assert refuse_path("", db) == "give a file name for the report"
    assert "is a directory" in refuse_path(str(tmp_path), db)
    assert "does not exist" in refuse_path(str(tmp_path / "nope" / "r.html"), db)
    assert "the database itself" in refuse_path(str(db), db)
    assert "write-ahead log" in refuse_path(f"{db}-wal", db)
    assert refuse_path(str(tmp_path / "r.html"), db) is None

    async def flow():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.pause()
            dialog = await _report(pilot, db)
            assert "the database itself" in _said(dialog) and not dialog.workers

    asyncio.run(flow())


def test_report_is_cancelled_with_escape(tmp_path):
    db = tmp_path / "m.db"
    model_db(db)  # a merged model: the report runs the MPC scenarios, long enough to cancel
    out = tmp_path / "r.html"

    async def flow():
        app = LimApp(db, reviewer="anna")
        async with app.run_test(size=(100, 30)) as pilot:
            await pilot.pause()
            dialog = await _report(pilot, out)
            for _ in range(2400):  # until it reports its first stage
                await asyncio.sleep(0.05)
                if "writing the report:" in _said(dialog):
                    break
            assert dialog.running
            await pilot.press("escape")  # cancels, the dialog stays
            await wait_group(pilot, dialog, "report", timeout_s=240)
            assert isinstance(app.screen, ReportScreen)
            assert "cancelled: no report written" in _said(dialog)
            assert not out.exists() and list(tmp_path.glob(".r.html*")) == []
            await pilot.press("escape")  # closes
            await pilot.pause()
            assert not isinstance(app.screen, ReportScreen)

    asyncio.run(flow())
