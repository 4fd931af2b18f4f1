"""Every trial, model and export carries the version and git commit of the lim that wrote it,
so that two rows of one version, made before and after a change (of the criteria, say), can
be told apart; the commit never moves a model's numbers."""

from __future__ import annotations

import json
import sqlite3

import numpy as np
import pytest
from test_store import PLANT, PLANT_HASH, make_trial
from tui_model_testdata import _trial, _verdict

from lim.core.base import version
from lim.core.cli.main import main
from lim.core.ident import export
from lim.core.pipeline.workflow import identify_channel, model_from_row
from lim.core.report import gather_report
from lim.data import Store

A, B = "a" * 40, "b" * 39 + "c"


@pytest.fixture
def running(monkeypatch):
    """``running(c)``: from now on, this process is lim at commit ``c``."""
    return lambda c: monkeypatch.setattr(version, "commit", lambda: c)


def add(store, seeds):
    pairs = [make_trial(s) for s in seeds]
    return store.trials.add([p[0] for p in pairs], [p[1] for p in pairs], PLANT,
                            PLANT_HASH).ids


def stamps(path, table) -> list[tuple]:
    with sqlite3.connect(path) as conn:
        return conn.execute(f"SELECT software_version, software_commit FROM {table} "
                            "ORDER BY id").fetchall()


def test_every_row_lim_writes_carries_the_running_version_and_commit(tmp_path, running):
    running(A)
    path = tmp_path / "lim.db"
    with Store.open(path) as store:
        store.campaigns.create("c", {"seeds": 1}, PLANT, PLANT_HASH)
        (tid,) = add(store, [1])
        mid = store.models.save("simo", "n", 1, 1.0, {"A": [[1.0]]}, provenance={"x": 1})
        store.models.record_export(mid, tmp_path / "m.json", "json", "ann", "lim-core export")
        assert store.trials.get(tid).software_commit == A
        model = store.models.get(mid)
        assert model["software_commit"] == A and model["provenance"]["software_commit"] == A
        assert store.models.exports(mid)[0]["software_commit"] == A
    for table in ("campaigns", "trials", "models", "exports"):
        assert stamps(path, table) == [(version.__version__, A)], table


def test_trials_stored_by_two_commits_read_apart_in_the_listing(tmp_path, running, capsys):
    db = str(tmp_path / "lim.db")
    with Store.open(db) as store:
        running(A)
        add(store, [1, 2])
        running(B)  # the same version, a later commit: a criteria change, say
        add(store, [3])
    assert main(["trials", "--db", db, "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["trials"]
    assert [(r["software_version"], r["software_commit"]) for r in rows] == [
        (version.__version__, A), (version.__version__, A), (version.__version__, B)]
    assert main(["trials", "--db", db]) == 0
    out = " ".join(capsys.readouterr().out.split())  # rich wraps to the terminal
    assert f"stored by lim {version.__version__} (commit {A}): 2 trials" in out
    assert f"stored by lim {version.__version__} (commit {B}): 1 trial" in out
    assert main(["trials", "3", "--history", "--db", db]) == 0
    assert f"stored by lim {version.__version__} (commit {B})" in " ".join(
        capsys.readouterr().out.split())


def test_the_report_names_its_commit_and_the_commits_that_stored_the_trials(tmp_path,
                                                                            running):
    with Store.open(tmp_path / "lim.db") as store:
        running(A)
        add(store, [1, 2])
        running(B)
        add(store, [3])
        meta = gather_report(store, mpc=False, examples_per_channel=0)["meta"]
    assert (meta["software_version"], meta["software_commit"]) == (version.__version__, B)
    assert [(s["software_commit"], s["trials"], s["first_trial_id"])
            for s in meta["stored_by"]] == [(A, 2, 1), (B, 1, 3)]


def _approved_trials(store, channel: str = "n") -> None:
    results = [_trial(channel, k) for k in range(6)]
    ids = store.trials.add(results, [_verdict(channel)] * 6, "lng_carrier_1to24",
                           "synthetic-models").ids
    for i in ids:
        store.decisions.decide(i, "approve", reviewer="anna")


def test_a_model_keeps_the_commit_that_made_it_and_its_numbers_never_depend_on_it(tmp_path,
                                                                                  running):
    with Store.open(tmp_path / "lim.db") as store:
        _approved_trials(store)
        running(A)
        first = identify_channel(store, "n")
        running(B)
        second = identify_channel(store, "n")
        row = store.models.get(first.model_id)
        assert row["software_commit"] == A
        assert model_from_row(row).provenance["software_commit"] == A  # not the running B
    assert second.model.provenance["software_commit"] == B
    a, b = export.model_to_dict(first.model), export.model_to_dict(second.model)
    assert a.pop("provenance") != b.pop("provenance")
    for d in (a, b):  # how long it took is no part of the model
        d["identification"].pop("timings")
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)  # bit for bit
    for name in ("A", "B", "C", "D"):
        assert np.array_equal(getattr(first.model, name), getattr(second.model, name))


def test_a_model_file_keeps_its_commit_and_one_without_reads_as_unknown(tmp_path, running):
    running(A)
    with Store.open(tmp_path / "lim.db") as store:
        _approved_trials(store)
        model = identify_channel(store, "n").model
    path = export.export(model, tmp_path / "m.json")
    running(B)
    assert export.load_json(path).provenance["software_commit"] == A
    d = json.loads(path.read_text())
    del d["provenance"]["software_commit"]  # as lim wrote it before it kept the commit
    assert export.model_from_dict(d).provenance["software_commit"] is None


def test_git_is_asked_once_per_process_however_many_rows_are_stored(tmp_path, monkeypatch):
    calls = []
    monkeypatch.setattr(version, "_stamped", lambda: calls.append("stamp"))
    monkeypatch.setattr(version, "checkout_commit", lambda f: calls.append("git") or A)
    version.commit.cache_clear()
    try:
        with Store.open(tmp_path / "lim.db") as store:
            for batch in range(3):
                add(store, range(10 * batch, 10 * batch + 10))
            store.models.save("simo", "n", 1, 1.0, {"A": [[1.0]]})
            assert {c for (_, c) in stamps(tmp_path / "lim.db", "trials")} == {A}
    finally:
        version.commit.cache_clear()  # the next caller asks again, unpatched
    assert calls == ["stamp", "git"]

