"""SPEC section 8 for the store: kill -9, two processes, newer schema, corrupt and locked files.

Children are real processes (``python -c``) killed with SIGKILL, so nothing is flushed
or cleaned up on the way out: what survives is what SQLite made durable.
"""

from __future__ import annotations

import hashlib
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from test_store import PLANT, PLANT_HASH, make_trial

from lim.core.base.errors import BadInput
from lim.data import CorruptDatabase, DatabaseLocked, NewerSchema, NotADatabase, Store

HERE = Path(__file__).resolve().parent
N_TRIALS, BATCH = 120, 8

PRELUDE = f"""
import sys, time
sys.path.insert(0, {str(HERE)!r})
from test_store import make_trial, PLANT, PLANT_HASH
from lim.data import Store
"""

SWEEPER = PRELUDE + f"""
db = sys.argv[1]
pause_s = float(sys.argv[2]) if len(sys.argv) > 2 else 0.0
with Store.open(db) as store:
    for start in range(0, {N_TRIALS}, {BATCH}):
        pairs = [make_trial(s, duration_s=60.0) for s in range(start, start + {BATCH})]
        store.trials.add([p[0] for p in pairs], [p[1] for p in pairs], PLANT, PLANT_HASH)
        print(start, flush=True)
        time.sleep(pause_s)
"""


