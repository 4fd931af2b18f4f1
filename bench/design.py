"""Benchmark: ``lim-core design`` on the built-in ship (issue 12: Table 1 recovered as the
top-ranked region, periods below the delay rejected, under 30 s a channel).

Per channel and seed block, the command runs in a new process (imports included) with the
proposed periods plus contrast periods below the delay (n: 2, 5 s; delta: 0.5 s), which
must come back rejected and unswept. Printed: the wall time of the process and the
design's own elapsed time, the delay and the latest-switch bound per std, the default
grid's periods, the top cells, and how well the ranking recovers Table 1:

* ``period``: of the k ranked cells whose period lies in Table 1's range (n 10-30 s,
  delta 1-5 s), how many are among the top k;
* ``std``: the same for Table 1's std range (n 0.6-1, delta 1.5-5);
* ``box``: the same for Table 1's box (period range and std range);
* the best rank of a cell outside the period range and of one outside the std range.

Usage: ``python bench/design.py [--blocks 0,1000,5000] [--seeds N] [--environment NAME]
[--json]``. Seed blocks 0 and 1000 were looked at while choosing the score, block 0 while
choosing the design disturbance (the plant's gusts, drift as nuisance) and the acceptance
seeds and model trials (200 seeds, 5 trials; 10 trials after the fits spread on 1000 and
2000, then 4000, 6000, 8000 measured); 1000 and 5000 were looked at with the gusts
before they were kept, 2000, 3000 and 7000 not before the 200-seed ranking was kept. The
1-minute load average before each run is printed with it.
Target: every run under 30 s, every contrast period rejected.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

TABLE1 = {"n": ((0.6, 1.0), (10.0, 30.0)), "delta": ((1.5, 5.0), (1.0, 5.0))}
CONTRAST = {"n": (2.0, 5.0), "delta": (0.5,)}


def one_run(channel: str, block: int, seeds: int | None, periods: list[float],
            environment: str | None = None) -> dict:
    argv = [sys.executable, "-m", "lim.core.cli.main", "design", "--channel", channel,
            "--first-seed", str(block), "--json",
            "--period", ",".join(f"{p:g}" for p in periods)]
    if seeds is not None:
        argv += ["--seeds", str(seeds)]
    if environment:
        argv += ["--environment", environment]
    with tempfile.TemporaryDirectory() as folder:
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        proc = subprocess.run(argv, cwd=folder, capture_output=True, text=True, timeout=600)
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"lim-core design failed ({proc.returncode}): {proc.stderr}")
    doc = json.loads(proc.stdout)
    (s0, s1), (p0, p1) = TABLE1[channel]
    ranked = [c for c in doc["cells"] if c["rank"] is not None]
    in_p = [c for c in ranked if p0 <= c["period_s"] <= p1]
    in_box = [c for c in in_p if s0 <= c["std"] <= s1]
    in_s = [c for c in ranked if s0 <= c["std"] <= s1]
    top_p = ranked[:len(in_p)]
    top_box = ranked[:len(in_box)]
    top_s = ranked[:len(in_s)]
    outside = [c["rank"] for c in ranked if not p0 <= c["period_s"] <= p1]
    outside_s = [c["rank"] for c in ranked if not s0 <= c["std"] <= s1]
    contrast = [c for c in doc["cells"] if c["period_s"] in CONTRAST[channel]]
    g = doc["grid"]
    return {"channel": channel, "block": block, "seeds": doc["seeds"], "wall_s": wall,
            "load_1min": load, "model_trials": doc["model_trials"],
            "elapsed_s": doc["elapsed_s"], "delay_s": g["delay_s"],
            "bounds": {f"{b['std']:g}": b["bound_s"] for b in g["bounds"]},
            "stds": g["stds"], "periods_s": g["periods_s"],
            "default_periods_s": g["default_periods_s"],
            "period_recovery": f"{sum(p0 <= c['period_s'] <= p1 for c in top_p)}/{len(in_p)}",
            "std_recovery": f"{sum(s0 <= c['std'] <= s1 for c in top_s)}/{len(in_s)}",
            "box_recovery": f"{sum(c in in_box for c in top_box)}/{len(in_box)}",
            "best_rank_outside": min(outside) if outside else None,
            "best_rank_outside_std": min(outside_s) if outside_s else None,
            "environment": doc["environment"],
            "ranked": len(ranked),
            "contrast_rejected": all(c["rank"] is None and c["trials"] == 0 for c in contrast)
            and len(contrast) == len(CONTRAST[channel]) * len(g["stds"]),
            "top": [{"rank": c["rank"], "std": c["std"], "period_s": c["period_s"],
                     "accepted": f"{c['accepted']}/{c['trials']}", "fit_pct": c["fit_pct"],
                     "score": c["score"]} for c in ranked[:12]]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--blocks", default="0", help="first seeds, comma separated")
    ap.add_argument("--seeds", type=int, default=None,
                    help="seeds per cell (default: the command's, 200)")
    ap.add_argument("--channels", default="n,delta")
    ap.add_argument("--environment", help="lim-core design --environment (default: the "
                                          "plant's design environment)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    from lim.core.plant import load_plant
    from lim.core.study.design import propose_grid

    plant = load_plant(None)
    runs = []
    for channel in args.channels.split(","):
        proposed = list(propose_grid(plant, channel).periods_s)
        periods = sorted(set(proposed) | set(CONTRAST[channel]))
        for block in (int(b) for b in args.blocks.split(",")):
            run = one_run(channel, block, args.seeds, periods, args.environment)
            runs.append(run)
            if not args.json:
                print(f"{channel} block {block}: {run['wall_s']:.1f} s wall at load "
                      f"{run['load_1min']:.1f}, {run['seeds']} seeds a cell, models from "
                      f"{run['model_trials']} accepted trials "
                      f"({run['elapsed_s']:.1f} s design, models in {run['environment']}), "
                      f"delay {run['delay_s']:g} s, "
                      f"bounds {run['bounds']}, default periods {run['default_periods_s']}")
                print(f"  Table 1 recovered: period {run['period_recovery']}, std "
                      f"{run['std_recovery']}, box {run['box_recovery']}; best rank outside "
                      f"the periods {run['best_rank_outside']}, outside the stds "
                      f"{run['best_rank_outside_std']} of {run['ranked']}; contrast periods "
                      f"{list(CONTRAST[channel])} rejected: {run['contrast_rejected']}")
                print("  top: " + "; ".join(f"#{c['rank']} {c['std']:g} x {c['period_s']:g} s "
                                           f"{c['accepted']}" for c in run["top"]))
    if args.json:
        print(json.dumps({"runs": runs}, indent=2))
    else:
        worst = max(r["wall_s"] for r in runs)
        print(f"slowest run {worst:.1f} s (target under 30 s)")


if __name__ == "__main__":
    main()
