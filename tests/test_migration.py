"""Databases written by earlier lims (schemas 2 to 5) open, migrate and keep everything."""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest
import sqlite_utils
from test_store import PLANT, PLANT_HASH, make_trial

from lim.core.base import version
from lim.data import Store
from lim.data.codec import encode_array
from lim.data.migrations import MIGRATIONS, SCHEMA_VERSION


def _schema_2(path, version=2):
    """Tables as schema ``version`` (2 or 3) made them, and one trial as lim 0.1 stored it."""
    conn = sqlite3.connect(path, isolation_level=None)
    db = sqlite_utils.Database(conn)
    for k in range(version):
        MIGRATIONS[k](db)
    conn.execute(f"PRAGMA user_version = {version}")
    t = np.arange(101) * 0.1
    du = np.column_stack([np.sin(t), np.zeros_like(t)])
    dy = np.column_stack([np.cumsum(du[:, 0]) * 0.1, 0 * t, 0 * t])
    conn.execute("INSERT INTO trials (id, key, source, channel, std, period_s, seed, "
                 "duration_s, dt_s, plant_name, plant_hash, status, passed, failed_criteria, "
                 "pose0, meta, created_at) VALUES (1, 'k1', 'simulated', 'n', 1.0, 10.0, 3, "
                 "10.0, 0.1, 'lng_carrier_1to24', 'oldhash', 'ok', 0, 'max_abs_dx', "
                 "'[0.0, 0.0, 0.0]', '{}', '2026-01-01T00:00:00.000Z')")
    conn.execute("INSERT INTO signals (trial_id, codec, n_samples, n_inputs, dt_s, t0_s, du, dy) "
                 "VALUES (1, 'f8-shuffle-zlib1', 101, 2, 0.1, 0.0, ?, ?)",
                 (encode_array(du, "f8-shuffle-zlib1"), encode_array(dy, "f8-shuffle-zlib1")))
    rows = [(0, "max_abs_dx", 0.3, "0.5..7", 0, "m", "largest |dx|"),
            (1, "max_abs_dy", 0.0, "<= 0.1 or max|dy| <= 0.1", 1, "m", ""),
            (2, "dx_zero_crossings", 3.0, ">= 1", 1, "", "")]
    conn.executemany("INSERT INTO criteria (trial_id, position, name, value, limit_text, "
                     "passed, unit, description) VALUES (1, ?, ?, ?, ?, ?, ?, ?)", rows)
    conn.execute("INSERT INTO decisions (trial_id, event, verdict, reviewer, at) VALUES "
                 "(1, 'decide', 'reject', 'ann', '2026-01-02T00:00:00.000Z')")
    conn.execute("UPDATE trials SET decision = 'reject', reviewer = 'ann' WHERE id = 1")
    conn.close()
    return dy


def test_a_schema_2_database_migrates_with_its_trials_limits_and_decisions(tmp_path):
    path = tmp_path / "old.db"
    dy = _schema_2(path)
    with Store.open(path) as store:
        assert store.schema_version == SCHEMA_VERSION == 7
        trial = store.trials.get(1)
        np.testing.assert_array_equal(trial.result.dy, dy)
        assert trial.result.ua is None
        c = {x.name: x for x in trial.verdict.criteria}
        assert (c["max_abs_dx"].low, c["max_abs_dx"].high) == (0.5, 7.0)
        assert c["max_abs_dx"].failed_bound == "below" and c["max_abs_dx"].output == "dx"
        assert (c["max_abs_dy"].high, c["max_abs_dy"].quiet) == (0.1, 0.1)
        assert (c["dx_zero_crossings"].low, c["dx_zero_crossings"].high) == (1.0, float("inf"))
        assert store.decisions.current(1).reviewer == "ann"
        assert store.plants.info("oldhash") is None  # no declaration was stored then
        from lim.core.plant.stored import plant_info_of

        info = plant_info_of(store, "oldhash", "lng_carrier_1to24")
        assert info.output_names == ("dx", "dy", "dpsi")  # the built-in ship's, by name
    with sqlite3.connect(path) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"


