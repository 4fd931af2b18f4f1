"""Bad input to the commands of decisions at scale and re-screening (decide with ids, ranges,
--filter and --group; trials --history/--search/--filter; rescreen): exit 2, one line naming
the option or value, nothing stored. Runs the cases with the runner of
``test_bad_input_corpus`` (in-process, and a sample as real processes)."""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from test_bad_input_corpus import Case, _argv, assert_names, assert_refused, in_file
from test_store import PLANT, PLANT_HASH, make_trial

from lim.core.cli.main import main
from lim.data import Store

DB = "{db}"
CASES: list[Case] = []


def case(argv, names, files=()):
    CASES.append(Case(tuple(argv), names, tuple((n, c if isinstance(c, bytes) else
                                                  c.encode()) for n, c in files)))


ANN = ["--reviewer", "ann", "--db", DB]

# ------------------------------------------------------------------ decide: ids and ranges
for ids in (["5-3"], ["1-x"], ["0-3"], ["1", "2", "-4"], ["1-3", "99998-99999"],
            ["1-20000000"], []):  # bad, unknown, too many, none
    case(["decide", *ids, "approve", *ANN], "ID")
case(["decide", "1", "7", "99999", "reject", *ANN], "ID")
case(["decide", "1-3", "maybe", *ANN], "VERDICT")
case(["decide", "1-3", "approve", "--reviewer", "", "--db", DB], "--reviewer")
case(["decide", "1-3", "approve", "--event", "3", *ANN], "--event")
case(["decide", "1-3", "undo", *ANN], "ID")  # undo takes one ID, or --group
# ------------------------------------------------------------------ decide: --filter
for expr in ("colour=red", "passed=maybe", "decision=later", "", "channel=n;x", "ids=5-3",
             "campaign=abc", "channel", "search=", "source=lake", "changed=maybe"):
    case(["decide", "--filter", expr, "approve", *ANN], "--filter")
# no trial matches the filter
case(["decide", "--filter", "channel=n,decision=reject", "approve", *ANN], "--filter")
case(["decide", "--filter", "channel=n,decision=reject", "approve", "--dry-run", "--db", DB],
     "--filter")
case(["decide", "--filter", "channel=zz", "approve", *ANN], "--filter")
case(["decide", "1", "3", "approve", "--filter", "ids=1", *ANN], "--filter")  # ids twice
case(["decide", "--filter", "channel=n", "undo", *ANN], "ID")
# ------------------------------------------------------------------ decide: --group
case(["decide", "--group", "99", "undo", *ANN], "--group")  # no such group
# the message names the group: another's, an undo itself, undone already, all superseded
case(["decide", "--group", "1", "undo", "--reviewer", "bob", "--db", DB], None)
case(["decide", "--group", "3", "undo", *ANN], None)
case(["decide", "--group", "2", "undo", *ANN], None)
case(["decide", "--group", "4", "undo", "--reviewer", "bob", "--db", DB], None)
case(["decide", "--group", "1", "approve", *ANN], "--group")    # only with undo
case(["decide", "--group", "1", "5", "undo", *ANN], "--group")  # no IDs with it
case(["decide", "--group", "1", "undo", "--dry-run", *ANN], "--dry-run")
for v in ("abc", "0", "-1", str(2**63)):
    case(["decide", "--group", v, "undo", *ANN], "--group")
case(["decide", "--group", "1", "undo", "--reviewer", "ann", "--db", "{dir}/missing.db"],
     "{dir}/missing.db")
case(["decide", "1-3", "approve", "--reviewer", "ann", "--db", "{dir}/missing.db"],
     "{dir}/missing.db")
# ------------------------------------------------------------------ trials
for expr in ("colour=x", "ids=5-3", "passed=perhaps", "changed=2"):
    case(["trials", "--filter", expr, "--db", DB], "--filter")
case(["trials", "--search", "", "--db", DB], "--search")
case(["trials", "--search", "  ", "--db", DB], "--search")
case(["trials", "--history", "--db", DB], "--history")
case(["trials", "99999", "--history", "--db", DB], "ID")
case(["trials", "99999", "--db", DB], "ID")
for v in ("0", "abc", "-3"):
    case(["trials", v, "--db", DB], "ID")
case(["trials", "--changed", "--db", "{dir}/missing.db"], "{dir}/missing.db")
# ------------------------------------------------------------------ rescreen
SHIP = "{dir}/ship.db"   # trials of the built-in ship (the corpus's world is a test plant)
RESCREEN = ["rescreen", "--db", SHIP]
for k, (text, key) in enumerate((  # a criteria file and the key of it at fault
        ("[v_cmd]\ncirculation_deg = 5\n", "v_cmd"),           # the robot's channel
        ("[w_cmd.dx]\nmax_abs = 1\n", "w_cmd"),
        ("[n.dz]\nmax_abs = 1\n", "n.dz"),                      # an output it lacks
        ("[n\n", ":1:3"), ("[n.dx]\nmin_abs = 8\nmax_abs = 7\n", "n.dx"),
        ("[n.dx]\nmax_abs = 'a'\n", "n.dx.max_abs"), (b"\xff\xfe[n]", None))):
    case([*RESCREEN, "--criteria", f"{{dir}}/rs{k}.toml"],
         in_file(f"{{dir}}/rs{k}.toml", key), [(f"rs{k}.toml", text)])
