"""The identification screen: both channels from approved trials, merge, validate, export."""

from __future__ import annotations

import asyncio
import json

from lim.core.base.trial import TrialSpec
from lim.core.plant import load_plant
from lim.core.screening.screen import screen
from lim.core.sim.simulate import simulate_trials
from lim.data import Store
from lim.tui.app import LimApp
from lim.tui.screens.identify_screen import IdentifyScreen


def approved_db(path):
    plant = load_plant(None)
    specs = [TrialSpec.single("n", 1.0, 15.0, k, 600.0) for k in range(5)]
    specs += [TrialSpec.single("delta", 2.0, 2.0, k, 200.0) for k in range(5)]
    results = simulate_trials(plant, specs)
    with Store.open(path) as store:
        ids = store.trials.add(results, [screen(r) for r in results], plant.name,
                               plant.parameter_hash()).ids
        for i in ids:
            store.decisions.decide(i, "approve", reviewer="anna")


async def wait_idle(pilot, screen, group="identify"):
    for _ in range(400):
        await asyncio.sleep(0.05)
        if not [w for w in screen.workers if w.group == group and w.is_running]:
            break
    await pilot.pause()


async def _flow(db, out):
    app = LimApp(db, reviewer="anna")
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        await pilot.press("i")
        await pilot.pause()
        ident = app.screen
        assert isinstance(ident, IdentifyScreen)
        await pilot.press("ctrl+r")
        await wait_idle(pilot, ident)
        assert "n" in ident.models, str(ident.query_one("#ident-status").render())
        ident.query_one("#ident-channel").value = "delta"
        await pilot.pause()
        await pilot.press("ctrl+r")
        await wait_idle(pilot, ident)
        assert "delta" in ident.models, str(ident.query_one("#ident-status").render())
        assert ident.models["delta"].checks["from_rest"]["pooled"]["dpsi"] is not None
        await pilot.press("ctrl+g")
        await wait_idle(pilot, ident)
        assert ident.mimo is not None, str(ident.query_one("#ident-status").render())
        assert ident.mimo.input_map.plant_inputs == ("n", "delta")
        assert ident.mimo.B.shape[1] == ident.mimo.input_map.width
        ident.query_one("#ident-path").value = str(out)
        await pilot.press("ctrl+e")
        await wait_idle(pilot, ident, "export")
        table = ident.query_one("#fit-table")
        assert table.row_count == 4  # two SIMO rows, the MIMO on each channel's held-out trials
    with Store.open(db) as store:
        kinds = [m["kind"] for m in store.models.list()]
        assert kinds == ["simo", "simo", "mimo"]
        mimo = store.models.latest("mimo")
        labels = [v["label"] for v in store.models.validations(mimo["id"])]
        assert sorted(labels) == ["holdout delta", "holdout n"]
        # the export is recorded: the MPC screen starts with the model exported last
        (record,) = store.models.exports()
        assert (record["model_id"], record["path"], record["format"], record["who"],
                record["via"]) == (mimo["id"], str(out), "json", "anna", "lim-tui")
    doc = json.loads(out.read_text())
    assert doc  # the exported model file is written and is JSON


def test_identify_merge_validate_export(tmp_path):
    db = tmp_path / "ident.db"
    approved_db(db)
    asyncio.run(_flow(db, tmp_path / "lim-model.json"))
