"""Bad input of the real-ship path (issue 12.6): ``plan`` and ``import``'s reference speed.

Every case is refused with exit 2 and one line on stderr naming the option or file, nothing
stored, no file written: the runner of :mod:`test_bad_input_corpus` (its populated ``world``
database and folder), on cases of its own.
"""

from __future__ import annotations

import pytest
from test_bad_input_corpus import (  # the corpus's runner, reused
    NEW_DB,
    Case,
    assert_refused,
    world,  # noqa: F401 - the fixture
)

from lim.core.cli.main import main

DB = "{db}"
PENDING = "{dir}/pending.db"  # trials of every channel, none approved

CASES: list[Case] = []


def case(argv, names):
    CASES.append(Case(tuple(argv), names))


# ------------------------------------------------------------------ plan

PLAN = ["plan", "--db", DB, "--channel", "n"]
# no approved simulated trials (of campaign 999)
case(["plan", "--db", PENDING, "--channel", "n", "-o", "{dir}/p.csv"], "--channel")
case(["plan", "--db", PENDING, "--channel", "delta", "-o", "{dir}/p.json"], "--channel")
case(["plan", "--db", DB, "--channel", "n", "--campaign", "999", "-o", "{dir}/p.csv"],
     "--channel")
case(["plan", "--db", DB, "--channel", "rudder", "-o", "{dir}/p.csv"], "--channel")
case(["plan", "--db", DB, "--channel", "bad name!", "-o", "{dir}/p.csv"], "--channel")
case(["plan", "--db", DB, "-o", "{dir}/p.csv"], None)  # argparse: --channel is required
# the output: exists, its suffix against --format, no format, a folder, no folder
for target in ("existing.json", "p.txt", "plan", "", "no-such-folder/p.csv"):
    case([*PLAN, "-o", f"{{dir}}/{target}".rstrip("/")], "-o")
case([*PLAN, "-o", "{dir}/p.json", "--format", "csv"], "-o")
case([*PLAN, "-o", "{dir}/p.csv", "--format", "json"], "-o")
case([*PLAN, "-o", "{dir}/p.csv", "--format", "xml"], "--format")
for v in ["0", "-1", "nan", "abc", "inf"]:
    case([*PLAN, "-o", "{dir}/p.csv", "--envelope", v], "--envelope")
for v in ["0", "-0.1", "abc", "nan"]:
    case([*PLAN, "-o", "{dir}/p.csv", "--dt", v], "--dt")
case([*PLAN, "-o", "{dir}/p.csv", "--dt", "0.15"], "--dt")  # not a multiple of the step
case([*PLAN, "-o", "{dir}/p.csv", "--dt", "7"], "--dt")     # set points between samples
for v in ["0", "-3", "abc"]:
    case([*PLAN, "-o", "{dir}/p.csv", "--campaign", v], "--campaign")
case(["plan", "--db", NEW_DB, "--channel", "n", "-o", "{dir}/p.csv"], NEW_DB)
case(["plan", "--db", "", "--channel", "n", "-o", "{dir}/p.csv"], "--db")


# ------------------------------------------------------------------ import: the reference

IMPORT = ["import", "{dir}/x.csv", "--db", NEW_DB]  # x.csv: a 60-s delta trial at 1.1 m/s
for v in ["0", "-1", "abc", "nan"]:
    case([*IMPORT, "--u0", v], "--u0")
for opt in ["--speed-tolerance", "--u0-window"]:
    for v in ["0", "-0.5", "abc"]:
        case([*IMPORT, opt, v], opt)
for opt in ["--run-in", "--position-noise"]:
    for v in ["-1", "abc", "inf"]:
        case([*IMPORT, opt, v], opt)
# the track's speed is not the reference speed (given, or the operating point's)
case([*IMPORT, "--u0", "2.0"], "{dir}/x.csv:2:5")
case([*IMPORT, "--u0", "0.8", "--speed-tolerance", "0.1"], "{dir}/x.csv:2:5")
case([*IMPORT, "--operating-point", "n=8", "--speed-tolerance", "0.05"], "{dir}/x.csv:2:5")
case([*IMPORT, "--run-in", "10"], "{dir}/x.csv:3:4: delta")  # moves inside the run-in
case([*IMPORT, "--run-in", "100"], "{dir}/x.csv:2:2: t")     # longer than the trial
case([*IMPORT, "--u0-window", "0.3"], "{dir}/x.csv:2:2: t")  # too few samples in it
case([*IMPORT, "--deviations", "--run-in", "10"], "--run-in")


@pytest.fixture(scope="module")
def realship(world):  # noqa: F811 - the corpus's fixture
    folder = world["dir"]
    if not (folder / "pending.db").exists():
        for channel, std, period in (("n", "0.6", "20"), ("delta", "2", "5")):
            assert main(["sweep", "--db", str(folder / "pending.db"), "--channel", channel,
                         "--std", std, "--period", period, "--seeds", "2", "--duration",
                         "60", "--json"]) == 0
    return world


def test_the_cases_are_many():
    assert len(CASES) >= 25, len(CASES)


@pytest.mark.parametrize("c", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_one_line_exit_2_and_stores_nothing(c, realship, capsys):
    assert_refused(c, realship, capsys)
