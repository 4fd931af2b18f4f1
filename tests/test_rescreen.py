"""Re-screening (issue 12.5): stored trials screened again as a new screening version; old
verdicts kept, the current verdict the latest screening's, decisions never touched, and a
killed run leaves the old screening current."""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest

from lim.core.base.errors import BadInput
from lim.core.cli.main import main
from lim.core.plant import load_plant
from lim.core.screening.rescreen import rescreen_batches, rescreen_criteria, screen_again
from lim.core.screening.screen import load_criteria, screen_results
from lim.data import Store, TrialFilter
from lim.data.check import check_database
from lim.data.errors import DamagedRecord
from lim.data.rescreening import prepare_rescreen, run_rescreen

# dy and dpsi of the small delta trials fail their lower bounds by default; these pass them
LOOSE = ("[delta.dy]\nmin_abs = 0\nmax_abs = 1000\n[delta.dpsi]\nmin_abs = 0\nmax_abs = 1000\n"
         "oscillates = false\n")
STRICT = "[n.dx]\nmin_abs = 0\nmax_abs = 0.001\n"


@pytest.fixture(scope="module")
def sweep_db(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rescreen")
    db = folder / "sweep.db"
    for channel, std, period in (("delta", "2", "2,30"), ("n", "0.5", "10")):
        assert main(["sweep", "--channel", channel, "--std", std, "--period", period,
                     "--seeds", "4", "--duration", "20", "--db", str(db), "--json"]) == 0
    return db


@pytest.fixture
def db(sweep_db, tmp_path):
    path = tmp_path / "r.db"
    shutil.copy(sweep_db, path)
    return path


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def run_json(capsys, *argv):
    code = main([*argv, "--json"])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    return json.loads(cap.out)


def decisions_state(path):
    conn = sqlite3.connect(path)
    try:
        return (conn.execute("SELECT * FROM decisions ORDER BY id").fetchall(),
                conn.execute("SELECT id, decision, reviewer, decided_at FROM trials "
                             "ORDER BY id").fetchall())
    finally:
        conn.close()


def test_screen_again_is_the_sweeps_screening(db):
    config = load_criteria(None, load_plant(None).info())
    with Store.open(db) as store:
        ids = store.trials.ids()
        results = store.trials.results(ids)
        stored = [store.trials.get(i).verdict for i in ids]
    again = screen_again(results, config)
    assert again == screen_results(results, config)
    # the stored signals are float32: the same verdicts, values equal to float32 precision
    for new, old in zip(again, stored, strict=True):
        assert (new.passed, new.failed_names) == (old.passed, old.failed_names)
        assert [c.name for c in new.criteria] == [c.name for c in old.criteria]
        np.testing.assert_allclose([c.value for c in new.criteria],
                                   [c.value for c in old.criteria], rtol=1e-6)
    batches = list(rescreen_batches(lambda chunk: [results[ids.index(i)] for i in chunk], ids,
                                    config, batch_size=5))
    assert [len(b.trial_ids) for b in batches] == [5, 5, 2]
    assert [v for b in batches for v in b.verdicts] == again and batches[-1].done == 12


def test_a_criteria_file_of_another_plant_is_refused(tmp_path):
    ship = load_plant(None).info()
    for text, key in (("[v_cmd]\ncirculation_deg = 5\n", "v_cmd"),
                      ("[n.dz]\nmax_abs = 1\n", "n.dz")):
        with pytest.raises(BadInput, match="unknown key") as exc:
            rescreen_criteria(write(tmp_path, "other.toml", text), ship)
        assert (exc.value.source.file, exc.value.param) == (
            str(tmp_path / "other.toml"), key)


def test_rescreen_stores_a_new_version_and_never_touches_decisions(db, tmp_path, capsys):
    assert main(["decide", "1-3", "approve", "--reviewer", "ann", "--db", str(db)]) == 0
    assert main(["decide", "9", "reject", "--reviewer", "bob", "--comment", "odd", "--db",
                 str(db)]) == 0
    capsys.readouterr()
    before = decisions_state(db)
    with Store.open(db) as store:
        old = {r["id"]: r["passed"] for r in store.trials.list()}
    assert sum(old.values()) < 8  # most delta trials fail by default
    doc = run_json(capsys, "rescreen", "--criteria", write(tmp_path, "loose.toml", LOOSE),
                   "--channel", "delta", "--db", str(db))
    assert doc["trials"] == 8 and doc["screening"]["id"] == 1
    flipped = sorted(t for t in range(1, 9) if not old[t])
    assert doc["now_pass"] == flipped and doc["now_fail"] == []
    assert doc["changed"] == len(flipped) > 0
    assert decisions_state(db) == before  # every decision event and cache untouched
    with Store.open(db) as store:
        rows = {r["id"]: r for r in store.trials.list()}
        assert all(rows[t]["passed"] for t in range(1, 9))
        assert all(rows[t]["screening_id"] == 1 for t in range(1, 9))
        assert all(rows[t]["screening_id"] is None for t in range(9, 13))  # not in it
        assert store.trials.ids(TrialFilter(changed=True)) == flipped
        assert store.trials.ids(TrialFilter(changed=False, channel="delta")) == sorted(
            set(range(1, 9)) - set(flipped))
        trial = store.trials.get(flipped[0])
        assert trial.verdict.passed and trial.screening_id == 1
        assert {c.name for c in trial.verdict.criteria} >= {"max_abs_dy", "max_abs_dpsi"}
        history = store.screenings.history(flipped[0])
        assert [(h["screening_id"], h["passed"]) for h in history] == [(None, False),
                                                                       (1, True)]
    listed = run_json(capsys, "trials", "--changed", "--db", str(db))
    assert [t["id"] for t in listed["trials"]] == flipped
    assert listed["screening"]["id"] == 1

    # a second screening back to the defaults' limits for n: the latest one is current
    doc = run_json(capsys, "rescreen", "--criteria", write(tmp_path, "strict.toml", STRICT),
                   "--db", str(db), "--description", "dx tighter")
    assert doc["screening"]["id"] == 2 and doc["trials"] == 12
    with Store.open(db) as store:
        n_trials = store.trials.list(channel="n")
        assert all(not r["passed"] and "max_abs_dx" in r["failed"] for r in n_trials)
        # delta trials: the defaults again (strict.toml changes n only): back to failing
        assert store.trials.ids(TrialFilter(changed=True, channel="delta")) == flipped
        assert [s["description"] for s in store.screenings.list()] == [
            f"{tmp_path / 'loose.toml'} on channel=delta", "dx tighter"]
        assert len(store.screenings.history(flipped[0])) == 3  # nothing overwritten
    assert decisions_state(db) == before
    assert check_database(str(db), full=True).ok


def test_an_unfinished_screening_is_never_current(db):
    config = load_criteria(None, load_plant(None).info())
    with Store.open(db) as store:
        ids = store.trials.ids()
        pending = store.screenings.begin(config.document, "half", config.source)
        verdicts = screen_again(store.trials.results(ids[:5]), config)
        store.screenings.add_verdicts(pending, list(zip(ids[:5], verdicts, strict=True)))
        assert store.screenings.current() is None
        assert all(r["screening_id"] is None for r in store.trials.list())
        assert _stored_rows(db) == (0, 0)  # staged outside the file: another reader sees none
        other = sqlite3.connect(db, timeout=0, isolation_level=None)
        try:  # and staging holds no write lock: another process writes meanwhile
            other.execute("BEGIN IMMEDIATE")
            other.execute("ROLLBACK")
        finally:
            other.close()
        with pytest.raises(BadInput, match="twice"):
            store.screenings.add_verdicts(pending, [(ids[0], verdicts[0])])
        done = store.screenings.complete(pending)
        assert done == {"id": 1, "trials": 5, "changed": 0} and _stored_rows(db) == (1, 5)
        with pytest.raises(BadInput, match="already complete"):
            store.screenings.add_verdicts(pending, [(ids[6], verdicts[0])])
    conn = sqlite3.connect(db)
    try:
        for sql in ("UPDATE screening_verdicts SET passed = 1", "DELETE FROM screenings",
                    "UPDATE screenings SET criteria = '{}'",
                    "UPDATE screenings SET completed_at = 'x'"):
            with pytest.raises(sqlite3.IntegrityError, match="append-only"):
                conn.execute(sql)
    finally:
        conn.close()


def _stored_rows(path) -> tuple[int, int]:
    """(screenings, screening verdicts) in the file, as another process sees them."""
    conn = sqlite3.connect(path, timeout=10)
    try:
        return (conn.execute("SELECT count(*) FROM screenings").fetchone()[0],
                conn.execute("SELECT count(*) FROM screening_verdicts").fetchone()[0])
    finally:
        conn.close()


def test_a_damaged_trial_met_half_way_stores_nothing(db, tmp_path, capsys):
    """A trial in the middle of the selection whose signals are damaged: rescreen fails with
    1 naming it, after screening the batches before it, and the file holds no new
    screening, no verdict and the trials' verdicts as they were; the TUI's library call too."""
    with Store.open(db) as store:
        ids = store.trials.ids()
    middle = ids[len(ids) // 2]
    conn = sqlite3.connect(db)
    blob = bytearray(conn.execute("SELECT dy FROM signals WHERE trial_id = ?",
                                  (middle,)).fetchone()[0])
    blob[len(blob) // 2] ^= 0xFF
    conn.execute("UPDATE signals SET dy = ? WHERE trial_id = ?", (bytes(blob), middle))
    conn.commit()
    conn.close()
    before = _stored_rows(db), trial_verdicts(db)
    loose = write(tmp_path, "loose.toml", LOOSE)
    code = main(["rescreen", "--criteria", loose, "--batch-size", "2", "--db", str(db)])
    err = capsys.readouterr().err
    assert code == 1 and f"trial {middle}" in err and len(err.splitlines()) == 1, err
    assert (_stored_rows(db), trial_verdicts(db)) == before
    with Store.open(db) as store:
        job = prepare_rescreen(store, loose)
        with pytest.raises(DamagedRecord):
            run_rescreen(store, job, batch_size=2)
        assert store.screenings.current() is None
    assert (_stored_rows(db), trial_verdicts(db)) == before


def _count_unfinished(path) -> int:
    conn = sqlite3.connect(path, timeout=10)
    try:
        return conn.execute("SELECT count(*) FROM screenings WHERE completed_at IS "
                            "NULL").fetchone()[0]
    finally:
        conn.close()


def trial_verdicts(path) -> list[tuple]:
    conn = sqlite3.connect(path, timeout=10)
    try:
        return conn.execute("SELECT id, passed, failed_criteria, screening_id, changed FROM "
                            "trials ORDER BY id").fetchall()
    finally:
        conn.close()


def test_kill_9_leaves_the_old_screening_or_a_complete_new_one(tmp_path):
    """Real processes: rescreen (batches of 3) killed while its batches are being screened,
    and at random moments; every time the old screening stays current or the new one is
    complete; then a rerun completes."""
    db = tmp_path / "k.db"
    assert main(["sweep", "--channel", "delta", "--std", "2", "--period", "2,30", "--seeds",
                 "40", "--duration", "20", "--db", str(db)]) == 0
    loose = write(tmp_path, "loose.toml", LOOSE)
    argv = [sys.executable, "-m", "lim.core.cli.main", "rescreen", "--criteria", loose,
            "--batch-size", "3", "--db", str(db)]
    rng = random.Random(7)
    mid_run = 0
    # the batches are staged outside the file, so kill at moments spread over a whole run
    shutil.copy(db, tmp_path / "timed.db")
    started = time.monotonic()
    subprocess.run([*argv[:-1], str(tmp_path / "timed.db")], check=True, timeout=120,
                   capture_output=True)
    whole_s = time.monotonic() - started
    for attempt in range(4):
        with Store.open(db) as store:
            before = store.screenings.current()
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                start_new_session=True)
        time.sleep(whole_s * ((0.5, 0.7, 0.85)[attempt] if attempt < 3
                              else rng.uniform(0.3, 1.2)))
        running = proc.poll() is None
        mid_run += running and attempt < 3
        if running:  # a random moment may fall after the run completed (then it is whole)
            os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        with Store.open(db) as store:
            current = store.screenings.current()
            rows = store.trials.list()
        carried = {r["screening_id"] for r in rows}
        if current == before:   # the old screening stays current, untouched
            assert carried == {None if before is None else before["id"]}
        else:                   # or the new one, complete: every trial carries it
            assert carried == {current["id"]} and current["trials"] == len(rows) == 80
        assert check_database(str(db)).ok
        assert _count_unfinished(db) == 0  # a killed run leaves no row behind
    assert mid_run >= 2  # the kills did land inside the runs
    rerun = subprocess.run([*argv, "--json"], capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    done = json.loads(rerun.stdout)
    with Store.open(db) as store:
        assert store.screenings.current()["id"] == done["screening"]["id"]
        assert {r["screening_id"] for r in store.trials.list()} == {done["screening"]["id"]}
        assert all(r["passed"] for r in store.trials.list())
