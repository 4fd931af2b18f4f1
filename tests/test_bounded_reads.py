"""Input files are read with bounds: a device, a FIFO, a file too large or a line too long is
refused at once with exit 2 and one line naming the file, before anything is stored; a FIFO
never blocks the open, ``/dev/zero`` is never read into memory."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lim.core.base.errors import BadInput
from lim.core.base.input_file import bounded_lines, read_bounded_bytes, read_bounded_text
from lim.core.cli.main import main

SIM = ["simulate", "--channel", "n", "--std", "1", "--period", "10", "--seed", "1",
       "--no-store", "--criteria"]


@pytest.fixture
def files(tmp_path):
    """A FIFO with no writer, a 2 GB sparse file (no disk used), a CSV of one 3 MB line."""
    os.mkfifo(tmp_path / "fifo")
    with open(tmp_path / "big.toml", "wb") as f:
        f.truncate(2_000_000_000)
    (tmp_path / "one.csv").write_text("trial,t,n,delta,x,y,psi\n" + "1" * 3_000_000 + "\n")
    return tmp_path


def test_a_regular_file_reads_as_it_is(tmp_path):
    p = tmp_path / "c.toml"
    p.write_bytes(b"a = 1\r\nb = 2\n")
    assert read_bounded_bytes(p) == b"a = 1\r\nb = 2\n"
    assert read_bounded_text(p) == "a = 1\nb = 2\n"  # as Path.read_text translates
    assert list(bounded_lines(p, 100)) == ["a = 1\r\n", "b = 2\n"]  # csv's newline=""


@pytest.mark.parametrize("name, words", [("/dev/zero", "character device"),
                                         ("fifo", "pipe"), ("big.toml", "2.0 GB")])
def test_a_device_a_fifo_and_a_huge_file_are_refused_before_reading(files, name, words):
    path = name if name.startswith("/") else files / name
    started = time.monotonic()
    with pytest.raises(BadInput) as err:
        read_bounded_text(path)
    assert time.monotonic() - started < 2  # the FIFO's open did not wait for a writer
    assert err.value.source.file == str(path) and words in err.value.message


def test_a_file_just_over_the_limit_is_refused_and_one_at_it_is_read(tmp_path):
    p = tmp_path / "c.toml"
    p.write_bytes(b"x" * 101)
    with pytest.raises(BadInput):
        read_bounded_bytes(p, limit_bytes=100)
    p.write_bytes(b"x" * 100)
    assert len(read_bounded_bytes(p, limit_bytes=100)) == 100


def test_a_line_too_long_is_refused_with_its_line_number(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("trial,t\n1,0\n" + "9" * 50 + "\n")
    lines = bounded_lines(p, 10_000, line_limit_chars=20)
    assert next(lines) == "trial,t\n" and next(lines) == "1,0\n"
    with pytest.raises(BadInput) as err:
        next(lines)
    assert err.value.source.line == 3


def test_missing_files_and_folders_raise_what_callers_already_handle(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_bounded_text(tmp_path / "none.toml")
    with pytest.raises(IsADirectoryError):
        read_bounded_text(tmp_path)


def _commands(d: Path) -> list[tuple[list[str], str]]:
    """Each reader of a file given on the command line, fed a bad file: argv, the file."""
    return [
        (SIM + ["/dev/zero"], "/dev/zero"),
        (SIM + [str(d / "fifo")], str(d / "fifo")),
        (SIM + [str(d / "big.toml")], str(d / "big.toml")),
        (["batch", "--db", str(d / "new.db"), "-o", str(d / "m.json"), "--config",
          "/dev/zero"], "/dev/zero"),
        (["batch", "--db", str(d / "new.db"), "-o", str(d / "m.json"), "--config",
          str(d / "fifo")], str(d / "fifo")),
        (["mpc", "--db", str(d / "new.db"), "--models", "ideal", "--scenario", "/dev/zero"],
         "/dev/zero"),
        (["import", "--db", str(d / "new.db"), str(d / "one.csv")], str(d / "one.csv")),
        (["import", "--db", str(d / "new.db"), "/dev/zero"], "/dev/zero"),
        (["import", "--db", str(d / "new.db"), str(d / "fifo")], str(d / "fifo")),
    ]


def test_every_reader_refuses_a_bad_file_with_one_line_and_stores_nothing(files, capsys):
    for argv, path in _commands(files):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"error: {path}" in err, (argv, err)
        assert not (files / "new.db").exists() and not (files / "m.json").exists(), argv


def test_in_a_real_process_a_bad_file_ends_at_once(files):
    """In a process: /dev/zero does not grow the process, a FIFO does not block it."""
    for argv, path in _commands(files)[:2] + _commands(files)[6:8]:
        started = time.monotonic()
        done = subprocess.run([sys.executable, "-m", "lim.core.cli.main", *argv],
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 2 and done.stderr.count("\n") == 1, (argv, done.stderr)
        assert path in done.stderr
        assert time.monotonic() - started < 30
    assert not (files / "new.db").exists()
