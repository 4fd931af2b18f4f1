"""Benchmark: ``lim-core report`` on a 2,000-trial campaign (issue 11 target: <= 15 s, < 5 MB).

Builds the campaign in a temporary folder (or reuses ``--db``): ``lim-core batch`` with the
paper's Table 1 grid at ``--seeds`` seeds per cell (95: 21 cells x 95 + 20 combined = 2,015
trials), screened, the passing trials auto-approved (reviewer ``auto``), both channels
identified, merged and validated. Two reviewers then decide some trials by hand, agreeing and
disagreeing with the screening, with comments, so every section of the report has content.

Measured: the whole command as a user runs it (``lim-core report``, a fresh process: imports,
reading the store, the MPC scenarios, the figures, the file), with and without the MPC runs,
and in-process the gathering and the drawing apart; the file's size and figure count. Each
command runs ``--repeat`` times (median reported, worst beside it) after one warm-up run.

Usage: ``python bench/report.py [--seeds 95] [--db FILE] [--repeat 3] [--json]``
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BATCH_CONFIG = """\
[campaign]
seeds = {seeds}
"""
TARGET_S = 15.0
TARGET_BYTES = 5_000_000


def lim_core(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("lim-core")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "lim.core.cli.main"]
    return subprocess.run([*cmd, *args], cwd=cwd, capture_output=True, text=True, check=True)


def build_campaign(folder: Path, seeds: int) -> tuple[Path, float]:
    """The batch campaign and the reviewers' decisions; returns the database and seconds."""
    from lim.data import Store

    t0 = time.perf_counter()
    (folder / "batch.toml").write_text(BATCH_CONFIG.format(seeds=seeds))
    db = folder / "lim.db"
    lim_core("batch", "--config", "batch.toml", "--db", str(db), "--json", cwd=folder)
    with Store.open(db, create=False) as store:
        rows = store.trials.list()
        for i, r in enumerate(rows[:300]):  # alice: channel trials, mostly with the screening
            if i % 3:
                continue
            verdict = "approve" if r["passed"] != (i % 27 == 0) else "reject"
            store.decisions.decide(r["id"], verdict, "alice", f"looked at trial {r['id']}")
        for i, r in enumerate(rows[-400:]):  # bob: stricter
            if i % 4:
                continue
            verdict = "approve" if r["passed"] and i % 3 else "reject"
            store.decisions.decide(r["id"], verdict, "bob")
            if i % 40 == 0:
                store.decisions.comment(r["id"], "bob", "drifts <b>slowly</b> & oscillates")
    return db, time.perf_counter() - t0


def timed_command(db: Path, folder: Path, repeat: int, *extra: str) -> dict:
    """The command's wall time, median and worst of ``repeat`` runs (the machine is shared:
    the median is the figure, the worst shows the noise)."""
    out = folder / "report.html"
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        proc = lim_core("report", "--db", str(db), "-o", str(out), "--force", "--json",
                        *extra, cwd=folder)
        walls.append(time.perf_counter() - t0)
    doc = json.loads(proc.stdout)
    return {"wall_s": statistics.median(walls), "wall_max_s": max(walls), "runs": repeat,
            "bytes": doc["bytes"], "figures": doc["figures"], "trials": doc["trials"],
            "mpc": doc["mpc"]}


def in_process(db: Path, folder: Path) -> dict:
    from lim.core.report import build_report, gather_report
    from lim.data import Store

    with Store.open(db, create=False) as store:
        t0 = time.perf_counter()
        data = gather_report(store, mpc=False)
        gather_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    build_report(data, folder / "inproc.html", overwrite=True)
    return {"gather_no_mpc_s": gather_s, "draw_and_write_s": time.perf_counter() - t0}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=95, help="seeds per grid cell (default 95)")
    ap.add_argument("--db", help="an existing campaign database (skips building one)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each command (median)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if args.db:
            db, build_s = Path(args.db).resolve(), None
        else:
            db, build_s = build_campaign(folder, args.seeds)
        lim_core("report", "--db", str(db), "-o", str(folder / "warm.html"), "--no-mpc",
                 cwd=folder)  # a fresh install compiles the plant kernel once (numba cache)
        full = timed_command(db, folder, args.repeat)
        no_mpc = timed_command(db, folder, args.repeat, "--no-mpc")
        parts = in_process(db, folder)
    doc = {"trials": full["trials"], "campaign_build_s": build_s, "report": full,
           "report_no_mpc": no_mpc, **parts, "cpu_count": os.cpu_count(),
           "targets": {"wall_s": TARGET_S, "bytes": TARGET_BYTES},
           "met": full["wall_s"] <= TARGET_S and full["bytes"] < TARGET_BYTES}
    if args.json:
        print(json.dumps(doc))
    else:
        print(f"campaign: {doc['trials']} trials"
              + ("" if build_s is None else f" (built in {build_s:.0f} s)"))
        for label, r in (("with MPC runs", full), ("without MPC (--no-mpc)", no_mpc)):
            print(f"lim-core report {label}: {r['wall_s']:.1f} s median of {r['runs']} "
                  f"(worst {r['wall_max_s']:.1f} s), {r['bytes'] / 1e6:.2f} MB, "
                  f"{r['figures']} figures")
        print(f"in process: gather (no MPC) {parts['gather_no_mpc_s']:.2f} s, draw and write "
              f"{parts['draw_and_write_s']:.2f} s")
        print(f"targets <= {TARGET_S:g} s and < {TARGET_BYTES / 1e6:g} MB: "
              f"{'met' if doc['met'] else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
