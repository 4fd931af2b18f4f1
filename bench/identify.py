"""Benchmark: multi-trial identification by lim against the ``nfoursid`` package (SPEC 7).

Data: the synthetic ship-like system of :mod:`synthetic` (one input driving a
first-order speed response integrated into ``dx``, and a first-order yaw rate integrated into
``dpsi`` and, through the heading, into ``dy``: three integrating outputs, minimal order 4),
sampled at 1 s, band-limited-white-noise input (std 1, change period 10 s), white measurement
noise (std 0.01 m, 0.01 m, 0.01 deg), trials from rest, generated from fixed seeds.

Cases: 20 trials x 600 samples, 100 trials x 600 samples, one record of 8,000 samples; plus
100 trials x 6,001 samples at 0.1 s through the whole channel pipeline (decimation to 1 s,
hold-out split, fits) for lim alone. lim identifies from the trials as trials (stacked Hankel
matrices, one factorisation). nfoursid takes a single record only, so for the multi-trial cases
its only option is the concatenation of the trials (the boundaries then look like dynamics to
it); it is run when its memory need fits (it computes a full SVD whose right factor is
``N x N`` for ``N`` samples, e.g. 27 GiB for 60,000 samples), and is reported as not run
otherwise. Both get the same horizon (``num_block_rows``) and the order lim chose.

Fit: MATLAB ``compare`` formula per output on 5 fresh validation trials (other seeds), initial
state estimated by least squares for both models, mean over the (three, all excited) outputs.
Time: estimation only (lim: ``lim.core.ident.subspace.identify``; nfoursid: constructor,
``subspace_identification`` and ``system_identification``), best of ``--repeat`` runs for lim.

Memory: ``tracemalloc`` peak of lim's identification at 50 and 100 trials (linear: ratio ~2).

BLAS threads: ``--blas-threads N`` re-runs the script with ``OPENBLAS_NUM_THREADS=N`` (and
``OMP_NUM_THREADS``) for both tools; on a loaded 2-core machine OpenBLAS threads contend and
``--blas-threads 1`` is faster for lim's small matrices. The setting is reported.

Usage: ``python bench/identify.py [--json] [--repeat 3] [--horizon 20] [--blas-threads N]``
Targets: lim fit >= nfoursid fit, speedup >= 20, 100 trials x 600 samples in under 0.5 s.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

from lim.core.ident import subspace
from lim.core.ident.checks import from_rest_fit
from lim.core.ident.data import ChannelTrial, model_data
from lim.core.ident.identification import identify_channel_model
from lim.core.plant.info import ChannelInfo, InputInfo, OutputInfo, PlantInfo

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # test-only systems
from synthetic import ShipLikeSystem, simulate_trials  # noqa: E402

TS_S = 1.0
NOISE = np.array([0.01, 0.01, 0.01])
SEED = 2024
VALIDATION_SEED = 4242


def data(n_trials: int, n_samples: int, seed: int, ts_s: float = TS_S):
    a, b, c = ShipLikeSystem().discrete(ts_s)
    return simulate_trials(a, b, c, n_trials, n_samples, int(round(10 / ts_s)), 1.0, seed,
                           NOISE)


def mean_fit(a, b, c, d, us, ys) -> float:
    fits = []
    for u, y in zip(us, ys, strict=True):
        x0 = subspace.estimate_x0(a, b, c, d, u, y)
        fits.append(subspace.fit_percent(y, subspace.simulate(a, b, c, d, u, x0)))
    return float(np.mean(fits))


def run_lim(us, ys, horizon: int, repeat: int):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = subspace.identify(us, ys, horizon=horizon)
        best = min(best, time.perf_counter() - t0)
    return r, best


def nfoursid_memory_gib(n_samples: int, horizon: int) -> float:
    cols = n_samples - 2 * horizon + 1
    return 2.0 * cols * cols * 8 / 2**30  # V of the full SVD plus LAPACK work of that size


def available_gib() -> float:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) / 2**20
    except OSError:
        pass
    return float("nan")


def run_nfoursid(u, y, horizon: int, order: int):
    import pandas as pd
    from nfoursid.nfoursid import NFourSID

    df = pd.DataFrame(np.hstack([u, y]), columns=["u", "dx", "dy", "dpsi"])
    t0 = time.perf_counter()
    n4 = NFourSID(df, output_columns=["dx", "dy", "dpsi"], input_columns=["u"],
                  num_block_rows=horizon)
    n4.subspace_identification()
    model, _ = n4.system_identification(rank=order)
    return model, time.perf_counter() - t0


def case(name: str, us, ys, val_u, val_y, horizon: int, repeat: int, note: str) -> dict:
    r, lim_s = run_lim(us, ys, horizon, repeat)
    lim_fit = mean_fit(r.A, r.B, r.C, r.D, val_u, val_y)
    samples = int(sum(u.shape[0] for u in us))
    out = {"name": name, "samples": samples, "trials": len(us), "order": r.order,
           "lim_s": lim_s, "lim_fit": lim_fit, "nfoursid_s": None, "nfoursid_fit": None,
           "speedup": None, "nfoursid_input": note}
    need, have = nfoursid_memory_gib(samples, horizon), available_gib()
    if not need < 0.5 * have:
        out["nfoursid_note"] = (f"not run: its full SVD needs about {need:.1f} GiB, "
                                f"{have:.1f} GiB available")
        return out
    u, y = np.concatenate(us), np.concatenate(ys)
    try:
        m, n4_s = run_nfoursid(u, y, horizon, r.order)
    except MemoryError as exc:
        out["nfoursid_note"] = f"failed: MemoryError ({exc})"
        return out
    out.update(nfoursid_s=n4_s, speedup=n4_s / lim_s,
               nfoursid_fit=mean_fit(m.a, m.b, m.c, m.d, val_u, val_y))
    return out


PIPELINE_PLANT = PlantInfo(
    "ship-like", "", (InputInfo("u", "-", "", -10.0, 10.0, 0.0),),
    (OutputInfo("dx", "m"), OutputInfo("dy", "m"), OutputInfo("dpsi", "deg")), 1.1,
    {"u": ChannelInfo("u", (1.0,), (10.0,), 600.0, 1.0, "dx", "dx")})
"""The synthetic system declared as a one-input plant, for the channel pipeline."""


def pipeline_case(horizon: int, repeat: int) -> dict:
    """100 trials of 600 s at 0.1 s: decimation, hold-out and fits included (lim only)."""
    us, ys = data(100, 6001, SEED, ts_s=0.1)
    trials = [ChannelTrial(i, u, y) for i, (u, y) in enumerate(zip(us, ys, strict=True))]
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        m = identify_channel_model(trials, PIPELINE_PLANT, "u", dt_s=0.1, ts_s=TS_S,
                                   method="subspace", input_map="identity", horizon=horizon)
        best = min(best, time.perf_counter() - t0)
    held = [t for t in trials if t.trial_id in set(m.identification["holdout_ids"])]
    vs, hy = model_data(held, m.input_map, 0.1, TS_S)
    fits = from_rest_fit(m.A, m.B, m.C, m.D, vs, hy)["pooled"]
    return {"name": "100x6001 at 0.1 s, whole channel pipeline (subspace)", "samples": 100 * 6001,
            "trials": 100, "order": m.order, "lim_s": best, "lim_fit": float(np.mean(fits)),
            "nfoursid_s": None, "nfoursid_fit": None, "speedup": None,
            "nfoursid_note": "not run (lim pipeline only; from-rest fit on its 20 held-out "
                             "trials)"}


def memory_check(horizon: int) -> dict:
    peaks = {}
    for n in (50, 100):
        us, ys = data(n, 600, SEED)
        tracemalloc.start()
        subspace.identify(us, ys, horizon=horizon)
        peaks[n] = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
    return {"peak_mib_50_trials": peaks[50], "peak_mib_100_trials": peaks[100],
            "ratio": peaks[100] / peaks[50],
            "data_mib_100_trials": 100 * 600 * 4 * 8 / 2**20}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    ap.add_argument("--repeat", type=int, default=3, help="lim runs per case (best is kept)")
    ap.add_argument("--horizon", type=int, default=20, help="block rows for both tools")
    ap.add_argument("--blas-threads", type=int, default=None,
                    help="re-run with OPENBLAS_NUM_THREADS set to this")
    args = ap.parse_args(argv)
    if args.blas_threads is not None and \
            os.environ.get("OPENBLAS_NUM_THREADS") != str(args.blas_threads):
        env = dict(os.environ, OPENBLAS_NUM_THREADS=str(args.blas_threads),
                   OMP_NUM_THREADS=str(args.blas_threads))
        os.execve(sys.executable, [sys.executable, *sys.argv], env)
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "default")

    val_u, val_y = data(5, 600, VALIDATION_SEED)
    concat = "the trials concatenated into one record (its only multi-trial option)"
    cases = []
    for name, n_trials, n_samples in (("20x600", 20, 600), ("100x600", 100, 600),
                                      ("1x8000", 1, 8000)):
        us, ys = data(n_trials, n_samples, SEED)
        note = concat if n_trials > 1 else "the same single record"
        cases.append(case(name, us, ys, val_u, val_y, args.horizon, args.repeat, note))
    cases.append(pipeline_case(args.horizon, args.repeat))
    mem = memory_check(args.horizon)

    if args.json:
        json.dump({"cases": cases, "memory": mem, "horizon": args.horizon,
                   "blas_threads": threads}, sys.stdout, indent=1)
        print()
        return 0
    print(f"identification bench (horizon {args.horizon}, BLAS threads {threads}, fit = mean "
          "over dx, dy, dpsi on 5 validation trials)")
    print(f"{'case':<44} {'samples':>8} {'n':>2} {'lim s':>8} {'nfoursid s':>10} "
          f"{'speedup':>8} {'lim fit':>8} {'n4sid fit':>9}")
    for c in cases:
        def f(v, fmt):
            return format(v, fmt) if v is not None else "-"
        print(f"{c['name']:<44} {c['samples']:>8} {c['order']:>2} {c['lim_s']:>8.3f} "
              f"{f(c['nfoursid_s'], '10.2f'):>10} {f(c['speedup'], '8.0f'):>8} "
              f"{c['lim_fit']:>8.3f} {f(c['nfoursid_fit'], '9.3f'):>9}")
        if c.get("nfoursid_note"):
            print(f"    nfoursid {c['nfoursid_note']}")
        elif c.get("nfoursid_input"):
            print(f"    nfoursid got {c['nfoursid_input']}")
    print(f"memory (tracemalloc peak of lim): 50 trials {mem['peak_mib_50_trials']:.1f} MiB, "
          f"100 trials {mem['peak_mib_100_trials']:.1f} MiB, ratio {mem['ratio']:.2f} "
          f"(data of 100 trials: {mem['data_mib_100_trials']:.1f} MiB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
