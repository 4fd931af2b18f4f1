"""``lim-core`` as a Unix tool: its output piped into a reader that stops early (``| head``).

Every command's stdout is a pipe whose reader has gone: the command exits 141 (a shell's
status for SIGPIPE, docs/cli.md) and prints nothing on stderr, never ``internal error:
BrokenPipeError``. Real processes, on a small database built once for the module.
"""

from __future__ import annotations

import io
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from measured_sim import Logger, sail, write_measured_csv

from lim.core.cli.main import EXIT_NOT_WRITTEN, EXIT_PIPE_CLOSED, main
from lim.core.plant import load_plant

SMALL_BATCH = """
[campaign]
seeds = 6
[validation]
seeds = 3
"""


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A small batch campaign (trials, channel models, their merge), a criteria file and a
    measured CSV of one trial."""
    folder = tmp_path_factory.mktemp("pipes")
    write_inputs(folder)
    db = folder / "p.db"
    assert main(["batch", "--config", str(folder / "small.toml"), "--db", str(db),
                 "-o", str(folder / "model.json"), "--json"]) == 0
    newest = sqlite3.connect(db).execute("SELECT max(id) FROM models").fetchone()[0]
    return {"dir": folder, "db": str(db), "model": str(newest)}


def write_inputs(folder: Path) -> None:
    """The files the commands of :func:`commands` read: a batch config, criteria and a
    measured CSV of one trial (a step of n, logged at 1 Hz)."""
    (folder / "small.toml").write_text(SMALL_BATCH)
    (folder / "criteria.toml").write_text("[n.dx]\nmin_abs = 0\n")
    ship = load_plant(None)
    setpoints = np.tile(ship.operating_inputs(), (1000, 1))
    setpoints[300:600, 0] += 0.5
    sailed = sail(ship, [("T1", setpoints)], 0.1, Logger(sample_s=1.0, run_in_s=10.0))
    write_measured_csv(folder / "m.csv", sailed, ship.input_names, channel="n")


def commands(w) -> dict[str, list[str]]:
    """Each command with small arguments that make it print (``--json`` added by the test)."""
    d, db, model = w["dir"], ["--db", w["db"]], w["model"]
    short = ["--duration", "20"]
    return {
        "plant": ["plant"],
        "dynamics": ["dynamics", "--channel", "n", "--std", "0.6"],
        "design": ["design", "--channel", "n", "--seeds", "2", "--std", "0.6",
                   "--period", "20", "--model-trials", "2"],
        "simulate": ["simulate", "--channel", "n", "--std", "0.6", "--period", "10",
                     "--seed", "1", *short, "--no-store"],
        "sweep": ["sweep", "--channel", "n", "--std", "0.6", "--period", "20", "--seeds", "2",
                  *short, *db],
        "trials": ["trials", *db],
        "decide": ["decide", "--filter", "channel=n", "approve", "--dry-run", *db],
        "agreement": ["agreement", *db],
        "rescreen": ["rescreen", "--criteria", str(d / "criteria.toml"), "--channel", "n", *db],
        "import": ["import", str(d / "m.csv"), "--run-in", "10", *db],
        "plan": ["plan", "--channel", "n", "-o", str(d / "plan.csv"), "--force", *db],
        "identify": ["identify", "--channel", "n", *db],
        "merge": ["merge", *db],
        "validate": ["validate", model, *db],
        "export": ["export", model, "-o", str(d / "m.json"), "--force", *db],
        "batch": ["batch", "--config", str(d / "small.toml"), "-o", str(d / "again.json"),
                  "--force", *db],
        "mpc": ["mpc", model, "--duration", "70", *db],  # the scenarios' horizon is 60 s
        "selection": ["selection", "--config", str(d / "small.toml"), "--blocks", "1",
                      "--env", "calm"],
        "report": ["report", "-o", str(d / "r.html"), "--force", "--no-mpc", *db],
        "check": ["check", *db],
        "backup": ["backup", "-o", str(d / "b.db"), "--force", *db],
        "completion": ["completion", "bash"],
    }


def test_every_command_is_in_the_table(tmp_path):
    from lim.core.cli.main import COMMANDS

    assert set(commands({"dir": tmp_path, "db": "x", "model": "1"})) == set(COMMANDS)


def lim_core(argv: list[str], stdout) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    return subprocess.run([sys.executable, "-m", "lim.core.cli.main", *argv], stdout=stdout,
                          stderr=subprocess.PIPE, text=True, env=env, timeout=600)


def into_a_closed_pipe(argv: list[str]) -> subprocess.CompletedProcess:
    """Run with stdout a pipe whose reader closed before the command wrote: what ``| head``
    does to a command that writes after head has its bytes, without the race."""
    r, w = os.pipe()
    os.close(r)
    try:
        return lim_core(argv, w)
    finally:
        os.close(w)


@pytest.mark.parametrize("name", sorted(commands({"dir": Path(), "db": "", "model": ""})))
def test_a_closed_pipe_exits_141_and_says_nothing(world, name):
    for argv in (commands(world)[name] + ["--json"], commands(world)[name]):
        proc = into_a_closed_pipe(argv)
        assert (proc.returncode, proc.stderr) == (EXIT_PIPE_CLOSED, ""), argv


def test_help_and_version_into_a_closed_pipe_too():
    """argparse's own output ignores a closed pipe (exit 0), ours is 141: both quiet."""
    for argv in (["--help"], ["--version"], ["trials", "--help"]):
        proc = into_a_closed_pipe(argv)
        assert proc.returncode in (0, EXIT_PIPE_CLOSED) and proc.stderr == "", argv


