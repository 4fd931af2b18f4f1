"""Benchmark: the paper's Table 1 on the default plant, measured over disjoint seed blocks.

For each cell of Table 1 and of the longer periods swept beside it, the share of seeds the
screening accepts, on ``--blocks`` blocks of ``--seeds`` seeds each (first seeds
``--first``, ``--first + 1000``, ...; the blocks of ``tests/blocks.py``), printed as the
pooled rate and its spread across blocks (the standard deviation of a block's rate). Then the
claims ``tests/test_table1.py`` makes, counted block by block: every Table 1 cell accepts at
least 5 % of seeds, and the much longer periods (n: 68 s and more; delta: 30 s) accept less
than every Table 1 cell of the same std.

Usage: ``python bench/table1.py [--blocks 30] [--seeds 100] [--first 0] [--channel n,delta]
[--json]``
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from lim.core.plant import load_plant
from lim.core.plants.lng_table1 import (
    DEFAULT_DURATION_S,
    LONG_PERIOD_S,
    TABLE1_PERIOD_S,
    TABLE1_STD,
)
from lim.core.screening.screen import load_criteria, screen_batch
from lim.core.sim.simulate import simulate_trials
from lim.core.study.sweep import SweepGrid

STRIDE = 1000
"""First seeds of two blocks differ by this (tests/blocks.py)."""

MUCH_LONGER_S = {"n": 68.0, "delta": 30.0}
"""The shortest period SPEC section 3 calls much longer than Table 1's [s]."""


def cell_rates(plant, config, channel: str, std: float, period_s: float,
               firsts: list[int], seeds: int) -> np.ndarray:
    """Acceptance of one cell on each block, shape ``(len(firsts),)``."""
    rates = []
    for first in firsts:
        grid = SweepGrid(channel, (std,), (period_s,), seeds, DEFAULT_DURATION_S[channel],
                         first_seed=first)
        results = simulate_trials(plant, grid.specs())
        passed = screen_batch(np.stack([r.dy for r in results]), channel, config).passed
        rates.append(float((np.asarray(passed) & np.array([r.ok for r in results])).mean()))
    return np.array(rates)


def claims(channel: str, rates: dict) -> dict:
    """Blocks on which each claim of tests/test_table1.py holds, per std."""
    out = {}
    long = [p for p in LONG_PERIOD_S[channel] if p >= MUCH_LONGER_S[channel]]
    for std in TABLE1_STD[channel]:
        table1 = np.min([rates[(std, p)] for p in TABLE1_PERIOD_S[channel]], axis=0)
        longest = np.max([rates[(std, p)] for p in long], axis=0)
        out[std] = {"table1_at_least_5pct": int(np.sum(table1 >= 0.05)),
                    "longer_accept_less": int(np.sum(longest < table1))}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--blocks", type=int, default=30, help="disjoint seed blocks")
    ap.add_argument("--seeds", type=int, default=100, help="seeds a cell in each block (< 1000)")
    ap.add_argument("--first", type=int, default=0, help="first seed of the first block")
    ap.add_argument("--channel", default="n,delta", help="channels, comma-separated")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    if not 0 < args.seeds < STRIDE or args.blocks < 1 or args.first % STRIDE:
        ap.error(f"--seeds must be 1..{STRIDE - 1}, --blocks >= 1, --first a multiple of "
                 f"{STRIDE}")
    firsts = [args.first + i * STRIDE for i in range(args.blocks)]
    plant, config = load_plant(None), load_criteria(None)
    doc = {"blocks": args.blocks, "seeds": args.seeds, "first": args.first, "channels": {}}
    t0 = time.perf_counter()
    for channel in args.channel.split(","):
        periods = TABLE1_PERIOD_S[channel] + LONG_PERIOD_S[channel]
        rates = {(s, p): cell_rates(plant, config, channel, s, p, firsts, args.seeds)
                 for s in TABLE1_STD[channel] for p in periods}
        doc["channels"][channel] = {
            "cells": [{"std": s, "period_s": p, "pooled": float(r.mean()),
                       "block_sd": float(r.std(ddof=1)) if len(r) > 1 else 0.0,
                       "block_min": float(r.min()), "block_max": float(r.max())}
                      for (s, p), r in rates.items()],
            "claims_hold_on_blocks": {str(s): c for s, c in claims(channel, rates).items()}}
    doc["seconds"] = time.perf_counter() - t0
    if args.json:
        print(json.dumps(doc))
        return 0
    print(f"Table 1 acceptance: {args.blocks} blocks x {args.seeds} seeds a cell (first seeds "
          f"{firsts[0]}..{firsts[-1]}), {doc['seconds']:.0f} s")
    for channel, ch in doc["channels"].items():
        periods = TABLE1_PERIOD_S[channel] + LONG_PERIOD_S[channel]
        print(f"\n{channel}: pooled rate (spread across blocks), Table 1 periods "
              f"{', '.join(f'{p:g}' for p in TABLE1_PERIOD_S[channel])} s")
        print("  std  " + "".join(f"{p:>15g} s" for p in periods))
        for std in TABLE1_STD[channel]:
            row = [c for c in ch["cells"] if c["std"] == std]
            print(f"  {std:<4g} " + "".join(
                f"{100 * c['pooled']:>9.1f} ({100 * c['block_sd']:4.1f})" for c in row))
        for std, c in ch["claims_hold_on_blocks"].items():
            print(f"  std {std}: Table 1 cells >= 5 % on {c['table1_at_least_5pct']}/"
                  f"{args.blocks} blocks; much longer periods accept less on "
                  f"{c['longer_accept_less']}/{args.blocks}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
