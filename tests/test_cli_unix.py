"""``lim-core`` as a Unix tool: help for every option, ``python -m lim.core``, and the bash
completion ``lim-core completion bash`` writes (tried in a real bash)."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys

import pytest

from lim.core.cli.main import COMMANDS, build_parser, main


def parsers():
    root = build_parser()
    yield "lim-core", root
    sub = next(a for a in root._actions if isinstance(a, argparse._SubParsersAction))
    yield from sub.choices.items()


def test_every_option_and_argument_of_every_command_has_help():
    missing = [f"{name}: {a.option_strings or a.dest}" for name, parser in parsers()
               for a in parser._actions
               if a.help is None or a.help == argparse.SUPPRESS or not a.help.strip()]
    assert missing == []
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert [c.dest for c in sub._choices_actions if c.help] == list(COMMANDS)


def test_python_m_lim_core_is_lim_core():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run([sys.executable, "-m", "lim.core", "--version"], capture_output=True,
                          text=True, env=env, timeout=60)
    assert proc.returncode == 0 and proc.stdout.startswith("lim "), proc.stderr
    bad = subprocess.run([sys.executable, "-m", "lim.core", "sweep", "--seeds", "x"],
                         capture_output=True, text=True, env=env, timeout=60)
    assert bad.returncode == 2 and bad.stderr.startswith("lim-core sweep: error: ")


def completions(script_path, *lines: str) -> list[list[str]]:
    """What bash offers at the end of each command line (the last word being completed)."""
    calls = "\n".join(f"c {line}" for line in lines)
    program = f"""
source {script_path}
c() {{
  COMP_WORDS=("$@"); COMP_CWORD=$(( $# - 1 )); COMP_LINE="$*"; COMP_POINT=${{#COMP_LINE}}
  COMPREPLY=()
  _shtab_lim_core lim-core "${{COMP_WORDS[-1]}}" "${{COMP_WORDS[-2]}}"
  echo "${{COMPREPLY[*]}}"
}}
{calls}
"""
    proc = subprocess.run(["bash", "-c", program], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    return [out.split() for out in proc.stdout.splitlines()]


def test_bash_completes_commands_options_channels_and_plants(tmp_path, capsys):
    assert main(["completion", "bash"]) == 0
    path = tmp_path / "lim-core.bash"
    path.write_text(capsys.readouterr().out)
    got = completions(path, "lim-core sw", "lim-core ''", "lim-core sweep --ch",
                      "lim-core sweep --channel ''", "lim-core identify --channel d",
                      "lim-core sweep --plant ''", "lim-core mpc --plant r",
                      "lim-core trials --decision ''", "lim-core completion ''")
    assert got[0] == ["sweep"]
    assert got[1] == list(COMMANDS)
    assert got[2] == ["--channel"]
    assert {"n", "delta", "v_cmd", "w_cmd", "both"} == set(got[3])
    assert got[4] == ["delta"]
    assert got[5] == ["lng_carrier", "robot"] and got[6] == ["robot"]
    assert got[7] == ["approve", "reject", "pending"]
    assert got[8] == ["bash", "zsh", "tcsh"]


@pytest.mark.parametrize("shell", ["zsh", "tcsh"])
def test_the_other_shells_get_a_script_naming_every_command(shell, capsys):
    assert main(["completion", shell]) == 0
    text = capsys.readouterr().out
    assert all(name in text for name in COMMANDS) and "lng_carrier" in text
