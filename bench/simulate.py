"""Benchmark: batch RK4 on the default plant against a per-trial solve_ivp loop (SPEC 7).

2,000 trials of 600 s at dt 0.1 s (fixed-step RK4, deviations kept), simulated through
``lim.core.sim.simulate.simulate_trials`` in chunks (input design, simulation and packaging of
the TrialResults all timed), then a few of the same trials with
``scipy.integrate.solve_ivp(max_step=0.1)`` on ``plant.derivatives``. The two paths must
agree. JIT compilation (or loading the cached machine code) is excluded from the timed
figure and reported as ``first_call_s``.

Usage: ``python bench/simulate.py [--trials 2000] [--baseline-trials 3] [--json]``
Targets: trials_per_s >= 1000 and ratio >= 1000.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

from lim.core.base.signals import design_inputs
from lim.core.base.trial import TrialSpec
from lim.core.plants.lng_carrier import LngCarrier
from lim.core.sim.simulate import simulate_commands, simulate_trials


def make_specs(n_trials: int, duration_s: float, dt_s: float) -> list[TrialSpec]:
    """Alternate Table 1 designs of both channels, one seed each."""
    designs = [("n", 1.0, 10.0), ("delta", 2.0, 2.0), ("n", 0.6, 30.0), ("delta", 5.0, 5.0)]
    return [TrialSpec.single(*designs[i % len(designs)], seed=i, duration_s=duration_s,
                             dt_s=dt_s) for i in range(n_trials)]


def time_fast(plant, specs, chunk: int) -> tuple[float, float, float]:
    """Seconds for all trials (end to end), kernel-only seconds, and max |dx| seen."""
    total = kernel = 0.0
    peak = 0.0
    for start in range(0, len(specs), chunk):
        part = specs[start:start + chunk]
        t0 = time.perf_counter()
        results = simulate_trials(plant, part, chunk_trials=chunk)
        total += time.perf_counter() - t0
        peak = max(peak, max(float(np.nanmax(np.abs(r.dy[:, 0]))) for r in results))
        del results
        cmd = np.stack([design_inputs(plant, s)[0][:-1] for s in part])
        t0 = time.perf_counter()
        simulate_commands(plant, cmd, part[0].dt_s)
        kernel += time.perf_counter() - t0
    return total, kernel, peak


def solve_ivp_trial(plant, spec: TrialSpec):
    """One trial with solve_ivp (RK45, max_step = dt) on the numpy derivatives."""
    cmd = design_inputs(plant, spec)[0]
    dt, k_max = spec.dt_s, spec.n_steps - 1
    t_eval = np.arange(spec.n_steps + 1) * dt

    def rhs(t, s):
        k = min(int(np.floor(t / dt + 1e-9)), k_max)
        return plant.derivatives(s[None], cmd[k][None])[0]

    sol = solve_ivp(rhs, (0.0, spec.duration_s), plant.initial_state(), max_step=dt,
                    t_eval=t_eval)
    x, y, psi = plant.pose(sol.y.T)
    from lim.core.base.deviations import deviations

    return deviations(t_eval, x, y, psi, plant.operating_point.speed_mps)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=2000)
    ap.add_argument("--duration", type=float, default=600.0, help="trial length [s]")
    ap.add_argument("--dt", type=float, default=0.1, help="step [s]")
    ap.add_argument("--chunk", type=int, default=250, help="trials simulated together")
    ap.add_argument("--baseline-trials", type=int, default=3)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)

    plant = LngCarrier()
    specs = make_specs(args.trials, args.duration, args.dt)
    t0 = time.perf_counter()
    simulate_trials(plant, specs[:2])  # compile or load the cached kernel
    first_call = time.perf_counter() - t0

    total, kernel, _ = time_fast(plant, specs, args.chunk)
    fast_rate = len(specs) / total
    kernel_rate = len(specs) / kernel

    base = specs[:args.baseline_trials]
    t0 = time.perf_counter()
    ref = [solve_ivp_trial(plant, s) for s in base]
    base_time = time.perf_counter() - t0
    base_rate = len(base) / base_time

    fast = simulate_trials(plant, base)
    generic = simulate_trials(plant, base, method="generic")
    err_ivp = max(float(np.max(np.abs(r - f.dy))) for r, f in zip(ref, fast, strict=True))
    err_generic = max(float(np.max(np.abs(g.dy - f.dy)))
                      for g, f in zip(generic, fast, strict=True))
    scale = max(float(np.max(np.abs(f.dy))) for f in fast)
    # solve_ivp runs at its default tolerances (rtol 1e-3) straight across the command
    # changes, so it is the less accurate of the two: agree within 1 % of the deviations'
    # range (tests/test_simulate.py checks 0.1 % against a tight reference)
    agree = err_ivp <= 1e-2 * max(scale, 1.0) and err_generic <= 1e-9 * max(scale, 1.0)

    doc = {"trials_per_s": fast_rate, "baseline_trials_per_s": base_rate,
           "ratio": fast_rate / base_rate, "trials": len(specs), "duration_s": args.duration,
           "dt_s": args.dt, "kernel_trials_per_s": kernel_rate, "first_call_s": first_call,
           "baseline_trials": len(base), "max_abs_diff_solve_ivp": err_ivp,
           "max_abs_diff_generic_rk4": err_generic, "agree": agree,
           "targets_met": bool(fast_rate >= 1000 and fast_rate / base_rate >= 1000 and agree)}
    if args.json:
        print(json.dumps(doc))
    else:
        print(f"{len(specs)} trials x {args.duration:g} s at dt {args.dt:g} s (RK4, deviations "
              f"kept), chunks of {args.chunk}")
        print(f"  simulate_trials (design + simulate + package): {fast_rate:8.1f} trials/s "
              f"({total:.2f} s)")
        print(f"  compiled kernel alone:                         {kernel_rate:8.1f} trials/s")
        print(f"  first call (JIT compile or cache load):        {first_call:8.2f} s, untimed")
        print(f"  solve_ivp loop (RK45, max_step {args.dt:g}) on {len(base)} trials: "
              f"{base_rate:.3f} trials/s")
        print(f"  ratio: {fast_rate / base_rate:.0f}")
        print(f"  agreement: max |diff| vs solve_ivp {err_ivp:.2e}, vs generic numpy RK4 "
              f"{err_generic:.2e} (deviations up to {scale:.3g}) -> "
              f"{'ok' if agree else 'MISMATCH'}")
        print(f"  targets (>= 1000 trials/s, ratio >= 1000): "
              f"{'met' if doc['targets_met'] else 'NOT met'}")
    return 0 if agree else 1


if __name__ == "__main__":
    sys.exit(main())
