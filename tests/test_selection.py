"""lim-core selection: models from approved, random and rejected trials of one sweep.

The set tests run on block 7000 (fixed: they check how the sets are made, not a rate; at 8
seeds a cell channel n's approved count is 19 +- 10 over blocks 0-29000, down to 1, so on
some blocks it has no sets at all). The statistical one, the current's bias and the drift
nuisance, runs on ``block(7000)`` (``LIM_TEST_BLOCK`` rotates it, tests/blocks.py).
"""

import json
from dataclasses import replace

import pytest
from blocks import block

from lim.core.base.errors import BadInput
from lim.core.cli.main import main
from lim.core.pipeline.batch_config import default_config
from lim.core.pipeline.selection import selection_study
from lim.core.plant import load_plant

PLANT = load_plant(None)
# the Table 1 grid with 8 seeds a cell (the batch uses 20): enough approved trials per channel
CONFIG = replace(default_config(PLANT.info()), seeds=8)


@pytest.fixture(scope="module")
def study():
    return selection_study(PLANT, CONFIG, [7000], ["calm"], holdout_every=3,
                           independent_seeds=1, methods=["structured", "subspace"])


@pytest.fixture(scope="module")
def current():
    return selection_study(PLANT, CONFIG, [block(7000)], ["current"], holdout_every=3,
                           independent_seeds=1)


def test_each_set_has_as_many_trials_as_the_approved_set_and_is_what_it_says(study):
    calm = study["runs"][0]
    assert calm["environment"] == "calm" and calm["block"] == 7000
    for channel, doc in calm["channels"].items():
        sets = calm["methods"]["structured"]["channels"][channel]["sets"]
        n = sets["approved"]["trials"]
        assert n == doc["approved"] - doc["holdout_trials"] and n >= 4, channel
        rejected = doc["trials"] - doc["approved"]  # all of them when fewer than n
        assert {s: e["trials"] for s, e in sets.items()} == {"approved": n, "random": n,
                                                             "rejected": min(n, rejected)}
        assert sets["approved"]["approved_share"] == 1.0
        assert sets["rejected"]["approved_share"] == 0.0
        for e in sets.values():  # every model checked on both check sets, as an MPC uses it
            for where in ("holdout", "independent"):
                assert {"from_rest", "kstep", "worst_step_error_pct"} <= set(e[where])
    assert set(calm["methods"]["structured"]["mimo"]) == {"approved", "random", "rejected"}
    summary = study["summary"]["calm"]["structured"]
    assert {"n holdout", "delta independent", "mimo combined"} <= set(summary)


def test_each_method_is_fitted_on_the_same_sets_and_reported_side_by_side(study):
    calm = study["runs"][0]
    assert study["methods"] == ["structured", "subspace"]
    by_method = {m: calm["methods"][m]["channels"] for m in study["methods"]}
    for channel in calm["channels"]:
        counts = {m: {s: (e["trials"], e["approved_share"])
                      for s, e in fits[channel]["sets"].items()}
                  for m, fits in by_method.items()}
        assert counts["structured"] == counts["subspace"], channel
        for m, fits in by_method.items():  # each method's models checked, held steps too
            entry = fits[channel]["sets"]["approved"]
            assert entry["holdout"]["worst_step_error_pct"] is not None, (m, channel)
    assert set(study["summary"]["calm"]) == {"structured", "subspace"}


def test_an_unknown_method_is_refused_naming_it(capsys):
    with pytest.raises(BadInput, match=r"unknown identification method 'arx'"):
        selection_study(PLANT, CONFIG, [7000], ["calm"], methods=["structured", "arx"])
    code = main(["selection", "--methods", "armax", "--blocks", "7000"])
    err = capsys.readouterr().err
    assert code == 2 and "--methods" in err and len(err.strip().splitlines()) == 1, err


def test_same_blocks_same_study_bit_for_bit(study):
    again = selection_study(PLANT, CONFIG, [7000], ["calm"], holdout_every=3,
                            independent_seeds=1, methods=["structured", "subspace"])
    strip = lambda r: {k: v for k, v in r.items() if k != "elapsed_s"}  # noqa: E731
    assert json.dumps(strip(again["runs"][0])) == json.dumps(strip(study["runs"][0]))


@pytest.mark.accuracy
def test_under_a_current_the_drift_nuisance_removes_the_selection_bias(current):
    """The current biases the sets' delta models; a constant drift per trial estimated as
    a nuisance brings the held steps back to the calm plant's.

    Measured on 16 blocks (0-17000 without 7000 and 14000), the worst held-step error on
    the hold-out: with the drift, every set 0.7-1.6 % (mean 1.0-1.2 %, spread 0.16-0.24;
    under 3 %: 7.5 spreads or more). Without it 1.2-64 %, spread on a log scale: the mean
    of the three sets above 3 % by 3.5 log-spreads (lowest 6.9 %). Each set above 3 %, as
    asserted before, is not a claim: the random set is at 1.2 and 1.7 % on blocks 3000 and
    6000 (a random draw can cancel the drift; 1.1 log-spreads), the approved and rejected
    ones 2.6-2.7 log-spreads, lowest 4.4 %; the approved set is not biased the most on
    every block either."""
    plain = current["runs"][0]["methods"]["structured"]["channels"]["delta"]["sets"]
    drift_config = replace(CONFIG, identification=replace(CONFIG.identification, drift=True))
    fixed = selection_study(PLANT, drift_config, [block(7000)], ["current"], holdout_every=3,
                            independent_seeds=1)["runs"][0]["methods"]["structured"]
    fixed = fixed["channels"]["delta"]["sets"]
    before = {s: plain[s]["holdout"]["worst_step_error_pct"] for s in SETS}
    after = {s: fixed[s]["holdout"]["worst_step_error_pct"] for s in SETS}
    assert sum(before.values()) / len(SETS) > 3.0, before
    assert all(v < 3.0 for v in after.values()), after


SETS = ("approved", "random", "rejected")


def test_an_unknown_environment_or_block_list_is_refused(capsys):
    with pytest.raises(BadInput, match=r"no environment 'storm' \(known: calm, noise"):
        selection_study(PLANT, CONFIG, [0], ["storm"])
    for argv, needle in ((["--env", "storm"], "storm"), (["--blocks", "a,b"], "--blocks"),
                         (["--holdout-every", "1"], "--holdout-every")):
        try:
            code = main(["selection", *argv])
        except SystemExit as exc:
            code = exc.code
        err = capsys.readouterr().err
        assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, err


def test_the_cli_prints_a_table_per_method(study):
    import io

    from rich.console import Console

    from lim.core.cli.cmd_selection import _render

    console = Console(file=io.StringIO(), width=100)
    _render(console, {**study, "blocks": [7000]})
    text = console.file.getvalue()
    assert "selection, calm, structured" in text and "selection, calm, subspace" in text
    assert text.count("│ n holdout ") == 2 * len(study["sets"]), text  # three sets each
