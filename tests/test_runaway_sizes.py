"""Work too large for the machine is refused from its numbers, before anything is allocated or
stored: exit 2, one line with the estimate and what the machine has."""

from __future__ import annotations

import time

import pytest

from lim.core.base.errors import BadInput
from lim.core.base.resources import check_memory
from lim.core.cli.main import main


def _refused(argv, capsys, tmp_path) -> str:
    started = time.monotonic()
    assert main(argv) == 2, argv
    assert time.monotonic() - started < 30  # refused from the numbers, not after trying
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "of memory" in err and "available" in err, err
    assert {p.name for p in tmp_path.iterdir()} <= {"c.toml"}  # nothing created
    return err


def test_a_batch_of_a_billion_seeds_is_refused_before_its_trials_are_listed(tmp_path, capsys):
    (tmp_path / "c.toml").write_text("[campaign]\nseeds = 1000000000\n")
    err = _refused(["batch", "--db", str(tmp_path / "new.db"), "-o", str(tmp_path / "m.json"),
                    "--config", str(tmp_path / "c.toml")], capsys, tmp_path)
    # 21 cells x 1e9 seeds, the 60 combined trials that validate and the 40 that refine
    assert "the batch campaign" in err and "21,000,000,100 trials" in err
    assert not (tmp_path / "new.db").exists()


def test_a_design_of_1e9_seconds_is_refused_naming_the_duration(tmp_path, capsys):
    err = _refused(["design", "--channel", "n", "--duration", "1e9"], capsys, tmp_path)
    assert "--duration: 1e+09 s" in err


def test_a_closed_loop_run_of_1e9_seconds_is_refused(tmp_path, capsys):
    err = _refused(["mpc", "--db", str(tmp_path / "new.db"), "--models", "ideal",
                    "--duration", "1e9"], capsys, tmp_path)
    assert "a run of 1e+09 s" in err and "shorter duration" in err
    assert not (tmp_path / "new.db").exists()


def test_check_memory_passes_what_fits_and_names_what_does_not():
    check_memory(1e6, "a small run", "never shown")
    with pytest.raises(BadInput) as err:
        check_memory(1e18, "a run of 1e9 s", "give a shorter duration", param="duration_s")
    assert err.value.param == "duration_s"
    assert err.value.message.startswith("a run of 1e9 s needs about 1e+06 TB of memory")