def test_head_c_1_reads_one_byte_and_lim_core_stays_quiet(world):
    """The real thing: ``lim-core trials --json | head -c 1`` (0 when lim-core wrote it all
    before head left, else 141)."""
    r, w = os.pipe()
    head = subprocess.Popen(["head", "-c", "1"], stdin=r, stdout=subprocess.PIPE)
    os.close(r)
    try:
        proc = lim_core(["trials", "--db", world["db"], "--json"], w)
    finally:
        os.close(w)
    assert head.communicate(timeout=60)[0] == b"{"
    assert proc.returncode in (0, EXIT_PIPE_CLOSED) and proc.stderr == ""


class ClosedPipe(io.StringIO):
    def write(self, text):
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self):
        raise BrokenPipeError(32, "Broken pipe")


def test_in_process_a_closed_stdout_is_141_with_nothing_on_stderr(monkeypatch, capsys):
    monkeypatch.setattr(sys, "stdout", ClosedPipe())
    assert main(["plant", "--json"]) == EXIT_PIPE_CLOSED
    assert main(["plant"]) == EXIT_PIPE_CLOSED
    assert capsys.readouterr().err == ""


# ------------------------------------------------------------- stdout on a full disk

FULL = "/dev/full"  # every write fails with ENOSPC
NOT_WRITTEN = "but its report could not be written: No space left on device"
#: The commands of :func:`commands` that store something (a record or a file) as run there.
STORING = {"sweep", "rescreen", "import", "plan", "identify", "merge", "validate", "export",
           "batch", "report", "backup"}


def into_a_full_disk(argv: list[str]) -> subprocess.CompletedProcess:
    with open(FULL, "w") as full:
        return lim_core(argv, full)


@pytest.mark.skipif(not os.path.exists(FULL), reason="no /dev/full")
@pytest.mark.parametrize("name", sorted(commands({"dir": Path(), "db": "", "model": ""})))
def test_a_full_disk_on_stdout_is_74_naming_what_was_stored(world, name):
    """Never ``internal error``: 74 and one line, ``stored ...`` by a command that stored."""
    for argv in (commands(world)[name] + ["--json"], commands(world)[name]):
        proc = into_a_full_disk(argv)
        lines = proc.stderr.splitlines()
        assert proc.returncode == EXIT_NOT_WRITTEN and len(lines) == 1, (argv, proc.stderr)
        if name in STORING:
            assert lines[0].startswith(f"lim-core {name}: stored "), lines
            assert lines[0].endswith(NOT_WRITTEN), lines
        else:
            assert lines[0] == (f"lim-core {name}: error: its report could not be written: "
                                "No space left on device"), lines


def _count(db: Path, sql: str) -> int:
    conn = sqlite3.connect(db, timeout=10)
    try:
        return conn.execute(sql).fetchone()[0]
    finally:
        conn.close()


