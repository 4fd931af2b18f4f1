"""Benchmark: the MPC on a LIM in closed loop with the nonlinear plant (issue 11).

Runs every built-in UNREP scenario (``core/scenarios``: station keeping with a current and
gusts, longitudinal re-positioning, lateral approach, speed change of the supply ship), 1,200 s
each, with each model:

- ``batch``: the model ``lim-core batch`` exports today (run in a temporary folder unless
  ``--model FILE`` is given; the paper's plain ``dn`` input, no input map);
- ``ideal_thrust``: the plant linearised at the operating point, ZOH at 1 s, thrust map on n
  (:mod:`lim.core.plants.lng_reference_lim`);
- ``ideal_dn``: the same with the plain ``dn`` input (identity map).

Figures: per scenario and model the metrics of :class:`lim.core.closed_loop.ScenarioResult`
(RMS and maximum errors after the transient, settling times, input use, hard-constraint
violations, QP times, stability, failed QPs) and the wall time of the 1,200-s run (plant
simulation included); per model the QP solve time (OSQP update + solve, wall) median and p99
over all its steps. The compiled kernel's first call (numba compilation or cache load) is
excluded by a short warm-up run.

Usage: ``python bench/mpc.py [--json] [--model FILE] [--models batch,ideal_thrust,ideal_dn]
[--scenarios a,b]``

Targets (issue 11): all scenarios stable for 1,200 s, no hard-constraint violation, no failed
QP; station keeping RMS dx <= 1.0 m, dy <= 0.5 m, dpsi <= 1 deg; re-positioning settles
within 0.5 m in <= 120 s (dx) and the approach in <= 90 s (dy); QP median <= 2 ms and
p99 <= 10 ms; a 1,200-s run <= 10 s wall.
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

import numpy as np

from lim.core.closed_loop import builtin_scenarios, load_scenario, run_scenario
from lim.core.plants.lng_carrier import LngCarrier
from lim.core.plants.lng_reference_lim import reference_lim

MODELS = ("batch", "ideal_thrust", "ideal_dn")


def batch_model(path: str | None) -> tuple[dict, dict]:
    """The exported model (from ``path`` or a fresh ``lim-core batch``) and how it was got."""
    if path:
        return json.loads(Path(path).read_text()), {"source": str(path)}
    with tempfile.TemporaryDirectory(prefix="lim-mpc-bench-") as tmp:
        t0 = time.perf_counter()
        env = dict(os.environ, LIM_DB=str(Path(tmp) / "lim.db"))
        proc = subprocess.run([sys.executable, "-m", "lim.core.cli.main", "batch", "--json",
                               "-o", str(Path(tmp) / "lim-model.json")], cwd=tmp, env=env,
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise SystemExit(f"lim-core batch failed: {proc.stderr.strip()}")
        out = json.loads(proc.stdout)
        model = json.loads((Path(tmp) / "lim-model.json").read_text())
    mimo = out["models"]["mimo"]
    return model, {"source": "lim-core batch (defaults)", "order": mimo["order"],
                   "fit": mimo["fit"], "elapsed_s": round(time.perf_counter() - t0, 2)}


def poles(model: dict) -> dict:
    eig = np.linalg.eigvals(np.array(model["A"], dtype=float))
    mag = np.abs(eig)
    return {"spectral_radius": float(mag.max()), "unstable": int(np.sum(mag > 1 + 1e-9)),
            "integrators": int(np.sum(np.abs(eig - 1) < 1e-6))}


def check_targets(results: dict, qp: dict) -> dict:
    """Each target of issue 11 with the measured value and whether it is met."""
    def get(name):
        return results.get(name)

    t = {}
    runs = list(results.values())
    t["all_stable_no_violation_no_failed_qp"] = {
        "value": all(r["stable"] and r["hard_violations"] == 0 and not r["failed"]
                     and r["simulated_s"] >= 1200 - 1e-9 for r in runs),
        "target": True}
    sk = get("station_keeping")
    if sk:
        for name, limit in (("dx", 1.0), ("dy", 0.5), ("dpsi", 1.0)):
            o = next(o for o in sk["outputs"] if o["name"] == name)
            t[f"station_keeping_rms_{name}"] = {"value": o["rms"], "target": f"<= {limit}"}
            t[f"station_keeping_rms_{name}"]["met"] = o["rms"] is not None and o["rms"] <= limit
    for scen, name, limit in (("repositioning", "dx", 120.0), ("approach", "dy", 90.0)):
        r = get(scen)
        if r:
            o = next(o for o in r["outputs"] if o["name"] == name)
            key = f"{scen}_settling_{name}_s"
            t[key] = {"value": o["settling_s"], "target": f"<= {limit}",
                      "met": o["settling_s"] is not None and o["settling_s"] <= limit}
    t["qp_median_ms"] = {"value": qp["median_ms"], "target": "<= 2",
                         "met": qp["median_ms"] <= 2.0}
    t["qp_p99_ms"] = {"value": qp["p99_ms"], "target": "<= 10", "met": qp["p99_ms"] <= 10.0}
    worst = max(r["wall_s"] for r in runs)
    t["run_wall_s_max"] = {"value": worst, "target": "<= 10", "met": worst <= 10.0}
    t["all_stable_no_violation_no_failed_qp"]["met"] = \
        t["all_stable_no_violation_no_failed_qp"]["value"]
    return t


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    ap.add_argument("--model", metavar="FILE", help="exported model for 'batch' (default: "
                    "run lim-core batch in a temporary folder)")
    ap.add_argument("--models", default=",".join(MODELS))
    ap.add_argument("--scenarios", default=",".join(builtin_scenarios()))
    args = ap.parse_args(argv)
    plant = LngCarrier()
    wanted = [m for m in args.models.split(",") if m]
    bad = sorted(set(wanted) - set(MODELS))
    if bad:
        ap.error(f"--models: unknown {bad[0]!r} (known: {', '.join(MODELS)})")
    models, info = {}, {}
    if "batch" in wanted:
        models["batch"], info["batch"] = batch_model(args.model)
    if "ideal_thrust" in wanted:
        models["ideal_thrust"] = reference_lim(plant, input_map="thrust")
        info["ideal_thrust"] = {"source": "linearised plant, thrust map on n"}
    if "ideal_dn" in wanted:
        models["ideal_dn"] = reference_lim(plant, input_map="identity")
        info["ideal_dn"] = {"source": "linearised plant, plain dn"}
    scenarios = [load_scenario(s) for s in args.scenarios.split(",") if s]
    # warm-up: numba compilation or cache load of the stepping kernel, OSQP import
    warm = load_scenario("repositioning", {"scenario": {"duration_s": 80.0,
                                                         "transient_s": 10.0}})
    t0 = time.perf_counter()
    run_scenario(plant, next(iter(models.values())), warm)
    warm_s = time.perf_counter() - t0
    report = {"cpus": os.cpu_count(), "warmup_s": round(warm_s, 3), "models": {}}
    for label, model in models.items():
        results, times = {}, []
        for sc in scenarios:
            r = run_scenario(plant, model, sc, keep_series=True, model_label=label)
            times.append(r.series["solve_ms"])
            results[sc.name] = r.to_dict()
        solve = np.concatenate(times)
        qp = {"median_ms": float(np.median(solve)), "p99_ms": float(np.percentile(solve, 99)),
              "max_ms": float(solve.max()), "steps": int(solve.size)}
        report["models"][label] = {"info": {**info[label], "poles": poles(model)}, "qp": qp,
                                   "wall_s": {k: v["wall_s"] for k, v in results.items()},
                                   "targets": check_targets(results, qp),
                                   "scenarios": results}
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    for label, rep in report["models"].items():
        print(f"== {label}: {rep['info']}")
        print(f"   QP median {rep['qp']['median_ms']:.3f} ms, p99 {rep['qp']['p99_ms']:.3f} ms,"
              f" max {rep['qp']['max_ms']:.3f} ms over {rep['qp']['steps']} steps")
        for name, r in rep["scenarios"].items():
            outs = "  ".join(
                f"{o['name']} rms {_f(o['rms'])} max {_f(o['max_abs'])} peak {_f(o['peak_abs'])}"
                f" settle {_f(o['settling_s'], 1)}" for o in r["outputs"])
            ins = "  ".join(f"{i['name']} [{i['min']:.2f}, {i['max']:.2f}]" for i in r["inputs"])
            print(f"   {name:16s} stable {r['stable']} failed {r['failed']} viol "
                  f"{r['hard_violations']} wall {r['wall_s']:.2f} s | {outs} | {ins}")
        for key, t in rep["targets"].items():
            verdict = "met" if t["met"] else "NOT met"
            print(f"   target {key}: {t['value']} ({t['target']}) {verdict}")
    return 0


def _f(x, nd=3):
    return "-" if x is None else f"{x:.{nd}f}"


if __name__ == "__main__":
    sys.exit(main())
