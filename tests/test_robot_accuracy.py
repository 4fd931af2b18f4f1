"""The batch defaults give an MPC-grade LIM of the robot too, on a seed block it was not made on.

``lim-core batch --plant robot`` as it runs (20 seeds a grid cell, the robot's own grid and
criteria), judged as an MPC uses the model: poles, from rest, 60 s ahead and held steps
against the plant, on held-out approved trials (the MIMO model on the combined trials). The
thresholds are those of the MPC-grade LIM issue for the ship's outputs of the same kind
(along-track, cross-track, heading); the held steps are compared at the robot's declared
times (within the admissible bound of the step, lim.core.plants.robot_design step 6).

What was chosen while the robot's design was made (the heading limit, the stds, the combined
validation design) was looked at on block 0 (first_seed 0, the batch default) only; the
block here is first_seed 7000 (``LIM_TEST_BLOCK`` rotates it, tests/blocks.py).

One block, not the three of before (7000, 14000, 21000): over 16 other blocks (0-17000
without 7000 and 14000) every asserted quantity is 6 or more across-block spreads inside its
target (the closest: the MIMO ds 60 s ahead, 93.9 +- 1.4 % against 85 %, 6.4 spreads; the
MIMO ds from rest 96.3 +- 0.6 % against 90 %, 9.8; every other 13 or more), so a second and
third block add no assurance, only 20 s.
"""

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from blocks import blocks

from lim.core.cli.main import main
from lim.core.pipeline.batch import run_batch
from lim.core.pipeline.batch_config import load_batch_config
from lim.core.plant import load_plant
from lim.data import Store

BLOCKS = blocks(7000)

TARGETS = {  # output -> (from rest pooled >=, 60 s ahead pooled >=)
    "v_cmd": {"ds": (90.0, 95.0)},
    "w_cmd": {"de": (90.0, 93.0), "dth": (88.0, 84.0)},
    "mimo": {"ds": (90.0, 85.0), "de": (65.0, 74.0), "dth": (65.0, 63.0)},
}
STEP_LIMITS = {"v_cmd": {"25": 5.0, "50": 8.0}, "w_cmd": {"12": 6.0, "25": 6.0, "50": 6.0}}


@pytest.fixture(scope="module", params=BLOCKS, ids=[f"block{b}" for b in BLOCKS])
def batch(request, tmp_path_factory):
    folder = tmp_path_factory.mktemp(f"robot{request.param}")
    config = replace(load_batch_config(None, load_plant("robot").info()),
                     first_seed=request.param, model_path=str(folder / "lim-model.json"))
    with Store.open(folder / "lim.db") as store:
        return run_batch(store, config, plant_ref="robot")


@pytest.mark.accuracy
@pytest.mark.parametrize("model", ["v_cmd", "w_cmd", "mimo"])
def test_poles_have_exact_integrators_and_no_growing_mode(batch, model):
    poles = batch.models[model]["checks"]["poles"]
    assert poles["unstable"] == 0 and poles["structural"]
    assert poles["integrators"] == {"v_cmd": 1, "w_cmd": 2, "mimo": 3}[model]
    assert poles["max_non_integrator"] <= 0.995, poles


@pytest.mark.accuracy
@pytest.mark.parametrize("model", ["v_cmd", "w_cmd", "mimo"])
def test_from_rest_and_60_s_ahead_meet_the_targets(batch, model):
    checks = batch.models[model]["checks"]
    for output, (rest, ahead) in TARGETS[model].items():
        assert checks["from_rest"]["pooled"][output] >= rest, (output, checks["from_rest"])
        assert checks["kstep"]["60"]["pooled"][output] >= ahead, (output, checks["kstep"])


@pytest.mark.accuracy
@pytest.mark.parametrize("channel", ["v_cmd", "w_cmd"])
def test_held_steps_follow_the_plant(batch, channel):
    steps = batch.models[channel]["checks"]["steps"][channel]["max_abs_error_pct"]
    assert set(steps) == {"v_cmd": {"ds"}, "w_cmd": {"de", "dth"}}[channel]
    for output, per_time in steps.items():
        for t, limit in STEP_LIMITS[channel].items():
            assert per_time[t] <= limit, (output, t, per_time)


@pytest.mark.accuracy
def test_each_channel_fits_only_what_it_drives_with_the_kinematic_coupling(batch):
    rest = batch.models["v_cmd"]["checks"]["from_rest"]["pooled"]
    assert rest["de"] is None and rest["dth"] is None
    assert batch.models["w_cmd"]["checks"]["from_rest"]["pooled"]["ds"] is None
    # of the 20 combined trials 7-15 passed on the 16 blocks (10.5 +- 2.4); 5, asserted
    # before, is 2.3 spreads below that, 3 is 3.1
    assert batch.models["mimo"]["combined_trials"] >= 3


def test_lim_core_batch_runs_the_robot_in_an_empty_folder(tmp_path, monkeypatch, capsys):
    """The command itself, on a smaller campaign (4 seeds a cell) so the test stays fast."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "small.toml").write_text("[campaign]\nseeds = 4\n[validation]\nseeds = 8\n")
    code = main(["batch", "--plant", "robot", "--config", "small.toml", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0
    model = json.loads((tmp_path / "lim-model.json").read_text())
    assert model["input_names"] == ["dv_cmd", "dw_cmd"]
    assert model["output_names"] == ["ds", "de", "dth"]
    assert set(doc["models"]) == {"v_cmd", "w_cmd", "mimo"}
    # exact integrators of ds, de, dth; de integrates the heading at u0 pi/180 m/s per deg
    A, ints = np.array(model["A"]), model["integrator_states"]
    de, dth = ints[1], ints[2]
    assert all(A[i, i] == 1.0 for i in ints)
    assert A[de, dth] == pytest.approx(model["ts_s"] * 0.5 * math.pi / 180, rel=1e-12)
    assert {c["channel"] for c in doc["cells"]} == {"v_cmd", "w_cmd", "both"}
