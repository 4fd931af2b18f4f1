"""Output files: checked before any work, written atomically, never over a database.

Every file lim writes for a user (a model export, a report, a test plan, a trial's signals, a
backup) goes through :func:`check_output` first and :func:`write_atomic` last:

- the target may never be a lim database in use, nor its ``-wal``, ``-shm`` or ``-journal``:
  replacing the database file under a process that holds it open loses that process's
  acknowledged writes (it keeps writing into the unlinked inode), and SQLite deletes a file
  named like a live database's write-ahead log when that database closes;
- only a backup may replace an SQLite database, and only one no process has open;
- an existing file is replaced only when asked (``overwrite``);
- the content goes to a temporary file beside the target, is flushed to disk, then renamed
  over it: a failure never leaves half a file, and a reader sees the old file or the new one.

The checks look at names and ``stat`` only for the databases given as ``protected``: a process
that holds a connection to a database must never ``open()`` and close that file (closing any
descriptor of a file drops the process's POSIX locks on it, which SQLite relies on).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import BinaryIO

from lim.core.base.errors import BadInput, Hint

SQLITE_COMPANIONS = ("-wal", "-shm", "-journal")
"""Suffixes of the files SQLite keeps beside a database (write-ahead log, shared memory index,
rollback journal)."""

_SQLITE_HEADER = b"SQLite format 3\x00"


def check_output(path: str | os.PathLike, *, overwrite: bool = False,
                 protected: Iterable[str | os.PathLike] = (), database: bool = False,
                 param: str = "path") -> Path:
    """The target of an output, refused before any work when writing it would do harm.

    Parameters
    ----------
    path : str or path-like
        The file to write.
    overwrite : bool
        Replace an existing file.
    protected : iterable of paths
        The databases the calling process works on: neither they nor their companions
        (``-wal``, ``-shm``, ``-journal``) may be the target, whether they exist yet or not.
    database : bool
        The output is itself an SQLite database (a backup): it may replace an SQLite file
        that no process has open, with ``overwrite``.
    param : str
        The caller's name of the output (its argument or config key), the errors'
        ``param``.

    Returns
    -------
    pathlib.Path
        ``path`` as a path.

    Raises
    ------
    BadInput
        An empty path or a folder; a missing folder; a protected database or its companion;
        a companion of any SQLite database; an SQLite database (unless ``database``, and then
        one in use); an existing file without ``overwrite``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> check_output(folder / "model.json", protected=[folder / "lim.db"]).name
    'model.json'
    >>> check_output(folder / "lim.db-wal", protected=[folder / "lim.db"])
    Traceback (most recent call last):
    ...
    lim.core.base.errors.BadInput: path: ...lim.db-wal' is the write-ahead log of the database ...
    """
    if not str(path).strip():
        raise BadInput("empty path, give a file name", param=param, value=str(path))
    target = Path(path).expanduser()
    if target.is_dir() or not target.name:
        raise BadInput(f"{str(path)!r} is a directory, give a file name", param=param,
                       value=str(path))
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise BadInput(f"folder {str(folder)!r} does not exist", param=param,
                       value=str(path))
    _refuse_protected(target, protected, param)
    _refuse_companion(target, param)
    if target.exists() and _is_sqlite(target):
        if not database:
            raise BadInput(f"{str(path)!r} is an SQLite database; lim never writes another "
                           "file over a database (give another name)", param=param,
                           value=str(path))
        busy = [c for c in _companions(target) if c.exists()]
        if busy:
            raise BadInput(f"{str(path)!r} is an SQLite database in use ({busy[0].name} "
                           "beside it); lim never replaces a database a process may hold "
                           "open", param=param, value=str(path))
    if (target.exists() or target.is_symlink()) and not overwrite:
        raise BadInput(f"{str(path)!r} exists", param=param, value=str(path),
                       hint=Hint("overwrite", "to replace it"))
    return target


def write_atomic(path: str | os.PathLike, write: Callable[[BinaryIO], object]) -> Path:
    """Call ``write(file)`` on a temporary file beside ``path``, sync it, rename it over
    ``path``.

    A new file gets the mode ``open()`` would give it under the umask; a replaced one keeps
    its mode. Check the target with :func:`check_output` first.

    Raises
    ------
    BadInput
        The folder does not exist or is not writable.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "plan.csv"
    >>> write_atomic(target, lambda f: f.write(b"t_s\\n0\\n")).read_text()
    't_s\\n0\\n'
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise BadInput(f"folder {str(folder)!r} does not exist", param="path",
                       value=str(path))
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise BadInput(f"cannot write in {str(folder)!r}: {exc.strerror}", param="path",
                       value=str(path)) from None
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            # mkstemp makes the file private (0600)
            os.fchmod(f.fileno(), path.stat().st_mode & 0o777 if path.exists()
                      else 0o666 & ~_umask())
            os.fsync(f.fileno())
        os.replace(tmp, path)
        _sync_folder(folder)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def temporary_beside(path: str | os.PathLike) -> Path:
    """A fresh temporary file name beside ``path``, for writers that need a name rather than a
    file object (SQLite's backup); rename it over ``path`` with :func:`replace_synced`."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise BadInput(f"cannot write in {str(folder)!r}: {exc.strerror}", param="path",
                       value=str(path)) from None
    os.close(fd)
    return Path(tmp)


def replace_synced(tmp: str | os.PathLike, path: str | os.PathLike) -> Path:
    """Sync ``tmp``, rename it over ``path`` and sync the folder (the last step of a write)."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.chmod(tmp, 0o666 & ~_umask())
    os.replace(tmp, path)
    _sync_folder(Path(path).parent if str(Path(path).parent) else Path("."))
    return Path(path)


