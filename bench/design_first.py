"""Benchmark: what running the design first costs ``lim-core batch`` on a plant with derived
channel defaults (the docs' skiff, ``tests/plant_from_docs.py``, given criteria limits of
5 m along the track and 10 deg of heading).

Printed per channel: the design's grid proposal (``propose_grid``: what the batch runs, its
cells) and the ranking sweep (``design_channel`` at its default seeds: what the batch does
not run), each timed in this process; then the whole ``lim-core batch`` on the skiff in a
new process in a fresh folder (imports included) at ``--seeds`` seeds a cell, with its
grids' sources. The 1-minute load average is printed with it (the machine may be shared).

Usage: ``python bench/design_first.py [--seeds 2] [--no-rank] [--json]``
Target: the proposal well under a second a channel, small beside the batch.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1] / "tests"
LIMITS = {"throttle": {"along": {"max_abs": 5.0}}, "rudder": {"heading": {"max_abs": 10.0}}}
GUARDED = f'''from plant_from_docs import Skiff


class Guarded(Skiff):
    def default_criteria(self):
        return {LIMITS!r}
'''


def in_process(rank: bool) -> dict:
    sys.path.insert(0, str(TESTS))
    from plant_from_docs import Skiff

    from lim.core.plant import load_plant
    from lim.core.study.design import design_channel, propose_grid

    Skiff.default_criteria = lambda self: LIMITS  # the guarded skiff, in this process only
    plant = load_plant("plant_from_docs:Skiff")
    out = {}
    for channel in plant.input_names:
        t0 = time.perf_counter()
        grid = propose_grid(plant, channel, dt_s=plant.dt_s)
        row = {"propose_s": time.perf_counter() - t0, "stds": list(grid.stds),
               "periods_s": list(grid.default_periods_s)}
        if rank:
            t0 = time.perf_counter()
            design_channel(plant, channel, dt_s=plant.dt_s)
            row["rank_s"] = time.perf_counter() - t0
        out[channel] = row
    return out


def batch_run(seeds: int) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        Path(folder, "guarded_skiff.py").write_text(GUARDED)
        Path(folder, "b.toml").write_text(f"[campaign]\nseeds = {seeds}\n")
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(TESTS), folder]))
        argv = [sys.executable, "-m", "lim.core.cli.main", "batch", "--plant",
                "guarded_skiff:Guarded", "--config", "b.toml", "--json"]
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        proc = subprocess.run(argv, cwd=folder, env=env, capture_output=True, text=True,
                              timeout=600)
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"lim-core batch failed ({proc.returncode}): {proc.stderr}")
    doc = json.loads(proc.stdout)
    return {"wall_s": wall, "elapsed_s": doc["elapsed_s"], "load_1min": load,
            "sources": {c: g["source"] for c, g in doc["grids"].items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=2, help="batch seeds a cell")
    parser.add_argument("--no-rank", action="store_true", help="skip design_channel")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    doc = {"channels": in_process(not args.no_rank), "batch": batch_run(args.seeds)}
    if args.json:
        print(json.dumps(doc, indent=2))
        return
    for channel, row in doc["channels"].items():
        rank = f", ranking sweep {row['rank_s']:.1f} s" if "rank_s" in row else ""
        print(f"{channel}: proposal {row['propose_s']:.2f} s "
              f"({len(row['stds'])} stds x {len(row['periods_s'])} periods){rank}")
    b = doc["batch"]
    print(f"batch at {args.seeds} seeds: {b['wall_s']:.1f} s wall ({b['elapsed_s']:.1f} s "
          f"own), grids {b['sources']}, load {b['load_1min']:.1f}")


if __name__ == "__main__":
    main()
