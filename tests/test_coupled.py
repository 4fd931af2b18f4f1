"""The coupled refinement of the merged LIM: the thrust-scheduled pod angle, on combined trials."""

import json

import numpy as np
import pytest

from lim.core.base.errors import BadInput
from lim.core.cli.main import main
from lim.core.ident.checks import pole_report
from lim.core.ident.coupled import coupled_merge
from lim.core.pipeline.batch import run_batch
from lim.core.pipeline.batch_config import load_batch_config
from lim.core.pipeline.workflow import load_trials, model_from_store
from lim.core.plant import load_plant
from lim.data import Store

SMALL = """
[campaign]
seeds = 6
[validation]
seeds = 8
refine_seeds = 16
"""


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    folder = tmp_path_factory.mktemp("coupled")
    cfg = folder / "small.toml"
    cfg.write_text(SMALL)
    with Store.open(folder / "lim.db") as store:
        result = run_batch(store, load_batch_config(cfg))
    return folder, result


def test_the_batch_refines_the_merge_and_checks_both_on_the_same_combined_trials(batch):
    folder, result = batch
    plain, coupled = result.models["mimo"], result.models["mimo_coupled"]
    assert plain["combined_trials"] == coupled["combined_trials"] > 0
    assert coupled["refined_on"] > 0 and (folder / "lim-model-coupled.json").exists()
    # what the scheduled input is for: dy and dpsi refitted, channel n untouched. How much
    # better is test_accuracy's (the batch defaults, 100 combined trials: 11-13 points, on
    # any block); on this small campaign (5-8 combined trials) the gain was 3.5-27 points
    # on blocks 0-17000, below 5 on 3 of the 18, and on 2 the campaign had too few n trials
    for o in ("dy", "dpsi"):
        assert coupled["fit"][o] != plain["fit"][o], (o, plain["fit"], coupled["fit"])
    # channel n untouched: dx moves only by the turn's along-track loss of the better heading
    assert abs(coupled["fit"]["dx"] - plain["fit"]["dx"]) < 0.5


def test_the_refined_model_keeps_its_integrators_and_stability(batch):
    folder, result = batch
    with Store.open(folder / "lim.db") as store:
        _, plain = model_from_store(store, result.models["mimo"]["model_id"])
        _, coupled = model_from_store(store, result.models["mimo_coupled"]["model_id"])
        refit = set(coupled.provenance["coupled_trial_ids"])
        mimo_id = result.models["mimo_coupled"]["model_id"]
        checked = {v["label"]: v for v in store.models.validations(mimo_id)}
    term = coupled.input_map.terms[-1]
    assert (term.kind, term.input, term.by, term.source) == ("scaled", "delta", "n",
                                                            "command")
    # the copy of channel delta's rate dynamics: its two rate states and the servo's lag
    assert coupled.order == plain.order + 3 and coupled.input_map.width == plain.input_map.width + 1
    assert coupled.integrator_states == plain.integrator_states
    poles = pole_report(coupled.A, coupled.integrator_states)
    assert poles["unstable"] == 0 and poles["integrators"] == 3
    assert poles["max_non_integrator"] == pytest.approx(
        pole_report(plain.A, plain.integrator_states)["max_non_integrator"])
    combined = next(v for label, v in checked.items() if label.startswith("combined"))
    assert not refit & set(combined["trial_ids"])  # never checked on what it was fitted on
    doc = json.loads((folder / "lim-model-coupled.json").read_text())
    assert doc["input_map"]["terms"][-1]["kind"] == "scaled"