@pytest.mark.parametrize("version", [2, 3])
def test_an_old_database_migrates_to_groups_and_screenings_keeping_its_decisions(tmp_path,
                                                                                  version):
    path = tmp_path / "old.db"
    _schema_2(path, version)
    with sqlite3.connect(path) as conn:  # a second decision and an undo, as lim 0.1 wrote
        conn.execute("INSERT INTO decisions (trial_id, event, verdict, reviewer, at, comment) "
                     "VALUES (1, 'decide', 'approve', 'bob', '2026-01-03T00:00:00.000Z', "
                     "'fine after all')")
        conn.execute("INSERT INTO decisions (trial_id, event, cancels, reviewer, at) VALUES "
                     "(1, 'undo', 2, 'bob', '2026-01-04T00:00:00.000Z')")
    with Store.open(path) as store:
        assert store.schema_version == SCHEMA_VERSION
        history = store.decisions.history(1)
        assert [(e.event, e.verdict, e.reviewer, e.group_id) for e in history] == [
            ("decide", "reject", "ann", None), ("decide", "approve", "bob", None),
            ("undo", None, "bob", None)]
        assert store.decisions.current(1).reviewer == "ann"
        row = store.trials.list()[0]
        assert (row["decision"], row["screening_id"], row["changed"]) == ("reject", None,
                                                                          False)
        assert store.decisions.groups() == [] and store.screenings.current() is None
        group = store.decisions.decide_group([1], "approve", "cy")  # the new tables work
        assert (group.count, group.against_screening) == (1, 1)  # trial 1 failed screening
        assert store.decisions.history(1)[-1].group_id == group.id
    with sqlite3.connect(path) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        for sql in ("UPDATE decisions SET verdict = 'approve'", "DELETE FROM decisions",
                    "UPDATE decision_groups SET count = 0", "DELETE FROM decision_groups",
                    "INSERT OR REPLACE INTO decisions (id, trial_id, event, reviewer, at) "
                    "VALUES (1, 1, 'comment', 'x', 'now')"):
            with pytest.raises(sqlite3.IntegrityError, match="append-only"):
                conn.execute(sql)


def _schema_4(path):
    """A schema-4 database as lim wrote it before the record of exports: the schema-2 trial,
    a decision group, a finished screening, a model and its validation."""
    _schema_2(path, 4)
    conn = sqlite3.connect(path, isolation_level=None)
    conn.execute("INSERT INTO decision_groups (id, at, reviewer, verdict, comment, description, "
                 "count, against_screening) VALUES (1, '2026-01-05T00:00:00.000Z', 'cy', "
                 "'approve', 'all good', 'ids 1', 1, 1)")
    conn.execute("INSERT INTO decisions (trial_id, event, verdict, reviewer, at, group_id) "
                 "VALUES (1, 'decide', 'approve', 'cy', '2026-01-05T00:00:00.000Z', 1)")
    conn.execute("UPDATE trials SET decision = 'approve', reviewer = 'cy' WHERE id = 1")
    conn.execute("INSERT INTO models (id, kind, channel, model_order, ts_s, payload, options, "
                 "provenance, fit, software_version, created_at) VALUES (1, 'mimo', NULL, 2, "
                 "1.0, '{\"A\": [[1.0]]}', '{\"coupled\": false}', '{\"plant_hash\": "
                 "\"oldhash\"}', '{\"dx\": 97.5}', '0.1.0', '2026-01-06T00:00:00.000Z')")
    conn.execute("INSERT INTO validations (model_id, label, fit, trial_ids, created_at) VALUES "
                 "(1, 'holdout n', '{\"dx\": 96.0}', '[1]', '2026-01-06T00:00:01.000Z')")
    conn.close()


def _rows(conn, tables, columns_of=None) -> dict:
    """Every row of ``tables``, in the columns they have (or had in ``columns_of``)."""
    out = {}
    for t in tables:
        cols = (list(columns_of[t][0]) if columns_of else
                [c[1] for c in conn.execute(f"PRAGMA table_info('{t}')")])
        rows = conn.execute(f"SELECT {', '.join(cols)} FROM {t} ORDER BY 1").fetchall()
        out[t] = (tuple(cols), rows)
    return out


