"""Benchmark of lim-tui: next-trial redraw latency and cold start on a 10,000-trial database.

Redraw: the review screen opened from the trials table of a 10,044-trial database of 600-s
trials (6,001 samples, simulated with the built-in plant), ``n`` pressed ``--presses`` times;
each press is timed from the key's action to the end of the repaint (every message it
caused handled, then the compositor run). Targets (issue 10): p95 <= 100 ms, median <= 50 ms.
Pilot: the same through ``pilot.press`` + ``pilot.pause`` (adds Textual's idle polling).
Target: median <= 100 ms.

Cold start: a new Python process starts lim-tui headless on the 10,000-trial database and
reports when the first frame of the trials table is painted; timed from process launch
(interpreter start and imports included). Target: <= 1.0 s.

    python bench/tui.py [--json] [--db10k PATH] [--presses 50] [--baseline TREE] [--rounds 2]
                        [--back-to-back]

``--baseline TREE`` measures another source tree too (a checkout holding core/, data/ and
tui/, e.g. ``git archive main | tar -x -C /tmp/base``), in the same run and interleaved
round by round with this one, so both see the same machine load (the machine may be
shared); the figures are printed side by side.

The 10,000-trial database is built once with the sweep engine (real simulated, screened
trials) and reused from ``--db10k`` on later runs.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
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
    from lim.core.study.sweep import SweepGrid, run_sweep
    from lim.data import Store

    grid = SweepGrid(channel, tuple(stds), tuple(periods), seeds, default_duration_s(channel))
    with Store.open(path, synchronous="NORMAL") as store:
        run_sweep(grid.specs(), store, batch_size=256)
        return store.trials.count()


def ensure_10k(path: Path) -> int:
    from lim.data import Store

    if path.exists():
        with Store.open(path, create=False) as store:
            if store.trials.count() >= 10_000:
                return store.trials.count()
    # 3 std x 7 periods x 477 seeds on channel n (600-s trials) + 27 delta: 10,044 trials
    build_db(path, "n", (0.6, 0.8, 1.0), (10, 15, 20, 30, 45, 68, 100), 477)
    return build_db(path, "delta", (1.5, 2.0, 5.0), (1, 2, 5), 3)


async def _look(pilot) -> None:
    """The analyst looks at the trial: the read-ahead starts after 0.3 s and finishes."""
    await pilot.pause(0.35)
    await pilot.app.workers.wait_for_complete()
    await pilot.pause()


async def _redraw(db: Path, presses: int, back_to_back: bool = False
                  ) -> tuple[list[float], list[float]]:
    """Per press: (work, pilot) seconds.

    work: from running the ``n`` binding's action to the end of the repaint (every message
    it caused handled, then the compositor run), what the analyst waits for. pilot: the
    same through ``pilot.press`` + ``pilot.pause``, which add Textual's idle polling
    (sleeps of 20 ms until the CPU is idle), so it is an upper bound.

    Between presses the analyst looks at the trial (0.35 s, and the app's workers finish:
    0.3 s after a trial is shown, the review reads and draws its neighbours ahead in a
    thread; an analyst looks at a trial far longer than that); ``back_to_back`` presses
    again at once instead.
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
            if not back_to_back:
                await _look(pilot)
        for _ in range(presses):
            before = review.trial_id
            t0 = time.perf_counter()
            await pilot.press("n")
            await pilot.pause()
            pilot_times.append(time.perf_counter() - t0)
            assert review.trial_id != before, "n did not move to the next trial"
            if not back_to_back:
                await _look(pilot)
    return work, pilot_times


def _env(tree: Path | None) -> dict:
    """The environment of a child measuring ``tree`` (``None``: this checkout, installed)."""
    env = dict(os.environ)
    if tree is not None:
        shim = Path(tempfile.gettempdir()) / f"lim-bench-shim-{os.getpid()}"
        (shim / "lim").mkdir(parents=True, exist_ok=True)
        for part in ("core", "data", "tui"):
            link = shim / "lim" / part
            if link.is_symlink() or link.exists():
                link.unlink()
            link.symlink_to(Path(tree).resolve() / part)
        env["PYTHONPATH"] = str(shim) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def redraw_in_child(db: Path, presses: int, tree: Path | None, back_to_back: bool = False
                    ) -> tuple[list, list]:
    """:func:`_redraw` in a new process on ``tree``'s code."""
    out = subprocess.run([sys.executable, __file__, "--child-redraw", str(db), "--presses",
                          str(presses), *(["--back-to-back"] if back_to_back else [])],
                         env=_env(tree), capture_output=True, text=True, check=False,
                         timeout=900)
    if out.returncode != 0:
        raise SystemExit(f"redraw child failed on {tree or 'this checkout'}:\n{out.stderr}")
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    return doc["work"], doc["pilot"]