@pytest.mark.skipif(not os.path.exists(FULL), reason="no /dev/full")
def test_stored_work_whose_report_cannot_be_written_is_stored_once_and_said(tmp_path):
    """sweep, decide and import with stdout on a full disk: each stores its work exactly
    once (never rolled back, never twice), exits 74 and says what it stored in one line;
    stdout closed (``>&-``) is the same."""
    write_inputs(tmp_path)
    db = tmp_path / "f.db"
    sweep = into_a_full_disk(["sweep", "--channel", "n", "--std", "0.6", "--period", "20",
                              "--seeds", "2", "--duration", "20", "--db", str(db)])
    assert sweep.returncode == EXIT_NOT_WRITTEN, sweep.stderr
    assert sweep.stderr == (f"lim-core sweep: stored campaign 1: 2 trials simulated (0 stored "
                            f"already), {NOT_WRITTEN}\n")
    assert _count(db, "SELECT count(*) FROM trials WHERE campaign_id = 1") == 2
    decide = into_a_full_disk(["decide", "2", "approve", "--reviewer", "ann", "--db", str(db)])
    assert (decide.returncode, decide.stderr) == (EXIT_NOT_WRITTEN, (
        f"lim-core decide: stored decision 1 on trial 2, {NOT_WRITTEN}\n"))
    assert _count(db, "SELECT count(*) FROM decisions") == 1
    assert _count(db, "SELECT count(*) FROM decisions WHERE trial_id = 2 AND reviewer = 'ann' "
                      "AND verdict = 'approve'") == 1
    imported = into_a_full_disk(["import", str(tmp_path / "m.csv"), "--run-in", "10",
                                 "--db", str(db), "--json"])
    assert (imported.returncode, imported.stderr) == (EXIT_NOT_WRITTEN, (
        f"lim-core import: stored 1 trial imported (0 stored already), {NOT_WRITTEN}\n"))
    assert _count(db, "SELECT count(*) FROM trials") == 3
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    closed = subprocess.run(f'"{sys.executable}" -m lim.core.cli.main decide 1 reject '
                            f'--reviewer ann --db "{db}" >&-', shell=True, env=env,
                            stderr=subprocess.PIPE, text=True, timeout=120)
    assert (closed.returncode, closed.stderr) == (EXIT_NOT_WRITTEN, (
        "lim-core decide: stored decision 2 on trial 1, but its report could not be "
        "written: stdout is closed\n"))
    assert _count(db, "SELECT count(*) FROM decisions") == 2


class FullDisk(io.StringIO):
    def write(self, text):
        raise OSError(28, "No space left on device")

    def flush(self):
        raise OSError(28, "No space left on device")


def test_in_process_a_full_stdout_after_a_decision_is_74_and_names_it(monkeypatch, capsys,
                                                                       tmp_path):
    db = str(tmp_path / "d.db")
    assert main(["simulate", "--channel", "n", "--std", "0.6", "--period", "10", "--seed", "1",
                 "--duration", "20", "--db", db, "--json"]) == 0
    capsys.readouterr()
    monkeypatch.setattr(sys, "stdout", FullDisk())
    assert main(["decide", "1-1", "reject", "--reviewer", "ann", "--db", db]) == \
        EXIT_NOT_WRITTEN
    assert capsys.readouterr().err == (
        "lim-core decide: stored decision group 1 (1 decision), but its report could not be "
        "written: No space left on device\n")
    assert main(["plant", "--json"]) == EXIT_NOT_WRITTEN  # stores nothing: says so
    assert capsys.readouterr().err == (
        "lim-core plant: error: its report could not be written: No space left on device\n")
    assert _count(Path(db), "SELECT count(*) FROM decisions") == 1
    conn = sqlite3.connect(db)  # a damaged trial: check's finding outranks its lost report
    blob = bytearray(conn.execute("SELECT dy FROM signals WHERE trial_id = 1").fetchone()[0])
    blob[len(blob) // 2] ^= 0xFF
    conn.execute("UPDATE signals SET dy = ? WHERE trial_id = 1", (bytes(blob),))
    conn.commit()
    conn.close()
    assert main(["check", "--full", "--db", db]) == 1
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "damaged" in err and "trial 1" in err, err
