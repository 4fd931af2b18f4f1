"""Bad input of ``lim-core design`` and of ``lim-core sweep --strict`` / ``batch --strict``:
one line on stderr, exit 2, nothing stored (the runner helpers and the populated database of
``tests/test_bad_input_corpus.py``)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from test_bad_input_corpus import (  # noqa: E402
    DB,
    NEW_DB,
    Case,
    assert_refused,
    world,  # noqa: F401 - the fixture
)

NO_BOUND = "[n]\ndx = { min_abs = 0.5, max_abs = 1e6, oscillates = true }\n"
"""Channel n's dx limit far beyond any hold: no std reaches a limit within the analysis run
(dy and dpsi keep their limits, which the port/starboard-symmetric ship never reaches)."""

NO_LIMIT = "[n]\ndx = { min_abs = 0.5, max_abs = inf, oscillates = true }\n"

DESIGN = ["design", "--db", NEW_DB]
CASES = [
    Case(("design", "--channel", "rudder"), "--channel"),
    Case(("design", "--channel", "both"), "--channel"),
    Case(("design", "--channel", "n", "--seeds", "0"), "--seeds"),
    Case(("design", "--channel", "n", "--seeds", "x"), "--seeds"),
    Case(("design", "--channel", "n", "--model-trials", "1"), "--model-trials"),
    Case(("design", "--channel", "n", "--model-trials", "2.5"), "--model-trials"),
    Case(("design", "--channel", "n", "--std", "0"), "--std"),
    Case(("design", "--channel", "n", "--period", "-1"), "--period"),
    Case(("design", "--channel", "n", "--period", "nan"), "--period"),
    Case(("design", "--channel", "n", "--order", "0"), "--order"),
    Case(("design", "--channel", "n", "--top", "0"), "--top"),
    Case(("design", "--channel", "n", "--first-seed", "-1"), "--first-seed"),
    Case(("design", "--channel", "n", "--duration", "0"), "--duration"),
    Case(("design", "--channel", "n", "--db", ""), "--db"),
    Case((*DESIGN, "--channel", "rudder"), "--channel"),
    # no std reaches a limit: the message names the plant and the channel
    Case((*DESIGN, "--channel", "n", "--criteria", "{dir}/nobound.toml"), None,
         (("nobound.toml", NO_BOUND.encode()),)),
    Case((*DESIGN, "--channel", "n", "--criteria", "{dir}/nolimit.toml"), "n.dx.max_abs",
         (("nolimit.toml", NO_LIMIT.encode()),)),
    Case((*DESIGN, "--channel", "n", "--criteria", "{dir}/missing.toml"),
         "{dir}/missing.toml"),
    Case((*DESIGN, "--channel", "n", "--plant", "corpus_raises_factory:make"), "--plant"),
    Case((*DESIGN, "--channel", "n", "--plant", "robot"), "--channel"),
    Case((*DESIGN, "--channel", "n", "--operating-point", "n=50"), "--operating-point"),
    # --strict: a period below the delay or above a std's admissible bound
    Case(("sweep", "--db", DB, "--channel", "n", "--std", "1", "--period", "2", "--seeds",
          "1", "--strict"), "--period"),
    Case(("sweep", "--db", NEW_DB, "--channel", "delta", "--std", "2", "--period", "0.5,2",
          "--seeds", "1", "--strict"), "--period"),
    Case(("sweep", "--db", NEW_DB, "--channel", "n", "--std", "1", "--period", "10,100",
          "--seeds", "1", "--strict"), "--period"),
    Case(("sweep", "--db", NEW_DB, "--channel", "n", "--std", "1", "--period", "10",
          "--seeds", "1", "--strict", "--criteria", "{dir}/nobound.toml"),
         "--period", (("nobound.toml", NO_BOUND.encode()),)),
    Case(("design", "--channel", "n", "--environment", "storm"), "--environment"),
    # lim-core batch --strict: the same check on the config's (or the plant's) grid
    Case(("batch", "--db", NEW_DB, "--strict", "--config", "{dir}/cfgstrict0/c.toml"),
         "channel.n.periods_s",
         (("cfgstrict0/c.toml", b"[channel.n]\nstds = [1.0]\nperiods_s = [5, 10]\n"),)),
    Case(("batch", "--db", NEW_DB, "--strict", "--config", "{dir}/cfgstrict1/c.toml"),
         "channel.n.periods_s",
         (("cfgstrict1/c.toml", b"[channel.n]\nstds = [0.6, 1.0]\nperiods_s = [10, 100]\n"),)),
    Case(("batch", "--db", NEW_DB, "--strict", "--config", "{dir}/cfgstrict2/c.toml"),
         "channel.delta.periods_s",
         (("cfgstrict2/c.toml", b"[channel.delta]\nperiods_s = [0.5, 1, 2]\n"),)),
    Case(("batch", "--db", NEW_DB, "--strict", "--plant", "robot", "--config",
          "{dir}/cfgstrict3/c.toml"),
         "channel.v_cmd.periods_s",
         (("cfgstrict3/c.toml", b"[channel.v_cmd]\nperiods_s = [0.1, 1]\n"),)),
]


@pytest.mark.parametrize("c", CASES, ids=[c.id for c in CASES])
def test_bad_design_input_is_one_line_exit_2_and_stores_nothing(c, world, capsys):  # noqa: F811
    assert_refused(c, world, capsys)
