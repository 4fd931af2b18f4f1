"""identify, merge, validate, export and batch through the CLI: the LIM a user gets."""

import json
import sqlite3

import pytest
import scipy.io

from lim.core.cli.main import main
from lim.core.ident.export import load_json

SMALL_BATCH = """
[campaign]
seeds = 6
[validation]
seeds = 3
"""


def run(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def run_json(capsys, *argv):
    code, out, err = run(capsys, *argv, "--json")
    assert code == 0, err
    return json.loads(out)


@pytest.fixture(scope="module")
def batch_db(tmp_path_factory):
    """A small batch campaign run once for the module: db, config, its JSON document."""
    tmp = tmp_path_factory.mktemp("batch")
    cfg = tmp / "small.toml"
    cfg.write_text(SMALL_BATCH)
    db, model = tmp / "b.db", tmp / "model.json"
    code = main(["batch", "--config", str(cfg), "--db", str(db), "-o", str(model), "--json"])
    assert code == 0
    return db, cfg, model


def test_batch_writes_the_model_and_reports_every_key(batch_db, tmp_path, capsys):
    db, cfg, model = batch_db
    doc = run_json(capsys, "batch", "--config", str(cfg), "--db", str(db), "-o",
                   str(tmp_path / "again.json"))
    assert {"cells", "models", "model_path", "elapsed_s"} <= set(doc)
    assert {"n", "delta", "mimo"} <= set(doc["models"])
    mimo = doc["models"]["mimo"]
    assert mimo["order"] == doc["models"]["n"]["order"] + doc["models"]["delta"]["order"]
    assert set(mimo["fit"]) == {"dx", "dy", "dpsi"}
    assert doc["models"]["n"]["fit"]["dy"] is None  # not excited in channel n: null, not noise
    # the main file is the model the batch names as the better validated one, the other
    # written beside it
    chosen = doc["main"]["model"]
    main_file = load_json(tmp_path / "again.json")
    assert main_file.order == doc["models"][chosen]["order"]
    lim = load_json(tmp_path / "again-plain.json") if chosen == "mimo_coupled" else main_file
    if chosen == "mimo_coupled":  # the refinement adds the scheduled term of n on delta
        assert main_file.input_names[:3] == ("dn", "dn2", "ddelta")
        assert len(main_file.input_names) == 4
    # the channels' maps, concatenated: n as a pair (dn and its square), delta as the
    # command through the servo's lag, the merged model's last state
    assert lim.input_map.plant_inputs == ("n", "delta")
    assert lim.input_names == ("dn", "dn2", "ddelta")
    assert [t.source for t in lim.input_map.terms] == ["command", "command", "command"]
    assert lim.provenance["actuator_states"] == {"delta": mimo["order"] - 1}
    assert lim.B.shape == (mimo["order"], 3) and lim.C.shape == (3, mimo["order"])
    assert lim.output_names == ("dx", "dy", "dpsi")
    assert len(lim.integrator_states) == 3 and mimo["checks"]["poles"]["stable"]
    # the rerun reused every stored trial and auto-approved nothing twice
    con = sqlite3.connect(db)
    # 21 cells x 6 seeds, 3 combined trials that validate, 40 that refine the merge
    assert con.execute("SELECT count(*) FROM trials").fetchone()[0] == 21 * 6 + 3 + 40
    assert con.execute("SELECT count(*) FROM decisions WHERE reviewer = 'auto'").fetchone()[0] \
        == con.execute("SELECT count(*) FROM trials WHERE decision = 'approve'").fetchone()[0]


def test_batch_never_overrides_an_analysts_decision(batch_db, tmp_path, capsys):
    db, cfg, _ = batch_db
    target = run_json(capsys, "trials", "--channel", "delta", "--decision", "approve",
                      "--db", str(db))["trials"][0]["id"]
    run_json(capsys, "decide", str(target), "reject", "--reviewer", "anna", "--db", str(db))
    run_json(capsys, "batch", "--config", str(cfg), "--db", str(db), "-o",
             str(tmp_path / "m.json"))
    row = sqlite3.connect(db).execute("SELECT decision, reviewer FROM trials WHERE id = ?",
                                      (target,)).fetchone()
    assert row == ("reject", "anna")


def test_identify_validate_and_export_each_format(batch_db, tmp_path, capsys):
    db, _, _ = batch_db
    ident = run_json(capsys, "identify", "--channel", "delta", "--order", "3",
                     "--not-excited", "dx", "--db", str(db))
    # rate order 3 plus the exact integrators of the two fitted outputs and the servo's lag
    assert ident["rate_order"] == 3 and ident["order"] == 3 + 2 + 1
    assert ident["fit"]["dx"] is None and ident["fit"]["dy"] > 90
    simo = run_json(capsys, "validate", str(ident["model_id"]), "--db", str(db))
    held = simo["checks"]["holdout"]
    assert set(held) == {"delta"} and held["delta"]["from_rest"]["pooled"]["dx"] is None
    assert simo["fit"]["dy"] is not None  # a channel model validates on its held-out trials
    assert held["delta"]["trials"] >= 1 and set(held["delta"]["kstep"]) == {"10", "30", "60"}
    merged = run_json(capsys, "merge", "--db", str(db))
    val = run_json(capsys, "validate", str(merged["model_id"]), "--db", str(db))
    assert set(val["fit"]) == {"dx", "dy", "dpsi"} and val["stable"]
    assert set(val["checks"]["holdout"]) == {"n", "delta"} and val["combined_trials"] > 0
    rest = {ch: c["from_rest"]["pooled"] for ch, c in val["checks"]["holdout"].items()}
    assert rest["delta"]["dx"] is None  # not fitted in channel delta: null
    assert rest["n"]["dy"] is None and rest["n"]["dx"] is not None
    for fmt in ("json", "mat", "npz"):
        path = tmp_path / f"lim.{fmt}"
        doc = run_json(capsys, "export", str(merged["model_id"]), "-o", str(path),
                       "--db", str(db))
        assert doc["path"] == str(path) and path.stat().st_size > 0
    mat = scipy.io.loadmat(tmp_path / "lim.mat")
    assert mat["A"].shape == (merged["order"], merged["order"]) and mat["Ts"].item() == 1.0


def test_every_export_is_recorded_in_the_store(batch_db, tmp_path, capsys, monkeypatch):
    from lim.data import Store

    db, _, model = batch_db
    with Store.open(db, create=False) as store:
        # the fixture's batch: the refined model, the plain merge, then the main file (the
        # better validated of the two)
        batch = store.models.exports()[:3]
        mimo = store.models.latest("mimo")["id"]
        before = len(store.models.exports())
        plain = batch[1]["model_id"]
        assert store.models.get(plain)["options"]["coupled"] is False
    assert [(r["via"], r["format"]) for r in batch] == [("lim-core batch", "json")] * 3
    assert [r["path"] for r in batch] == [str(model.with_name("model-coupled.json")),
                                          str(model.with_name("model-plain.json")), str(model)]
    assert batch[2]["model_id"] in (batch[0]["model_id"], plain)
    monkeypatch.setattr("getpass.getuser", lambda: "dora")
    out = tmp_path / "for-the-mpc.mat"
    run_json(capsys, "export", str(plain), "-o", str(out), "--db", str(db))
    # refused: the file exists (no --force); the database itself as the file
    code, _, err = run(capsys, "export", str(mimo), "-o", str(out), "--db", str(db))
    assert code == 2 and "exists" in err
    code, _, err = run(capsys, "export", str(mimo), "-o", str(db), "--force", "--db", str(db))
    assert code == 2 and "is the database itself" in err and err.count("\n") == 1
    with Store.open(db, create=False) as store:
        records = store.models.exports()
        assert len(records) == before + 1  # nothing recorded for a refused export
        last = store.models.latest_export("mimo")
        assert store.models.last_exports()[plain]["id"] == last["id"]
    assert (last["model_id"], last["path"], last["format"], last["who"], last["via"]) == (
        plain, str(out), "mat", "dora", "lim-core export")
    assert out.stat().st_size > 0


@pytest.mark.parametrize("argv, needle", [
    (["identify", "--channel", "n"], "no approved trials for channel n"),
    (["merge"], "no SIMO model for channel n"),
    (["export", "7", "-o", "x.json"], "model 7"),
    (["validate", "3"], "model 3"),
])
def test_model_commands_on_an_empty_store_are_bad_input(tmp_path, capsys, argv, needle):
    db = tmp_path / "empty.db"
    run_json(capsys, "sweep", "--channel", "n", "--std", "1", "--period", "10", "--seeds", "1",
             "--duration", "20", "--db", str(db))
    code, _, err = run(capsys, *argv, "--db", str(db))
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, err


def test_identify_order_above_the_maximum_names_the_limit(batch_db, capsys):
    db, _, _ = batch_db
    code, _, err = run(capsys, "identify", "--channel", "n", "--order", "500", "--db", str(db))
    assert code == 2 and "order" in err and len(err.strip().splitlines()) == 1, err


def test_batch_require_decisions_without_decisions_is_bad_input(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[campaign]\nseeds = 1\n[validation]\nseeds = 0\n")
    code, _, err = run(capsys, "batch", "--config", str(cfg), "--require-decisions",
                       "--db", str(tmp_path / "r.db"), "-o", str(tmp_path / "m.json"))
    assert code == 2 and "no approved trials for channel n" in err
    assert not (tmp_path / "m.json").exists()


@pytest.mark.parametrize("text, needle", [
    ("[campaign]\nseedz = 3\n", "campaign.seedz"),
    ("[identification]\norder = { n = 0 }\n", "identification.order.n"),
    ("[channel.n]\nstds = [1, -1]\n", "channel.n.stds"),
    ("[campaign\n", "not valid TOML"),
])
def test_batch_config_errors_name_file_and_key(tmp_path, capsys, text, needle):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    code, _, err = run(capsys, "batch", "--config", str(cfg), "--db", str(tmp_path / "x.db"))
    assert code == 2 and needle in err and "bad.toml" in err, err
    assert not (tmp_path / "x.db").exists()  # nothing was touched before the settings held


@pytest.mark.parametrize("text, needle", [
    ("channel = { n = 5 }\n", "channel.n"),
    ("[validation]\nn = 5\n", "validation.n"),
    ("[identification]\nnot_excited = { delta = 5 }\n", "identification.not_excited.delta"),
])
def test_batch_config_wrong_types_are_bad_input(tmp_path, capsys, text, needle):
    cfg = tmp_path / "types.toml"
    cfg.write_text(text)
    code, _, err = run(capsys, "batch", "--config", str(cfg), "--db", str(tmp_path / "x.db"))
    assert code == 2 and needle in err, err


def test_batch_config_auto_order(tmp_path):
    from lim.core.pipeline.batch_config import load_batch_config

    cfg = tmp_path / "auto.toml"
    cfg.write_text('[identification]\norder = { n = "auto", delta = 3 }\n')
    assert load_batch_config(cfg).identification.order == {"n": None, "delta": 3}


@pytest.mark.parametrize("argv, needle", [
    (["identify", "--channel", "n", "--ts", "1000"], "--ts"),
    (["identify", "--channel", "n", "--not-excited", "dx,dy,dpsi"], "no output"),
    (["decide", "99999999999999999999999", "approve"], "no such id"),
    (["validate", "0"], "no such id"),
])
def test_model_commands_reject_impossible_values(batch_db, capsys, argv, needle):
    db, _, _ = batch_db
    code, _, err = run(capsys, *argv, "--db", str(db))
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("setup, argv, needle", [
    ("", ["-o", "/nonexistent-folder/m.json"], "output.model"),
    ("[identification]\nts_s = 0.35\n", [], "identification.ts_s"),
    ("[channel.n]\nperiods_s = [0.05]\n", [], "channel.n.periods_s"),  # the key, not a flag
    (b"\xff\xfe", [], "not UTF-8"),
])
def test_batch_settings_fail_before_the_database_is_touched(tmp_path, capsys, setup, argv,
                                                            needle):
    cfg = tmp_path / "c.toml"
    cfg.write_bytes(setup if isinstance(setup, bytes) else setup.encode())
    db = tmp_path / "never.db"
    code, _, err = run(capsys, "batch", "--config", str(cfg), "--db", str(db), *argv)
    assert code == 2 and needle in err, err
    assert not db.exists()