def cold_start(db: Path, runs: int = 3, tree: Path | None = None) -> list[float]:
    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, "-c", COLD_START_CODE, str(db)],
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                                env=_env(tree))
        for line in proc.stdout:
            if line.startswith("FRAME"):
                out.append(time.perf_counter() - t0)
                break
        proc.wait(timeout=60)
    if not out:
        raise SystemExit("cold start: the app never painted its first frame")
    return out


def _p95(values: list[float]) -> float:
    v = sorted(values)
    return v[min(len(v) - 1, int(round(0.95 * (len(v) - 1))))]


def _summary(work: list[float], pilot: list[float], starts: list[float]) -> dict:
    ms = [t * 1000 for t in work]
    pms = [t * 1000 for t in pilot]
    return {
        "redraw_median_ms": round(statistics.median(ms), 1),
        "redraw_p95_ms": round(_p95(ms), 1),
        "pilot_press_median_ms": round(statistics.median(pms), 1),
        "pilot_press_p95_ms": round(_p95(pms), 1),
        "cold_start_s": round(statistics.median(starts), 3),
        "cold_start_runs_s": [round(x, 3) for x in starts],
        "presses": len(ms),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    ap.add_argument("--db10k", default=str(Path(tempfile.gettempdir()) / "lim-bench-tui-10k.db"),
                    help="10,000-trial database (built once, then reused)")
    ap.add_argument("--presses", type=int, default=50)
    ap.add_argument("--baseline", metavar="TREE", help="another source tree to measure too")
    ap.add_argument("--rounds", type=int, default=2,
                    help="rounds of (this, baseline) measurements, interleaved")
    ap.add_argument("--back-to-back", action="store_true",
                    help="press n again at once (no time to read the next trial ahead)")
    ap.add_argument("--child-redraw", metavar="DB", help=argparse.SUPPRESS)
    args = ap.parse_args()

    if args.child_redraw:
        work, pilot = asyncio.run(_redraw(Path(args.child_redraw), args.presses,
                                          args.back_to_back))
        print(json.dumps({"work": work, "pilot": pilot}))
        return 0

    db = Path(args.db10k)
    total = ensure_10k(db)
    trees = {"this": None}
    if args.baseline:
        trees["baseline"] = Path(args.baseline)
    got = {name: ([], [], []) for name in trees}
    for _ in range(max(1, args.rounds)):
        for name, tree in trees.items():
            work, pilot = redraw_in_child(db, args.presses, tree, args.back_to_back)
            got[name][0].extend(work)
            got[name][1].extend(pilot)
            got[name][2].extend(cold_start(db, 2, tree))
    doc = {name: _summary(*got[name]) for name in trees}
    doc["samples_per_trial"] = 6001
    doc["trials_in_db"] = total
    if args.json:
        print(json.dumps(doc))
        return 0
    for name in trees:
        d = doc[name]
        label = "this checkout" if name == "this" else f"baseline {args.baseline}"
        print(f"[{label}]")
        print(f"  next-trial redraw: median {d['redraw_median_ms']} ms, p95 "
              f"{d['redraw_p95_ms']} ms over {d['presses']} presses (6,001-sample trials, "
              f"{total} trials in the database; targets median <= 50 ms, p95 <= 100 ms)")
        print(f"  key press through the pilot (press + pause): median "
              f"{d['pilot_press_median_ms']} ms, p95 {d['pilot_press_p95_ms']} ms "
              f"(target median <= 100 ms)")
        print(f"  cold start to the first frame: {d['cold_start_s']} s (median of "
              f"{len(d['cold_start_runs_s'])}: {d['cold_start_runs_s']}; target <= 1.0 s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
