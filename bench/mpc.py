"""Benchmark: the MPC on LIMs in closed loop with the nonlinear plant (issue 11).

Runs every scenario the plant declares (the ship's UNREP scenarios, ``core/plants/
lng_scenarios``: station keeping with a current and gusts, longitudinal re-positioning,
lateral approach, speed change of the supply ship, the replenishment's speed change across
the band; 1,200 s each, measurement noise in all)
with each model:

- ``batch``: the plain merge ``lim-core batch`` exports (defaults: the pair map on ``n``, the
  pod angle command through the servo's identified lag on ``delta``; ``lim-model-plain.json``
  when the coupled refinement is the main file; ``--model FILE`` to give one), the model the
  targets are measured on;
- ``coupled``: the batch's coupled refinement (``lim-model-coupled.json``: the pod's gain
  scheduled by the thrust, :mod:`lim.core.ident.coupled`; the batch's main file when it
  validates better on the combined trials, as on every block measured);
- ``plain_dn``: a batch with ``input_map = { n = "none" }`` (the paper's plain ``dn``, delta
  as in the batch); ``plain``: both channels plain (the paper's LIM of the commands);
- ``order_plus``: a batch with the rate orders one above the batch's choice
  (``order = { n = 2, delta = 3 }``);
- ``approved``, ``random``, ``rejected``: the merged LIMs from the approved, as many random
  and as many rejected trials of one sweep (:func:`lim.core.pipeline.selection.selection_models`,
  block 0, calm water, every 5th approved trial held out); ``approved@all``, ...: the same
  with the trials simulated in the ship's ``all`` environment (measurement noise, a
  current, gusts: the conditions of the lake);
- ``ideal_thrust``, ``ideal_dn``: the plant linearised at its operating point, ZOH at 1 s
  (:meth:`lim.core.plant.Plant.reference_model`).

Figures: per scenario and model the metrics of :class:`lim.core.control.closed_loop.ScenarioResult`
and the wall time of the 1,200-s run (plant simulation included); per model the QP solve time
(OSQP update + solve, wall) median and p99 over all its steps; the issue's targets on
``batch``; and ``robustness``: station keeping with the ideal model's second input (the pod
angle) gain scaled by 0.8 .. 2.0, and every model in station keeping, under the plant's
tuning and under the first one (``dy`` scale 0.25 m, ``delta`` moves of 2 deg): why the
coupled model, which predicts more pod gain at the higher ``n`` of station keeping, and the
models identified under disturbances needed the softer tuning. The compiled kernel's first
call (numba compilation or cache load) is excluded by a short warm-up run.

Usage: ``python bench/mpc.py [--json] [--model FILE] [--models batch,coupled,...]
[--scenarios a,b] [--no-robustness]``

Targets (issue 11, on ``batch``): all scenarios stable for 1,200 s, no hard-constraint
violation, no failed QP; station keeping RMS dx <= 1.0 m, dy <= 0.5 m, dpsi <= 1 deg;
re-positioning settles within 0.5 m in <= 120 s (dx) and the approach in <= 90 s (dy); QP
median <= 2 ms and p99 <= 10 ms; a 1,200-s run <= 10 s wall.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from lim.core.control.closed_loop import builtin_scenarios, load_scenario, run_scenario
from lim.core.control.mpc import MpcModel, MpcSettings
from lim.core.ident.export import model_to_dict
from lim.core.pipeline.batch_config import default_config
from lim.core.pipeline.selection import SETS, selection_models
from lim.core.plants.lng_carrier import LngCarrier

ENVIRONMENT = "all"
"""The disturbed environment of the second selection study (the ship's preset: measurement
noise, a current and gusts during identification)."""

MODELS = ("batch", "coupled", "plain_dn", "plain", "order_plus", *SETS,
          *(f"{s}@{ENVIRONMENT}" for s in SETS), "ideal_thrust", "ideal_dn")

VARIANTS = {
    "plain_dn": '[identification]\ninput_map = { n = "none" }\n',
    "plain": '[identification]\ninput_map = { n = "none", delta = "none" }\n',
    "order_plus": "[identification]\norder = { n = 2, delta = 3 }\n",
}
"""Batch configurations of the model variants (``[validation] refine_seeds = 0``: no coupled
refinement, which they do not need)."""


def batch_models(config: str | None, tmp: Path, label: str) -> tuple[dict, dict | None, dict]:
    """``lim-core batch`` in ``tmp`` (with a config text): the model, the coupled model (or
    None) and what the batch said about the model."""
    folder = tmp / label
    folder.mkdir()
    argv = [sys.executable, "-m", "lim.core.cli.main", "batch", "--json", "-o",
            str(folder / "lim-model.json")]
    if config is not None:
        (folder / "batch.toml").write_text(config + "[validation]\nrefine_seeds = 0\n")
        argv += ["--config", str(folder / "batch.toml")]
    t0 = time.perf_counter()
    env = dict(os.environ, LIM_DB=str(folder / "lim.db"))
    proc = subprocess.run(argv, cwd=folder, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"lim-core batch ({label}) failed: {proc.stderr.strip()}")
    out = json.loads(proc.stdout)
    # the main file is the better validated of the two; the plain merge is then beside it
    plain_file = folder / "lim-model-plain.json"
    model = json.loads((plain_file if plain_file.exists() else
                        folder / "lim-model.json").read_text())
    coupled_file = folder / "lim-model-coupled.json"
    coupled = json.loads(coupled_file.read_text()) if coupled_file.exists() else None
    mimo = out["models"]["mimo"]
    info = {"source": f"lim-core batch ({label}), the plain merge",
            "main_file": (out.get("main") or {}).get("model", "mimo"), "order": mimo["order"],
            "channel_orders": {k: v["order"] for k, v in out["models"].items()
                               if k not in ("mimo", "mimo_coupled")},
            "elapsed_s": round(time.perf_counter() - t0, 2)}
    return model, coupled, info


def poles(model: dict) -> dict:
    eig = np.linalg.eigvals(np.array(model["A"], dtype=float))
    mag = np.abs(eig)
    return {"spectral_radius": float(mag.max()), "unstable": int(np.sum(mag > 1 + 1e-9)),
            "integrators": int(np.sum(np.abs(eig - 1) < 1e-6))}


def gather_models(plant, wanted: list[str], model_file: str | None) -> tuple[dict, dict]:
    """Label -> exported model (JSON form), and label -> where it came from."""
    models, info = {}, {}
    with tempfile.TemporaryDirectory(prefix="lim-mpc-bench-") as tmp:
        tmp = Path(tmp)
        if "batch" in wanted or "coupled" in wanted:
            if model_file and "coupled" not in wanted:
                models["batch"] = json.loads(Path(model_file).read_text())
                info["batch"] = {"source": model_file}
            else:
                model, coupled, meta = batch_models(None, tmp, "batch")
                models["batch"], info["batch"] = model, meta
                if coupled is not None:
                    models["coupled"] = coupled
                    info["coupled"] = {**meta, "source": "lim-core batch (coupled)",
                                       "order": len(coupled["A"])}
        for label, config in VARIANTS.items():
            if label in wanted:
                model, _, meta = batch_models(config, tmp, label)
                models[label], info[label] = model, meta
    for env, suffix in (("calm", ""), (ENVIRONMENT, f"@{ENVIRONMENT}")):
        if not any(s + suffix in wanted for s in SETS):
            continue
        t0 = time.perf_counter()
        sel = selection_models(plant, default_config(plant.info()), block=0, environment=env)
        run = sel.pop("run")
        (fits,) = run["methods"].values()  # the config's method only
        for s in SETS:
            label = s + suffix
            if label in wanted and s in sel:
                models[label] = model_to_dict(sel[s])
                ch = {c: d["sets"].get(s, {}) for c, d in fits["channels"].items()}
                info[label] = {"source": f"selection set {s!r} (block 0, {env})",
                               "trials": {c: e.get("trials") for c, e in ch.items()},
                               "approved_share": {c: e.get("approved_share")
                                                  for c, e in ch.items()},
                               "channel_orders": {c: e.get("order") for c, e in ch.items()},
                               "holdout_from_rest": {c: e.get("holdout", {}).get("from_rest")
                                                     for c, e in ch.items()},
                               "mimo_checks_from_rest": fits["mimo"].get(s, {}).get(
                                   "checks", {}).get("from_rest"),
                               "elapsed_s": round(time.perf_counter() - t0, 2)}
            elif label in wanted:
                info[label] = {"source": f"selection set {s!r} ({env})",
                               "note": "not identified"}
    if "ideal_thrust" in wanted:
        models["ideal_thrust"] = plant.reference_model()
        info["ideal_thrust"] = {"source": "linearised plant, thrust map on n"}
    if "ideal_dn" in wanted:
        models["ideal_dn"] = plant.reference_model(plain=True)
        info["ideal_dn"] = {"source": "linearised plant, plain dn"}
    return models, info


def check_targets(results: dict, qp: dict) -> dict:
    """Each target of issue 11 with the measured value and whether it is met."""
    t = {}
    runs = list(results.values())
    ok = all(r["stable"] and r["hard_violations"] == 0 and not r["failed"]
             and r["simulated_s"] >= r["duration_s"] - 1e-9 for r in runs)
    t["all_stable_no_violation_no_failed_qp"] = {"value": ok, "target": True, "met": ok}
    sk = results.get("station_keeping")
    if sk:
        for name, limit in (("dx", 1.0), ("dy", 0.5), ("dpsi", 1.0)):
            o = next(o for o in sk["outputs"] if o["name"] == name)
            t[f"station_keeping_rms_{name}"] = {
                "value": o["rms"], "target": f"<= {limit}",
                "met": o["rms"] is not None and o["rms"] <= limit}
    for scen, name, limit in (("repositioning", "dx", 120.0), ("approach", "dy", 90.0)):
        r = results.get(scen)
        if r:
            o = next(o for o in r["outputs"] if o["name"] == name)
            t[f"{scen}_settling_{name}_s"] = {
                "value": o["settling_s"], "target": f"<= {limit}",
                "met": o["settling_s"] is not None and o["settling_s"] <= limit}
    t["qp_median_ms"] = {"value": qp["median_ms"], "target": "<= 2",
                         "met": qp["median_ms"] <= 2.0}
    t["qp_p99_ms"] = {"value": qp["p99_ms"], "target": "<= 10", "met": qp["p99_ms"] <= 10.0}
    worst = max(r["wall_s"] for r in runs)
    t["run_wall_s_max"] = {"value": worst, "target": "<= 10", "met": worst <= 10.0}
    return t


FIRST_TUNING = {"output_scale": {"dy": 0.25}, "move_scale": {"delta": 2.0}}
"""The prototype's tuning where it differs from the ship's declared one."""


def robustness(plant, scenario, models: dict) -> dict:
    """Station keeping under the plant's tuning and under :data:`FIRST_TUNING`: the ideal
    model with its second input's (the pod angle's) gain scaled, and every model."""
    base = MpcModel.from_dict(plant.reference_model(plain=True))
    tunings = {"plant_tuning": MpcSettings.for_plant(plant),
               "first_tuning": MpcSettings.for_plant(plant, FIRST_TUNING)}
    out = {}
    for label, settings in tunings.items():
        rows = []
        for gain in (0.8, 1.0, 1.2, 1.4, 1.6, 2.0):
            B = base.B.copy()
            B[:, base.primary[1]] *= gain
            rows.append({"gain": gain, **_summary(run_scenario(
                plant, replace(base, B=B), scenario, settings))})
        out[label] = {"ideal_gain": rows, "models": {
            name: _summary(run_scenario(plant, m, scenario, settings))
            for name, m in models.items()}}
    return out


def _summary(r) -> dict:
    return {"stable": r.stable, "rms": {o.name: o.rms for o in r.outputs},
            "input_rms_deviation": {i.name: i.rms_deviation for i in r.inputs}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    ap.add_argument("--model", metavar="FILE", help="exported model for 'batch' (default: "
                    "run lim-core batch in a temporary folder)")
    ap.add_argument("--models", default=",".join(MODELS))
    ap.add_argument("--scenarios", default=None)
    ap.add_argument("--no-robustness", action="store_true")
    args = ap.parse_args(argv)
    plant = LngCarrier()
    wanted = [m for m in args.models.split(",") if m]
    bad = sorted(set(wanted) - set(MODELS))
    if bad:
        ap.error(f"--models: unknown {bad[0]!r} (known: {', '.join(MODELS)})")
    t_models = time.perf_counter()
    models, info = gather_models(plant, wanted, args.model)
    t_models = time.perf_counter() - t_models
    names = args.scenarios.split(",") if args.scenarios else builtin_scenarios(plant)
    scenarios = [load_scenario(s, plant) for s in names if s]
    # warm-up: numba compilation or cache load of the stepping kernel, OSQP import
    warm = load_scenario("repositioning", plant, {"scenario": {"duration_s": 80.0,
                                                                "transient_s": 10.0}})
    t0 = time.perf_counter()
    run_scenario(plant, next(iter(models.values())), warm)
    report = {"cpus": os.cpu_count(), "warmup_s": round(time.perf_counter() - t0, 3),
              "models_built_s": round(t_models, 1), "settings": MpcSettings.for_plant(
                  plant).to_dict(), "models": {}}
    for label in [m for m in wanted if m in models]:
        model = models[label]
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
    for label in wanted:
        if label not in models and label in info:
            report["models"][label] = {"info": info[label]}
    if not args.no_robustness:
        report["robustness"] = robustness(plant, load_scenario("station_keeping", plant),
                                          models)
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    print_report(report)
    return 0


def print_report(report: dict) -> None:
    print(f"models built in {report['models_built_s']} s; warm-up {report['warmup_s']} s")
    print("model          | SK rms dx  dy   dpsi  | repo settle dx | appr settle dy | "
          "speed peak dx settle | QP p50/p99 ms | wall max s | stable, no viol.")
    for label, rep in report["models"].items():
        if "scenarios" not in rep:
            print(f"{label:14s} | {rep['info'].get('note', 'no model')}")
            continue
        sc = rep["scenarios"]

        def out(scen, name, key, sc=sc):
            r = sc.get(scen)
            return None if r is None else next(o for o in r["outputs"]
                                               if o["name"] == name)[key]

        ok = rep["targets"]["all_stable_no_violation_no_failed_qp"]["met"]
        print(f"{label:14s} | {_f(out('station_keeping', 'dx', 'rms'))} "
              f"{_f(out('station_keeping', 'dy', 'rms'))} "
              f"{_f(out('station_keeping', 'dpsi', 'rms'))} | "
              f"{_f(out('repositioning', 'dx', 'settling_s'), 1):>14s} | "
              f"{_f(out('approach', 'dy', 'settling_s'), 1):>14s} | "
              f"{_f(out('speed_change', 'dx', 'peak_abs'), 2)} "
              f"{_f(out('speed_change', 'dx', 'settling_s'), 1)} | "
              f"{rep['qp']['median_ms']:.2f}/{rep['qp']['p99_ms']:.2f} | "
              f"{max(rep['wall_s'].values()):.2f} | {ok}")
    for label, rep in report["models"].items():
        if "targets" not in rep or label != "batch":
            continue
        for key, t in rep["targets"].items():
            print(f"target {key}: {t['value']} ({t['target']}) "
                  f"{'met' if t['met'] else 'NOT met'}")
    for label, rob in report.get("robustness", {}).items():
        print(f"station keeping, {label}: ideal, pod gain " + "; ".join(
            f"x{r['gain']}: " + _rms(r) for r in rob["ideal_gain"]))
        print("   models: " + "; ".join(f"{k}: {_rms(r)}" for k, r in rob["models"].items()))


def _rms(r: dict) -> str:
    return "/".join(_f(v, 2) for v in r["rms"].values()) + ("" if r["stable"] else " DIVERGED")


def _f(x, nd=3):
    return "-" if x is None else f"{x:.{nd}f}"


if __name__ == "__main__":
    sys.exit(main())
