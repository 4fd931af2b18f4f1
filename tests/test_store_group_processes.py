"""A bulk decision (one group of hundreds of decisions, one transaction) in one process while
another process decides single trials in a loop: every decision of both is stored exactly
once, the cache agrees with the history, integrity_check is ok. Real processes."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
import textwrap
from collections import Counter

from test_store_processes import LIM_CORE, PRELUDE, integrity, seed_db

from lim.data import Store
from lim.data.check import check_database


def test_bulk_decisions_beside_single_decisions_in_other_processes(tmp_path):
    db = tmp_path / "bulk.db"
    seed_db(db, 400)
    single = PRELUDE + textwrap.dedent("""
    db, stop = sys.argv[1], sys.argv[2]
    import os
    store = Store.open(db)
    made = []
    k = 0
    while not os.path.exists(stop) or k < 150:
        tid = 301 + k % 100 if k % 3 else 1 + (7 * k) % 300  # its own trials, and the bulk's
        e = store.decisions.decide(tid, "reject" if k % 2 else "approve", "single")
        made.append(e.id)
        if k == 0:
            print("ready", flush=True)
        k += 1
    store.close()
    print(json.dumps(made))
    """)
    stop = tmp_path / "stop"
    child = subprocess.Popen([sys.executable, "-c", single, str(db), str(stop)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "ready", child.stderr.read()
    groups = []
    for first, last, verdict in ((1, 300, "approve"), (50, 250, "reject"), (1, 120, "reject")):
        proc = subprocess.run([*LIM_CORE, "decide", f"{first}-{last}", verdict, "--reviewer",
                               "bulk", "--db", str(db), "--json"], capture_output=True,
                              text=True, timeout=120)
        assert proc.returncode == 0, proc.stderr
        groups.append(json.loads(proc.stdout)["group"])
    undo = subprocess.run([*LIM_CORE, "decide", "--group", str(groups[2]["id"]), "undo",
                           "--reviewer", "bulk", "--db", str(db), "--json"],
                          capture_output=True, text=True, timeout=120)
    assert undo.returncode == 0, undo.stderr
    undone = json.loads(undo.stdout)
    stop.touch()
    out, err = child.communicate(timeout=120)
    assert child.returncode == 0, err
    single_ids = json.loads(out)
    assert len(single_ids) >= 150

    assert integrity(db) == "ok"
    report = check_database(str(db), full=True)
    assert report.ok, report.findings()  # the cached decisions agree with the history
    conn = sqlite3.connect(db)
    try:
        rows = conn.execute("SELECT id, trial_id, event, reviewer, group_id FROM decisions "
                            "ORDER BY id").fetchall()
    finally:
        conn.close()
    ids = [r[0] for r in rows]
    assert len(ids) == len(set(ids))
    singles = [r for r in rows if r[3] == "single"]
    assert sorted(r[0] for r in singles) == sorted(single_ids)  # each exactly once
    assert all(r[4] is None for r in singles)
    per_group = Counter(r[4] for r in rows if r[3] == "bulk")
    assert [per_group[g["id"]] for g in groups] == [300, 201, 120]
    assert per_group[undone["group"]["id"]] == undone["undone"]
    assert undone["undone"] + undone["skipped"] == 120
    for g in groups:  # each group's trials exactly once in it
        trials = [r[1] for r in rows if r[4] == g["id"]]
        assert len(trials) == len(set(trials)) == g["count"]
    with Store.open(db) as store:
        assert store.decisions.group(groups[2]["id"]).undone_by == undone["group"]["id"]


def test_a_bulk_decision_killed_9_is_all_or_nothing(tmp_path):
    """kill -9 of lim-core decide at random moments: each group is whole or absent."""
    import os
    import random
    import signal
    import time

    db = tmp_path / "kill.db"
    seed_db(db, 1500)
    rng = random.Random(3)
    for attempt in range(6):
        proc = subprocess.Popen([*LIM_CORE, "decide", "1-1500", "reject" if attempt % 2 else
                                 "approve", "--reviewer", "bulk", "--db", str(db)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)
        time.sleep(rng.uniform(0.3, 2.5))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert integrity(db) == "ok"
    assert check_database(str(db)).ok
    conn = sqlite3.connect(db)
    try:
        groups = conn.execute("SELECT g.id, g.count, (SELECT count(*) FROM decisions d WHERE "
                              "d.group_id = g.id) FROM decision_groups g").fetchall()
        loose = conn.execute("SELECT count(*) FROM decisions WHERE group_id IS NULL"
                             ).fetchone()[0]
    finally:
        conn.close()
    assert loose == 0
    assert all(count == events == 1500 for _, count, events in groups), groups
