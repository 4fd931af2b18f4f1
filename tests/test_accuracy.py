"""The batch defaults give an MPC-grade LIM of the default plant, on three disjoint seed blocks.

Judged as an MPC uses the model (issue: an MPC-grade LIM): from rest, 60 s ahead, by its
poles and by held steps against the plant, on held-out approved trials (the MIMO model on the
combined trials). Nothing was tuned on these blocks: the one tuned number of the method (the
order rule's 0.5-point tolerance) was set on block 0 (first_seed 0), and the blocks here are
first_seed 7000, 14000 and 21000 (each 20 seeds a Table 1 cell, as the batch runs).
"""

from dataclasses import replace

import pytest

from lim.core.pipeline.batch import run_batch
from lim.core.pipeline.batch_config import load_batch_config
from lim.data import Store

BLOCKS = (7000, 14000, 21000)

TARGETS = {  # output -> (from rest pooled >=, 60 s ahead pooled >=)
    "n": {"dx": (90.0, 95.0)},
    "delta": {"dy": (90.0, 93.0), "dpsi": (88.0, 84.0)},
    "mimo": {"dx": (90.0, 85.0), "dy": (65.0, 74.0), "dpsi": (65.0, 63.0)},
}
STEP_LIMITS = {"n": {"200": 5.0, "400": 8.0}, "delta": {"100": 6.0, "200": 6.0, "400": 6.0}}


@pytest.fixture(scope="module", params=BLOCKS, ids=[f"block{b}" for b in BLOCKS])
def batch(request, tmp_path_factory):
    folder = tmp_path_factory.mktemp(f"block{request.param}")
    config = replace(load_batch_config(None), first_seed=request.param,
                     model_path=str(folder / "lim-model.json"))
    with Store.open(folder / "lim.db") as store:
        return run_batch(store, config)


@pytest.mark.parametrize("model", ["n", "delta", "mimo"])
def test_poles_have_exact_integrators_and_no_growing_mode(batch, model):
    poles = batch.models[model]["checks"]["poles"]
    assert poles["unstable"] == 0 and poles["structural"]
    assert poles["integrators"] == {"n": 1, "delta": 2, "mimo": 3}[model]
    assert poles["max_non_integrator"] <= 0.995, poles


@pytest.mark.parametrize("model", ["n", "delta", "mimo"])
def test_from_rest_and_60_s_ahead_meet_the_targets(batch, model):
    checks = batch.models[model]["checks"]
    for output, (rest, ahead) in TARGETS[model].items():
        assert checks["from_rest"]["pooled"][output] >= rest, (output, checks["from_rest"])
        assert checks["kstep"]["60"]["pooled"][output] >= ahead, (output, checks["kstep"])


@pytest.mark.parametrize("channel", ["n", "delta"])
def test_held_steps_follow_the_plant(batch, channel):
    steps = batch.models[channel]["checks"]["steps"][channel]["max_abs_error_pct"]
    for output, per_time in steps.items():
        for t, limit in STEP_LIMITS[channel].items():
            assert per_time[t] <= limit, (output, t, per_time)


def test_outputs_a_channel_does_not_drive_are_not_fitted(batch):
    rest = batch.models["n"]["checks"]["from_rest"]["pooled"]
    assert rest["dy"] is None and rest["dpsi"] is None
    assert batch.models["delta"]["checks"]["from_rest"]["pooled"]["dx"] is None
