"""The model-against-data screen's residual analysis on the residual from rest or on the
k-step one (r toggles; the tab says which), computed by lim.core.ident.analysis."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest
from tui_model_testdata import make_model_db

from lim.core.ident.analysis import residual_analysis, trial_prediction
from lim.core.pipeline.workflow import load_trials, model_from_store
from lim.data import Store
from lim.tui.app import LimApp
from lim.tui.screens.model_data_screen import ModelDataScreen


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    path = tmp_path_factory.mktemp("resid") / "models.db"
    return path, make_model_db(path, merge=False)


async def settle(pilot, screen):
    for _ in range(600):
        await pilot.pause(0.02)
        if not [w for w in screen.workers if w.is_running]:
            break
    await pilot.pause()


def tab_label(screen) -> str:
    return str(screen.query_one("#md-tabs").get_tab("tab-corr").label)


def test_r_analyses_the_k_step_residuals_and_the_tab_says_so(db):
    path, info = db
    model_id = info["models"]["n"]
    trial = info["trials"]["n"][4]  # held out

    async def flow():
        app = LimApp(path, reviewer="anna")
        async with app.run_test(size=(120, 40)) as pilot:
            await pilot.pause()
            app.push_screen(ModelDataScreen(model_id, trial))
            await pilot.pause()
            screen = app.screen
            await settle(pilot, screen)
            await pilot.press("t", "t")  # the residual analysis tab
            await pilot.pause()
            assert screen.correlation["residuals"] == "simulated"  # from rest, as before
            assert tab_label(screen) == "residual analysis: from rest (r)"
            rest = screen.correlation
            await pilot.press("r")
            await pilot.pause()
            assert tab_label(screen) == "residual analysis: 60 s ahead (r)"
            assert any("the residuals 60 s ahead" in n.message for n in app._notifications)
            ahead = screen.correlation
            await pilot.press("k")  # the next horizon: the k-step residuals of 10 s
            await settle(pilot, screen)
            assert tab_label(screen) == "residual analysis: 10 s ahead (r)"
            assert screen.correlation["horizon_s"] == 10.0
            await pilot.press("r")
            await pilot.pause()
            assert tab_label(screen) == "residual analysis: from rest (r)"
            return rest, ahead

    rest, ahead = asyncio.run(flow())
    with Store.open(path, create=False) as store:
        _, model = model_from_store(store, model_id)
        data = load_trials(store, [trial])
    want = trial_prediction(model, data.trials[0], data.dt_s, horizon_s=60.0)
    np.testing.assert_allclose(rest["auto"], residual_analysis(want, "simulated")["auto"])
    expect = residual_analysis(want, "predicted")
    assert ahead["samples"] == expect["samples"] < rest["samples"]  # after window + horizon
    np.testing.assert_allclose(ahead["cross"], expect["cross"])
    assert ahead["band"] == pytest.approx(2.5758 / np.sqrt(expect["samples"]), rel=1e-4)
