"""The stored-trial commands: sweep (resumable), trials, decide, import — through the CLI."""

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest

from lim.core.cli.main import main

SMALL = ["--channel", "delta", "--std", "2", "--period", "2,30", "--seeds", "3",
         "--duration", "20"]


def run(capsys, *argv):
    code = main(list(argv))
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def run_json(capsys, *argv):
    code, out, err = run(capsys, *argv, "--json")
    assert code == 0, err
    return json.loads(out)


def test_sweep_stores_screens_and_resumes(tmp_path, capsys):
    db = str(tmp_path / "s.db")
    doc = run_json(capsys, "sweep", *SMALL, "--db", db)
    assert doc["simulated"] == 6 and doc["skipped"] == 0
    assert {(c["std"], c["period_s"]) for c in doc["cells"]} == {(2.0, 2.0), (2.0, 30.0)}
    assert all(c["trials"] == 3 and 0 <= c["accepted"] <= 3 for c in doc["cells"])
    again = run_json(capsys, "sweep", *SMALL, "--db", db)
    assert again["simulated"] == 0 and again["skipped"] == 6
    assert again["cells"] == doc["cells"]
    n = sqlite3.connect(db).execute("SELECT count(*) FROM trials").fetchone()[0]
    assert n == 6


def test_sweep_in_worker_processes_matches_in_process(tmp_path, capsys, monkeypatch):
    from lim.core.base import version

    a = run_json(capsys, "sweep", *SMALL, "--db", str(tmp_path / "a.db"))
    # the workers import lim afresh: were they to stamp the trials, they would stamp the
    # checkout's commit, not the one this process runs as
    monkeypatch.setattr(version, "commit", lambda: "f" * 40)
    b = run_json(capsys, "sweep", *SMALL, "--db", str(tmp_path / "b.db"), "--workers", "2",
                 "--batch-size", "2")
    assert a["cells"] == b["cells"]
    sig = "SELECT key, dy FROM signals JOIN trials ON trials.id = trial_id ORDER BY key"
    blobs_a = sqlite3.connect(tmp_path / "a.db").execute(sig).fetchall()
    blobs_b = sqlite3.connect(tmp_path / "b.db").execute(sig).fetchall()
    assert blobs_a == blobs_b  # same seed, same trial, bit for bit, wherever it ran
    stamped = sqlite3.connect(tmp_path / "b.db").execute(
        "SELECT DISTINCT software_commit FROM trials").fetchall()
    assert stamped == [("f" * 40,)]  # the parent's commit, on every trial


def test_trials_decide_and_undo(tmp_path, capsys):
    db = str(tmp_path / "d.db")
    run_json(capsys, "sweep", *SMALL, "--db", db)
    trials = run_json(capsys, "trials", "--db", db)["trials"]
    assert len(trials) == 6 and all(t["decision"] is None for t in trials)
    tid = trials[0]["id"]
    doc = run_json(capsys, "decide", str(tid), "approve", "--reviewer", "anna",
                   "--comment", "clean", "--db", db)
    assert doc == {"trial_id": tid, "decision": "approve", "reviewer": "anna",
                   "decided_by": "anna"}
    run_json(capsys, "decide", str(tid), "reject", "--reviewer", "anna", "--db", db)
    undo = run_json(capsys, "decide", str(tid), "undo", "--reviewer", "anna", "--db", db)
    assert undo["decision"] == "approve"
    assert undo["undone"]["verdict"] == "reject" and undo["undone"]["reviewer"] == "anna"
    approved = run_json(capsys, "trials", "--decision", "approve", "--db", db)["trials"]
    assert [t["id"] for t in approved] == [tid]
    # another reviewer's standing decision is never taken back by a plain undo
    run_json(capsys, "decide", str(tid), "reject", "--reviewer", "bob", "--db", db)
    assert main(["decide", str(tid), "undo", "--reviewer", "anna", "--db", db]) == 2
    err = capsys.readouterr().err
    assert "reject by bob" in err and "--event" in err and len(err.splitlines()) == 1
    event = sqlite3.connect(db).execute("SELECT max(id) FROM decisions").fetchone()[0]
    named = run_json(capsys, "decide", str(tid), "undo", "--reviewer", "anna", "--event",
                     str(event), "--db", db)
    assert named["undone"] == {"event_id": event, "verdict": "reject", "reviewer": "bob",
                               "at": named["undone"]["at"]}
    assert named["decision"] == "approve" and named["decided_by"] == "anna"
    history = sqlite3.connect(db).execute(
        "SELECT event, verdict, reviewer FROM decisions WHERE trial_id = ? ORDER BY id",
        (tid,)).fetchall()
    assert history == [("decide", "approve", "anna"), ("decide", "reject", "anna"),
                       ("undo", None, "anna"), ("decide", "reject", "bob"),
                       ("undo", None, "anna")]


