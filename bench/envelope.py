"""Benchmark: the single n0 = 7 LIM against a family of LIMs across the speed band (issue 18).

For each seed block (default first_seed 7000, 14000, 21000: none of them tuned on) this runs
``lim-core batch --band n=5:9 --operating-points n=6,6.5,7,7.5,8`` (the Table 1 campaign at
each point, 20 seeds a cell, in a temporary folder; the band widened so that the points at
its ends are excited both ways) and then, in the closed loop on the ship's ``replenishment``
scenario (n 6.25 -> 7.75 beside the supply ship) on the same scenario seeds for every model:

- ``single``: the block's n0 = 7 member alone (flagged off its point);
- ``nearest``: the family, the member nearest the measured speed;
- ``blend``: the family, the two members around the measured speed, commands blended.

Printed per block and model: tracking RMS of dx, dy [m] and dpsi [deg] after the transients,
the peak |dx| over the run (the lag the speed change leaves) [m], settling of dx after the
speed change [s], hard violations, failed QPs, the time off the
operating point [s] and the largest speed gap [m/s]; then the means over every run.

Usage: ``python bench/envelope.py [--json] [--blocks 7000,14000,21000] [--seeds 5,6,7]``
(``--points`` another grid, ``--families DIR`` reuse ``DIR/BLOCK/lim-family.json``).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

SCENARIO = "replenishment"
SEEDS = (5, 6, 7)
POINTS = (6.0, 6.5, 7.0, 7.5, 8.0)
BAND = {"n": (5.0, 9.0)}


def family_of_block(first_seed: int, folder: Path, points=POINTS) -> Path:
    """The family of one seed block (its batch run at every point), written in ``folder``."""
    from lim.core.pipeline.batch import family_file, run_family
    from lim.core.pipeline.batch_config import load_batch_config
    from lim.core.plant import load_plant, plant_ref
    from lim.data import Store

    ref = plant_ref(None, bands=BAND)
    config = replace(load_batch_config(None, load_plant(ref).info()), first_seed=first_seed,
                     model_path=str(folder / "lim-model.json"),
                     operating_points=tuple({"n": p} for p in points))
    with Store.open(folder / "lim.db") as store:
        run_family(store, config, plant_ref=ref, overwrite=True)
    return Path(family_file(config.model_path))


def closed_loop(family_path: Path, seeds=SEEDS) -> list[dict]:
    """The single n0 = 7 member and the family (nearest, blend) on the scenario's seeds."""
    from lim.core.control.closed_loop import load_scenario, run_scenario
    from lim.core.control.schedule import ModelSchedule, model_schedule
    from lim.core.plant import load_plant

    plant = load_plant(None)
    doc = json.loads(family_path.read_text())
    family = model_schedule(doc)
    home = family.nearest(plant.operating_point.speed_mps)
    single = ModelSchedule((family.members[home],), (family.points[home],))
    rows = []
    for seed in seeds:
        sc = load_scenario(SCENARIO, plant, {"scenario": {"seed": seed}})
        for label, model, how in (("single", single, "nearest"), ("nearest", family, "nearest"),
                                  ("blend", family, "blend")):
            t0 = time.perf_counter()
            r = run_scenario(plant, replace(model, how=how), sc, model_label=label)
            rows.append(_row(label, seed, r, time.perf_counter() - t0))
    return rows


def _row(label: str, seed: int, r, wall_s: float) -> dict:
    out = {o.name: o for o in r.outputs}
    dx = out["dx"]
    settle = [e.get("settling_s") for e in (dx.settling_per_event or []) if e.get("step")]
    return {"model": label, "seed": seed, "stable": r.stable, "failed": r.qp_failure_count,
            "rms": {k: o.rms for k, o in out.items()},
            "max_abs": {k: o.max_abs for k, o in out.items()},
            "peak_abs": {k: o.peak_abs for k, o in out.items()},
            "settling_dx_s": dx.settling_s, "settling_events": settle,
            "hard_violations": r.hard_violations, "qp_excess": r.qp_excess,
            "off_point_s": r.schedule["off_point_s"], "max_gap_mps": r.schedule["max_gap_mps"],
            "switches": r.schedule["switches"], "used_s": r.schedule["used_s"],
            "wall_s": wall_s}


