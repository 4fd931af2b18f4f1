"""Soak test of the store: several processes and the TUI on one database for a while.

Four processes work for ``--seconds`` (default 60): one sweeps (the real sweep path, in
small batches), one decides in a tight loop (a script: approve, reject, now and then undo
its own), one decides every 50 ms (an analyst's pace, to measure what a person waits behind
the script), one lists and identifies; meanwhile this process drives ``lim-tui`` through
Textual's pilot, reviewing trials (a / r + comment / j). Then it counts:

- decisions made (every event a process was told is recorded) vs stored, per reviewer;
- duplicates: trials stored twice (same key), events stored twice;
- errors other than a reported busy timeout (must be 0);
- ``PRAGMA integrity_check``, and whether the WAL and SHM files were present every time
  they were looked at while connections were open;
- decision commit latency under that load (median, p95, max), per deciding process.

Run: ``python bench/soak.py --json`` (about 75 s with the default 60-s soak). The suite
runs it for a few seconds (tests/test_store_soak.py).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

SWEEPER = """
import os, sys, time
from lim.core.study.sweep import SweepGrid, run_sweep
from lim.data import Store
db, stop = sys.argv[1], sys.argv[2]
errors, stored, block = [], 0, 0
with Store.open(db) as store:
    open(stop + ".sweeper.ready", "w").close()
    while not os.path.exists(stop):
        grid = SweepGrid("delta", (2.0, 5.0), (1.0, 2.0), 4, 20.0, first_seed=100 * block)
        try:
            report = run_sweep(grid.specs(), store, batch_size=4)
            stored += report.simulated
        except Exception as exc:
            errors.append(f"{type(exc).__name__}: {exc}")
        block += 1
        time.sleep(0.05)
import json
print(json.dumps({"stored": stored, "errors": errors}))
"""

DECIDER = """
import json, os, sys, time
from lim.data import DatabaseLocked, Store
db, stop, name, pause_s = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
reserved = int(sys.argv[6])  # trials 1..reserved are the TUI's to review
made, latency_ms, errors, busy, k = [], [], [], 0, 0
if sys.argv[5] == "sqlite":  # the peer: SQLite's own busy handler (backs off to 100 ms)
    Store._begin_immediate = lambda self: self._conn.execute("BEGIN IMMEDIATE")
with Store.open(db) as store:
    open(stop + "." + name + ".ready", "w").close()
    while not os.path.exists(stop):
        rows = [r for r in store.trials.list(decision="pending", limit=20, offset=reserved)] \
            or store.trials.list(limit=20, offset=reserved)
        if not rows:
            time.sleep(0.01)
            continue
        tid = rows[k % len(rows)]["id"]
        try:
            t0 = time.perf_counter()
            if k % 7 == 6 and store.decisions.current(tid) and \\
                    store.decisions.current(tid).reviewer == name:
                e = store.decisions.undo(tid, name, own=True)
            else:
                e = store.decisions.decide(tid, "approve" if k % 3 else "reject", name,
                                           comment=f"soak {k}")
            latency_ms.append((time.perf_counter() - t0) * 1e3)
            made.append(e.id)
        except DatabaseLocked:
            busy += 1
        except Exception as exc:
            if "no standing decision" not in str(exc) and "not yours" not in str(exc):
                errors.append(f"{type(exc).__name__}: {exc}")
        k += 1
        time.sleep(pause_s)
print(json.dumps({"made": made, "latency_ms": latency_ms, "errors": errors, "busy": busy}))
"""

LISTER = """
import json, os, sys, time
from lim.data import DatabaseLocked, Store
from lim.core.pipeline.workflow import identify_channel
db, stop = sys.argv[1], sys.argv[2]
lists = idents = busy = 0
errors = []
last = 0.0
with Store.open(db) as store:
    open(stop + ".lister.ready", "w").close()
    while not os.path.exists(stop):
        try:
            store.trials.list(limit=500)
            store.trials.count_by_channel()
            lists += 1
            if time.monotonic() - last > 2.0 and len(store.trials.approved("delta")) >= 6:
                last = time.monotonic()
                identify_channel(store, "delta", order=2, horizon=5, ts_s=1.0,
                                 not_excited=["dx"])
                idents += 1
        except DatabaseLocked:
            busy += 1
        except Exception as exc:
            errors.append(f"{type(exc).__name__}: {exc}")
        time.sleep(0.01)
print(json.dumps({"lists": lists, "identifications": idents, "errors": errors,
                  "busy": busy}))
