"""The robot's design: its criteria limits, design grid, trial lengths and held-step times,
derived from its dynamics the paper's way (SPEC section 2, step 2).

Every period below comes from the dynamics analysis of :mod:`lim.core.study.dynamics` on the
robot with its criteria (``robot_criteria.toml``)::

    lim-core dynamics --plant robot --channel v_cmd
    lim-core dynamics --plant robot --channel w_cmd

which print (delay: the derivative of the observed deviation above 12 % of its final value;
max period: the first time a held step of +-std drives the constrained deviation past its
limit)::

    channel   observed  delay  settling  limit      std -> max period
    v_cmd     ds        0.2 s  1.1 s     ds 1 m     0.01: 100.4 s  0.02: 50.4 s  0.03: 33.8 s
    w_cmd     dth       0.2 s  0.8 s     dth 5 deg  0.05: 100.3 s  0.1: 50.3 s   0.15: 33.7 s

(``tests/test_robot_plant.py`` runs the analysis and checks the grid against it.)

1. **Limits** (the criteria file; the task and the LIM's linear range decide them):

   * heading ``dth`` within 5 deg: there the speed lost along the track in a turn,
     ``u0 (1 - cos dth)`` = 0.0019 m/s (0.4 % of ``u0``; even in the turn rate, so no LIM
     has it), stays a fifth of the speed channel's smallest std, and ``sin dth`` differs
     from ``dth`` by 0.1 %;
   * cross-track ``de`` within 2 m: the half-width of a 4-m lane over the 100-m path of a
     200-s trial;
   * along-track ``ds`` within 1 m: two seconds of schedule at ``u0``; in turn-rate trials
     within 0.25 m (the turn loss, which the LIM does not represent, kept to a quarter);
   * excitation floors: ``ds``, ``de`` at least 0.05 m, ``dth`` at least 0.5 deg; the shape
     thresholds (oscillation, monotonic share) are the ship's, calibrated there.

2. **Speed band** ``u0 +- 0.2`` m/s (0.3..0.7 at the default ``u0``): the robot keeps
   going forward, well clear of its wheel limit in turns.

3. **Stds**:

   * ``v_cmd``: the velocity loop stays linear while a change of set point is below
     ``a_v T_v`` = 0.3 m/s^2 x 0.3 s = 0.09 m/s (larger ones saturate the acceleration).
     Successive held values differ by ``std sqrt(2)`` (std), so 95 % of the changes stay
     linear when ``2 sqrt(2) std <= 0.09``, i.e. ``std <= 0.032``: stds 0.01, 0.02, 0.03 m/s;
   * ``w_cmd``: the rotation loop's linear range (``a_w T_w`` = 20 deg/s) never binds; the
     heading limit does. The largest std gets the same admissible hold as the speed
     channel's largest (33.8 s): ``5 deg / 33.8 s = 0.15`` deg/s; stds 0.05, 0.1, 0.15.

4. **Change periods**, between the delay and the bound: from the identification sample
   time ``ts`` = 1 s (holds shorter than ``ts`` are averaged away by the decimation; the
   delay, 0.2 s, is shorter still) up to 0.3 of the tightest bound (0.3 x 33.7 = 10.1 s;
   the paper's Table 1 for ``n`` reaches 30 s at a bound of 78 s, 0.39), on the 1-2-5
   series: 1, 2, 5, 10 s for both channels. Longer periods for contrast: 20 s (0.6 of the
   tightest bound) and 40 s (beyond it), which should be accepted less.

   This is the shared rule of :mod:`lim.core.study.design` (the path a new plant's default grid
   takes): ``propose_grid(robot, C, stds=STDS[C], series=PERIOD_SERIES).default_periods_s``
   gives exactly these periods from the analysis (the series from the delay and ``ts`` to
   half the tightest latest-switch bound, 33.4 s for ``v_cmd`` and 33.3 s for ``w_cmd``);
   ``tests/test_design.py`` checks it. The stds are the robot's own rule (step 3): the
   generic reference of :func:`lim.core.study.design.reference_std` (the speed band's half-width,
   0.2 m/s) would drive the velocity loop past its acceleration limit, which the plant does
   not declare.

5. **Trials** of 200 s: the 60-s-ahead check needs the horizon plus its 60-s observer
   window within a trial (120 s); 200 s as the ship's turning trials.

6. **Held steps**: the step is the middle std (0.02 m/s, 0.1 deg/s); model and plant are
   compared at the bound of that step (50 s for both channels: ``lim-core dynamics
   --plant robot --channel C --std STEP``) and at its half and quarter (25, 12 s), where a
   held step keeps the robot within the limits its LIM is meant for. (A 0.1-deg/s step held
   400 s turns the robot by 40 deg: beyond them.)

7. **Combined trials** (validation of the merged LIM): each input at its middle std, the
   speed at its third period and the turn rate at its second (5 s and 2 s), as the ship's
   combined design takes Table 1.
"""

from __future__ import annotations

STDS = {"v_cmd": (0.01, 0.02, 0.03), "w_cmd": (0.05, 0.1, 0.15)}
"""Stds of the design grid: v_cmd [m/s], w_cmd [deg/s] (step 3)."""

PERIODS_S = {"v_cmd": (1.0, 2.0, 5.0, 10.0), "w_cmd": (1.0, 2.0, 5.0, 10.0)}
"""Change periods of the design grid [s] (step 4)."""

PERIOD_SERIES = (1.0, 2.0, 5.0)
"""The series the periods are taken from (step 4; :func:`lim.core.study.design.series_between`)."""

LONG_PERIODS_S = {"v_cmd": (20.0, 40.0), "w_cmd": (20.0, 40.0)}
"""Longer periods swept for contrast [s] (step 4)."""

STEP = {"v_cmd": 0.02, "w_cmd": 0.1}
"""Typical deviation of the dynamics analysis and the held steps (step 6)."""

STEP_TIMES_S = {"v_cmd": (12.0, 25.0, 50.0), "w_cmd": (12.0, 25.0, 50.0)}
"""Times of the held-step check [s] (step 6)."""

DURATION_S = 200.0
"""Trial length [s] (step 5)."""

DYNAMICS_DURATION_S = 120.0
"""Length of the dynamics analysis' step runs [s]: past the longest bound (100.4 s)."""

COMBINED_STDS = {"v_cmd": 0.02, "w_cmd": 0.1}
COMBINED_PERIODS_S = {"v_cmd": 5.0, "w_cmd": 2.0}
"""The combined validation design (step 7)."""

SPEED_BAND_HALF_WIDTH_MPS = 0.2
"""Half-width of the speed band around ``u0`` [m/s] (step 2)."""

PERIOD_SHARE_OF_BOUND = 0.3
"""The grid's longest period over the tightest admissible bound (step 4)."""


def speed_band(v0_mps: float) -> tuple[float, float]:
    """The band the designed speed commands stay in [m/s]: ``v0 +- 0.2``."""
    return (v0_mps - SPEED_BAND_HALF_WIDTH_MPS, v0_mps + SPEED_BAND_HALF_WIDTH_MPS)
