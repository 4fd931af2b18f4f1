"""Benchmarks of decisions at scale, search and re-screening on a 12,800-trial database.

Run: ``python bench/store_groups.py`` (human figures) or ``--json``; ``--trials N`` for
another size. The trials are short synthetic ones (the figures measured here depend on the
row count, not on signal length, except re-screening, reported per trial), 1 in 20 with a
comment.

Measured: a filter count and a text search over comments and failed criteria (SQL, median
of 5), a bulk decision of every trial of a channel (one transaction) and its group undo,
and re-screening throughput (trials/s, 200 per batch, each batch one transaction).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from lim.core.base.trial import TrialResult, TrialSpec
from lim.core.base.verdict import CriterionResult, Verdict
from lim.core.plant import load_plant
from lim.core.screening.screen import load_criteria
from lim.data import Store, TrialFilter, prepare_trial
from lim.data.rescreening import prepare_rescreen, run_rescreen


def _trial(i: int, duration_s: float) -> tuple[TrialResult, Verdict]:
    channel = "n" if i % 2 == 0 else "delta"
    spec = TrialSpec.single(channel, 1.0, 10.0, i, duration_s)
    k = spec.n_steps + 1
    rng = np.random.default_rng(i)
    du = np.zeros((k, 2))
    du[:, 0 if channel == "n" else 1] = rng.normal(size=k)
    dy = np.cumsum(rng.normal(size=(k, 3)), axis=0) * 0.05
    passed = i % 3 != 0
    crit = (CriterionResult("max_abs_dx", float(np.abs(dy[:, 0]).max()), "0.5..7", passed,
                            "m", low=0.5, high=7.0, output="dx"),)
    return TrialResult(np.arange(k) * spec.dt_s, du, dy, (0.0, 0.0, 0.0), spec), Verdict(crit)


def build(path: Path, n: int, duration_s: float = 20.0) -> None:
    plant = load_plant(None)
    with Store.open(path, synchronous="NORMAL") as store:
        store.plants.register(plant.info(), "default")
        for start in range(0, n, 1000):
            prepared = [prepare_trial(*_trial(i, duration_s), plant.name,
                                      plant.parameter_hash())
                        for i in range(start, min(n, start + 1000))]
            store.trials.add_prepared(prepared)
        for i in range(1, n + 1, 20):
            store.decisions.comment(i, "ann",
                                    f"note {i}: dy looks {'small' if i % 40 else 'noisy'}")


def _median_ms(fn, repeat: int = 5) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=12_800)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "groups.db"
        t0 = time.perf_counter()
        build(db, args.trials)
        build_s = time.perf_counter() - t0
        with Store.open(db) as store:
            f = TrialFilter(channel="n", passed=False, decision="pending")
            figures = {
                "trials": args.trials, "build_s": round(build_s, 1),
                "count_filter_ms": _median_ms(lambda: store.trials.count(where=f)),
                "search_comments_ms": _median_ms(
                    lambda: store.trials.ids(TrialFilter(search="noisy"))),
                "search_criteria_ms": _median_ms(
                    lambda: store.trials.count(where=TrialFilter(search="abs_dx",
                                                                 channel="delta"))),
                "list_page_search_ms": _median_ms(
                    lambda: store.trials.list(where=TrialFilter(search="dy looks"),
                                              limit=200)),
            }
            t0 = time.perf_counter()
            group = store.decisions.decide_group(TrialFilter(channel="n"), "approve", "ann")
            figures["decide_group_ms"] = (time.perf_counter() - t0) * 1e3
            figures["decide_group_count"] = group.count
            t0 = time.perf_counter()
            undo = store.decisions.undo_group(group.id, "ann")
            figures["undo_group_ms"] = (time.perf_counter() - t0) * 1e3
            figures["undo_group_count"] = undo.undone
            crit = Path(tmp) / "c.toml"
            crit.write_text("[n.dx]\nmin_abs = 0\n")
            load_criteria(None)  # warm the plant's defaults
            job = prepare_rescreen(store, str(crit), TrialFilter(channel="n"))
            t0 = time.perf_counter()
            doc = run_rescreen(store, job)
            dt = time.perf_counter() - t0
            figures["rescreen_trials"] = doc["trials"]
            figures["rescreen_trials_per_s"] = round(doc["trials"] / dt)
            figures["rescreen_changed"] = doc["changed"]
    figures = {k: round(v, 1) if isinstance(v, float) else v for k, v in figures.items()}
    if args.json:
        json.dump(figures, sys.stdout)
        print()
    else:
        for k, v in figures.items():
            print(f"{k:24s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
