"""A model is a function of its trials, not of their store ids: one campaign swept three ways
(in process, on two worker processes, on a local Dask cluster of two worker processes) gives
bit-identical models, exports and checks, though the store numbers the trials differently."""

import json
import sqlite3

import numpy as np
import pytest
import scipy.io

from lim.core.cli.main import main
from lim.core.pipeline.workflow import export_model, identify_channel, validate_model
from lim.data import Store

CELL = ["--channel", "delta", "--std", "2", "--period", "2", "--duration", "60"]
SEEDS = 10


def sweep(capsys, db, *argv):
    code = main(["sweep", *CELL, "--db", str(db), "--json", *argv])
    assert code == 0, capsys.readouterr().err
    capsys.readouterr()


def identified(db, tmp_path):
    """Approve every trial, identify the channel, validate and export it: (model, JSON
    document, .mat contents)."""
    with Store.open(db) as store:
        for tid in [r["id"] for r in store.trials.list()]:
            store.decisions.decide(tid, "approve", reviewer="anna")
        model = identify_channel(store, "delta", order=2).model
        model_id = store.models.latest("simo")["id"]
        validate_model(store, model_id)  # stored, so the export carries its fits too
        path = tmp_path / f"{db.stem}.json"
        export_model(store, model_id, str(path))
        export_model(store, model_id, str(tmp_path / f"{db.stem}.mat"))
    return model, json.loads(path.read_text()), scipy.io.loadmat(tmp_path / f"{db.stem}.mat")


STORAGE_ONLY = ("model_id", "trial_id", "worst_trial", "timings", "created_at", "decided_at")
"""What may differ between two stores of the same trials (besides every ``*_ids``): store
ids (the worst trial of a fit by id; by content key, ``worst_trial_key``, it is the same),
how long the work took, when the file was written and when a trial was approved."""


def storage_free(doc):
    """``doc`` without the :data:`STORAGE_ONLY` parts: the model proper, to compare."""
    if isinstance(doc, dict):
        return {k: storage_free(v) for k, v in doc.items()
                if not (k.endswith("_ids") or k in STORAGE_ONLY)}
    if isinstance(doc, list):
        return [storage_free(v) for v in doc]
    return doc


def ids_by_key(db):
    return dict(sqlite3.connect(db).execute("SELECT key, id FROM trials").fetchall())


def test_the_same_campaign_local_on_workers_and_on_dask_gives_the_same_model(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    local, workers, dask = (tmp_path / f"{n}.db" for n in ("local", "workers", "dask"))
    # seeds 3-9 first: the store numbers the trials in another order, one in which every
    # 5th by id (seeds 7 and 2) is not every 5th by seed (4 and 9), as an id rule would take
    sweep(capsys, local, "--first-seed", "3", "--seeds", str(SEEDS - 3))
    sweep(capsys, local, "--first-seed", "0", "--seeds", "3")
    sweep(capsys, workers, "--seeds", str(SEEDS), "--workers", "2", "--batch-size", "1")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        sweep(capsys, dask, "--seeds", str(SEEDS), "--scheduler", cluster.scheduler_address,
              "--batch-size", "1")
    orders = [ids_by_key(db) for db in (local, workers, dask)]
    assert orders[0].keys() == orders[1].keys() == orders[2].keys()  # the same trials
    keys = sorted(orders[0])
    # the ids differ in order, so an id rule would split them differently
    assert (sorted(keys, key=orders[0].get) != sorted(keys, key=orders[1].get))
    runs = [identified(db, tmp_path) for db in (local, workers, dask)]
    (m0, doc0, mat0), rest = runs[0], runs[1:]
    assert m0.identification["holdout_rule"] == "content-key-v1"
    assert len(m0.identification["holdout_keys"]) == SEEDS // 5
    behind = doc0["provenance"]["trials"]  # the trials and decisions behind the file
    assert sorted(t["key"] for t in behind) == keys
    assert {(t["decision"], t["reviewer"]) for t in behind} == {("approve", "anna")}
    assert [t["role"] for t in behind].count("holdout") == SEEDS // 5
    for model, doc, mat in rest:
        for name in ("A", "B", "C", "D"):
            assert np.array_equal(getattr(model, name), getattr(m0, name))  # bit for bit
            assert np.array_equal(mat[name], mat0[name])
        assert model.identification["holdout_keys"] == m0.identification["holdout_keys"]
        assert storage_free(model.checks) == storage_free(m0.checks)
        assert json.dumps(storage_free(doc)) == json.dumps(storage_free(doc0))
    assert "validations" in doc0["checks"]  # the validation's fits went into the files
