"""lim-core sweep --channel both: combined trials (every input at once) from the CLI, stored
as channel both and screened by the plant's combined criteria, the batch's validation seeds."""

import json

import pytest

from lim.core.cli.main import main
from lim.core.pipeline.batch import VALIDATION_SEED_OFFSET, campaign_specs
from lim.core.pipeline.batch_config import load_batch_config
from lim.core.plant import load_plant
from lim.core.screening.screen import load_criteria, screen
from lim.core.sim.simulate import simulate_trials
from lim.data import Store

BOTH = ["sweep", "--channel", "both", "--std", "n=0.8,delta=2", "--period", "n=20,delta=2"]


def run(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_combined_trials_are_stored_as_both_and_screened_by_the_combined_criteria(tmp_path,
                                                                                  capsys):
    db = str(tmp_path / "c.db")
    code, out, err = run(capsys, *BOTH, "--seeds", "3", "--duration", "100", "--db", db,
                         "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["simulated"] == 3 and [c["channel"] for c in doc["cells"]] == ["both"]
    with Store.open(db, create=False) as store:
        rows = store.trials.list(channel="both")
        trials = [store.trials.get(r["id"]) for r in rows]
    assert len(rows) == 3
    assert [t.spec.seed for t in trials] == [VALIDATION_SEED_OFFSET + k for k in range(3)]
    assert all({d.input for d in t.spec.designs} == {"n", "delta"} for t in trials)
    # the same verdicts as the plant's combined criteria give the same trials
    plant = load_plant(None)
    criteria = load_criteria(None, plant.info())
    verdicts = [screen(r, criteria).passed
                for r in simulate_trials(plant, [t.spec for t in trials])]
    assert [bool(r["passed"]) for r in rows] == verdicts
    # the batch's combined validation trials for first seed 0 are these very trials
    config = load_batch_config(None)
    batch = campaign_specs(config)["both"][:3]
    assert [s.seed for s in batch] == [t.spec.seed for t in trials]
    assert [s.designs for s in batch] == [t.spec.designs for t in trials]
    # rerun: nothing simulated twice
    code, out, _ = run(capsys, *BOTH, "--seeds", "3", "--duration", "100", "--db", db, "--json")
    assert code == 0 and json.loads(out)["skipped"] == 3


@pytest.mark.parametrize("argv, needle", [
    (["--std", "0.8", "--period", "n=20,delta=2"], "--std: combined trials take one value "
                                                   "per input, e.g. n=0.8,delta=2"),
    (["--std", "n=0.8", "--period", "n=20,delta=2"], "--std: give every input's value; "
                                                     "delta missing"),
    (["--std", "n=0.8,rudder=2", "--period", "n=20,delta=2"], "no input 'rudder'"),
    (["--std", "n=0.8,delta=2", "--period", "n=20,delta=0.01"], "--period"),
    (["--std", "n=0.8,delta=90", "--period", "n=20,delta=2"], "--std"),
])
def test_bad_combined_designs_are_refused_before_anything_is_stored(tmp_path, capsys, argv,
                                                                    needle):
    db = tmp_path / "c.db"
    code, _, err = run(capsys, "sweep", "--channel", "both", *argv, "--seeds", "1", "--db",
                       str(db))
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, err
    assert not db.exists()


def test_a_channel_sweep_refuses_per_input_values(tmp_path, capsys):
    code, _, err = run(capsys, "sweep", "--channel", "n", "--std", "n=1", "--period", "20",
                       "--seeds", "1", "--db", str(tmp_path / "c.db"))
    assert code == 2 and "--std: input=value lists are for --channel both" in err
