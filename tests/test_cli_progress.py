"""Progress of the long commands (identify per order scanned, validate per trial set, merge
--coupled, mpc per model and scenario, report): reported by the library through a callback,
drawn by ``lim-core`` with rich on stderr when it is a terminal, and silent when piped."""

from __future__ import annotations

import os
import pty
import sqlite3
import subprocess
import sys
import threading
from contextlib import contextmanager

import pytest

from lim.core.cli import progress
from lim.core.cli.main import main

SMALL_BATCH = """
[campaign]
seeds = 6
[validation]
seeds = 3
"""


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    folder = tmp_path_factory.mktemp("progress")
    (folder / "small.toml").write_text(SMALL_BATCH)
    db = folder / "p.db"
    assert main(["batch", "--config", str(folder / "small.toml"), "--db", str(db),
                 "-o", str(folder / "model.json"), "--json"]) == 0
    newest = sqlite3.connect(db).execute("SELECT max(id) FROM models").fetchone()[0]
    return {"db": str(db), "model": str(newest), "dir": folder}


def long_commands(c) -> dict[str, list[str]]:
    db = ["--db", c["db"]]
    return {"identify": ["identify", "--channel", "n", *db],
            "validate": ["validate", c["model"], *db],
            "merge": ["merge", "--coupled", *db],
            # two scenarios at the model's operating point (off it, mpc warns on stderr)
            "mpc": ["mpc", c["model"], "--duration", "70", "--scenario", "approach",
                    "--scenario", "speed_change", *db],
            "report": ["report", "-o", str(c["dir"] / "r.html"), "--force", "--no-mpc", *db]}


@pytest.fixture
def stages(monkeypatch):
    """Every (stage, done, total) the commands report to their bar, in process."""
    seen: list[tuple] = []

    @contextmanager
    def recording(description):
        yield lambda done, total, stage=None: seen.append((stage or description, done, total))

    monkeypatch.setattr(progress, "progress_bar", recording)
    return seen


def test_identify_reports_each_order_it_scans_then_the_checks(campaign, stages, capsys):
    assert main(long_commands(campaign)["identify"] + ["--json"]) == 0
    names = [s[0] for s in stages]
    assert names[0] == "scan rate order 1" and "scan rate order 2" in names
    assert any(n.startswith("fit rate order ") for n in names)
    assert names[-1].startswith("check the model on ")
    assert all(0 <= done <= total for _, done, total in stages)


def test_validate_mpc_and_merge_report_their_stages(campaign, stages, capsys):
    commands = long_commands(campaign)
    assert main(commands["validate"] + ["--json"]) == 0
    assert {"check channel n", "check channel delta"} <= {s[0] for s in stages}
    stages.clear()
    assert main(commands["mpc"] + ["--json"]) == 0
    runs = [s for s in stages if s[0].startswith("mpc: ")]
    assert len(runs) >= 2 and [s[1] for s in runs] == list(range(len(runs)))
    stages.clear()
    assert main(commands["merge"] + ["--json"]) == 0
    assert stages and stages[0][0] == "load the combined trials"


def lim_core(argv, stderr):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path), COLUMNS="100")
    return subprocess.run([sys.executable, "-m", "lim.core", *argv], stdout=subprocess.PIPE,
                          stderr=stderr, env=env, timeout=600)


@pytest.mark.parametrize("name", ["identify", "validate", "merge", "mpc", "report"])
def test_silent_when_stderr_is_piped(campaign, name):
    proc = lim_core(long_commands(campaign)[name] + ["--json"], subprocess.PIPE)
    assert proc.returncode == 0 and proc.stderr == b"", proc.stderr[-500:]


def test_a_bar_on_stderr_when_it_is_a_terminal(campaign):
    main_fd, terminal = pty.openpty()
    drawn = bytearray()

    def read():
        while True:
            try:
                chunk = os.read(main_fd, 4096)
            except OSError:  # the terminal closed
                return
            if not chunk:
                return
            drawn.extend(chunk)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        proc = lim_core(long_commands(campaign)["identify"] + ["--json"], terminal)
    finally:
        os.close(terminal)
        reader.join(timeout=10)
        os.close(main_fd)
    assert proc.returncode == 0
    assert b"scan rate order" in drawn and proc.stdout.startswith(b"{")
