"""Benchmark of lim-tui: next-trial redraw latency and cold start on a 10,000-trial database.

Redraw: the review screen on 600-s trials (6,001 samples, simulated with the built-in plant),
``n`` pressed 50 times through Textual's pilot; each press is timed from the key to the end
of the repaint (the pilot waits until every message is handled, then runs the compositor).
Targets (SPEC section 7): median <= 100 ms.

Cold start: a new Python process starts lim-tui headless on a 10,000-trial database and
reports when the first frame of the trials table is painted; timed from process launch
(interpreter start and imports included). Target: <= 1.5 s.

    python bench/tui.py [--json] [--db10k PATH] [--presses 50]

The 10,000-trial database is built once with the sweep engine (real simulated, screened
trials) and reused from ``--db10k`` on later runs.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COLD_START_CODE = r"""
import sys, time
t0 = time.perf_counter()
from lim.tui.app import LimApp

async def first_frame(pilot):
    app = pilot.app
    while app.screen.__class__.__name__ != "HomeScreen":
        await pilot.pause()
    await pilot.pause()
    print("FRAME", time.perf_counter() - t0, flush=True)
    app.exit()

LimApp(sys.argv[1], reviewer="bench").run(headless=True, size=(100, 30),
                                           auto_pilot=first_frame)
"""


def build_db(path: Path, channel: str, stds, periods, seeds: int) -> int:
    """Simulate, screen and store a grid into ``path`` (skipping stored trials)."""
    from lim.core.plants.lng_table1 import default_duration_s
    from lim.core.sweep import SweepGrid, run_sweep
    from lim.data import Store

    grid = SweepGrid(channel, tuple(stds), tuple(periods), seeds, default_duration_s(channel))
    with Store.open(path, synchronous="NORMAL") as store:
        run_sweep(grid.specs(), store, batch_size=256)
        return store.count_trials()


def ensure_10k(path: Path) -> int:
    from lim.data import Store

    if path.exists():
        with Store.open(path, create=False) as store:
            if store.count_trials() >= 10_000:
                return store.count_trials()
    # 3 std x 7 periods x 477 seeds on channel n (600-s trials) + 27 delta: 10,044 trials
    build_db(path, "n", (0.6, 0.8, 1.0), (10, 15, 20, 30, 45, 68, 100), 477)
    return build_db(path, "delta", (1.5, 2.0, 5.0), (1, 2, 5), 3)


async def _redraw(db: Path, presses: int) -> tuple[list[float], list[float]]:
    """Per press: (work, pilot) seconds.

    work: from running the ``n`` binding's action to the end of the repaint (every message
    it caused handled, then the compositor run), what the analyst waits for. pilot: the
    same through ``pilot.press`` + ``pilot.pause``, which add Textual's idle polling
    (sleeps of 20 ms until the CPU is idle), so it is an upper bound.
    """
    from lim.tui.app import LimApp

    app = LimApp(db, reviewer="bench")
    work, pilot_times = [], []
    async with app.run_test(size=(100, 30)) as pilot:
        await pilot.pause()
        await pilot.press("enter")
        await pilot.pause()
        review = app.screen
        assert review.__class__.__name__ == "ReviewScreen", review
        for _ in range(presses):
            before = review.trial_id
            t0 = time.perf_counter()
            await app.run_action("step(1)", review)
            await pilot._wait_for_screen()
            app.screen._on_timer_update()
            work.append(time.perf_counter() - t0)
            assert review.trial_id != before, "n did not move to the next trial"
            await pilot.pause()
        for _ in range(presses):
            before = review.trial_id
            t0 = time.perf_counter()
            await pilot.press("n")
            await pilot.pause()
            pilot_times.append(time.perf_counter() - t0)
            assert review.trial_id != before, "n did not move to the next trial"
    return work, pilot_times


def cold_start(db: Path, runs: int = 3) -> list[float]:
    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-c", COLD_START_CODE, str(db)],
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        for line in proc.stdout:
            if line.startswith("FRAME"):
                out.append(time.perf_counter() - t0)
                break
        proc.wait(timeout=60)
    if not out:
        raise SystemExit("cold start: the app never painted its first frame")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    ap.add_argument("--db10k", default=str(Path(tempfile.gettempdir()) / "lim-bench-tui-10k.db"),
                    help="10,000-trial database (built once, then reused)")
    ap.add_argument("--presses", type=int, default=50)
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        small = Path(tmp) / "redraw.db"
        # 2 x presses + 1 trials of 600 s (6,001 samples): every press shows a new trial
        build_db(small, "n", (0.8, 1.0), (10, 20, 30), args.presses // 3 + 1)
        times, pilot_times = asyncio.run(_redraw(small, args.presses))
    total = ensure_10k(Path(args.db10k))
    starts = cold_start(Path(args.db10k))
    ms = sorted(t * 1000 for t in times)
    pms = sorted(t * 1000 for t in pilot_times)
    doc = {
        "redraw_median_ms": round(statistics.median(ms), 1),
        "redraw_p95_ms": round(ms[min(len(ms) - 1, int(round(0.95 * (len(ms) - 1))))], 1),
        "cold_start_s": round(statistics.median(starts), 3),
        "presses": len(ms),
        "pilot_press_median_ms": round(statistics.median(pms), 1),
        "pilot_press_p95_ms": round(pms[min(len(pms) - 1, int(round(0.95 * (len(pms) - 1))))],
                                    1),
        "samples_per_trial": 6001,
        "cold_start_runs_s": [round(s, 3) for s in starts],
        "trials_in_db": total,
    }
    if args.json:
        print(json.dumps(doc))
    else:
        print(f"next-trial redraw: median {doc['redraw_median_ms']} ms, p95 "
              f"{doc['redraw_p95_ms']} ms over {len(ms)} presses (6,001-sample trials; "
              f"target median <= 100 ms)")
        print(f"  through pilot.press + pause (adds Textual's 20-ms idle polling): median "
              f"{doc['pilot_press_median_ms']} ms, p95 {doc['pilot_press_p95_ms']} ms")
        print(f"cold start to first frame on {total} trials: {doc['cold_start_s']} s "
              f"(median of {len(starts)}: {doc['cold_start_runs_s']}; target <= 1.5 s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