def run_child(code: str, *args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", code, *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def assert_complete(db: Path) -> int:
    """Every trial has its signals and both criteria; no key twice. Returns the count."""
    conn = sqlite3.connect(db)
    try:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        n = conn.execute("SELECT count(*) FROM trials").fetchone()[0]
        keys = conn.execute("SELECT count(DISTINCT key) FROM trials").fetchone()[0]
        orphans = conn.execute(
            "SELECT count(*) FROM trials t WHERE NOT EXISTS "
            "(SELECT 1 FROM signals s WHERE s.trial_id = t.id) OR "
            "(SELECT count(*) FROM criteria c WHERE c.trial_id = t.id) != 2").fetchone()[0]
        stray = conn.execute("SELECT count(*) FROM signals WHERE trial_id NOT IN "
                             "(SELECT id FROM trials)").fetchone()[0]
    finally:
        conn.close()
    assert keys == n and orphans == 0 and stray == 0
    return n


def digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_kill_9_during_inserts_then_rerun_completes_without_partial_or_duplicate(tmp_path):
    db = tmp_path / "lim.db"
    killed_at = []
    for lines, delay_s in ((1, 0.0), (3, 0.004), (6, 0.011)):
        child = run_child(SWEEPER, str(db))
        for _ in range(lines):
            assert child.stdout.readline(), child.stderr.read()
        time.sleep(delay_s)  # land inside the next batch's encode or transaction
        child.send_signal(signal.SIGKILL)
        child.wait()
        assert child.returncode == -signal.SIGKILL
        killed_at.append(assert_complete(db))
    assert 0 < killed_at[-1] < N_TRIALS and killed_at[-1] % BATCH == 0
    child = run_child(SWEEPER, str(db))
    out, err = child.communicate(timeout=120)
    assert child.returncode == 0, err
    assert assert_complete(db) == N_TRIALS


def test_a_decision_survives_kill_9_right_after_decide_returns(tmp_path):
    db = tmp_path / "lim.db"
    with Store.open(db) as store:
        pairs = [make_trial(s) for s in range(3)]
        store.trials.add([p[0] for p in pairs], [p[1] for p in pairs], PLANT, PLANT_HASH)
    code = PRELUDE + textwrap.dedent("""
    import os, signal
    store = Store.open(sys.argv[1])
    store.decisions.decide(1, "approve", "ann", comment="good")
    store.decisions.decide(2, "reject", "ann")
    store.decisions.undo(2, "ann")
    store.decisions.decide(3, "reject", "ann")
    os.kill(os.getpid(), signal.SIGKILL)
    """)
    child = run_child(code, str(db))
    _, err = child.communicate(timeout=60)
    assert child.returncode == -signal.SIGKILL, err
    with Store.open(db) as store:
        assert store.decisions.current(1).verdict == "approve"
        assert store.decisions.current(2) is None
        assert store.decisions.current(3).verdict == "reject"
        assert [e.event for e in store.decisions.history(2)] == ["decide", "undo"]
        assert [r["decision"] for r in store.trials.list()] == ["approve", None, "reject"]


def test_a_sweeping_and_a_deciding_process_work_side_by_side(tmp_path):
    db = tmp_path / "lim.db"
    done = tmp_path / "sweep.done"
    Store.open(db).close()
    reviewer = PRELUDE + textwrap.dedent("""
    import os
    db, done = sys.argv[1], sys.argv[2]
    n = early = 0
    with Store.open(db) as store:
        while True:
            tid = store.trials.next_pending()
            if tid is None:
                if os.path.exists(done) and store.trials.next_pending() is None:
                    break
                time.sleep(0.002)
                continue
            store.decisions.decide(tid, "approve" if tid % 3 else "reject", "rev")
            store.trials.list(limit=50)
            n += 1
            early += not os.path.exists(done)
    print(n, early)
    """)
    sweeper = SWEEPER + f"\nopen({str(done)!r}, 'w').close()\n"
    procs = [run_child(sweeper, str(db), "0.02"), run_child(reviewer, str(db), str(done))]
    results = [p.communicate(timeout=180) for p in procs]
    for p, (_, err) in zip(procs, results, strict=True):
        assert p.returncode == 0, err
        assert "locked" not in err
    decided, while_sweeping = map(int, results[1][0].split())
    assert decided == N_TRIALS and while_sweeping > 0
    assert assert_complete(db) == N_TRIALS
    with Store.open(db) as store:
        counts = store.trials.count_by_channel()["n"]
        assert counts["pending"] == 0
        assert counts["rejected"] == len([i for i in range(1, N_TRIALS + 1) if i % 3 == 0])


@pytest.mark.parametrize("journal", ["DELETE", "WAL"])
def test_a_newer_schema_is_refused_and_the_file_untouched(tmp_path, journal):
    db = tmp_path / "new.db"
    Store.open(db).close()
    conn = sqlite3.connect(db)
    conn.execute(f"PRAGMA journal_mode = {journal}")
    conn.execute("PRAGMA user_version = 999")
    conn.commit()
    conn.close()
    before, mtime = digest(db), db.stat().st_mtime_ns
    with pytest.raises(NewerSchema, match=r"new\.db.*schema version 999") as info:
        Store.open(db)
    assert isinstance(info.value, BadInput)  # CLI exit 2
    assert digest(db) == before and db.stat().st_mtime_ns == mtime
    conn = sqlite3.connect(db)
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == journal.lower()
    conn.close()


def test_files_that_are_not_sqlite_or_are_corrupt_get_a_clear_error(tmp_path):
    text = tmp_path / "notes.db"
    text.write_text("trial,t,n\n1,0,0.5\n")
    garbage = tmp_path / "garbage.db"
    garbage.write_bytes(os.urandom(8192))
    for path in (text, garbage):
        before = digest(path)
        with pytest.raises(NotADatabase, match=rf"{path.name}: not an SQLite database"):
            Store.open(path)
        assert digest(path) == before

    good = tmp_path / "good.db"
    with Store.open(good) as store:
        pairs = [make_trial(s) for s in range(30)]
        store.trials.add([p[0] for p in pairs], [p[1] for p in pairs], PLANT, PLANT_HASH)
    data = good.read_bytes()
    truncated = tmp_path / "truncated.db"
    truncated.write_bytes(data[: len(data) // 2])
    # SQLite reports the damage itself, on open or on the first read of a missing page
    with pytest.raises(CorruptDatabase, match=r"truncated\.db: the database is damaged"):
        with Store.open(truncated) as store:
            store.trials.list()
            [store.trials.get(r["id"]) for r in store.trials.list()]
    header = tmp_path / "header.db"
    header.write_bytes(b"\x00" * 16 + data[16:])
    with pytest.raises(NotADatabase, match=r"header\.db: not an SQLite database"):
        Store.open(header)
    scrambled = tmp_path / "scrambled.db"
    page = 4096
    scrambled.write_bytes(data[:page] + os.urandom(len(data) - page))
    with pytest.raises(NotADatabase, match=r"scrambled\.db"):
        with Store.open(scrambled) as store:
            store.trials.list()
            store.trials.get(30)


def test_a_locked_database_is_a_clear_error_after_the_busy_timeout(tmp_path):
    db = tmp_path / "lim.db"
    Store.open(db).close()
    holder = sqlite3.connect(db, isolation_level=None)
    holder.execute("BEGIN IMMEDIATE")
    try:
        with Store.open(db, busy_timeout_s=0.3) as store:
            start = time.perf_counter()
            with pytest.raises(DatabaseLocked, match=r"lim\.db: database is locked"):
                store.campaigns.create("c", {}, None, None)
            assert time.perf_counter() - start >= 0.25
            assert store.trials.list() == []  # readers are not blocked in WAL
    finally:
        holder.execute("ROLLBACK")
        holder.close()


# ------------------------------------------------------------------ checkpoints and WAL

WAL_WRITER = PRELUDE + """
import os, signal
db, n = sys.argv[1], int(sys.argv[2])
store = Store.open(db)
store.db.execute("PRAGMA wal_autocheckpoint = 0")   # keep every page in the WAL
for start in range(0, n, 50):
    pairs = [make_trial(s, duration_s=600.0) for s in range(start, min(n, start + 50))]
    store.trials.add([p[0] for p in pairs], [p[1] for p in pairs], PLANT, PLANT_HASH)
for tid in range(1, n + 1, 3):
    store.decisions.decide(tid, "approve", "ann")
print("written", flush=True)
os.kill(os.getpid(), signal.SIGKILL)                  # the WAL stays, never checkpointed
"""


def _db_with_live_wal(folder: Path, n: int) -> Path:
    db = folder / "lim.db"
    child = run_child(WAL_WRITER, str(db), str(n))
    out, err = child.communicate(timeout=120)
    assert child.returncode == -signal.SIGKILL and "written" in out, err
    assert Path(f"{db}-wal").stat().st_size > db.stat().st_size
    return db


def _assert_all_there(db: Path, n: int) -> None:
    with Store.open(db) as store:
        assert store.trials.count() == n
        assert store.trials.count_by_channel()["n"]["approved"] == len(range(1, n + 1, 3))
        store.trials.get(n)  # the last page written is readable
    assert assert_complete(db) == n


def test_a_checkpoint_cut_after_page_1_opens_and_loses_nothing(tmp_path):
    """Page 1 of the WAL copied into the main file, which has not grown yet: the header
    says more pages than the file holds. SQLite recovers this from the WAL."""
    db = _db_with_live_wal(tmp_path, 120)
    wal = Path(f"{db}-wal").read_bytes()
    page_size = int.from_bytes(wal[8:12], "big")
    frame, last_page1 = 32, None
    while frame + 24 + page_size <= len(wal):
        if int.from_bytes(wal[frame:frame + 4], "big") == 1:
            last_page1 = wal[frame + 24:frame + 24 + page_size]
        frame += 24 + page_size
    assert last_page1 is not None
    main = bytearray(db.read_bytes())
    header_pages = int.from_bytes(last_page1[28:32], "big")
    assert header_pages * page_size > len(main)  # the state the old size check refused
    main[:page_size] = last_page1
    db.write_bytes(bytes(main))
    _assert_all_there(db, 120)


CHECKPOINTER = """
import sqlite3, sys
conn = sqlite3.connect(sys.argv[1], isolation_level=None)
print("open", flush=True)
conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
print("done", flush=True)
"""


def test_kill_9_inside_checkpoints_never_leaves_a_database_lim_refuses(tmp_path):
    source = _db_with_live_wal(tmp_path, 150)
    main, wal = source.read_bytes(), Path(f"{source}-wal").read_bytes()

    def fresh(name: str) -> tuple[Path, subprocess.Popen]:
        folder = tmp_path / name
        folder.mkdir()
        db = folder / "lim.db"
        db.write_bytes(main)
        Path(f"{db}-wal").write_bytes(wal)
        child = run_child(CHECKPOINTER, str(db))
        assert child.stdout.readline().strip() == "open"
        return db, child

    _, child = fresh("timing")  # how long one whole checkpoint takes here
    start = time.perf_counter()
    assert child.stdout.readline().strip() == "done"
    span_s = time.perf_counter() - start
    child.wait()
    rng = __import__("random").Random(8)
    outcomes = []
    for attempt in range(20):
        db, child = fresh(f"try{attempt}")
        time.sleep(rng.uniform(0.0, 0.9 * span_s))
        child.send_signal(signal.SIGKILL)
        child.wait()
        outcomes.append(Path(f"{db}-wal").exists() and Path(f"{db}-wal").stat().st_size > 0)
        _assert_all_there(db, 150)
        with Store.open(db) as store:  # and it keeps working: a rerun completes its grid
            pairs = [make_trial(s, duration_s=60.0) for s in range(150, 160)]
            store.trials.add([p[0] for p in pairs], [p[1] for p in pairs], PLANT, PLANT_HASH)
        assert assert_complete(db) == 160
    print("killed before the end of the checkpoint:", sum(outcomes), "of", len(outcomes))
    assert any(outcomes), "no kill landed before the checkpoint finished"


@pytest.fixture
def small_disk(tmp_path):
    """A 4-MB tmpfs; skipped where this process may not mount one."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mnt)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def _fill(folder: Path) -> Path:
    filler = folder / "filler.bin"
    with open(filler, "wb") as f:  # not a database: a plain file to eat the free space
        try:
            while True:
                f.write(b"\0" * 65536)
                f.flush()
        except OSError:
            pass
    return filler


def test_a_full_disk_loses_no_decision_and_the_database_opens_again(small_disk):
    db = small_disk / "lim.db"
    with Store.open(db) as store:
        pairs = [make_trial(s) for s in range(10)]
        store.trials.add([p[0] for p in pairs], [p[1] for p in pairs], PLANT, PLANT_HASH)
        for tid in range(1, 11):
            store.decisions.decide(tid, "approve" if tid % 2 else "reject", "ann")
    lim = [sys.executable, "-m", "lim.core.cli.main"]
    sweep = [*lim, "sweep", "--db", str(db), "--channel", "delta", "--std", "2,5",
             "--period", "1,2", "--seeds", "25", "--duration", "100", "--batch-size", "8"]
    child = subprocess.Popen(sweep, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and child.poll() is None:
        with Store.open(db) as store:
            if store.trials.count() > 20:
                break
        time.sleep(0.05)
    filler = _fill(small_disk)
    _, err = child.communicate(timeout=120)
    assert child.returncode == 1, err
    assert len(err.strip().splitlines()) == 1 and "full" in err and "Traceback" not in err
    decide = subprocess.run([*lim, "decide", "3", "reject", "--reviewer", "bob", "--db",
                             str(db)], capture_output=True, text=True)
    assert decide.returncode in (0, 1) and "Traceback" not in decide.stderr
    bob = decide.returncode == 0
    filler.unlink()
    assert assert_complete_loose(db) > 10
    with Store.open(db) as store:
        assert [e.verdict for e in store.decisions.history(3)] == ["approve"] + (
            ["reject"] if bob else [])
        assert store.trials.count_by_channel()["n"]["approved"] == 5 - (1 if bob else 0)
    rerun = subprocess.run(sweep + ["--json"], capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    with Store.open(db) as store:
        assert store.trials.count(channel="delta") == 100


def assert_complete_loose(db: Path) -> int:
    """Integrity, and every trial whole (signals and criteria); criteria counts vary."""
    conn = sqlite3.connect(db)
    try:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        orphans = conn.execute("SELECT count(*) FROM trials t WHERE NOT EXISTS (SELECT 1 FROM "
                               "signals s WHERE s.trial_id = t.id)").fetchone()[0]
        assert orphans == 0
        return conn.execute("SELECT count(*) FROM trials").fetchone()[0]
    finally:
        conn.close()
