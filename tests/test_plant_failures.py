"""A user plant (``--plant MODULE:FACTORY``) that raises or calls ``sys.exit`` anywhere (its
factory, ``info()``, ``parameter_hash()``, ``derivatives`` while simulated), in this process
or in a sweep's worker processes: exit 2, one line naming the plant reference and what it
did, no traceback; and a sweep or batch it stops before any trial is stored leaves no
campaign row, a batch no database file it created."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys

import pytest
from test_bad_input_corpus import PLANT_BASE

from lim.core.cli.main import main

MOVED = "(c[:, 0] != 1.0).any() or (c[:, 1] != 0).any()"  # not at the operating point
PLANTS = {
    "exit_factory": "def make():\n    import sys\n    sys.exit(7)\n",
    "exit_info": "class Q(P):\n    def info(self):\n        import sys\n        sys.exit(7)\n"
                 "def make():\n    return Q()\n",
    "zde_info": "class Q(P):\n    def info(self):\n        return 1 / 0\n"
                "def make():\n    return Q()\n",
    "exit_hash": "class Q(P):\n    def parameter_hash(self):\n        import sys\n"
                 "        sys.exit(7)\ndef make():\n    return Q()\n",
    # sound when checked at the operating point, failing once a trial moves an input
    "exit_moved": f"class Q(P):\n    def derivatives(self, s, c):\n        if {MOVED}:\n"
                  "            import sys\n            sys.exit(7)\n"
                  "        return super().derivatives(s, c)\ndef make():\n    return Q()\n",
    "zde_moved": f"class Q(P):\n    def derivatives(self, s, c):\n        if {MOVED}:\n"
                 "            raise ZeroDivisionError('x')\n"
                 "        return super().derivatives(s, c)\ndef make():\n    return Q()\n",
}
SWEEP = ["sweep", "--channel", "delta", "--std", "2", "--period", "2", "--seeds", "2",
         "--duration", "20"]
BATCH_CONFIG = ("[campaign]\nseeds = 1\n[channel.n]\nduration_s = 200\n[channel.delta]\n"
                "duration_s = 200\n[validation]\nseeds = 1\nduration_s = 200\n")


@pytest.fixture(scope="module")
def plants(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plants")
    for name, code in PLANTS.items():
        (folder / f"failing_{name}.py").write_text(PLANT_BASE + code)
    sys.path.insert(0, str(folder))
    yield folder
    sys.path.remove(str(folder))


def _campaigns(db) -> int:
    conn = sqlite3.connect(db)
    try:
        return conn.execute("SELECT count(*) FROM campaigns").fetchone()[0]
    finally:
        conn.close()


@pytest.mark.parametrize("name, did", [
    ("exit_factory", "the factory called sys.exit(7)"),
    ("exit_info", "called sys.exit(7) while checked"),
    ("zde_info", "raised ZeroDivisionError: division by zero while checked"),
    ("exit_hash", "called sys.exit(7) while checked"),
    ("exit_moved", "called sys.exit(7)"),
    ("zde_moved", "raised ZeroDivisionError: x"),
])
def test_in_process_exit_2_names_the_plant_and_stores_no_campaign(name, did, plants, tmp_path,
                                                                  capsys):
    db = tmp_path / "s.db"
    code = main([*SWEEP, "--plant", f"failing_{name}:make", "--db", str(db)])
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if ": warning:" not in x]
    assert code == 2, err
    assert lines == [f"lim-core sweep: error: --plant: failing_{name}:make: {did}"]
    assert not db.exists() or _campaigns(db) == 0


def _run(argv, plants, cwd):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(plants), *sys.path]))
    return subprocess.run([sys.executable, "-m", "lim.core.cli.main", *argv], cwd=cwd,
                          capture_output=True, text=True, env=env, timeout=300)


def test_in_worker_processes_too(plants, tmp_path):
    db = tmp_path / "s.db"
    proc = _run([*SWEEP, "--workers", "2", "--plant", "failing_exit_moved:make", "--db",
                 str(db)], plants, tmp_path)
    assert proc.returncode == 2, proc.stderr
    errors = [x for x in proc.stderr.splitlines() if ": warning:" not in x]
    assert errors == ["lim-core sweep: error: --plant: failing_exit_moved:make: called "
                      "sys.exit(7)"]
    assert _campaigns(db) == 0


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_failed_batch_leaves_no_database_it_created(workers, plants, tmp_path):
    (tmp_path / "b.toml").write_text(BATCH_CONFIG)
    argv = ["batch", "--config", "b.toml", "-o", "m.json", "--workers", workers, "--plant",
            "failing_exit_moved:make", "--db"]
    proc = _run([*argv, "new.db"], plants, tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == (
        "lim-core batch: error: --plant: failing_exit_moved:make: called sys.exit(7)")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.toml"]
    if workers == "1":  # a database that was there is kept, without a campaign of this run
        assert main(["sweep", "--channel", "n", "--std", "0.5", "--period", "20", "--seeds",
                     "1", "--duration", "20", "--db", str(tmp_path / "old.db")]) == 0
        assert _run([*argv, "old.db"], plants, tmp_path).returncode == 2
        assert (tmp_path / "old.db").exists() and _campaigns(tmp_path / "old.db") == 1