"""


def _percentile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    return float(sorted(values)[min(len(values) - 1, int(q * len(values)))])


async def _review(db: Path, seconds: float, stop: Path, watch) -> dict:
    """Drive lim-tui: review trials for ``seconds``, deciding each one shown."""
    from lim.tui.app import LimApp
    from lim.tui.screens.modals import CommentScreen, ConfirmScreen
    from lim.tui.screens.review_screen import ReviewScreen

    app = LimApp(db, reviewer="tui")
    presses = 0
    latency_ms: list[float] = []
    commit_ms: list[float] = []
    lock_ms: list[float] = []
    async with app.run_test(size=(120, 40)) as pilot:
        await pilot.pause()
        decide = app.store.decisions.decide

        def timed(*args, **kw):  # the commit itself, apart from the redraw that follows
            t0 = time.perf_counter()
            try:
                return decide(*args, **kw)
            finally:
                commit_ms.append((time.perf_counter() - t0) * 1e3)

        app.store.decisions.decide = timed
        begin = app.store._begin_immediate

        def timed_begin():
            t0 = time.perf_counter()
            try:
                return begin()
            finally:
                lock_ms.append((time.perf_counter() - t0) * 1e3)

        app.store._begin_immediate = timed_begin
        watcher = asyncio.ensure_future(watch())  # from here on a connection is open
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if not isinstance(app.screen, ReviewScreen):
                await pilot.press("j")
                await pilot.pause(0.05)
                continue
            before = len(app._session_decisions)
            t0 = time.perf_counter()
            await pilot.press("a" if presses % 2 == 0 else "r")
            await pilot.pause()
            if isinstance(app.screen, ConfirmScreen):
                await pilot.press("y")
                await pilot.pause()
            if isinstance(app.screen, CommentScreen):
                await pilot.press("s", "o", "a", "k", "enter")
                await pilot.pause()
            if len(app._session_decisions) > before:
                latency_ms.append((time.perf_counter() - t0) * 1e3)
            presses += 1
        stop.touch()
        await watcher
        made = [event_id for _, event_id in app._session_decisions]
    return {"made": made, "key_to_screen_ms": latency_ms, "commit_ms": commit_ms,
            "lock_wait_ms": lock_ms}


RESERVED = 40
"""Trials 1..RESERVED are stored before the soak and left to the TUI to review."""

READY = ("sweeper", "script", "analyst", "lister")
"""Processes that signal, by a file beside the stop file, that their store is open."""


def run_soak(folder: Path, seconds: float, handler: str = "lim") -> dict:
    """Run the soak in ``folder`` for ``seconds``; returns the counts (see the module doc).

    ``handler`` is ``"lim"`` (the store's jittered polling) or ``"sqlite"`` (SQLite's busy
    handler in the deciding processes: the peer it is measured against).
    """
    db = folder / "soak.db"
    stop = folder / "stop"
    from lim.core.study.sweep import SweepGrid, run_sweep
    from lim.data import Store

    # the TUI's own trials to review (the scripts decide only later ones: with these shared,
    # a tight-loop script left the TUI nothing pending on a loaded machine)
    seeded = SweepGrid("delta", (2.0,), (1.0, 2.0), RESERVED // 2, 20.0, first_seed=10**6)
    with Store.open(db) as store:
        run_sweep(seeded.specs(), store)
    env = dict(os.environ)
    procs = {
        "sweeper": subprocess.Popen([sys.executable, "-c", textwrap.dedent(SWEEPER), str(db),
                                     str(stop)], stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True, env=env),
        "decider": subprocess.Popen([sys.executable, "-c", textwrap.dedent(DECIDER), str(db),
                                     str(stop), "script", "0", handler, str(RESERVED)],
                                    stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True, env=env),
        "analyst": subprocess.Popen([sys.executable, "-c", textwrap.dedent(DECIDER), str(db),
                                     str(stop), "analyst", "0.05", handler, str(RESERVED)],
                                    stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True, env=env),
        "lister": subprocess.Popen([sys.executable, "-c", textwrap.dedent(LISTER), str(db),
                                    str(stop)], stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True, env=env),
    }
    wal_seen = []

    async def watch():
        while not stop.exists():
            wal_seen.append(Path(f"{db}-wal").exists() and Path(f"{db}-shm").exists())
            await asyncio.sleep(0.25)

    async def main() -> dict:
        try:
            # the clock starts once every process has its store open (imports take seconds
            # on a loaded machine: a 6-s soak could end before the lister had begun)
            deadline = time.monotonic() + 120.0
            while not all(Path(f"{stop}.{n}.ready").exists() for n in READY) \
                    and time.monotonic() < deadline \
                    and all(p.poll() is None for p in procs.values()):
                await asyncio.sleep(0.05)
            return await _review(db, seconds, stop, watch)
        finally:
            stop.touch()

    start = time.perf_counter()
    tui = asyncio.run(main())
    results = {}
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=120)
        if proc.returncode != 0:
            results[name] = {"errors": [f"exit {proc.returncode}: {err.strip()[-500:]}"]}
        else:
            results[name] = json.loads(out.strip().splitlines()[-1])
    elapsed = time.perf_counter() - start
    conn = sqlite3.connect(db)
    try:
        integrity = conn.execute("PRAGMA integrity_check").fetchone()[0]
        stored = dict(conn.execute("SELECT reviewer, count(*) FROM decisions "
                                   "GROUP BY reviewer").fetchall())
        stored_ids = {r: {i for (i,) in conn.execute("SELECT id FROM decisions WHERE "
                                                    "reviewer = ?", (r,))}
                      for r in ("script", "analyst", "tui")}
        n_trials, n_keys = conn.execute("SELECT count(*), count(DISTINCT key) FROM trials"
                                        ).fetchone()
        models = conn.execute("SELECT count(*) FROM models").fetchone()[0]
    finally:
        conn.close()
    made = {"script": results["decider"].get("made", []),
            "analyst": results["analyst"].get("made", []), "tui": tui["made"]}
    lost = {r: len(set(made[r]) - stored_ids[r]) for r in made}
    extra = {r: len(stored_ids[r] - set(made[r])) for r in made}
    dup_events = {r: len(made[r]) - len(set(made[r])) for r in made}
    errors = [e for r in results.values() for e in r.get("errors", [])]
    lat = results["decider"].get("latency_ms", [])
    alat = results["analyst"].get("latency_ms", [])
    return {
        "seconds": seconds, "elapsed_s": elapsed, "busy_handler": handler,
        "decisions_made": {r: len(v) for r, v in made.items()},
        "decisions_stored": {r: stored.get(r, 0) for r in made},
        "lost": lost, "unacknowledged_stored": extra, "duplicate_events": dup_events,
        "duplicate_trials": n_trials - n_keys, "trials": n_trials, "models": models,
        "sweeper_trials": results["sweeper"].get("stored"),
        "lister": {k: results["lister"].get(k) for k in ("lists", "identifications")},
        "busy_timeouts": sum(r.get("busy", 0) for r in results.values()),
        "errors": errors, "integrity": integrity,
        "wal_and_shm_always_present": bool(wal_seen) and all(wal_seen),
        "wal_checks": len(wal_seen),
        "decision_commit_ms": {"median": statistics.median(lat) if lat else None,
                               "p95": _percentile(lat, 0.95), "max": max(lat, default=None)},
        "analyst_commit_ms": {"median": statistics.median(alat) if alat else None,
                              "p95": _percentile(alat, 0.95), "max": max(alat, default=None)},
        "tui_decision_commit_ms": {"median": statistics.median(tui["commit_ms"])
                                   if tui["commit_ms"] else None,
                                   "p95": _percentile(tui["commit_ms"], 0.95)},
        "tui_lock_wait_ms": {"median": statistics.median(tui["lock_wait_ms"])
                             if tui["lock_wait_ms"] else None},
        "tui_key_to_next_trial_ms": {"median": statistics.median(tui["key_to_screen_ms"])
                                     if tui["key_to_screen_ms"] else None,
                                     "p95": _percentile(tui["key_to_screen_ms"], 0.95)},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--compare", action="store_true",
                        help="run a second soak with SQLite's busy handler in the deciders")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        doc = run_soak(Path(tmp), args.seconds)
    if args.compare:
        with tempfile.TemporaryDirectory() as tmp:
            peer = run_soak(Path(tmp), args.seconds, handler="sqlite")
        doc["peer_sqlite_busy_handler"] = {k: peer[k] for k in (
            "decision_commit_ms", "analyst_commit_ms", "decisions_made", "lost", "errors",
            "integrity")}
    if args.json:
        print(json.dumps(doc, indent=1))
    else:
        for k, v in doc.items():
            print(f"{k}: {v}")
    ok = (doc["integrity"] == "ok" and not doc["errors"] and not any(doc["lost"].values())
          and not any(doc["duplicate_events"].values()) and doc["duplicate_trials"] == 0)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
