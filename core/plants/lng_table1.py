"""Table 1 of the paper: the acceptable signal parameters, and the default trial durations.

=======  =========  ============  ======================
input    reference  std           change period [s]
=======  =========  ============  ======================
dn       7          0.6; 0.8; 1   10; 15; 20; 30
ddelta   0 deg      1.5; 2; 5 deg 1; 2; 5
=======  =========  ============  ======================
"""

from __future__ import annotations

TABLE1_STD = {"n": (0.6, 0.8, 1.0), "delta": (1.5, 2.0, 5.0)}
"""Standard deviations of Table 1, per channel (n [-], delta [deg])."""

TABLE1_PERIOD_S = {"n": (10.0, 15.0, 20.0, 30.0), "delta": (1.0, 2.0, 5.0)}
"""Change periods of Table 1 [s], per channel."""

LONG_PERIOD_S = {"n": (45.0, 68.0, 100.0), "delta": (10.0, 30.0)}
"""Longer periods swept beside Table 1 to show they are accepted less often [s]."""

DEFAULT_DURATION_S = {"n": 400.0, "delta": 200.0, "both": 200.0}
"""Default trial durations [s]. Heading integrates, so delta trials are short (200 s, as SPEC
section 3 suggests). Channel n trials are 400 s, not the suggested 600 s: dx integrates the
speed change like a random walk, and over 600 s the Table 1 cell std 1 x 30 s accepts only
2 % of seeds (100 seeds), below the paper's "acceptable" (>= 5 %); at 400 s every Table 1 cell
accepts 15.8 % or more, pooled over 30 blocks of 100 seeds, and the 68-s and 100-s periods
accept less (docs/table1.md, ``bench/table1.py``)."""

DEFAULT_DT_S = 0.1
"""Simulation step [s] (fixed-step RK4)."""


def default_duration_s(channel: str) -> float:
    """Default trial duration of a channel [s]."""
    return DEFAULT_DURATION_S[channel]
