"""Deterministic small databases for the lim-tui tests (synthetic signals, fixed verdicts).

The signals are sines and seeded holds, and the verdicts are written by hand, so the
screens' content depends on nothing but this file (snapshots stay stable while the
simulator and the screening are tuned).
"""

from __future__ import annotations

import numpy as np

from lim.core.base.trial import TrialResult, TrialSpec
from lim.core.base.verdict import CriterionResult, Verdict
from lim.data import Store

PLANT_NAME = "lng_carrier_1to24"


def synthetic_trial(channel: str, std: float, period_s: float, seed: int,
                    duration_s: float = 100.0, dt_s: float = 0.1) -> TrialResult:
    """A trial whose input is a seeded hold sequence and whose outputs are sines."""
    spec = TrialSpec.single(channel, std, period_s, seed, duration_s, dt_s)
    t = np.arange(spec.n_steps + 1) * dt_s
    rng = np.random.default_rng([seed, 7])
    holds = rng.normal(0.0, std, size=int(np.ceil(duration_s / period_s)) + 1)
    du = np.zeros((t.size, 2))
    du[:, 0 if channel == "n" else 1] = holds[(t // period_s).astype(int)]
    w = 2 * np.pi / (period_s * 4)
    dy = np.column_stack([3.0 * np.sin(w * t + seed), 0.05 * np.sin(0.5 * w * t),
                          0.05 * np.cos(0.5 * w * t)])
    return TrialResult(t, du, dy, (0.0, 0.0, 0.0), spec)


def verdict(passed: bool, dx_peak: float = 3.0) -> Verdict:
    """A hand-written n-channel verdict: passes, or fails on max_abs_dx."""
    return Verdict((
        CriterionResult("max_abs_dx", dx_peak if passed else 9.5, "0.5..7", passed, "m",
                        low=0.5, high=7.0, output="dx"),
        CriterionResult("dx_zero_crossings", 6.0, ">= 2", True, low=2.0, output="dx"),
        CriterionResult("max_abs_dy", 0.05, "<= 0.1", True, "m", high=0.1, output="dy"),
        CriterionResult("max_abs_dpsi", 0.05, "<= 0.1", True, "deg", high=0.1,
                        output="dpsi"),
    ))


def make_db(path, n_trials: int = 6, duration_s: float = 100.0) -> list[int]:
    """A database of ``n_trials`` channel-n trials; odd seeds fail screening. Returns ids."""
    results = [synthetic_trial("n", 1.0 if k < 3 else 0.6, 10.0 if k % 3 else 20.0, k,
                               duration_s) for k in range(n_trials)]
    verdicts = [verdict(k % 2 == 0) for k in range(n_trials)]
    with Store.open(path) as store:
        return store.trials.add(results, verdicts, PLANT_NAME, "synthetic").ids
