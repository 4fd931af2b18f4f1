"""Table 1 of the paper on the default plant: its cells yield acceptable trials, longer
periods yield fewer (SPEC section 3, last calibration row; 40 seeds a cell here, the README's
documented sweep uses 100)."""

import pytest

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

SEEDS = 40


def acceptance(channel: str, periods: tuple) -> dict:
    plant, config = load_plant(None), load_criteria(None)
    grid = SweepGrid(channel, TABLE1_STD[channel], periods, SEEDS, DEFAULT_DURATION_S[channel])
    specs = grid.specs()
    import numpy as np

    dev = np.stack([r.dy for r in simulate_trials(plant, specs)])
    passed = screen_batch(dev, channel, config).passed
    out = {}
    for spec, ok in zip(specs, passed, strict=True):
        cell = out.setdefault((spec.std, spec.period_s), [0, 0])
        cell[0] += bool(ok)
        cell[1] += 1
    return {k: a / n for k, (a, n) in out.items()}


@pytest.mark.parametrize("channel", ["n", "delta"])
def test_table1_cells_accept_and_longer_periods_accept_less(channel):
    long = tuple(p for p in LONG_PERIOD_S[channel] if p >= {"n": 68.0, "delta": 30.0}[channel])
    acc = acceptance(channel, TABLE1_PERIOD_S[channel] + long)
    for std in TABLE1_STD[channel]:
        table1 = [acc[(std, p)] for p in TABLE1_PERIOD_S[channel]]
        assert min(table1) >= 0.05, f"std {std}: Table 1 cells accept {table1}"
        for p in long:
            assert acc[(std, p)] < min(table1), (
                f"std {std}, period {p} s accepts {acc[(std, p)]:.1%}, "
                f"not less than every Table 1 cell ({min(table1):.1%})")