@pytest.mark.parametrize("argv, needle", [
    (["sweep", "--channel", "x", "--std", "1", "--period", "2", "--seeds", "1"], "--channel"),
    (["sweep", "--channel", "n", "--std", "-1", "--period", "2", "--seeds", "1"], "--std"),
    (["sweep", "--channel", "n", "--std", "1", "--period", "0.01", "--seeds", "1"], "--period"),
    (["sweep", "--channel", "n", "--std", "1", "--period", "2", "--seeds", "0"], "--seeds"),
    (["decide", "99", "approve"], "99"),
    (["decide", "1", "maybe"], "VERDICT"),
    (["trials", "--db", "/nonexistent/dir/x.db"], "x.db"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, needle):
    db = tmp_path / "bad.db"
    run_json(capsys, "sweep", *SMALL, "--db", str(db))
    try:
        code = main([*argv, "--db", str(db)] if "--db" not in argv else argv)
    except SystemExit as exc:  # argparse's own usage errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err


def _csv(path, rows, header="trial,t,n,delta,x,y,psi"):
    path.write_text(header + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    return path


def _measured_rows(k=300, dt=0.1):
    t = np.arange(k) * dt
    delta = 2.0 * np.sign(np.sin(2 * np.pi * t / 10.0))
    psi = np.cumsum(0.03 * delta) * dt
    x = np.cumsum(1.1 * np.cos(np.radians(psi))) * dt
    y = np.cumsum(1.1 * np.sin(np.radians(psi))) * dt
    return [("m1", f"{a:.3f}", 7, f"{d:g}", f"{b:.6f}", f"{c:.6f}", f"{e:.6f}")
            for a, d, b, c, e in zip(t, delta, x, y, psi, strict=True)]


def test_import_measured_csv_then_screened_and_listed(tmp_path, capsys):
    db = str(tmp_path / "m.db")
    path = _csv(tmp_path / "trial.csv", _measured_rows())
    doc = run_json(capsys, "import", str(path), "--db", db)
    assert len(doc["trial_ids"]) == 1 and doc["imported"] == 1
    rows = run_json(capsys, "trials", "--db", db)["trials"]
    assert rows[0]["source"] == "measured" and rows[0]["channel"] == "delta"
    assert run_json(capsys, "import", str(path), "--db", db)["already_stored"] == 1


def test_import_bad_csv_names_line_and_column_and_stores_nothing(tmp_path, capsys):
    db = tmp_path / "m.db"
    run_json(capsys, "sweep", *SMALL, "--db", str(db))
    before = sqlite3.connect(db).execute("SELECT count(*) FROM trials").fetchone()[0]
    rows = _measured_rows()
    rows[40] = rows[40][:4] + ("nan",) + rows[40][5:]
    path = _csv(tmp_path / "bad.csv", rows)
    code, out, err = run(capsys, "import", str(path), "--db", str(db))
    assert code == 2 and "bad.csv:42" in err and "x" in err and len(err.strip().splitlines()) == 1
    after = sqlite3.connect(db).execute("SELECT count(*) FROM trials").fetchone()[0]
    assert after == before


TOTAL = 300


def test_sweep_killed_then_rerun_completes_without_duplicates(tmp_path):
    db = str(tmp_path / "k.db")
    argv = [sys.executable, "-m", "lim.core.cli.main", "sweep", "--channel", "n", "--std", "1",
            "--period", "10,20", "--seeds", "150", "--duration", "200", "--batch-size", "4",
            "--db", db, "--json"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ})
    deadline = time.time() + 60
    while time.time() < deadline:
        time.sleep(0.02)
        try:
            n = sqlite3.connect(db, timeout=5).execute("SELECT count(*) FROM trials").fetchone()
        except sqlite3.OperationalError:
            continue
        if n and 0 < n[0] < TOTAL:
            break
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    con = sqlite3.connect(db)
    partial = con.execute("SELECT count(*) FROM trials").fetchone()[0]
    assert partial < TOTAL, "the sweep finished before it could be killed"
    orphans = con.execute("SELECT count(*) FROM trials t LEFT JOIN signals s ON s.trial_id = t.id "
                          "WHERE s.trial_id IS NULL").fetchone()[0]
    assert orphans == 0
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout)
    assert doc["skipped"] == partial and doc["simulated"] == TOTAL - partial
    assert con.execute("SELECT count(*), count(DISTINCT key) FROM trials").fetchone() == (TOTAL,
                                                                                          TOTAL)


def test_sweep_on_a_dask_cluster_stores_the_same_trials(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    local = run_json(capsys, "sweep", *SMALL, "--db", str(tmp_path / "local.db"))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        remote = run_json(capsys, "sweep", *SMALL, "--db", str(tmp_path / "dask.db"),
                          "--scheduler", cluster.scheduler_address, "--batch-size", "2")
    assert remote["cells"] == local["cells"] and remote["simulated"] == 6
    sig = "SELECT key, dy FROM signals JOIN trials ON trials.id = trial_id ORDER BY key"
    assert (sqlite3.connect(tmp_path / "local.db").execute(sig).fetchall()
            == sqlite3.connect(tmp_path / "dask.db").execute(sig).fetchall())


def test_sweep_to_an_unreachable_scheduler_is_bad_input(tmp_path, capsys):
    code, _, err = run(capsys, "sweep", *SMALL, "--db", str(tmp_path / "x.db"),
                       "--scheduler", "tcp://127.0.0.1:9")
    assert code == 2 and "--scheduler" in err and len(err.strip().splitlines()) == 1
