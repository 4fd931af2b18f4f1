"""lim-core check and backup, damaged records named by id, the append-only history."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from test_store import PLANT, PLANT_HASH, make_trial

from lim.core.cli.main import main
from lim.data import DamagedRecord, Store

HERE = Path(__file__).resolve().parent


@pytest.fixture
def db(tmp_path):
    path = tmp_path / "lim.db"
    with Store.open(path) as store:
        pairs = [make_trial(s) for s in range(8)]
        store.trials.add([p[0] for p in pairs], [p[1] for p in pairs], PLANT, PLANT_HASH)
        store.decisions.decide(1, "approve", "ann")
        store.models.save("simo", "n", 2, 1.0, {"A": [[1.0]]}, provenance={"x": 1})
    return path


def sql(db, statement, params=()):
    conn = sqlite3.connect(db, isolation_level=None)
    try:
        return conn.execute(statement, params).fetchall()
    finally:
        conn.close()


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_check_of_a_whole_database_is_ok(db, capsys):
    code, out, err = run(capsys, "check", "--full", "--db", str(db), "--json")
    assert code == 0, err
    doc = json.loads(out)
    assert doc["ok"] and doc["sqlite"] == ["ok"] and doc["counts"]["trials"] == 8
    assert doc["schema_version"] >= 2 and doc["findings"] == []


def test_a_flipped_byte_in_a_signal_blob_names_the_trial(db, capsys):
    blob = bytearray(sql(db, "SELECT dy FROM signals WHERE trial_id = 3")[0][0])
    blob[len(blob) // 2] ^= 0xFF
    sql(db, "UPDATE signals SET dy = ? WHERE trial_id = 3", (bytes(blob),))
    with Store.open(db) as store, pytest.raises(DamagedRecord, match=r"lim\.db: trial 3:"):
        store.trials.get(3)
    code, out, err = run(capsys, "check", "--full", "--db", str(db), "--json")
    assert code == 1 and len(err.splitlines()) == 1 and "trial 3" in err
    assert [d["id"] for d in json.loads(out)["damaged"]] == [3]
    code, out, err = run(capsys, "check", "--db", str(db))  # quick: SQLite sees no damage
    assert code == 0, err


def test_damaged_model_json_missing_signals_and_a_stale_cache_are_found(db, capsys):
    sql(db, "UPDATE models SET payload = '{\"A\": [[1.0' WHERE id = 1")
    sql(db, "DELETE FROM criteria WHERE trial_id = 5")
    sql(db, "DELETE FROM signals WHERE trial_id = 6")
    sql(db, "UPDATE trials SET decision = 'reject', reviewer = 'x' WHERE id = 2")
    with Store.open(db) as store, pytest.raises(DamagedRecord, match=r"model 1: its stored"):
        store.models.get(1)
    code, out, err = run(capsys, "validate", "1", "--db", str(db))
    assert code == 1 and "model 1" in err and "internal error" not in err
    code, out, _ = run(capsys, "check", "--full", "--db", str(db), "--json")
    doc = json.loads(out)
    assert code == 1 and not doc["ok"]
    assert doc["missing_screening"] == [5] and doc["missing_signals"] == [6]
    assert doc["decision_mismatch"] == [2]
    assert {(d["kind"], d["id"]) for d in doc["damaged"]} == {("model", 1)}


def test_check_of_a_file_sqlite_cannot_read_reports_it(tmp_path, capsys):
    bad = tmp_path / "bad.db"
    bad.write_bytes(b"not a database at all" * 100)
    code, out, err = run(capsys, "check", "--db", str(bad), "--json")
    assert code == 2 and "not an SQLite database" in err
    assert not Path(f"{bad}-wal").exists()
    code, _, err = run(capsys, "check", "--db", str(tmp_path / "none.db"))
    assert code == 2 and "no such database" in err and not (tmp_path / "none.db").exists()


def test_the_history_refuses_insert_or_replace(db):
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        sql(db, "INSERT OR REPLACE INTO decisions (id, trial_id, event, verdict, reviewer, at) "
                "VALUES (1, 1, 'decide', 'reject', 'mallory', 'now')")
    assert sql(db, "SELECT verdict, reviewer FROM decisions") == [("approve", "ann")]


WRITER = f"""
import sys
sys.path.insert(0, {str(HERE)!r})
from test_store import make_trial, PLANT, PLANT_HASH
from lim.data import Store
with Store.open(sys.argv[1]) as store:
    k = 100
    print("go", flush=True)
    while True:
        pairs = [make_trial(s) for s in range(k, k + 4)]
        store.trials.add([p[0] for p in pairs], [p[1] for p in pairs], PLANT, PLANT_HASH)
        store.decisions.decide(store.trials.list(limit=1, order_by="-id")[0]["id"], "approve", "w")
        k += 4
"""


def test_backup_is_consistent_while_another_process_writes(db, tmp_path, capsys):
    child = subprocess.Popen([sys.executable, "-c", textwrap.dedent(WRITER), str(db)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "go", child.stderr.read()
        time.sleep(0.3)
        out_path = tmp_path / "copy.db"
        code, out, err = run(capsys, "backup", "-o", str(out_path), "--db", str(db), "--json")
        assert code == 0, err
        time.sleep(0.2)
        code, _, err = run(capsys, "backup", "-o", str(out_path), "--db", str(db))
        assert code == 2 and "--force" in err  # never replaced without asking
    finally:
        child.kill()
        child.wait()
    assert json.loads(out)["path"] == str(out_path)
    assert sql(out_path, "PRAGMA integrity_check") == [("ok",)]
    n = sql(out_path, "SELECT count(*) FROM trials")[0][0]
    assert n > 8 and n < sql(db, "SELECT count(*) FROM trials")[0][0] + 1
    # every trial of the copy has its signals and every approval its trial
    assert sql(out_path, "SELECT count(*) FROM signals")[0][0] == n
    assert not Path(f"{out_path}-wal").exists()
    with Store.open(out_path) as copy:
        assert copy.trials.count() == n


def test_lim_tui_offers_the_check_when_the_database_is_damaged(tmp_path):
    import asyncio

    path = tmp_path / "lim.db"
    with Store.open(path) as store:
        pairs = [make_trial(s, duration_s=300.0) for s in range(40)]
        store.trials.add([p[0] for p in pairs], [p[1] for p in pairs], PLANT, PLANT_HASH)
    data = bytearray(path.read_bytes())
    page = int.from_bytes(data[16:18], "big")
    data[100:page] = b"\xff" * (page - 100)  # page 1 after its header: the schema table
    path.write_bytes(bytes(data))
    asyncio.run(_tui_check(path))


async def _tui_check(path):
    from lim.tui.app import LimApp
    from lim.tui.screens.error_screen import ErrorScreen

    app = LimApp(path, reviewer="ann")
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        assert isinstance(app.screen, ErrorScreen)
        assert app.screen.check_path == str(path)
        await pilot.press("c")
        for _ in range(50):
            await pilot.pause(0.05)
            text = str(app.screen.query_one("#error-check").render())
            if "checking" not in text:
                break
        assert "SQLite" in text or "damaged" in text or "cannot" in text, text
