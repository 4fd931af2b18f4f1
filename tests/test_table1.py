"""Table 1 of the paper on the default plant (SPEC section 3, last calibration row): with the
default durations every Table 1 cell accepts at least 5 % of seeds, and the cells with much
longer periods (n: 68 and 100 s; delta: 30 s) accept less than every Table 1 cell of the
same std.

Seeds a cell, from the spread: the README's two sweeps were measured on 30 blocks (first
seeds 0, 1000, ..., 29000, 100 seeds a cell; across blocks a cell's acceptance varies as a
binomial's does). Pooled over those 3,000 seeds the closest comparisons are n's std 0.6 at
30 s against 68 s (19.4 % and 10.8 %) and delta's std 1.5 at 1 s against 30 s (20.6 % and
3.5 %) and against 5 % (20.6 %). With the seeds below every assertion is at least 3 binomial
standard errors from failing at those rates (n at 360 seeds: 3.2 SE, the next 3.9 SE; delta
at 80 seeds: 3.4 SE). The 40 seeds of before gave n 1.1 SE: it failed on 13 of the 30
blocks.

Block 0 by default (``LIM_TEST_BLOCK`` rotates it, tests/blocks.py). Checked after the seeds
were chosen on blocks 100000, 110000, 120000, 130000, 140000, never looked at before: see
the report of branch ``stats`` (README's Table 1 gives the measured map with its spread).
"""

import numpy as np
import pytest
from blocks import block

from lim.core.plant import load_plant
from lim.core.plants.lng_table1 import (
    DEFAULT_DURATION_S,
    LONG_PERIOD_S,
    TABLE1_PERIOD_S,
    TABLE1_STD,
)
from lim.core.screening.screen import load_criteria, screen_batch
from lim.core.sim.simulate import simulate_trials
from lim.core.study.sweep import SweepGrid

SEEDS = {"n": 360, "delta": 80}
"""Seeds a cell: each assertion 3 standard errors or more from failing (module docstring)."""

FIRST_SEED = block(0)

MUCH_LONGER_S = {"n": 68.0, "delta": 30.0}
"""The shortest period SPEC section 3 calls much longer than Table 1's."""


def acceptance(channel: str, periods: tuple) -> dict:
    """(std, period) -> share of SEEDS[channel] seeds accepted, one cell simulated at a time
    (a cell of 360 trials of 400 s is some 100 MB of results)."""
    plant, config = load_plant(None), load_criteria(None)
    out = {}
    for std in TABLE1_STD[channel]:
        for period in periods:
            grid = SweepGrid(channel, (std,), (period,), SEEDS[channel],
                             DEFAULT_DURATION_S[channel], first_seed=FIRST_SEED)
            results = simulate_trials(plant, grid.specs())
            passed = screen_batch(np.stack([r.dy for r in results]), channel, config).passed
            ok = np.asarray(passed) & np.array([r.ok for r in results])
            out[(std, period)] = float(ok.mean())
    return out


@pytest.mark.accuracy
@pytest.mark.parametrize("channel", [pytest.param("n", marks=pytest.mark.slow), "delta"])
def test_table1_cells_accept_and_longer_periods_accept_less(channel):
    long = tuple(p for p in LONG_PERIOD_S[channel] if p >= MUCH_LONGER_S[channel])
    acc = acceptance(channel, TABLE1_PERIOD_S[channel] + long)
    where = f"block {FIRST_SEED}, {SEEDS[channel]} seeds a cell"
    for std in TABLE1_STD[channel]:
        table1 = [acc[(std, p)] for p in TABLE1_PERIOD_S[channel]]
        assert min(table1) >= 0.05, f"std {std}: Table 1 cells accept {table1} ({where})"
        for p in long:
            assert acc[(std, p)] < min(table1), (
                f"std {std}, period {p:g} s accepts {acc[(std, p)]:.1%}, "
                f"not less than every Table 1 cell ({min(table1):.1%}; {where})")
