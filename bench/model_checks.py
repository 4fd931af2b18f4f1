"""Benchmark: the MPC-grade model checks of the batch's LIMs, per seed block (issue 9).

For each seed block (default first_seed 7000, 14000, 21000: none of them tuned on; the one
tuned number of the method, the order rule's 0.5-point tolerance, was set on block 0) this runs
``lim-core batch``'s pipeline in a temporary database (the Table 1 grid, 20 seeds a cell,
auto-approval, every 5th approved trial held out) and prints every check of each model:

- channel models n and delta (structured: exact integrators, stable rate dynamics; n through
  the pair map, delta through the achieved pod angle), checked on their held-out trials;
- beside them, the paper's plain model of channel n (``--input-map none``: linear in dn), on
  the same trials;
- the MIMO model (block-diagonal merge) and the coupled refinement, both on the same combined
  trials.

Checks: fit from rest (pooled, worst trial), k steps ahead at 10, 30, 60 s (moving-horizon
observer over the preceding 60 s), poles (spectral radius, largest non-integrator, integrators,
unstable), held steps against the plant (n +-1, delta +-2 deg at 100, 200, 400 s), and the
MATLAB-``compare`` fit with x0 estimated (labelled). Time to identify: per channel the
identification record's timings (initial poles by subspace, variable-projection refinement,
order scan); plus one channel from 100 trials (600 samples at 1 s) with the automatic order and
with a fixed order (the issue's "100 trials under 1 s with refinement"); and the batch's wall
time (target: under a minute).

Usage: ``python bench/model_checks.py [--json] [--blocks 7000,14000,21000]``
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path


def run_block(first_seed: int) -> dict:
    from lim.core.ident.checks import headline
    from lim.core.pipeline.batch import run_batch
    from lim.core.pipeline.batch_config import load_batch_config
    from lim.core.pipeline.workflow import identify_trials, model_from_store
    from lim.data import Store

    with tempfile.TemporaryDirectory() as folder:
        config = replace(load_batch_config(None), first_seed=first_seed,
                         model_path=str(Path(folder) / "lim-model.json"))
        t0 = time.perf_counter()
        with Store.open(Path(folder) / "lim.db") as store:
            result = run_batch(store, config)
            wall = time.perf_counter() - t0
            out = {"first_seed": first_seed, "batch_wall_s": wall, "models": {}}
            for name, m in result.models.items():
                checks = m["checks"]
                _, model = model_from_store(store, m["model_id"])
                entry = {"model_id": m["model_id"], "order": m["order"],
                         "inputs": list(model.input_names), "headline": headline(checks),
                         "checks": checks}
                if name in ("n", "delta"):
                    entry["timings_s"] = model.identification.get("timings", {})
                    entry["order_reason"] = model.identification.get("order_reason")
                out["models"][name] = entry
            # the paper's plain dn model, on the same approved trials and hold-out
            ids = store.models.get(result.models["n"]["model_id"])["provenance"]["trial_ids"]
            plain = identify_trials(store, "n", ids,
                                    **{**config.identification.for_channel("n"),
                                       "input_map": "none"})
            out["models"]["n_plain_dn"] = {"model_id": plain.model_id,
                                           "order": plain.model.order,
                                           "inputs": list(plain.model.input_names),
                                           "headline": headline(plain.model.checks),
                                           "checks": plain.model.checks}
    return out


def timing_100_trials() -> dict:
    """One channel from 100 trials of 600 samples at 1 s (60,000 samples), as the issue
    states the target: automatic order (scan + final fit) and a fixed rate order."""
    import numpy as np

    from lim.core.base.trial import TrialSpec
    from lim.core.ident.data import ChannelTrial
    from lim.core.ident.identification import identify_channel_model
    from lim.core.plant import load_plant
    from lim.core.sim.simulate import simulate_trials

    plant = load_plant(None)
    info = plant.info()
    out = {}
    for channel, std, period in (("n", 0.8, 20.0), ("delta", 2.0, 2.0)):
        specs = [TrialSpec.single(channel, std, period, 900_000 + k, 600.0) for k in range(100)]
        trials = [ChannelTrial(k, r.du, r.dy, r.ua, True)
                  for k, r in enumerate(simulate_trials(plant, specs)) if r.ok]
        row = {"trials": len(trials), "samples_at_1s": int(sum(len(t.dy) // 10 for t in trials))}
        for label, order in (("auto_order", None), ("fixed_order", 2)):
            t0 = time.perf_counter()
            model = identify_channel_model(trials, info, channel, holdout_every=0, order=order)
            row[f"{label}_s"] = time.perf_counter() - t0
            row[f"{label}_timings_s"] = {k: float(v) for k, v in
                                         model.identification["timings"].items()}
            row[f"{label}_rate_order"] = model.identification["order"]
        row["max_non_integrator_pole"] = float(np.max(np.abs(np.linalg.eigvals(model.A))
                                                      [np.abs(np.linalg.eigvals(model.A))
                                                       < 1 - 1e-9]))
        out[channel] = row
    return out


def render(doc: dict) -> None:
    for block in doc["blocks"]:
        print(f"block first_seed {block['first_seed']}: batch {block['batch_wall_s']:.1f} s")
        for name, m in block["models"].items():
            h = m["headline"]

            def f(d):
                return " ".join(f"{o} {v:.1f}" for o, v in d.items() if v is not None)

            print(f"  {name:12s} order {m['order']:2d}  from rest: {f(h['from_rest'])}  |  "
                  f"{h['kstep_horizon_s']:.0f} s ahead: {f(h['kstep'])}  |  max pole "
                  f"{h['max_non_integrator_pole']:.4f}, unstable {h['unstable_poles']}  |  "
                  f"step err {h['worst_step_error_pct'] or 0:.1f} %")
    for ch, row in doc["timing_100_trials"].items():
        print(f"100 trials of channel {ch}: automatic order {row['auto_order_s']:.2f} s "
              f"(rate order {row['auto_order_rate_order']}), fixed order "
              f"{row['fixed_order_s']:.2f} s")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--blocks", default="7000,14000,21000")
    args = ap.parse_args(argv)
    blocks = [int(b) for b in args.blocks.split(",") if b.strip()]
    doc = {"blocks": [run_block(b) for b in blocks], "timing_100_trials": timing_100_trials()}
    if args.json:
        json.dump(doc, sys.stdout, default=float)
        print()
    else:
        render(doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
