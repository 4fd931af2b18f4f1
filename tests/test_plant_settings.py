"""A plant's settings from the command line: operating point, design bands, parameters."""

import json

import numpy as np

from lim.core.base.signals import design_inputs
from lim.core.base.trial import TrialSpec
from lim.core.cli.main import main
from lim.core.plant import load_plant, plant_ref
from lim.core.plant.stored import plant_of
from lim.data import Store


def test_the_operating_point_moves_the_reference_speed_and_the_plant_identity():
    default = load_plant(None)
    low = load_plant(plant_ref(None, operating_point={"n": 6.5}))
    assert low.operating_point.inputs["n"] == 6.5
    assert low.operating_point.speed_mps == default.steady_speed(6.5)
    assert 1.0 < low.operating_point.speed_mps < default.operating_point.speed_mps
    assert low.parameter_hash() != default.parameter_hash()
    assert low.input_bands == default.input_bands == {"n": (6.0, 8.0)}


def test_the_band_keeps_designed_set_points_in_it_and_off_gives_them_the_actuator_range():
    spec = TrialSpec.single("n", 1.0, 10.0, 3, 400.0)
    banded, clipped = design_inputs(load_plant(None), spec)
    free, none_clipped = design_inputs(load_plant(plant_ref(None, bands={"n": None})), spec)
    assert banded[:, 0].min() >= 6.0 and banded[:, 0].max() <= 8.0 and clipped > 0.2
    assert free[:, 0].min() < 6.0 and free[:, 0].max() > 8.0 and none_clipped < 0.05  # limits
    inside = (free[:, 0] >= 6.0) & (free[:, 0] <= 8.0)
    assert np.array_equal(banded[inside, 0], free[inside, 0])  # the band only clips


def test_a_sweep_in_worker_processes_stores_the_plant_it_can_rebuild(tmp_path, capsys):
    db = tmp_path / "op.db"
    argv = ["sweep", "--channel", "n", "--std", "0.8", "--period", "20", "--seeds", "4",
            "--duration", "100", "--workers", "2", "--operating-point", "n=6.5", "--set",
            "noise_dx_m=0.01", "--db", str(db), "--json"]
    assert main(argv) == 0
    capsys.readouterr()
    expected = load_plant(plant_ref(None, {"noise_dx_m": 0.01}, None, {"n": 6.5}))
    with Store.open(db) as store:
        hashes = {r["plant_hash"] for r in store.trials.list()}
        assert hashes == {expected.parameter_hash()}
        rebuilt = plant_of(store, expected.parameter_hash())  # e.g. for the held steps
        assert rebuilt is not None and rebuilt.operating_point.inputs["n"] == 6.5
    assert main(["plant", "--db", str(db), "--json"]) == 0  # the stored plant, with --db
    doc = json.loads(capsys.readouterr().out)
    assert doc["operating_point"]["inputs"]["n"] == 6.5
