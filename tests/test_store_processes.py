"""Several processes on one database: no decision is ever lost (issue: store integrity).

The defect this guards against: a process that holds an SQLite connection and then opens and
closes the same file with a plain ``open()`` drops every POSIX lock it holds on it; the next
process to close thinks it is the last connection, checkpoints and deletes the live WAL, and
writes made afterwards diverge. Everything here runs in real processes.
"""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from lim.data import Store

HERE = Path(__file__).resolve().parent
LIM_CORE = [sys.executable, "-m", "lim.core.cli.main"]

PRELUDE = f"""
import sys, time, json
sys.path.insert(0, {str(HERE)!r})
from test_store import make_trial, PLANT, PLANT_HASH
from lim.data import Store
"""


def seed_db(db: Path, n: int) -> None:
    import test_store

    with Store.open(db) as store:
        pairs = [test_store.make_trial(s) for s in range(n)]
        store.trials.add([p[0] for p in pairs], [p[1] for p in pairs], test_store.PLANT,
                         test_store.PLANT_HASH)


def cli(*argv: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([*LIM_CORE, *argv], capture_output=True, text=True, timeout=timeout)


def integrity(db: Path) -> str:
    conn = sqlite3.connect(db)
    try:
        return conn.execute("PRAGMA integrity_check").fetchone()[0]
    finally:
        conn.close()


def decisions(db: Path) -> list[tuple]:
    conn = sqlite3.connect(db)
    try:
        return conn.execute("SELECT trial_id, event, verdict, reviewer FROM decisions "
                            "ORDER BY id").fetchall()
    finally:
        conn.close()


def test_a_second_store_closed_in_a_process_never_costs_a_decision(tmp_path):
    """The reported reproduction: s1 open, s2 opened and closed, another process lists."""
    db = tmp_path / "t.db"
    seed_db(db, 10)
    holder = PRELUDE + textwrap.dedent("""
    db = sys.argv[1]
    s1 = Store.open(db)
    s2 = Store.open(db)
    s2.close()                       # as the TUI's workers did
    print("ready", flush=True)
    sys.stdin.readline()             # another process lists the trials meanwhile
    for tid in range(1, 6):
        s1.decisions.decide(tid, "approve", "holder")
    print("decided", flush=True)
    sys.stdin.readline()             # another process decides meanwhile
    s1.decisions.decide(6, "reject", "holder")
    s1.close()
    print("closed", flush=True)
    """)
    child = subprocess.Popen([sys.executable, "-c", holder, str(db)], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "ready", child.stderr.read()
    listed = cli("trials", "--db", str(db), "--json")
    assert listed.returncode == 0, listed.stderr
    assert Path(f"{db}-wal").exists(), "the live WAL was deleted under a connection"
    child.stdin.write("go\n")
    child.stdin.flush()
    assert child.stdout.readline().strip() == "decided", child.stderr.read()
    other = cli("decide", "7", "approve", "--reviewer", "other", "--db", str(db))
    assert other.returncode == 0, other.stderr
    seen = json.loads(cli("trials", "--db", str(db), "--json").stdout)["trials"]
    assert [t["decision"] for t in seen[:7]] == ["approve"] * 5 + [None, "approve"]
    child.stdin.write("go\n")
    child.stdin.flush()
    assert child.stdout.readline().strip() == "closed", child.stderr.read()
    assert child.wait(timeout=30) == 0
    assert integrity(db) == "ok"
    got = decisions(db)
    assert sorted((t, v, r) for t, _, v, r in got) == sorted(
        [(i, "approve", "holder") for i in range(1, 6)] + [(6, "reject", "holder"),
                                                           (7, "approve", "other")])
    with Store.open(db) as store:
        assert [r["decision"] for r in store.trials.list()][:7] == ["approve"] * 5 + [
            "reject", "approve"]


def test_many_processes_deciding_reading_and_sweeping_keep_every_decision(tmp_path):
    """A process holding a connection opens and closes a second store, then keeps deciding
    while other processes list, decide and sweep on the same file."""
    db = tmp_path / "lim.db"
    seed_db(db, 60)
    stop = tmp_path / "stop"
    decider = PRELUDE + textwrap.dedent("""
    import os
    db, name, first, last, stop = sys.argv[1], sys.argv[2], int(sys.argv[3]), \\
        int(sys.argv[4]), sys.argv[5]
    store = Store.open(db)
    Store.open(db).close()           # a second owner in the same process, closed
    made = []
    k = 0
    while not os.path.exists(stop) or k < 2 * (last - first + 1):
        tid = first + k % (last - first + 1)
        verdict = "approve" if (k // (last - first + 1)) % 2 == 0 else "reject"
        e = store.decisions.decide(tid, verdict, name)
        made.append(e.id)
        k += 1
    store.close()
    print(json.dumps(made))
    """)
    lister = PRELUDE + textwrap.dedent("""
    import os
    db, stop = sys.argv[1], sys.argv[2]
    n = 0
    while not os.path.exists(stop):
        with Store.open(db) as store:
            store.trials.list(limit=100)
            store.trials.count_by_channel()
        n += 1
    print(n)
    """)
    procs = [
        subprocess.Popen([sys.executable, "-c", decider, str(db), "ann", "1", "20", str(stop)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True),
        subprocess.Popen([sys.executable, "-c", decider, str(db), "bob", "21", "40", str(stop)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True),
        subprocess.Popen([sys.executable, "-c", lister, str(db), str(stop)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True),
    ]
    cli_decided = []
    deadline = time.monotonic() + 4.0
    k = 0
    while time.monotonic() < deadline:
        tid = 41 + k % 20
        r = cli("decide", str(tid), "approve" if k % 2 == 0 else "reject",
                "--reviewer", "cli", "--db", str(db), "--json")
        assert r.returncode == 0, r.stderr
        cli_decided.append(tid)
        k += 1
    sweep = cli("sweep", "--db", str(db), "--channel", "delta", "--std", "2", "--period", "2",
                "--seeds", "4", "--duration", "20", timeout=120)
    assert sweep.returncode == 0, sweep.stderr
    stop.touch()
    outs = [p.communicate(timeout=120) for p in procs]
    for p, (_, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
    made = {name: json.loads(out) for name, (out, _) in zip(("ann", "bob"), outs[:2],
                                                            strict=False)}
    assert integrity(db) == "ok"
    got = decisions(db)
    by_reviewer = {}
    for _tid, _event, _verdict, reviewer in got:
        by_reviewer[reviewer] = by_reviewer.get(reviewer, 0) + 1
    assert by_reviewer == {"ann": len(made["ann"]), "bob": len(made["bob"]),
                           "cli": len(cli_decided)}
    conn = sqlite3.connect(db)
    try:
        ids = [r[0] for r in conn.execute("SELECT id FROM decisions")]
        assert len(ids) == len(set(ids))
        stored = {r[0] for r in conn.execute("SELECT id FROM decisions WHERE reviewer IN "
                                             "('ann', 'bob')")}
        assert stored == set(made["ann"]) | set(made["bob"])
        assert conn.execute("SELECT count(*) FROM trials WHERE channel = 'delta'"
                            ).fetchone()[0] == 4
    finally:
        conn.close()


APPROVER = PRELUDE + textwrap.dedent("""
import os
db, stop = sys.argv[1], sys.argv[2]
made = []
while not os.path.exists(db):
    time.sleep(0.05)
time.sleep(0.5)
with Store.open(db) as store:
    while not os.path.exists(stop):
        for r in store.trials.list(decision="pending", limit=50):
            e = store.decisions.decide(r["id"], "approve" if r["passed"] else "reject", "script")
            made.append(e.id)
        time.sleep(0.02)
print(json.dumps(made))
""")


def test_lim_tui_creates_sweeps_and_identifies_while_lim_core_works_on_the_file(tmp_path):
    """The TUI's whole path (new database, default campaign, a sweep, identification) with
    a deciding process and lim-core commands on the same file at the same time."""
    import asyncio

    db = tmp_path / "lim.db"
    stop = tmp_path / "stop"
    approver = subprocess.Popen([sys.executable, "-c", APPROVER, str(db), str(stop)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        asyncio.run(_tui_session(db, stop))
    finally:
        stop.touch()
    out, err = approver.communicate(timeout=60)
    assert approver.returncode == 0, err
    made = json.loads(out)
    assert integrity(db) == "ok"
    conn = sqlite3.connect(db)
    try:
        stored = {i for (i,) in conn.execute("SELECT id FROM decisions WHERE reviewer = "
                                             "'script'")}
        keys = conn.execute("SELECT count(*) - count(DISTINCT key) FROM trials").fetchone()[0]
        models = conn.execute("SELECT count(*) FROM models WHERE kind = 'simo'").fetchone()[0]
    finally:
        conn.close()
    assert stored == set(made) and len(made) > 50
    assert keys == 0 and models >= 1


async def _tui_session(db, stop):
    from lim.tui.app import LimApp
    from lim.tui.screens.identify_screen import IdentifyScreen
    from lim.tui.screens.sweep_screen import SweepScreen

    app = LimApp(db, reviewer="ann")
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        await pilot.press("y")  # create the database and run the default campaign
        for _ in range(600):
            await pilot.pause(0.05)
            if app.store is not None and app.store.trials.count() >= 105 and \
                    len(app.screen_stack) == 1:
                break
        assert app.store.trials.count() >= 105
        listed = cli("trials", "--db", str(db), "--json", "--limit", "5")
        assert listed.returncode == 0, listed.stderr
        await pilot.press("s")
        await pilot.pause()
        sweep = app.screen
        assert isinstance(sweep, SweepScreen)
        sweep.query_one("#sweep-channel").value = "delta"
        await pilot.pause()
        sweep.query_one("#sweep-std").value = "2"
        sweep.query_one("#sweep-periods").value = "1, 2"
        sweep.query_one("#sweep-seeds").value = "20"
        await pilot.press("ctrl+r")
        side = subprocess.Popen([*LIM_CORE, "sweep", "--db", str(db), "--channel", "n",
                                 "--std", "1", "--period", "10", "--seeds", "10",
                                 "--duration", "100"], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        for _ in range(1200):
            await pilot.pause(0.05)
            if not sweep.running:
                break
        assert not sweep.running
        assert "done" in str(sweep.query_one("#sweep-status").render())
        _, err = side.communicate(timeout=120)
        assert side.returncode == 0, err
        for _ in range(200):  # the script approves as trials appear
            await pilot.pause(0.05)
            if len(app.store.trials.approved("delta")) >= 10:
                break
        await pilot.press("i")
        await pilot.pause()
        ident = app.screen
        assert isinstance(ident, IdentifyScreen)
        ident.query_one("#ident-channel").value = "delta"
        await pilot.pause()
        await pilot.press("ctrl+r")
        for _ in range(600):
            await pilot.pause(0.05)
            if "delta" in ident.models:
                break
        assert "delta" in ident.models, str(ident.query_one("#ident-status").render())
        checked = cli("check", "--db", str(db), "--json")
        assert checked.returncode == 0, checked.stdout + checked.stderr
    stop.touch()
