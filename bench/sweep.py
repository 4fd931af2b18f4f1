"""Sweep end to end: simulate, screen, encode and store 600-s trials (SPEC 7: >= 500 trials/s).

Runs ``lim.core.study.sweep.run_sweep`` into a fresh store, in this process and with 2 local worker
processes, and prints trials/s for each; ``--json`` prints one object.

    python bench/sweep.py [--trials 2000] [--duration 600] [--json]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from lim.core.study.sweep import SweepGrid, run_sweep
from lim.data import Store


def measure(trials: int, duration_s: float, workers: int, batch: int) -> dict:
    seeds = max(1, trials // 4)
    grid = SweepGrid("n", (0.6, 1.0), (10.0, 30.0), seeds, duration_s)
    specs = grid.specs()
    with tempfile.TemporaryDirectory() as tmp:
        store = Store.open(Path(tmp) / "bench.db")
        run_sweep(specs[:batch], store, batch_size=batch)  # compile/load kernels outside timing
        t0 = time.perf_counter()
        report = run_sweep(specs, store, batch_size=batch, workers=workers)
        elapsed = time.perf_counter() - t0
        size = (Path(tmp) / "bench.db").stat().st_size
        store.close()
    n = report.simulated
    return {"workers": workers, "trials": n, "elapsed_s": elapsed, "trials_per_s": n / elapsed,
            "db_bytes_per_trial": size / max(1, n + batch)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=2000)
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    runs = [measure(args.trials, args.duration, w, args.batch) for w in (1, 2)]
    best = max(r["trials_per_s"] for r in runs)
    doc = {"duration_s": args.duration, "runs": runs, "trials_per_s": best,
           "target_trials_per_s": 500, "target_met": best >= 500}
    if args.json:
        print(json.dumps(doc))
        return
    for r in runs:
        print(f"workers {r['workers']}: {r['trials']} trials of {args.duration:g} s in "
              f"{r['elapsed_s']:.2f} s = {r['trials_per_s']:.0f} trials/s "
              f"({r['db_bytes_per_trial'] / 1024:.1f} kB/trial stored)")
    print(f"best {best:.0f} trials/s (target 500): {'met' if best >= 500 else 'NOT met'}")


if __name__ == "__main__":
    main()
