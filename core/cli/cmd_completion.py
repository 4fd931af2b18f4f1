"""``lim-core completion SHELL``: a shell completion script for lim-core (shtab).

The script is static, written from the argparse tree once, so a TAB costs no Python start:
commands, options, the choices argparse knows, the built-in plants' names after ``--plant``,
their channels after ``--channel``, and file names after the options that take a file.
"""

from __future__ import annotations

SHELLS = ("bash", "zsh", "tcsh")
#: Options (dest) completed with file names.
FILE_DESTS = ("db", "criteria", "config", "output", "out", "file", "scenario", "models")


def add_parser(sub, parents) -> None:
    p = sub.add_parser("completion", parents=[parents["json"]],
                       help="print a shell completion script for lim-core",
                       description="Print a completion script for SHELL on stdout: commands, "
                                   "options, choices, the built-in plants after --plant and "
                                   "their channels after --channel. For bash: "
                                   "eval \"$(lim-core completion bash)\" in ~/.bashrc.")
    p.add_argument("shell", metavar="SHELL", choices=SHELLS,
                   help=f"the shell: {', '.join(SHELLS)}")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    import shtab

    from lim.core.base.names import COMBINED
    from lim.core.plant import load_plant
    from lim.core.plant.loading import BUILT_IN

    channels = sorted({c for name in BUILT_IN for c in load_plant(name).info().channels}
                      | {COMBINED})
    words = {"plant": sorted(BUILT_IN), "channel": channels}
    preamble = {"bash": "\n".join(_bash_words(dest, items) for dest, items in words.items())}
    for parser in _parsers(args.root_parser):
        for action in parser._actions:  # argparse has no public walk of its actions
            if action.dest in words:
                action.complete = _complete(action.dest, words[action.dest])
            elif action.dest in FILE_DESTS:
                action.complete = shtab.FILE
    script = shtab.complete(args.root_parser, shell=args.shell,
                            preamble=preamble.get(args.shell, ""))
    doc = {"shell": args.shell, "script": script}
    out.emit(doc, lambda d: print(d["script"], end=""))
    return doc


def _parsers(root):
    """The root parser and every sub-command's."""
    import argparse

    yield root
    for action in root._actions:
        if isinstance(action, argparse._SubParsersAction):
            for parser in action.choices.values():
                yield from _parsers(parser)


def _bash_words(dest: str, items: list[str]) -> str:
    return f'_lim_core_{dest}s() {{ compgen -W "{" ".join(items)}" -- "$1"; }}'


def _complete(dest: str, items: list[str]) -> dict[str, str]:
    listed = " ".join(items)
    return {"bash": f"_lim_core_{dest}s", "zsh": f"({listed})", "tcsh": f"({listed})"}
