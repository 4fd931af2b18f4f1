"""The four-eyes flow in tmux: two ``lim-tui`` reviewers on one database, then a third.

Run: ``python bench/four_eyes_tmux.py`` (human figures) or ``--json``; needs tmux. It sweeps
40 trials of the built-in ship (20 per channel, 300 s), makes their campaigns require two
reviewers (``lim-core agreement --require 2``), starts ``lim-tui --reviewer ann`` and
``lim-tui --reviewer bob`` side by side in a detached tmux session and types their keys:
ann reviews the 40 trials first, bob starts 10 trials behind her (so he meets her decisions
hidden), each deciding as the screening says except for a few trials of their own (ann 7,
bob 2). Each key press is followed until its decision is in the database (resent once if
the screen missed it). Then ``lim-tui --reviewer cy`` opens the agreement (``A``) and
resolves the queue from it, as the screening says.

Measured: the wall time of each reviewer's 40 decisions and the key-to-stored time (the
script's 0.4 s pause after each key included), whether
bob's screen hid ann's decision before he decided, Cohen's kappa and the queue
(``lim-core agreement --json``), the time cy took to empty the queue, and the trials
identification takes before and after (agreed or resolved on approve, and with
``--any-decision``).
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BIN = Path(sys.executable).parent
SESSION = "lim-four-eyes"
FLIPS = {"ann": {2, 4, 7, 13, 15, 21, 25}, "bob": {7, 30}}
"""Trials each reviewer decides against the screening."""


def tmux(*args: str) -> str:
    return subprocess.run(["tmux", *args], capture_output=True, text=True).stdout


def screen(pane: int) -> str:
    return tmux("capture-pane", "-p", "-t", f"{SESSION}:0.{pane}")


def press(pane: int, *keys: str, pause_s: float = 0.4) -> None:
    for k in keys:
        tmux("send-keys", "-t", f"{SESSION}:0.{pane}", k)
        time.sleep(pause_s)


def wait_for(pane: int, text: str, timeout_s: float = 60.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if text in screen(pane):
            return True
        time.sleep(0.2)
    return False


def decided(db: Path, reviewer: str) -> int:
    with sqlite3.connect(db) as c:
        return c.execute("SELECT count(DISTINCT trial_id) FROM decisions WHERE reviewer = ? "
                         "AND event = 'decide'", (reviewer,)).fetchone()[0]


def keys_for(passed: bool, approve: bool) -> list[str]:
    """The review screen's keys: approving a failed trial and rejecting a passed one ask
    first (y); a rejection asks why (Enter: no comment)."""
    if approve:
        return ["a"] + ([] if passed else ["y"])
    return ["r"] + (["y"] if passed else []) + ["Enter"]


def decide(db: Path, pane: int, reviewer: str, passed: bool, approve: bool) -> float:
    """Type one decision and wait until it is stored; the seconds it took."""
    before, t0 = decided(db, reviewer), time.monotonic()
    for _ in range(2):  # a second try when the screen missed the keys
        press(pane, *keys_for(passed, approve))
        end = time.monotonic() + 15.0
        while time.monotonic() < end:
            if decided(db, reviewer) > before:
                return time.monotonic() - t0
            time.sleep(0.05)
        press(pane, "Escape")  # a dialog left open: close it, type the decision again
    raise RuntimeError(f"{reviewer}: a decision was not stored; screen:\n{screen(pane)}")


def sweep(db: Path) -> None:
    for channel, stds in (("n", "0.5,1.5"), ("delta", "5,15")):
        subprocess.run([BIN / "lim-core", "sweep", "--db", str(db), "--channel", channel,
                        "--std", stds, "--period", "20,60", "--seeds", "5", "--duration",
                        "300", "--workers", "1"], check=True, capture_output=True)
    subprocess.run([BIN / "lim-core", "agreement", "--require", "2", "--db", str(db)],
                   check=True, capture_output=True)


def start(pane: int, reviewer: str, db: Path) -> None:
    press(pane, f"{BIN / 'lim-tui'} --reviewer {reviewer} --db {db}", "Enter")
    if not wait_for(pane, f"reviewer {reviewer}"):
        raise RuntimeError(f"lim-tui for {reviewer} did not start:\n{screen(pane)}")
    time.sleep(2.0)


def run(workdir: Path) -> dict:
    db = workdir / "four.db"
    sweep(db)
    with sqlite3.connect(db) as c:
        passed = {t: p == 1 for t, p in c.execute("SELECT id, passed FROM trials")}
    trials = sorted(passed)
    tmux("kill-session", "-t", SESSION)
    tmux("new-session", "-d", "-s", SESSION, "-x", "240", "-y", "45", "-c", str(workdir))
    tmux("split-window", "-h", "-t", f"{SESSION}:0", "-c", str(workdir))
    try:
        return _review(db, passed, trials)
    finally:
        tmux("kill-session", "-t", SESSION)


def _review(db: Path, passed: dict, trials: list[int]) -> dict:
    start(0, "ann", db)
    start(1, "bob", db)
    lag = 10
    times: dict[str, list[float]] = {"ann": [], "bob": []}
    wall: dict[str, float] = {}
    hidden = None
    press(0, "Enter")  # the first trial of the table
    t_ann = time.monotonic()
    for k in range(len(trials) + lag):
        if k < len(trials):
            t = trials[k]
            times["ann"].append(decide(db, 0, "ann", passed[t], passed[t] != (t in FLIPS["ann"])))
        if k == len(trials) - 1:
            wall["ann"] = time.monotonic() - t_ann
        if k == lag:
            press(1, "Enter")
            time.sleep(1.0)
            text = screen(1)
            hidden = "hidden until you decide" in text and not re.search(r"\bann\b", text)
            t_bob = time.monotonic()
        if k >= lag:
            t = trials[k - lag]
            times["bob"].append(decide(db, 1, "bob", passed[t], passed[t] != (t in FLIPS["bob"])))
    wall["bob"] = time.monotonic() - t_bob
    doc = _agreement(db)
    before = _approved(db)
    press(0, "q", pause_s=3.0)
    start(0, "cy", db)
    press(0, "A")
    if not wait_for(0, "disputed trials (enter: review them)"):
        raise RuntimeError(f"no agreement screen:\n{screen(0)}")
    press(0, "Enter")  # the first disputed trial; n/p walk the queue
    if not wait_for(0, f"1/{len(doc['queue'])}"):
        raise RuntimeError(f"the queue's review did not open:\n{screen(0)}")
    t_cy = time.monotonic()
    cy = [decide(db, 0, "cy", passed[t], passed[t]) for t in doc["queue"]]
    wall["cy"] = time.monotonic() - t_cy
    after = _agreement(db)
    return {"trials": len(trials), "wall_s": wall,
            "key_to_stored_s": {r: {"median": statistics.median(v), "max": max(v)}
                                for r, v in {**times, "cy": cy}.items() if v},
            "bob_saw_ann_hidden": hidden, "kappa": doc["overall"]["kappa"],
            "observed": doc["overall"]["observed"], "expected": doc["overall"]["expected"],
            "queue": doc["queue"], "status_before": doc["status"],
            "status_after": after["status"],
            "approved_for_identification": {"before_cy": before, "after_cy": _approved(db)}}


def _approved(db: Path) -> dict:
    """Per channel, the trials identification takes (agreed or resolved on approve) and
    those it would take with ``--any-decision``."""
    out = {}
    for channel in ("n", "delta"):
        run_ = subprocess.run([BIN / "python", "-c", "import sys; from lim.data import Store; "
                               "s = Store.open(sys.argv[1]); print(len(s.trials.approved("
                               "sys.argv[2])), len(s.trials.approved(sys.argv[2], True)))",
                               str(db), channel], capture_output=True, text=True, check=True)
        out[channel] = dict(zip(("agreed", "any_decision"), map(int, run_.stdout.split()),
                                strict=True))
    return out


def _agreement(db: Path) -> dict:
    out = subprocess.run([BIN / "lim-core", "agreement", "--db", str(db), "--json"],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    ap.add_argument("--keep", metavar="DIR", help="work in DIR and keep the database")
    args = ap.parse_args()
    if shutil.which("tmux") is None:
        sys.exit("tmux is not installed")
    workdir = Path(args.keep or tempfile.mkdtemp(prefix="lim-four-eyes-"))
    workdir.mkdir(parents=True, exist_ok=True)
    doc = run(workdir)
    if args.json:
        print(json.dumps(doc, indent=1))
        return
    w, k = doc["wall_s"], doc["key_to_stored_s"]
    print(f"{doc['trials']} trials; ann {w['ann']:.1f} s, bob {w['bob']:.1f} s for their 40 "
          f"decisions (key to stored: median {k['ann']['median']:.2f} / "
          f"{k['bob']['median']:.2f} s)")
    print(f"bob's screen hid ann's decision before he decided: {doc['bob_saw_ann_hidden']}")
    print(f"Cohen's kappa {doc['kappa']:.3f} (p_o {doc['observed']:.3f}, p_e "
          f"{doc['expected']:.3f}); queue {len(doc['queue'])} trials {doc['queue']}")
    print(f"cy emptied the queue from the agreement screen in {w['cy']:.1f} s: "
          f"{doc['status_after']}")
    print(f"approved for identification (agreed or resolved / any decision): "
          f"{doc['approved_for_identification']}")


if __name__ == "__main__":
    main()
