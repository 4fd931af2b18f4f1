"""Benchmarks of the trial store (SPEC section 7): codec, inserts, listing, decisions.

Run: ``python bench/store.py`` (human figures) or ``python bench/store.py --json``.
Everything is built in a temporary directory from 600-s trials (dt 0.1 s, 6001 samples)
simulated on the default plant and screened with the default criteria, so rows, signals
and criteria are realistic.

Targets: a decision durable within 5 ms median; listing 10,000 trials within 200 ms; the
sweep needs >= 500 trials/s end to end, so the insert-only rate (parent process) must be
well above that and encoding (in workers) cheap per core.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from lim.core.base.trial import TrialSpec
from lim.core.plant import load_plant
from lim.core.screening.screen import load_criteria, screen
from lim.core.sim.simulate import simulate_trials
from lim.data import CODECS, Store, decode_signals, encode_signals, prepare_trial


def simulated(n_base: int) -> tuple[list, list, str, str]:
    """``n_base`` realistic trials (half channel n, half delta) and their verdicts."""
    plant = load_plant(None)
    specs = [TrialSpec.single("n", 1.0 + 0.2 * (i % 3), (10.0, 30.0, 68.0)[i % 3], i, 600.0)
             if i % 2 == 0 else
             TrialSpec.single("delta", 5.0 + 5.0 * (i % 3), (10.0, 30.0)[i % 2], i, 600.0)
             for i in range(n_base)]
    results = simulate_trials(plant, specs)
    config = load_criteria()
    return results, [screen(r, config) for r in results], plant.name, plant.parameter_hash()


def variant(result, seed: int):
    """The same signals under a new seed: a distinct key, realistic bytes."""
    spec = result.spec
    return dataclasses.replace(result, spec=dataclasses.replace(spec, seed=seed))


def per_call_ms(fn, items, repeat: int = 1) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        for x in items:
            fn(x)
        best = min(best, (time.perf_counter() - t0) / len(items) * 1e3)
    return best


def bench_codecs(results) -> dict:
    out = {}
    for codec in CODECS:
        encoded = [encode_signals(r, codec) for r in results]
        err = max(float(np.max(np.abs(decode_signals(e)[2] - r.dy) /
                               np.maximum(np.abs(r.dy), 1e-12)))
                  for e, r in zip(encoded, results, strict=True))
        out[codec] = {
            "kB_per_trial": statistics.mean(e.nbytes for e in encoded) / 1e3,
            "encode_ms": per_call_ms(lambda r, c=codec: encode_signals(r, c), results, 3),
            "decode_ms": per_call_ms(decode_signals, encoded, 3),
            "max_rel_error_dy": err,
        }
    raw = results[0].du.nbytes + results[0].dy.nbytes
    out["raw_float64_kB"] = raw / 1e3
    return out


def build(path: Path, results, verdicts, name, phash, n: int, batch: int,
          synchronous: str) -> dict:
    """Insert ``n`` trials in batches; returns prepare and insert rates and size."""
    prepared_ms, insert_s, t_build = [], 0.0, time.perf_counter()
    with Store.open(path, synchronous=synchronous) as store:
        for start in range(0, n, batch):
            idx = range(start, min(n, start + batch))
            t0 = time.perf_counter()
            prepared = [prepare_trial(variant(results[i % len(results)], i),
                                      verdicts[i % len(results)], name, phash) for i in idx]
            t1 = time.perf_counter()
            store.trials.add_prepared(prepared)
            insert_s += time.perf_counter() - t1
            prepared_ms.append((t1 - t0) / len(idx) * 1e3)
        store.db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    return {"trials": n, "batch": batch, "synchronous": synchronous,
            "prepare_ms_per_trial": statistics.median(prepared_ms),
            "prepare_rate_per_core": 1e3 / statistics.median(prepared_ms),
            "insert_rate_trials_per_s": n / insert_s,
            "build_s": time.perf_counter() - t_build,
            "db_kB_per_trial": path.stat().st_size / n / 1e3}


def timed(fn, repeat: int) -> dict:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return {"median_ms": statistics.median(times), "max_ms": max(times)}


def bench_reads(path: Path) -> dict:
    t0 = time.perf_counter()
    store = Store.open(path)
    open_ms = (time.perf_counter() - t0) * 1e3
    with store:
        n = store.trials.count()
        return {
            "open_ms": open_ms,
            f"list_all_{n}_ms": timed(lambda: store.trials.list(), 10),
            "list_channel_pending_ms": timed(
                lambda: store.trials.list(channel="n", decision="pending"), 10),
            "list_page_100_ms": timed(lambda: store.trials.list(limit=100, offset=5000), 20),
            "count_by_channel_ms": timed(store.trials.count_by_channel, 20),
            "get_trial_ms": timed(lambda: store.trials.get(n // 2), 50),
            "next_pending_ms": timed(lambda: store.trials.next_pending(after_id=n // 3), 50),
        }


def bench_decisions(path: Path, synchronous: str, n: int = 200) -> dict:
    with Store.open(path, synchronous=synchronous) as store:
        times = []
        for i in range(1, n + 1):
            t0 = time.perf_counter()
            store.decisions.decide(i, "approve" if i % 4 else "reject", "bench")
            times.append((time.perf_counter() - t0) * 1e3)
    times.sort()
    return {"synchronous": synchronous, "decisions": n, "median_ms": statistics.median(times),
            "p95_ms": times[int(0.95 * len(times)) - 1], "max_ms": times[-1]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    ap.add_argument("--trials", type=int, default=10_000, help="trials in the listing DB")
    ap.add_argument("--batch", type=int, default=100, help="trials per insert transaction")
    args = ap.parse_args(argv)

    results, verdicts, name, phash = simulated(64)
    doc = {"samples_per_trial": int(results[0].t_s.size), "codecs": bench_codecs(results)}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        doc["insert"] = [build(tmp / f"ins-{s}.db", results, verdicts, name, phash, 2000,
                               args.batch, s) for s in ("FULL", "NORMAL")]
        big = tmp / "big.db"
        doc["build_listing_db"] = build(big, results, verdicts, name, phash, args.trials,
                                        args.batch, "FULL")
        doc["reads"] = bench_reads(big)
        doc["decisions"] = [bench_decisions(big, s) for s in ("FULL", "NORMAL")]
    if args.json:
        json.dump(doc, sys.stdout, indent=None)
        sys.stdout.write("\n")
    else:
        render(doc)
    return 0


def render(doc: dict) -> None:
    print(f"Store benchmarks ({doc['samples_per_trial']} samples per trial)")
    c = doc["codecs"]
    print(f"  signals raw float64: {c['raw_float64_kB']:.1f} kB/trial")
    for codec, r in c.items():
        if isinstance(r, dict):
            print(f"  codec {codec}: {r['kB_per_trial']:.1f} kB/trial, encode "
                  f"{r['encode_ms']:.2f} ms ({1e3 / r['encode_ms']:.0f}/s per core), decode "
                  f"{r['decode_ms']:.2f} ms, max rel error dy {r['max_rel_error_dy']:.1e}")
    for r in [*doc["insert"], doc["build_listing_db"]]:
        print(f"  {r['trials']} trials, batch {r['batch']}, synchronous={r['synchronous']}: "
              f"insert only {r['insert_rate_trials_per_s']:.0f} trials/s; prepare (encode, "
              f"hash, rows) {r['prepare_ms_per_trial']:.2f} ms = "
              f"{r['prepare_rate_per_core']:.0f}/s per core; DB {r['db_kB_per_trial']:.1f} "
              f"kB/trial")
    for k, v in doc["reads"].items():
        print(f"  {k}: " + (f"{v:.1f} ms" if isinstance(v, float) else
                            f"median {v['median_ms']:.2f} ms, max {v['max_ms']:.2f} ms"))
    for r in doc["decisions"]:
        print(f"  decision commit (synchronous={r['synchronous']}, {r['decisions']}): median "
              f"{r['median_ms']:.2f} ms, p95 {r['p95_ms']:.2f} ms, max {r['max_ms']:.2f} ms")


if __name__ == "__main__":
    sys.exit(main())
