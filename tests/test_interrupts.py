"""Ctrl-C and SIGTERM stop ``lim-core sweep --workers 2`` at once: the parent exits within a
second or so on a quiet machine (the bound here, 5 s, leaves room for a loaded CI), its
worker processes killed by their process groups, the batches stored before kept whole."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time

import psutil
import pytest

BATCH = 8
SWEEP = ["sweep", "--channel", "delta", "--std", "2,4", "--period", "2,4", "--seeds", "2000",
         "--duration", "200", "--batch-size", str(BATCH), "--workers", "2"]


def _stored(db) -> int:
    if not db.exists():
        return 0
    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)
    try:
        return conn.execute("SELECT count(*) FROM trials").fetchone()[0]
    except sqlite3.OperationalError:  # the schema not written yet
        return 0
    finally:
        conn.close()


def _workers(pid: int) -> list[psutil.Process]:
    return [c for c in psutil.Process(pid).children(recursive=True)
            if "spawn" in " ".join(c.cmdline())]


def _alive(procs) -> list[int]:
    out = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                out.append(p.pid)
        except psutil.NoSuchProcess:
            pass
    return out


@pytest.mark.parametrize("how, code, word", [("ctrl-c", 130, "interrupted"),
                                             ("sigterm", 143, "terminated")])
def test_workers_2_stop_within_seconds_and_leave_no_worker(how, code, word, tmp_path):
    db = tmp_path / "s.db"
    # a session of its own: Ctrl-C is SIGINT to the terminal's foreground group, as here
    proc = subprocess.Popen([sys.executable, "-m", "lim.core.cli.main", *SWEEP, "--db",
                             str(db)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 180
        while _stored(db) == 0 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)  # the workers busy, batches already stored
        workers = _workers(proc.pid)
        assert proc.poll() is None and len(workers) == 2, proc.stderr
        t0 = time.perf_counter()
        if how == "ctrl-c":
            os.killpg(proc.pid, signal.SIGINT)
        else:
            proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        elapsed = time.perf_counter() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == code, err
    assert err.strip().splitlines() == [f"lim-core sweep: {word}"]
    assert elapsed < 5.0, f"{elapsed:.2f} s from the signal to the exit"
    time.sleep(0.3)
    assert _alive(workers) == []
    stored = _stored(db)
    assert stored > 0 and stored % BATCH == 0  # whole batches, one transaction each
    conn = sqlite3.connect(db)
    try:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    finally:
        conn.close()