def test_merge_coupled_from_the_cli_and_its_bad_input(batch, capsys):
    folder, _ = batch
    db = str(folder / "lim.db")
    assert main(["merge", "--coupled", "--db", db, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["inputs"][-1] == "sn_ddelta" and doc["coupled_trial_ids"]
    for argv, needle in ((["--coupled-trials", "1"], "--coupled-trials: applies with"),
                         (["--coupled", "--coupled-trials", "1"], "not a combined trial"),
                         (["--coupled", "--coupled-trials", "0-3"], "--coupled-trials")):
        try:
            code = main(["merge", *argv, "--db", db])
        except SystemExit as exc:
            code = exc.code
        err = capsys.readouterr().err
        assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, err


def test_a_plant_without_scheduled_inputs_is_refused(batch):
    from dataclasses import replace

    folder, result = batch
    info = load_plant(None).info()
    with Store.open(folder / "lim.db") as store:
        models = [model_from_store(store, result.models[c]["model_id"])[1]
                  for c in ("n", "delta")]
        trials = load_trials(store, result.models["mimo_coupled"]["checks"]["trial_ids"])
    with pytest.raises(BadInput, match="declares no scheduled inputs"):
        coupled_merge(models, trials.trials, trials.dt_s,
                      replace(info, combined=replace(info.combined, scheduled=())))
    with pytest.raises(BadInput, match="no combined estimation trials"):
        coupled_merge(models, [], 0.1, info)
    assert np.all(np.isfinite(models[0].A))


def test_the_main_file_is_the_better_validated_mimo_model_and_both_are_written(batch):
    from lim.core.ident.export import load_json
    from lim.core.pipeline.batch import main_choice

    folder, result = batch
    plain, coupled = result.models["mimo"], result.models["mimo_coupled"]
    main = result.main
    assert main == main_choice(plain, coupled)
    chosen = main["model"]
    # the rule: the mean from-rest fit over the outputs on the combined validation trials
    mean = {k: sum(m["fit"].values()) / 3 for k, m in (("mimo", plain),
                                                        ("mimo_coupled", coupled))}
    assert chosen == ("mimo_coupled" if mean["mimo_coupled"] > mean["mimo"] else "mimo")
    assert f"{mean[chosen]:.1f} %" in main["reason"]
    written = load_json(folder / "lim-model.json")
    assert written.input_names == load_json(folder / ("lim-model-coupled.json"
                                                      if chosen == "mimo_coupled" else
                                                      "lim-model-plain.json")).input_names
    assert load_json(folder / "lim-model-plain.json").input_names[-1] == "ddelta"
    assert load_json(folder / "lim-model-coupled.json").input_names[-1] == "sn_ddelta"
    assert result.plain_path.endswith("lim-model-plain.json")


def test_combined_held_steps_and_worst_trials_are_in_the_mimo_checks(batch):
    folder, result = batch
    for name in ("mimo", "mimo_coupled"):
        checks = result.models[name]["checks"]
        both = checks["combined_steps"]
        assert len(both["steps"]) == 8 and {"n": -0.5, "delta": 5.0} in both["steps"]
        assert set(both["max_abs_error_pct"]) == {"dx", "dy", "dpsi"}
        assert set(both["max_abs_error_pct"]["dy"]) == {"200", "400"}
        worst = checks["from_rest"]["worst_trial"]
        assert set(worst.values()) <= set(checks["trial_ids"])
        assert all(checks["from_rest"]["worst"][o] <= checks["from_rest"]["pooled"][o]
                   for o in worst)
    # the scheduled pod angle is what the combined steps show: dpsi's error at least halved
    plain = result.models["mimo"]["checks"]["combined_steps"]["max_abs_error_pct"]
    coupled = result.models["mimo_coupled"]["checks"]["combined_steps"]["max_abs_error_pct"]
    assert coupled["dpsi"]["400"] < 0.5 * plain["dpsi"]["400"], (plain, coupled)
    # both merges carry the turn's along-track loss; the coupled one's better heading gives
    # the better dx (without the loss both were about 100 % off at 400 s)
    assert coupled["dx"]["400"] < plain["dx"]["400"] < 50.0, (plain, coupled)
    with Store.open(folder / "lim.db") as store:
        for name in ("mimo", "mimo_coupled"):
            _, model = model_from_store(store, result.models[name]["model_id"])
            assert (model.turn_geometry["heading"], model.turn_geometry["along"]) == (
                "dpsi", "dx")


def test_a_merge_validated_on_no_combined_trial_says_so_in_batch_merge_and_validate(
        tmp_path, capsys):
    cfg = tmp_path / "none.toml"
    cfg.write_text("[campaign]\nseeds = 4\n[validation]\nseeds = 0\nrefine_seeds = 0\n")
    db = str(tmp_path / "none.db")
    needle = "validated on 0 combined trials"
    assert main(["batch", "--config", str(cfg), "--db", db, "--json"]) == 0
    cap = capsys.readouterr()
    assert needle in cap.err and "lim-core batch: warning" in cap.err
    assert any(w.get("kind") == "no_combined_trials" for w in json.loads(cap.out)["warnings"])
    for argv in (["merge"], ["validate"]):
        assert main([*argv, "--db", db]) == 0
        err = capsys.readouterr().err
        assert f"lim-core {argv[0]}: warning: " in err and needle in err, err