def summary(rows: list[dict]) -> dict:
    """Mean over every run of each model (settling: mean of the settled runs, and how many)."""
    import numpy as np

    out = {}
    for label in dict.fromkeys(r["model"] for r in rows):
        mine = [r for r in rows if r["model"] == label]
        settled = [r["settling_dx_s"] for r in mine if r["settling_dx_s"] is not None]
        out[label] = {"runs": len(mine),
                      "rms": {k: float(np.mean([r["rms"][k] for r in mine]))
                              for k in mine[0]["rms"]},
                      "peak_abs": {k: float(np.mean([r["peak_abs"][k] for r in mine]))
                                   for k in mine[0]["peak_abs"]},
                      "settling_dx_s": float(np.mean(settled)) if settled else None,
                      "settled": len(settled),
                      "hard_violations": sum(r["hard_violations"] for r in mine),
                      "failed_qps": sum(r["failed"] for r in mine),
                      "off_point_s": float(np.mean([r["off_point_s"] for r in mine]))}
    return out


def render(doc: dict) -> None:
    print(f"{SCENARIO}: scenario seeds {doc['seeds']}, family points n = {doc['points']}")
    for b in doc["blocks"]:
        print(f"block {b['first_seed']} (family batch {b['batch_wall_s']:.0f} s)")
        for r in b["runs"]:
            rms = " ".join(f"{k} {v:.3f}" for k, v in r["rms"].items())
            st = "-" if r["settling_dx_s"] is None else f"{r['settling_dx_s']:.0f} s"
            print(f"  {r['model']:8s} seed {r['seed']}: RMS {rms}; dx peak "
                  f"{r['peak_abs']['dx']:.3f}; dx settles {st}; "
                  f"violations {r['hard_violations']}, failed QPs {r['failed']}; off point "
                  f"{r['off_point_s']:.0f} s (gap <= {r['max_gap_mps']:.3f} m/s)")
    print("mean over every block and seed:")
    for label, s in doc["summary"].items():
        rms = " ".join(f"{k} {v:.3f}" for k, v in s["rms"].items())
        st = "-" if s["settling_dx_s"] is None else f"{s['settling_dx_s']:.0f} s"
        print(f"  {label:8s}: RMS {rms}; dx peak {s['peak_abs']['dx']:.3f}; dx settles {st} "
              f"({s['settled']}/{s['runs']}); "
              f"violations {s['hard_violations']}, failed QPs {s['failed_qps']}; off point "
              f"{s['off_point_s']:.0f} s")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--blocks", default="7000,14000,21000")
    ap.add_argument("--seeds", default=",".join(map(str, SEEDS)))
    ap.add_argument("--points", default=",".join(f"{p:g}" for p in POINTS))
    ap.add_argument("--families", metavar="DIR",
                    help="reuse DIR/BLOCK/lim-family.json (written there when missing)")
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    points = [float(p) for p in args.points.split(",")]
    doc: dict = {"scenario": SCENARIO, "seeds": seeds, "points": points, "blocks": []}
    for block in (int(b) for b in args.blocks.split(",")):
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(args.families) / str(block) if args.families else Path(tmp)
            folder.mkdir(parents=True, exist_ok=True)
            t0 = time.perf_counter()
            path = folder / "lim-family.json"
            if not path.exists():
                path = family_of_block(block, folder, points)
            wall = time.perf_counter() - t0
            doc["blocks"].append({"first_seed": block, "batch_wall_s": wall,
                                  "runs": closed_loop(path, seeds)})
    doc["summary"] = summary([r for b in doc["blocks"] for r in b["runs"]])
    if args.json:
        json.dump(doc, sys.stdout, indent=1)
        print()
    else:
        render(doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
