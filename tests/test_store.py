"""lim.data.Store: what the sweep, the CLI and the TUI rely on."""

from __future__ import annotations

import sqlite3
import threading

import numpy as np
import pytest

from lim.core.base.errors import BadInput
from lim.core.base.trial import TrialResult, TrialSpec
from lim.core.base.verdict import CriterionResult, Verdict
from lim.data import (
    MissingDatabase,
    NotADatabase,
    Store,
    UnknownId,
    decode_signals,
    default_db_path,
    encode_signals,
    prepare_trial,
)

PLANT, PLANT_HASH = "test-plant", "0123abcd"


def make_trial(seed: int, channel: str = "n", std: float = 1.0, period_s: float = 10.0,
               duration_s: float = 30.0, fail: str | None = None) -> tuple[TrialResult, Verdict]:
    """A small simulated-looking trial and its verdict; deterministic in ``seed``."""
    spec = TrialSpec.single(channel, std, period_s, seed, duration_s)
    k = spec.n_steps + 1
    rng = np.random.default_rng(seed)
    hold = int(round(period_s / spec.dt_s))
    du = np.zeros((k, 2))
    du[:, 0 if channel == "n" else 1] = np.repeat(rng.normal(0, std, k // hold + 1), hold)[:k]
    dy = np.cumsum(rng.normal(size=(k, 3)), axis=0) * 0.01
    result = TrialResult(np.arange(k) * spec.dt_s, du, dy, (10.0, -5.0, 1.5), spec,
                         clipped_fraction=0.0)
    criteria = (CriterionResult("max_abs_dx", float(np.abs(dy[:, 0]).max()), "0.5..7",
                                fail != "max_abs_dx", "m", "largest |dx|"),
                CriterionResult("dx_oscillates", float("nan"), "<= 0.1",
                                fail != "dx_oscillates"))
    return result, Verdict(criteria)


def make_measured(seed: int, channel: str = "delta") -> TrialResult:
    rng = np.random.default_rng(seed)
    k = 101
    return TrialResult(np.arange(k) * 0.5, rng.normal(size=(k, 2)), rng.normal(size=(k, 3)),
                       spec=None, source="measured",
                       meta={"channel": channel, "file": "sea.csv", "trial": f"T{seed}"})


@pytest.fixture
def store(tmp_path):
    with Store.open(tmp_path / "lim.db") as s:
        yield s


def add(store, seeds, **kw):
    pairs = [make_trial(s, **kw) for s in seeds]
    return store.trials.add([p[0] for p in pairs], [p[1] for p in pairs], PLANT, PLANT_HASH)


def test_trial_round_trip_keeps_spec_screening_pose_and_signals(store):
    result, verdict = make_trial(3)
    tid = store.trials.add([result], [verdict], PLANT, PLANT_HASH).ids[0]
    got = store.trials.get(tid)
    assert got.spec == result.spec
    assert got.key == result.spec.key(PLANT_HASH)
    assert got.result.pose0 == (10.0, -5.0, 1.5)
    assert np.array_equal(got.result.t_s, result.t_s)
    np.testing.assert_allclose(got.result.du, result.du, rtol=1e-7)
    np.testing.assert_allclose(got.result.dy, result.dy, rtol=1e-6, atol=1e-9)
    assert got.verdict.criteria[0] == verdict.criteria[0]
    assert np.isnan(got.verdict.criteria[1].value) and got.verdict.criteria[1].limit == "<= 0.1"
    assert got.passed and got.decision is None
    assert (got.plant_name, got.plant_hash, got.channel, got.seed) == (PLANT, PLANT_HASH, "n", 3)


def test_lossless_codec_is_bit_exact_and_irregular_time_is_kept(store):
    result, verdict = make_trial(4)
    result.t_s = result.t_s + np.linspace(0, 1e-9, result.t_s.size)  # not arange * dt
    tid = store.trials.add([result], [verdict], PLANT, PLANT_HASH,
                           codec="f8-shuffle-zlib1").ids[0]
    got = store.trials.get(tid).result
    for a, b in ((got.t_s, result.t_s), (got.du, result.du), (got.dy, result.dy)):
        assert np.array_equal(a, b)


def test_codec_rejects_bad_shapes_and_unknown_codecs():
    result, _ = make_trial(1)
    with pytest.raises(BadInput, match="unknown"):
        encode_signals(result, "gzip")
    result.dy = result.dy[:-1]
    with pytest.raises(BadInput, match="dy"):
        encode_signals(result)
    r2, _ = make_trial(2)
    t, du, dy, _ = decode_signals(encode_signals(r2))
    assert du.shape == r2.du.shape and dy.shape == r2.dy.shape and t.dtype == np.float64


def test_rerun_batch_skips_stored_keys_and_never_duplicates(store):
    first = add(store, [1, 2, 3])
    assert first.n_inserted == 3 and first.n_skipped == 0
    again = add(store, [2, 3, 4, 4])
    assert again.inserted == [False, False, True, False]
    assert again.ids[:2] == first.ids[1:] and again.ids[2] == again.ids[3]
    assert store.trials.count() == 4
    keys = [make_trial(s)[0].spec.key(PLANT_HASH) for s in (1, 9)]
    assert store.trials.existing_keys(keys) == {keys[0]}


def test_a_failing_batch_stores_nothing(store):
    r1, v1 = make_trial(1)
    r2, v2 = make_trial(2)
    good = prepare_trial(r1, v1, PLANT, PLANT_HASH)
    bad = prepare_trial(r2, v2, PLANT, PLANT_HASH)
    bad = type(bad)(bad.key, bad.values, bad.signals, bad.criteria + bad.criteria[:1])
    with pytest.raises(sqlite3.IntegrityError):
        store.trials.add_prepared([good, bad])
    assert store.trials.count() == 0
    assert store.db["signals"].count == 0 and store.db["criteria"].count == 0
    with pytest.raises(UnknownId, match="campaign 99"):
        store.trials.add_prepared([good], campaign_id=99)
    assert store.trials.count() == 0


def test_measured_trials_are_keyed_by_content_and_listed_like_simulated(store):
    m = make_measured(1)
    ids = store.trials.add([m, make_measured(1)], [None, None], PLANT, PLANT_HASH)
    assert ids.inserted == [True, False]
    assert store.trials.add([make_measured(2)], [None], PLANT, PLANT_HASH).n_inserted == 1
    rows = store.trials.list(channel="delta")
    assert [r["source"] for r in rows] == ["measured", "measured"]
    assert rows[0]["std"] is None and rows[0]["passed"] is False
    got = store.trials.get(ids.ids[0])
    assert got.spec is None and got.result.meta["file"] == "sea.csv"
    assert got.verdict.failure == "not screened"
    np.testing.assert_allclose(got.result.t_s, m.t_s)
    bad = make_measured(3)
    bad.meta = {}
    with pytest.raises(BadInput, match="channel"):
        store.trials.add([bad], [None], PLANT, PLANT_HASH)


def test_listing_filters_orders_pages_and_counts(store):
    add(store, [1, 2, 3], channel="n")
    add(store, [4], channel="n", fail="max_abs_dx")
    add(store, [5, 6], channel="delta", std=5.0, period_s=30.0)
    assert [r["id"] for r in store.trials.list(channel="n")] == [1, 2, 3, 4]
    failed = store.trials.list(passed=False)
    assert [(r["id"], r["failed"]) for r in failed] == [(4, ["max_abs_dx"])]
    assert [r["id"] for r in store.trials.list(order_by="-id", limit=2, offset=1)] == [5, 4]
    assert [r["std"] for r in store.trials.list(order_by="-std", limit=1)] == [5.0]
    store.decisions.decide(1, "approve", "ann")
    store.decisions.decide(5, "reject", "bob")
    assert [r["id"] for r in store.trials.list(decision="pending", channel="n")] == [2, 3, 4]
    assert store.trials.list(decision="approve")[0]["reviewer"] == "ann"
    assert store.trials.count_by_channel() == {
        "delta": {"trials": 2, "passed": 2, "approved": 0, "rejected": 1, "pending": 1},
        "n": {"trials": 4, "passed": 3, "approved": 1, "rejected": 0, "pending": 3}}
    assert store.trials.next_pending() == 2
    assert store.trials.next_pending(after_id=4) == 6
    assert store.trials.next_pending(after_id=6) is None
    assert store.trials.next_pending(channel="n", passed=False) == 4
    assert store.trials.approved("n") == [1] and store.trials.approved("delta") == []
    assert store.trials.list(channel="rudder") == []  # another plant's channel: none here
    for bad in ({"order_by": "key; drop"}, {"decision": "maybe"}, {"channel": "x; y"}):
        with pytest.raises(BadInput):
            store.trials.list(**bad)


def test_decisions_are_an_append_only_history_and_undo_restores_the_previous(store):
    add(store, [1])
    store.decisions.decide(1, "reject", "ann", comment="drifts")
    store.decisions.decide(1, "approve", "bob")
    assert store.decisions.current(1).verdict == "approve"
    undo = store.decisions.undo(1, "bob")
    assert undo.cancels == 2 and store.decisions.current(1).verdict == "reject"
    store.decisions.comment(1, "cy", "looks fine to me")
    assert store.trials.get(1).decision == "reject"
    store.decisions.undo(1, "ann")
    assert store.decisions.current(1) is None and store.trials.get(1).decision is None
    with pytest.raises(BadInput, match="no standing decision"):
        store.decisions.undo(1, "ann")
    history = store.decisions.history(1)
    assert [e.event for e in history] == ["decide", "decide", "undo", "comment", "undo"]
    assert history[0].comment == "drifts" and history[0].at.endswith("Z")
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        store.db.execute("UPDATE decisions SET verdict = 'approve'")
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        store.db.execute("DELETE FROM decisions")
    assert len(store.decisions.history(1)) == 5


def test_cached_decision_agrees_with_the_history_after_random_events(store):
    add(store, range(1, 6))
    rng = np.random.default_rng(7)
    for _ in range(200):
        tid = int(rng.integers(1, 6))
        action = rng.choice(["approve", "reject", "undo", "comment"])
        if action == "undo":
            if store.decisions.current(tid) is not None:
                store.decisions.undo(tid, "r")
        elif action == "comment":
            store.decisions.comment(tid, "r", "note")
        else:
            store.decisions.decide(tid, str(action), "r")
    listed = {r["id"]: r["decision"] for r in store.trials.list()}
    derived = {t: (d.verdict if (d := store.decisions.current(t)) else None) for t in listed}
    assert listed == derived
    assert len(set(derived.values())) > 1


def test_bad_decisions_and_unknown_ids_are_clear_errors(store):
    add(store, [1])
    with pytest.raises(BadInput, match="approve or reject"):
        store.decisions.decide(1, "yes", "ann")
    with pytest.raises(BadInput, match="reviewer"):
        store.decisions.decide(1, "approve", "")
    with pytest.raises(UnknownId, match="trial 42"):
        store.decisions.decide(42, "approve", "ann")
    with pytest.raises(UnknownId, match="trial 42"):
        store.trials.get(42)
    with pytest.raises(UnknownId, match="model 7"):
        store.models.get(7)
    assert store.decisions.history(1) == []


def test_models_and_validations_round_trip(store):
    payload = {"A": np.eye(2), "B": np.ones((2, 1)), "C": np.zeros((3, 2))}
    m1 = store.models.save("simo", "n", 2, 1.0, payload, options={"method": "moesp"},
                           provenance={"trial_ids": [1, 2], "plant_hash": PLANT_HASH},
                           fit={"dx": 95.0, "dy": None, "dpsi": None})
    m2 = store.models.save("simo", "n", 3, 1.0, payload)
    store.models.save("mimo", "both", 4, 1.0, payload)
    got = store.models.get(m1)
    assert got["order"] == 2 and got["payload"]["A"] == [[1.0, 0.0], [0.0, 1.0]]
    assert got["provenance"]["trial_ids"] == [1, 2] and got["provenance"]["software_version"]
    assert got["fit"] == {"dx": 95.0, "dy": None, "dpsi": None}
    assert store.models.latest("simo", "n")["id"] == m2
    assert store.models.latest("simo", "delta") is None
    assert store.models.latest("mimo")["order"] == 4
    v = store.models.save_validation(m1, {"dx": 90.5}, [3, 4], label="held-out")
    stored = store.models.validations(m1)
    assert stored == [{**stored[0], "id": v, "model_id": m1, "fit": {"dx": 90.5},
                       "trial_ids": [3, 4], "label": "held-out"}]
    with pytest.raises(UnknownId):
        store.models.save_validation(99, {}, [])
    with pytest.raises(BadInput, match="kind"):
        store.models.save("arx", "n", 2, 1.0, payload)


def test_campaigns_are_reused_for_the_same_sweep(store):
    c1 = store.campaigns.create("sweep-n", {"std": [1, 2], "seeds": 3}, PLANT, PLANT_HASH)
    c2 = store.campaigns.create("sweep-n", {"seeds": 3, "std": [1, 2]}, PLANT, PLANT_HASH)
    c3 = store.campaigns.create("sweep-n", {"std": [1], "seeds": 3}, PLANT, PLANT_HASH)
    assert c1 == c2 != c3
    r, v = make_trial(1)
    tid = store.trials.add([r], [v], PLANT, PLANT_HASH, campaign_id=c1).ids[0]
    assert store.trials.list(campaign_id=c1)[0]["id"] == tid
    assert store.campaigns.get(c1)["settings"] == {"seeds": 3, "std": [1, 2]}
    assert [c["id"] for c in store.campaigns.list()] == [c1, c3]


def test_default_path_and_environment_override(monkeypatch, tmp_path):
    monkeypatch.delenv("LIM_DB", raising=False)
    assert default_db_path() == "lim.db"
    monkeypatch.setenv("LIM_DB", str(tmp_path / "env.db"))
    assert default_db_path() == str(tmp_path / "env.db")
    assert default_db_path(tmp_path / "cli.db") == str(tmp_path / "cli.db")
    with Store.open() as s:
        assert s.path == str(tmp_path / "env.db")
    with pytest.raises(MissingDatabase, match="nope.db"):
        Store.open(tmp_path / "nope.db", create=False)
    with pytest.raises(BadInput, match="does not exist"):
        Store.open(tmp_path / "no" / "dir.db")


def test_pragmas_wal_busy_timeout_and_foreign_keys(store):
    c = store.db
    assert c.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert c.execute("PRAGMA foreign_keys").fetchone()[0] == 1
    assert c.execute("PRAGMA busy_timeout").fetchone()[0] == 10000
    assert store.schema_version >= 1


def test_a_foreign_sqlite_database_is_refused(tmp_path):
    path = tmp_path / "other.db"
    conn = sqlite3.connect(path)
    conn.execute("CREATE TABLE photos (id INTEGER)")
    conn.commit()
    conn.close()
    with pytest.raises(NotADatabase, match="not lim's"):
        Store.open(path)


def test_one_store_serves_worker_threads(store):
    add(store, range(1, 21))
    errors = []

    def review(ids):
        try:
            for i in ids:
                store.decisions.decide(i, "approve", "thread")
                store.trials.list(limit=5)
                store.trials.get(i)
        except Exception as e:  # noqa: BLE001 - reported to the main thread
            errors.append(e)

    threads = [threading.Thread(target=review, args=(range(k, 21, 4),)) for k in range(1, 5)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert store.trials.count_by_channel()["n"]["approved"] == 20


def test_a_failing_migration_leaves_the_file_at_its_old_version(tmp_path, monkeypatch):
    import lim.data.migrations as migrations

    def broken(db):
        db["half_done"].create({"id": int}, pk="id")
        raise RuntimeError("migration bug")

    path = tmp_path / "lim.db"
    monkeypatch.setattr(migrations, "MIGRATIONS", (broken,))
    with pytest.raises(RuntimeError, match="migration bug"):
        Store.open(path)
    conn = sqlite3.connect(path)
    assert conn.execute("PRAGMA user_version").fetchone()[0] == 0
    assert conn.execute("SELECT count(*) FROM sqlite_master").fetchone()[0] == 0
    conn.close()
    monkeypatch.undo()
    with Store.open(path) as s:
        assert "trials" in s.db.table_names() and "half_done" not in s.db.table_names()


def test_listing_sorts_by_verdict_and_decision(tmp_path):
    t = np.arange(11) * 0.1
    results = [TrialResult(t, np.zeros((11, 2)), np.full((11, 3), float(k)),
                           meta={"channel": "n", "key": f"k{k}"}, source="measured",
                           spec=None) for k in range(4)]
    verdicts = [Verdict((CriterionResult("c", 1.0, "<= 2", k % 2 == 0),)) for k in range(4)]
    with Store.open(tmp_path / "s.db") as store:
        ids = store.trials.add(results, verdicts, "p", "h").ids
        store.decisions.decide(ids[3], "reject", "anna")
        store.decisions.decide(ids[1], "approve", "anna")
        assert [r["passed"] for r in store.trials.list(order_by="-passed")] == [True, True,
                                                                                False, False]
        by_decision = [r["decision"] for r in store.trials.list(order_by="-decision")]
        assert by_decision == ["reject", "approve", None, None]


def test_approve_pending_leaves_decided_trials_alone(tmp_path):
    t = np.arange(11) * 0.1
    results = [TrialResult(t, np.zeros((11, 2)), np.full((11, 3), float(k)),
                           meta={"channel": "n", "key": f"p{k}"}, source="measured",
                           spec=None) for k in range(3)]
    with Store.open(tmp_path / "s.db") as store:
        ids = store.trials.add(results, [None] * 3, "p", "h").ids
        store.decisions.decide(ids[1], "reject", "anna")
        assert store.decisions.approve_pending(ids, "auto", "batch") == [ids[0], ids[2]]
        assert store.decisions.current(ids[1]).reviewer == "anna"
        assert [store.decisions.current(i).verdict for i in ids] == ["approve", "reject",
                                                                     "approve"]
        assert store.decisions.approve_pending(ids, "auto") == []  # nothing pending any more


def test_undo_of_a_superseded_decision_is_refused(tmp_path):
    t = np.arange(11) * 0.1
    result = TrialResult(t, np.zeros((11, 2)), np.zeros((11, 3)),
                         meta={"channel": "n", "key": "u"}, source="measured", spec=None)
    with Store.open(tmp_path / "s.db") as store:
        tid = store.trials.add([result], [None], "p", "h").ids[0]
        mine = store.decisions.decide(tid, "approve", "anna")
        store.decisions.decide(tid, "reject", "bob")
        with pytest.raises(BadInput, match="no longer the standing one"):
            store.decisions.undo(tid, "anna", event_id=mine.id)
        assert store.decisions.current(tid).reviewer == "bob"
