"""Input files are read with bounds: regular files only, within a size, lines within a length.

A path given as criteria, config, scenario, model or CSV may name anything: ``/dev/zero``
reads forever and grows the process to its memory cap, a FIFO blocks ``open()`` until a writer
comes, a 1 GB file of one line is held whole by the line reader before any check sees it. The
readers here refuse each of those before reading (from ``fstat`` of the opened file, so the
check and the read see the same file), read at most ``limit_bytes + 1`` bytes (a file that
grows while read is refused too) and hand line readers lines of a bounded length.

Missing files, directories and undecodable text raise the ``OSError`` or
``UnicodeDecodeError`` the callers already turn into their own messages; what only this module
detects raises :class:`~lim.core.base.errors.BadInput` with the file as its ``source``.
"""

from __future__ import annotations

import io
import os
import stat
from collections.abc import Iterator

from lim.core.base.errors import BadInput, Source
from lim.core.base.resources import MEMORY_SHARE, available_memory_bytes

TEXT_LIMIT_BYTES = 16_000_000
"""Largest criteria, config or scenario file [bytes]: each is a few kilobytes."""

MODEL_LIMIT_BYTES = 256_000_000
"""Largest model file [bytes]: a MIMO model with its checks is a few hundred kilobytes."""

LINE_LIMIT_CHARS = 1_000_000
"""Longest line a CSV reader is handed [characters]: a row of numbers is under a kilobyte."""

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a pipe (FIFO)"),
          (stat.S_ISSOCK, "a socket"))


def data_limit_bytes() -> int:
    """Largest data file (a measured CSV, a test plan) this machine can read now [bytes]:
    its numbers take at most 4 times the bytes of their text (8 bytes a value, at least 2
    characters a value in the file)."""
    return int(available_memory_bytes() * MEMORY_SHARE / 4)


def _size(n: float) -> str:
    for unit in ("bytes", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} GB"


def _open_regular(path: str | os.PathLike, limit_bytes: int) -> int:
    """An O_RDONLY descriptor of ``path``, a regular file of at most ``limit_bytes``."""
    name = str(path)
    # O_NONBLOCK: opening a FIFO must not wait for a writer (it is refused just below)
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise IsADirectoryError(21, "Is a directory", name)
        if not stat.S_ISREG(st.st_mode):
            kind = next((k for test, k in _KINDS if test(st.st_mode)), "not a regular file")
            raise BadInput(f"is {kind}, give a regular file", source=Source(name))
        if st.st_size > limit_bytes:
            raise BadInput(f"is {_size(st.st_size)}, more than the {_size(limit_bytes)} such a "
                           "file may hold", source=Source(name))
        os.set_blocking(fd, True)
        return fd
    except BaseException:
        os.close(fd)
        raise


def read_bounded_bytes(path: str | os.PathLike, limit_bytes: int = TEXT_LIMIT_BYTES) -> bytes:
    """The bytes of the regular file ``path``, refused above ``limit_bytes``.

    Parameters
    ----------
    path : str or os.PathLike
    limit_bytes : int
        Most bytes the file may hold (checked before reading and while reading).

    Raises
    ------
    BadInput
        ``path`` is not a regular file (device, FIFO, socket) or holds more than
        ``limit_bytes``; ``source`` is the file.
    FileNotFoundError, IsADirectoryError, PermissionError
        As ``open()`` would raise them.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "c.toml"
    >>> _ = p.write_text("a = 1\\n")
    >>> read_bounded_bytes(p)
    b'a = 1\\n'
    >>> read_bounded_bytes("/dev/zero")
    Traceback (most recent call last):
    lim.core.base.errors.BadInput: /dev/zero: is a character device, give a regular file
    """
    fd = _open_regular(path, limit_bytes)
    with os.fdopen(fd, "rb") as f:
        data = f.read(limit_bytes + 1)
    if len(data) > limit_bytes:
        raise BadInput(f"grew past the {_size(limit_bytes)} such a file may hold while it was "
                       "read", source=Source(str(path)))
    return data


def read_bounded_text(path: str | os.PathLike, limit_bytes: int = TEXT_LIMIT_BYTES,
                      encoding: str = "utf-8") -> str:
    """The text of the regular file ``path`` (see :func:`read_bounded_bytes`).

    Raises ``UnicodeDecodeError`` when the bytes are not ``encoding``. Line endings are
    translated as ``Path.read_text`` does.
    """
    raw = read_bounded_bytes(path, limit_bytes)
    return io.TextIOWrapper(io.BytesIO(raw), encoding=encoding).read()


def bounded_lines(path: str | os.PathLike, limit_bytes: int,
                  line_limit_chars: int = LINE_LIMIT_CHARS,
                  encoding: str = "utf-8-sig") -> Iterator[str]:
    """The lines of the regular file ``path``, streamed, each at most ``line_limit_chars``.

    For ``csv.reader``: it is handed lines, never a whole file, and a line longer than the
    limit (a file of one 1 GB line) is refused after reading that many characters.

    Raises
    ------
    BadInput
        As :func:`read_bounded_bytes`, and for a line longer than ``line_limit_chars``
        (``source`` names its line).
    """
    fd = _open_regular(path, limit_bytes)
    with open(fd, encoding=encoding, newline="") as fh:
        number = 0
        while True:
            line = fh.readline(line_limit_chars + 1)
            if not line:
                return
            number += 1
            if len(line) > line_limit_chars:
                raise BadInput(f"a line longer than {line_limit_chars:,} characters",
                               source=Source(str(path), number))
            yield line