def _companions(db: Path) -> list[Path]:
    return [db.with_name(db.name + s) for s in SQLITE_COMPANIONS]


def _same_file(a: Path, b: Path) -> bool:
    """``a`` and ``b`` name one file: by resolved name (either may not exist yet) or, when
    both exist, by device and inode (hard links). Uses ``stat`` only."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        sa, sb = os.stat(a), os.stat(b)
    except OSError:
        return False
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


def _refuse_protected(target: Path, protected: Iterable[str | os.PathLike], param: str) -> None:
    for db in (Path(p).expanduser() for p in protected):
        if _same_file(target, db):
            raise BadInput(f"{str(target)!r} is the database itself; give another file name",
                           param=param, value=str(target))
        for companion, suffix in zip(_companions(db), SQLITE_COMPANIONS, strict=True):
            if _same_file(target, companion):
                raise BadInput(f"{str(target)!r} is the {_ROLE[suffix]} of the database "
                               f"{str(db)!r}; give another file name", param=param,
                               value=str(target))


_ROLE = {"-wal": "write-ahead log", "-shm": "shared-memory index", "-journal": "journal"}


def _refuse_companion(target: Path, param: str) -> None:
    """A name SQLite owns: the companion of an existing database beside it."""
    for suffix in SQLITE_COMPANIONS:
        if target.name.endswith(suffix) and len(target.name) > len(suffix):
            db = target.with_name(target.name[: -len(suffix)])
            if db.is_file():
                raise BadInput(f"{str(target)!r} is the {_ROLE[suffix]} of the database "
                               f"{str(db)!r}; give another file name", param=param,
                               value=str(target))


def _is_sqlite(path: Path) -> bool:
    """Whether ``path`` starts with SQLite's header. Only ever called on files that are not a
    protected database (their names and inodes are checked first)."""
    if not path.is_file():
        return False
    try:
        with open(path, "rb") as f:
            return f.read(len(_SQLITE_HEADER)) == _SQLITE_HEADER
    except OSError:
        return False


def _sync_folder(folder: Path) -> None:
    """Make a rename durable: fsync the folder where the system allows it."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _umask() -> int:
    """The process's umask, read without changing it where the system allows."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0)
    os.umask(mask)
    return mask
