"""Benchmark: ``lim-core batch --plant robot`` in an empty folder (issue 12: under a minute).

Each run is the command itself in a new process (imports included) in a fresh temporary
folder: sweep both channels' grids and the combined trials, screen, auto-approve, identify
both channels (structured, exact integrators and the heading-to-cross-track coupling),
merge, validate, export. Printed per run: the wall time of the process, the batch's own
elapsed time, trials auto-approved, and the models' headline checks (from rest and 60 s
ahead, pooled, largest non-integrator pole, worst held-step error). ``--first-seed`` picks
the seed block (default 0, the batch default).

Usage: ``python bench/robot_batch.py [--repeat 3] [--first-seed 0] [--workers 1] [--json]``
Target: every run under 60 s.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def one_run(first_seed: int, workers: int) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        argv = [sys.executable, "-m", "lim.core.cli.main", "batch", "--plant", "robot",
                "--json", "--workers", str(workers)]
        if first_seed:
            Path(folder, "block.toml").write_text(f"[campaign]\nfirst_seed = {first_seed}\n")
            argv += ["--config", "block.toml"]
        t0 = time.perf_counter()
        proc = subprocess.run(argv, cwd=folder, capture_output=True, text=True, timeout=600)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise SystemExit(f"lim-core batch failed ({proc.returncode}): {proc.stderr}")
        doc = json.loads(proc.stdout)
    models = {}
    for name, m in doc["models"].items():
        c = m["checks"]
        steps = [v for st in (c.get("steps") or {}).values()
                 for per in st["max_abs_error_pct"].values() for v in per.values()
                 if v is not None]
        models[name] = {"trials": m.get("trials_used", m.get("combined_trials")),
                        "order": m["order"], "from_rest": c["from_rest"]["pooled"],
                        "ahead_60s": c["kstep"]["60"]["pooled"],
                        "max_non_integrator_pole": c["poles"]["max_non_integrator"],
                        "worst_step_error_pct": max(steps) if steps else None}
    return {"wall_s": wall, "batch_elapsed_s": doc["elapsed_s"],
            "auto_approved": doc["auto_approved"], "models": models}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    runs = [one_run(args.first_seed, args.workers) for _ in range(args.repeat)]
    walls = [r["wall_s"] for r in runs]
    summary = {"command": "lim-core batch --plant robot", "first_seed": args.first_seed,
               "workers": args.workers, "runs": runs, "wall_s_median": statistics.median(walls),
               "wall_s_max": max(walls), "under_a_minute": max(walls) < 60.0,
               "models_identical": all(r["models"] == runs[0]["models"] for r in runs)}
    if args.json:
        print(json.dumps(summary, indent=2))
        return
    print(f"lim-core batch --plant robot (first_seed {args.first_seed}, workers "
          f"{args.workers}), {args.repeat} runs in empty folders")
    for k, r in enumerate(runs):
        print(f"  run {k + 1}: wall {r['wall_s']:.1f} s (batch {r['batch_elapsed_s']:.1f} s), "
              f"{r['auto_approved']} trials auto-approved")
    print(f"  wall time median {summary['wall_s_median']:.1f} s, max {summary['wall_s_max']:.1f} s"
          f" -> {'under' if summary['under_a_minute'] else 'OVER'} a minute")
    print("  models: " + ("identical in every run" if summary["models_identical"] else
                          "DIFFER between runs"))
    for name, m in runs[0]["models"].items():
        fits = ", ".join(f"{o} {m['from_rest'][o]:.1f} / {m['ahead_60s'][o]:.1f}"
                         for o in m["from_rest"] if m["from_rest"][o] is not None)
        step = m["worst_step_error_pct"]
        print(f"    {name:6s} {m['trials']:4d} trials, order {m['order']}: {fits} (rest / 60 s)"
              f"; max pole {m['max_non_integrator_pole']:.4f}; worst held step "
              f"{'-' if step is None else f'{step:.2f} %'}")


if __name__ == "__main__":
    main()