def test_a_schema_4_database_gains_the_record_of_exports_and_loses_nothing(tmp_path):
    path = tmp_path / "v4.db"
    _schema_4(path)
    with sqlite3.connect(path) as conn:
        before = _rows(conn, ("trials", "signals", "criteria", "decisions", "decision_groups",
                              "models", "validations"))
    with Store.open(path) as store:
        assert store.schema_version == SCHEMA_VERSION
        assert store.models.exports() == [] and store.models.latest_export("mimo") is None
        assert store.models.last_exports() == {}
        assert store.models.get(1)["fit"] == {"dx": 97.5}
        assert [v["fit"] for v in store.models.validations(1)] == [{"dx": 96.0}]
        assert store.decisions.current(1).reviewer == "cy"
        assert store.decisions.group(1).comment == "all good"
        rid = store.models.record_export(1, tmp_path / "m.json", "json", "dora", "lim-core export")
        record = store.models.latest_export("mimo")
        assert (record["id"], record["model_id"], record["who"], record["format"]) == (
            rid, 1, "dora", "json")
        assert record["path"] == str(tmp_path / "m.json")
        assert store.models.latest_export("simo") is None
    with sqlite3.connect(path) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert _rows(conn, before, before) == before  # every row of schema 4, as it was
        for sql in ("UPDATE exports SET who = 'eve'", "DELETE FROM exports",
                    "INSERT OR REPLACE INTO exports (id, model_id, path, format, who, via, at) "
                    "VALUES (1, 1, 'x', 'json', 'eve', 'x', 'now')"):
            with pytest.raises(sqlite3.IntegrityError, match="append-only"):
                conn.execute(sql)


def test_a_crash_inside_the_exports_migration_leaves_schema_4(tmp_path, monkeypatch):
    import lim.data.migrations as migrations

    path = tmp_path / "v4.db"
    _schema_4(path)

    def broken(db):
        migrations._v5_exports(db)
        raise RuntimeError("power cut")

    monkeypatch.setattr(migrations, "MIGRATIONS", (*MIGRATIONS[:4], broken))
    with pytest.raises(RuntimeError, match="power cut"):
        Store.open(path)
    with sqlite3.connect(path) as conn:
        assert conn.execute("PRAGMA user_version").fetchone()[0] == 4
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master")}
        assert "exports" not in tables
    monkeypatch.undo()
    with Store.open(path) as store:  # and it migrates the next time
        assert store.schema_version == SCHEMA_VERSION and store.models.exports() == []


def _schema_5(path):
    """A schema-5 database as lim wrote it before it kept the commit: the schema-4 rows, a
    campaign and an export record."""
    _schema_4(path)
    conn = sqlite3.connect(path, isolation_level=None)
    MIGRATIONS[4](sqlite_utils.Database(conn))
    conn.execute("PRAGMA user_version = 5")
    conn.execute("INSERT INTO campaigns (id, name, settings, plant_name, plant_hash, "
                 "software_version, created_at) VALUES (1, 'sweep', '{}', 'lng_carrier_1to24', "
                 "'oldhash', '0.1.0', '2026-01-01T00:00:00.000Z')")
    conn.execute("INSERT INTO exports (model_id, path, format, who, via, at, software_version) "
                 "VALUES (1, '/m.json', 'json', 'dora', 'lim-core export', "
                 "'2026-01-07T00:00:00.000Z', '0.1.0')")
    conn.execute("UPDATE trials SET software_version = '0.1.0' WHERE id = 1")
    conn.close()


def test_a_schema_5_database_gains_the_commit_unknown_for_its_rows(tmp_path, monkeypatch):
    path = tmp_path / "v5.db"
    _schema_5(path)
    tables = ("campaigns", "trials", "signals", "criteria", "decisions", "decision_groups",
              "models", "validations", "exports")
    with sqlite3.connect(path) as conn:
        before = _rows(conn, tables)
    monkeypatch.setattr(version, "commit", lambda: "c" * 40)
    with Store.open(path) as store:
        assert store.schema_version == SCHEMA_VERSION == 7
        old = store.trials.get(1)
        assert (old.software_version, old.software_commit) == ("0.1.0", None)  # not made up
        assert store.models.get(1)["software_commit"] is None
        assert store.models.exports()[0]["software_commit"] is None
        assert store.campaigns.get(1)["software_commit"] is None
    with sqlite3.connect(path) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert _rows(conn, tables, before) == before  # every row of schema 5, as it was
        for sql in ("UPDATE exports SET software_commit = 'x'", "DELETE FROM exports"):
            with pytest.raises(sqlite3.IntegrityError, match="append-only"):
                conn.execute(sql)
    with Store.open(path) as store:
        result, verdict = make_trial(5)
        (new,) = store.trials.add([result], [verdict], PLANT, PLANT_HASH).ids
        assert [(r["id"], r["software_commit"]) for r in store.trials.list()] == [
            (1, None), (new, "c" * 40)]  # a trial stored before the change reads apart
