"""Benchmark: the library's hot paths on this checkout and on another source tree, side by side.

Per tree, each figure in a process of its own: ``simulate_trials`` on ``--trials`` Table 1
trials of 600 s (trials/s; the kernel compiled or loaded beforehand, untimed),
``identify_channel_model`` on 40 simulated trials of each channel (s), and the cold start of
``lim-core --help`` (a fresh interpreter, best of 5, s). With ``--baseline TREE`` (a checkout
holding core/, data/ and tui/, of any layout since lim.core's sub-packages: the old flat
module names are tried too) the trees alternate round by round so both see the same machine
load, and the models of both must be the same to the last bit (their matrices' checksums are
compared).

Usage: ``python bench/core_trees.py [--baseline TREE] [--rounds 3] [--trials 1000] [--json]``
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: Where each piece lives: the layered name first, the flat one of the first layout after it.
MODULES = {"sim": ("lim.core.sim.simulate", "lim.core.simulate"),
           "trial": ("lim.core.base.trial", "lim.core.trial"),
           "ident": ("lim.core.ident.identification", "lim.core.identification"),
           "data": ("lim.core.ident.data", "lim.core.identification"),
           "carrier": ("lim.core.plants.lng_carrier",)}

CHANNELS = (("n", 1.0, 10.0, 400.0), ("delta", 2.0, 2.0, 200.0))
"""Identification workloads: channel, std, change period [s], trial length [s]."""

HELP = "from lim.core.cli.main import main\ntry: main(['--help'])\nexcept SystemExit: pass"


def _module(key: str):
    for name in MODULES[key]:
        try:
            return importlib.import_module(name)
        except ImportError:
            continue
    raise ImportError(f"none of {MODULES[key]}")


def measure(trials: int) -> dict:
    """This process's figures (run in a child, on the tree its PYTHONPATH names)."""
    import numpy as np

    sim, trial, ident, data = (_module(k) for k in ("sim", "trial", "ident", "data"))
    plant = _module("carrier").LngCarrier()
    designs = [("n", 1.0, 10.0), ("delta", 2.0, 2.0), ("n", 0.6, 30.0), ("delta", 5.0, 5.0)]
    specs = [trial.TrialSpec.single(*designs[i % 4], seed=i, duration_s=600.0, dt_s=0.1)
             for i in range(trials)]
    sim.simulate_trials(plant, specs[:2])  # compile or load the cached kernel
    t0 = time.perf_counter()
    for k in range(0, trials, 250):
        sim.simulate_trials(plant, specs[k:k + 250], chunk_trials=250)
    out: dict = {"simulate_trials_per_s": trials / (time.perf_counter() - t0)}
    for channel, std, period_s, duration_s in CHANNELS:
        results = sim.simulate_trials(plant, [
            trial.TrialSpec.single(channel, std, period_s, seed=10_000 + i,
                                   duration_s=duration_s, dt_s=0.1) for i in range(40)])
        ts = [data.ChannelTrial(i, r.du, r.dy, r.ua, True) for i, r in enumerate(results)]
        ident.identify_channel_model(ts[:10], plant.info(), channel)  # warm the caches
        t0 = time.perf_counter()
        model = ident.identify_channel_model(ts, plant.info(), channel)
        out[f"identify_{channel}_s"] = time.perf_counter() - t0
        lim = getattr(model, "model", model)
        out[f"model_{channel}_checksum"] = float(sum(np.sum(np.asarray(getattr(lim, m)) ** 2)
                                                     for m in ("A", "B", "C")))
    return out


def _env(tree: Path | None) -> dict:
    env = dict(os.environ)
    if tree is not None:  # a folder whose lim/ links to the tree's parts
        shim = Path(tempfile.gettempdir()) / f"lim-core-trees-{os.getpid()}"
        (shim / "lim").mkdir(parents=True, exist_ok=True)
        for part in ("core", "data", "tui"):
            link = shim / "lim" / part
            if link.is_symlink() or link.exists():
                link.unlink()
            link.symlink_to(tree.resolve() / part)
        env["PYTHONPATH"] = str(shim) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _child(tree: Path | None, trials: int) -> dict:
    env = _env(tree)
    out = subprocess.run([sys.executable, __file__, "--child", "--trials", str(trials)],
                         env=env, capture_output=True, text=True, cwd=tempfile.gettempdir())
    if out.returncode != 0:
        raise SystemExit(f"child failed on {tree or 'this checkout'}:\n{out.stderr}")
    doc = json.loads(out.stdout.strip().splitlines()[-1])
    cold = []
    for _ in range(5):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", HELP], env=env, capture_output=True, check=True,
                       cwd=tempfile.gettempdir())
        cold.append(time.perf_counter() - t0)
    doc["lim_core_help_cold_s"] = min(cold)
    return doc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", metavar="TREE", type=Path,
                    help="another source tree to measure too")
    ap.add_argument("--rounds", type=int, default=3, help="rounds, trees alternating")
    ap.add_argument("--trials", type=int, default=1000, help="trials simulated (x 600 s)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(measure(args.trials)))
        return 0
    trees: dict[str, Path | None] = {"this": None}
    if args.baseline:
        trees["baseline"] = args.baseline
    runs: dict[str, list[dict]] = {name: [] for name in trees}
    loads = []
    for r in range(args.rounds):
        for name in (list(trees) if r % 2 == 0 else list(reversed(trees))):
            runs[name].append(_child(trees[name], args.trials))
        loads.append(os.getloadavg()[0])
    figures = {name: {k: [doc[k] for doc in docs] for k in docs[0]} for name, docs in runs.items()}
    same = (len(trees) == 1 or all(
        len(set(figures["this"][k] + figures["baseline"][k])) == 1
        for k in figures["this"] if k.startswith("model_")))
    doc = {"figures": figures, "load_1min": loads, "same_models": same}
    if args.json:
        print(json.dumps(doc))
        return 0 if same else 1
    print(f"median [min-max] of {args.rounds} rounds, load {min(loads):.1f}-{max(loads):.1f}")
    print(f"{'figure':28s}" + "".join(f"{name:>26s}" for name in trees))
    for k in figures["this"]:
        if not k.startswith("model_"):
            print(f"{k:28s}" + "".join(
                f"{statistics.median(v):>12.4g} [{min(v):.4g}-{max(v):.4g}]".rjust(26)
                for v in (figures[name][k] for name in trees)))
    print(f"models the same to the last bit: {'yes' if same else 'NO'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
