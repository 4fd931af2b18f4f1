"""The version of lim and the git commit of the running code.

``__version__`` is the single version source: ``pyproject.toml`` reads it (a dynamic version).
The version is stamped on every trial, model and export; the commit tells apart two runs of
one version, e.g. trials screened before and after a change to the criteria.
"""

from __future__ import annotations

import functools
import re
import subprocess
from pathlib import Path

#: The distribution's name on the package index (``pip install ship-lim``; ``lim`` there is
#: another project's). The import names and the commands stay lim's.
DISTRIBUTION = "ship-lim"

#: The program's name, as ``lim-core --version`` and every stored row's software line say it.
PRODUCT = "lim"

__version__ = "0.2.0"

#: Written into the installed package by the build (``setup.py``); absent in a checkout.
COMMIT_STAMP = "_commit.txt"

_COMMIT = re.compile(r"[0-9a-f]{40}(-dirty)?")
# where this file sits in a checkout of lim, relative to the work tree's top
_IN_CHECKOUT = ("core", "base", "version.py")


@functools.cache
def commit() -> str:
    """The git commit of the running code.

    Returns
    -------
    str
        The 40-digit commit, with ``-dirty`` when tracked files differed from it: the build's
        stamp in an installed package, else ``git rev-parse HEAD`` when running from a checkout
        (an editable install), else ``"unknown"``. Never raises; cached, so git runs once.
    """
    return _stamped() or checkout_commit(Path(__file__)) or "unknown"


def version_line() -> str:
    """What ``lim-core --version`` prints: lim, its version and its commit."""
    return software_line(__version__, commit())


def software_line(version: str | None, commit: str | None) -> str:
    """How a stored row's ``software_version`` and ``software_commit`` read, e.g.
    ``lim 0.2.0 (commit 1f0e...)``; ``unknown`` for either not recorded."""
    return f"{PRODUCT} {version or 'unknown'} (commit {commit or 'unknown'})"


def _stamped() -> str | None:
    try:
        text = Path(__file__).with_name(COMMIT_STAMP).read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError):
        return None
    return text if _COMMIT.fullmatch(text) else None


def checkout_commit(version_file: Path) -> str | None:
    """The commit checked out in the git work tree that holds ``version_file`` as lim's.

    Parameters
    ----------
    version_file : Path
        This module's file, in a checkout or not.

    Returns
    -------
    str or None
        The commit, ``-dirty`` appended when tracked files differ from it; ``None`` when git
        is missing or fails, or when ``version_file`` is not ``core/base/version.py`` of the
        work tree it lies in (an installed copy in a virtual environment inside a checkout).
    """
    here = Path(version_file).resolve()
    try:
        top, head = _git(here.parent, "rev-parse", "--show-toplevel", "HEAD").split()
        if Path(top, *_IN_CHECKOUT).resolve() != here or not _COMMIT.fullmatch(head):
            return None
        # exit 1: tracked files differ from HEAD (untracked ones do not count)
        dirty = subprocess.run(["git", "-C", top, "diff", "--quiet", "HEAD", "--"],
                               capture_output=True, timeout=10).returncode == 1
    except (OSError, ValueError, subprocess.SubprocessError):
        return None
    return f"{head}-dirty" if dirty else head


def _git(where: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(where), *args], capture_output=True, text=True,
                          check=True, timeout=10).stdout