case([*RESCREEN, "--criteria", "{dir}/robot_criteria.toml"],   # the robot's file
     "{dir}/robot_criteria.toml: v_cmd")
case([*RESCREEN, "--criteria", "{dir}/none.toml"], "{dir}/none.toml")
case([*RESCREEN, "--criteria", "{dir}"], "{dir}")
case(RESCREEN, None)  # argparse: --criteria is required
case([*RESCREEN, "--criteria", "{dir}/ok.toml", "--filter", "colour=x"], "--filter")
# no trial matches (the filter, or the filter with --channel)
case([*RESCREEN, "--criteria", "{dir}/ok.toml", "--filter", "channel=n,decision=reject"],
     "--filter")
case([*RESCREEN, "--criteria", "{dir}/ok.toml", "--channel", "zz"], "--filter")
case([*RESCREEN, "--criteria", "{dir}/ok.toml", "--channel", "x;y"], "--channel")
for v in ("0", "-1", "abc"):
    case([*RESCREEN, "--criteria", "{dir}/ok.toml", "--batch-size", v], "--batch-size")
case([*RESCREEN, "--criteria", "{dir}/ok.toml", "--description", " "], "--description")
case(["rescreen", "--criteria", "{dir}/ok.toml", "--db", "{dir}/missing.db"],
     "{dir}/missing.db")
case(["rescreen", "--criteria", "{dir}/ok.toml", "--db", ""], "--db")
case(["rescreen", "--criteria", "{dir}/ok.toml", "--db", DB],  # test-plant trials
     "{dir}/ok.toml: n")


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """12 trials: 1-6 of n (even ids fail), 7-12 of delta; groups 1 (ann approves 1-3),
    2 (ann rejects 4-5, undone by group 3), 4 (bob rejects 6, superseded by ann)."""
    folder = tmp_path_factory.mktemp("store_corpus")
    db = folder / "world.db"
    with Store.open(db) as s:
        pairs = [make_trial(k, "n", fail="max_abs_dx" if k % 2 == 0 else None)
                 for k in range(1, 7)] + [make_trial(k, "delta") for k in range(7, 13)]
        s.trials.add([p[0] for p in pairs], [p[1] for p in pairs], PLANT, PLANT_HASH)
        s.decisions.decide_group([1, 2, 3], "approve", "ann")
        second = s.decisions.decide_group([4, 5], "reject", "ann")
        s.decisions.undo_group(second.id, "ann")
        s.decisions.decide_group([6], "reject", "bob")
        s.decisions.decide(6, "approve", "ann")
    assert main(["sweep", "--channel", "n", "--std", "0.5", "--period", "10", "--seeds", "3",
                 "--duration", "20", "--db", str(folder / "ship.db")]) == 0
    (folder / "ok.toml").write_text("[n.dx]\nmin_abs = 0\n")
    from lim.core.plants import robot

    shutil.copy(Path(robot.__file__).with_name("robot_criteria.toml"), folder)
    yield {"dir": folder, "db": db, "csv": {}}


TABLES = ("campaigns", "trials", "decisions", "decision_groups", "screenings",
          "screening_verdicts", "models", "validations")


def _state(world) -> tuple:
    state = []
    for db in (world["db"], world["dir"] / "ship.db"):
        conn = sqlite3.connect(db)
        try:
            state.append(tuple(conn.execute(f"SELECT count(*) FROM {t}").fetchone()[0]
                               for t in TABLES))
            state.append(conn.execute("SELECT group_concat(coalesce(decision, '-') || passed "
                                      "|| coalesce(screening_id, '-'), ',') FROM trials"
                                      ).fetchone()[0])
        finally:
            conn.close()
    files = sorted(p.name for p in world["dir"].rglob("*") if not p.name.startswith("ship.db-"))
    return tuple(state), files


def test_the_store_corpus_covers_the_new_options():
    assert len(CASES) >= 75, len(CASES)


@pytest.mark.parametrize("c", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_one_line_exit_2_and_stores_nothing(c, world, capsys):
    assert_refused(c, world, capsys, state=_state, new_db=False)


SAMPLE = CASES[::7]


@pytest.mark.parametrize("c", SAMPLE, ids=[c.id for c in SAMPLE])
def test_in_a_real_process_too(c, world):
    argv = _argv(c, world)
    before = _state(world)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run([sys.executable, "-m", "lim.core.cli.main", *argv],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert_names(c, world, lines[0])
    assert proc.stdout == "" and _state(world) == before
