"""The batch defaults give an MPC-grade LIM of the default plant, on three disjoint seed blocks.

Judged as an MPC uses the model (issue: an MPC-grade LIM): from rest, 60 s ahead, by its
poles and by held steps against the plant, on held-out approved trials (the MIMO model on the
combined trials). Nothing was tuned on these blocks: the one tuned number of the method (the
order rule's 0.5-point tolerance) was set on block 0 (first_seed 0), and the blocks here are
first_seed 7000, 14000 and 21000 (each 20 seeds a Table 1 cell, as the batch runs;
``LIM_TEST_BLOCK=K`` runs K, K + 1000, K + 2000 instead, tests/blocks.py).

How sure, from the spread over 16 other blocks (0-17000 without 7000 and 14000), per block:
every target below is met by 3 or more across-block spreads but two. The MIMO model is
checked on 100 combined trials here, not the batch's 20 (the model is the same: the merge
does not use them): on 20 (about 14 passed) its 60-s-ahead dpsi fit spread 5.7 points
across blocks and fell to 58.2 % on block 10000; on 100 it is 69.2 % with a spread of 2.7,
the rest of that spread being the model's. So for it, and for channel n's held step at 200 s
(3.9 +- 0.44 %, limit 5 %: 2.4 spreads), the target is asserted on the mean over the three
blocks (3.9 and 4.3 standard errors) and each block is held to a stated tolerance
(:data:`TOLERANCE`: 3.4 and 3.6 spreads). The smallest other margin is the MIMO dpsi from
rest, 79.4 +- 1.6 % against 65 % (9 spreads). The coupled refinement's gain, asserted here
on the defaults, is test_coupled's no longer (its small campaign's gain spread 3.5-27 points).
"""

from dataclasses import replace

import pytest
from blocks import blocks

from lim.core.pipeline.batch import run_batch
from lim.core.pipeline.batch_config import load_batch_config
from lim.data import Store

BLOCKS = blocks(7000, 14000, 21000)

CHECK_COMBINED = 100
"""Combined trials the MIMO model is checked on (the batch's default: 20)."""

TARGETS = {  # output -> (from rest pooled >=, 60 s ahead pooled >=)
    "n": {"dx": (90.0, 95.0)},
    "delta": {"dy": (60.0, 80.0), "dpsi": (75.0, 60.0)},  # fed commands: see below
    "mimo": {"dx": (90.0, 85.0), "dy": (65.0, 74.0), "dpsi": (65.0, 63.0)},
}
STEP_LIMITS = {"n": {"200": 5.0, "400": 8.0}, "delta": {"100": 6.0, "200": 6.0, "400": 6.0}}

# Channel delta's model is command-driven (the servo's lag a state of it, docs/actuator.md)
# and checked fed the commands, on held-out trials of all nine Table 1 cells: the std-5 cells
# drive the servo into its 15 deg/s rate limit, which no linear model follows (on the designs
# in the servo's linear range the same models fit 98.9-99.4 %, bench/model_checks.py). Over
# ten blocks (3000, where the servo map was tuned, 7000-63000 in steps of 7000; python
# bench/model_checks.py --blocks ...): from rest dy 88.8 +- 6.3 % (lowest 72.1, block 21000,
# where one std-5 trial held out fits -13.7 %), dpsi 88.7 +- 4.3 (81.6); 60 s ahead dy
# 92.6 +- 3.2 (86.5), dpsi 85.7 +- 6.8 (68.9, block 35000). The floors sit 3 spreads or more
# under the mean (dy from rest: under the lowest block). The achieved-angle model it
# replaced, fed the angles, met 90 / 93 and 88 / 84.

TOLERANCE = {("mimo", "kstep", "dpsi"): 3.0, ("n", "step", "200"): 0.5}
"""Targets met on the mean over the blocks; each block within this of the target."""


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    done = {}

    def run(block):
        if block not in done:
            folder = tmp_path_factory.mktemp(f"block{block}")
            config = load_batch_config(None)
            config = replace(config, first_seed=block,
                             model_path=str(folder / "lim-model.json"),
                             validation=replace(config.validation, seeds=CHECK_COMBINED))
            with Store.open(folder / "lim.db") as store:
                done[block] = run_batch(store, config)
        return done[block]
    return run


@pytest.fixture(params=BLOCKS, ids=[f"block{b}" for b in BLOCKS])
def batch(request, runs):
    return runs(request.param)


def tolerance(model, check, key):
    return TOLERANCE.get((model, check, key), 0.0)


pytestmark = [pytest.mark.accuracy, pytest.mark.slow]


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
        assert checks["kstep"]["60"]["pooled"][output] >= \
            ahead - tolerance(model, "kstep", output), (output, checks["kstep"])


@pytest.mark.parametrize("channel", ["n", "delta"])
def test_held_steps_follow_the_plant(batch, channel):
    steps = batch.models[channel]["checks"]["steps"][channel]["max_abs_error_pct"]
    for output, per_time in steps.items():
        for t, limit in STEP_LIMITS[channel].items():
            assert per_time[t] <= limit + tolerance(channel, "step", t), (output, t, per_time)


def test_the_targets_given_a_tolerance_are_met_on_the_mean_over_the_blocks(runs):
    models = [runs(b).models for b in BLOCKS]
    ahead = [m["mimo"]["checks"]["kstep"]["60"]["pooled"]["dpsi"] for m in models]
    step = [m["n"]["checks"]["steps"]["n"]["max_abs_error_pct"]["dx"]["200"] for m in models]
    assert sum(ahead) / len(ahead) >= TARGETS["mimo"]["dpsi"][1], ahead
    assert sum(step) / len(step) <= STEP_LIMITS["n"]["200"], step


COUPLED_GAIN = 5.0
"""Points the coupled refinement adds to the MIMO's dy and dpsi fits, at least."""


def test_the_coupled_refinement_fits_dy_and_dpsi_better(batch):
    """On the combined trials: the refinement (thrust-scheduled pod angle) adds 11.4 +- 1.0
    points to dy and 12.6 +- 1.1 to dpsi over 16 other blocks (more than 5: 6.3 and 6.7
    spreads), reaching 92.4 +- 0.5 and 92.0 +- 0.8 % (the README's stretch target 85 %: 9 or
    more spreads)."""
    plain, coupled = batch.models["mimo"]["fit"], batch.models["mimo_coupled"]["fit"]
    for o in ("dy", "dpsi"):
        assert coupled[o] > plain[o] + COUPLED_GAIN, (o, plain, coupled)
        assert coupled[o] >= 85.0, (o, coupled)


def test_outputs_a_channel_does_not_drive_are_not_fitted(batch):
    rest = batch.models["n"]["checks"]["from_rest"]["pooled"]
    assert rest["dy"] is None and rest["dpsi"] is None
    assert batch.models["delta"]["checks"]["from_rest"]["pooled"]["dx"] is None
