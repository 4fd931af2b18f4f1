"""Shared pieces of the ``lim-core`` subcommands: common options and output.

Every subcommand module defines ``add_parser(subparsers, parents)`` which registers its
parser with ``handler=run``; ``run(args, out)`` returns the JSON document of SPEC section 6
and renders it for humans through ``out``. Heavy imports go inside ``run`` so that
``lim-core --help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable

import numpy as np

from lim.core.base.errors import BadInput, LimError
from lim.core.base.usertext import clean
from lim.core.plant import load_plant, plant_ref
from lim.core.plant.loading import BUILT_IN, DEFAULT

DEFAULT_DB = "lim.db"


def db_path(args: argparse.Namespace) -> str:
    """``--db``, else ``$LIM_DB``, else ``./lim.db`` (:func:`lim.data.default_db_path`)."""
    # lazy: lim.data loads sqlite-utils (0.5 s); --help and bad usage never open a database
    from lim.data.store import default_db_path

    given = getattr(args, "db", None)
    if given is not None and not given.strip():
        raise BadInput("empty path, give a database file", param="db", value=given)
    return default_db_path(given)


def common_parents() -> dict[str, argparse.ArgumentParser]:
    """Parent parsers: ``json`` (--json), ``db`` (--db), ``plant`` (--plant)."""
    pj = argparse.ArgumentParser(add_help=False)
    pj.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    pdb = argparse.ArgumentParser(add_help=False)
    pdb.add_argument("--db", metavar="PATH",
                     help=f"SQLite database (default: $LIM_DB or ./{DEFAULT_DB})")
    pp = argparse.ArgumentParser(add_help=False)
    pp.add_argument("--plant", metavar="NAME|MODULE:FACTORY",
                    help=f"plant to simulate: a built-in one ({', '.join(BUILT_IN)}), one an "
                         "installed package declares (lim-core plant --list) or "
                         f"module:factory, found from the current directory too (default: "
                         f"{DEFAULT})")
    pp.add_argument("--operating-point", action="append", type=_setting,
                    metavar="INPUT=VALUE", default=[],
                    help="move the plant's operating point (e.g. n=6.5); repeatable")
    pp.add_argument("--band", action="append", type=_band, metavar="INPUT=LOW:HIGH",
                    default=[], help="band the designed commands of INPUT stay in (off: the "
                                     "actuator limits); repeatable")
    pp.add_argument("--set", action="append", type=_setting, metavar="NAME=VALUE",
                    default=[], dest="plant_set",
                    help="a plant parameter (names: lim-core plant --json), e.g. "
                         "wind_speed_mps=0.3; repeatable")
    return {"json": pj, "db": pdb, "plant": pp}


def _setting(text: str) -> tuple[str, float]:
    """argparse type of ``--set`` and ``--operating-point``: ``NAME=VALUE``."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return name.strip(), _float(value)


def _band(text: str) -> tuple[str, tuple[float, float] | None]:
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"expected INPUT=LOW:HIGH or INPUT=off, got {text!r}")
    if value.strip().lower() == "off":
        return name.strip(), None
    lo, sep, hi = value.partition(":")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected LOW:HIGH after {name}=, got {value!r}")
    return name.strip(), (_float(lo), _float(hi))


def apply_plant_settings(args: argparse.Namespace) -> None:
    """Fold ``--operating-point``, ``--band`` and ``--set`` into ``args.plant`` (a reference
    with settings, :func:`lim.core.plant.plant_ref`), so that every layer (worker processes,
    the store) rebuilds the same plant from the one string."""
    if not hasattr(args, "plant"):
        return
    args.plant = plant_ref(args.plant, dict(getattr(args, "plant_set", []) or []),
                           dict(getattr(args, "band", []) or []),
                           dict(getattr(args, "operating_point", []) or []))


# The argument types below raise argparse.ArgumentTypeError with the message alone:
# argparse knows the option and lim-core's parser names it (main._Parser).

def record_id(text: str) -> int:
    """argparse type: a stored trial or model id (a whole number from 1 to 2**63 - 1)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if not 1 <= v < 2**63:
        raise argparse.ArgumentTypeError(f"no such id: {text!r} (ids are 1 .. 2**63 - 1)")
    return v


def positive_float(text: str) -> float:
    """argparse type: a finite float > 0."""
    v = _float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return v


def nonnegative_float(text: str) -> float:
    """argparse type: a finite float >= 0."""
    v = _float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def float_list(minimum: float = 0.0, strict: bool = False) -> Callable[[str], list[float]]:
    """argparse type: comma-separated floats, e.g. ``0.6,0.8,1``."""
    def parse(text: str) -> list[float]:
        items = text.replace(";", ",").split(",")
        if not text.strip():
            raise argparse.ArgumentTypeError(f"empty list {text!r}")
        if any(not s.strip() for s in items):  # '1,,2': a value left out, not a shorter list
            raise argparse.ArgumentTypeError(f"an empty value in the list {text!r}")
        out = []
        for s in items:
            v = _float(s)
            if v < minimum or (strict and v == minimum):
                rel = ">" if strict else ">="
                raise argparse.ArgumentTypeError(f"values must be {rel} {minimum:g}, got "
                                                 f"{s.strip()!r}")
            out.append(v)
        return out
    return parse


def _float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def jsonable(obj):
    """Convert numpy scalars/arrays and non-finite floats for ``json.dumps``."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def counted(n: int, noun: str) -> str:
    """``1 trial``, ``2 trials``: a count with its noun (plural by an ``s``)."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


class ReportNotWritten(Exception):
    """stdout could not take a command's report (a full disk, an I/O error, stdout closed),
    after the command stored what ``stored`` says (``None``: nothing); ``lim-core`` exits
    with :data:`lim.core.cli.main.EXIT_NOT_WRITTEN`."""

    def __init__(self, stored: str | None, reason: str):
        super().__init__(reason)
        self.stored = stored
        self.reason = reason


class Output:
    """Where a subcommand's result goes: one JSON document, or rich text for humans."""

    def __init__(self, as_json: bool):
        self.as_json = as_json
        self._console = None
        self.stored: str | None = None
        self.not_written: ReportNotWritten | None = None

    @property
    def console(self):
        """A rich console on stdout (created on first use)."""
        if self._console is None:
            self._console = _stdout_console()
        return self._console

    @property
    def err_console(self):
        """A rich console on stderr, for progress bars (never pollutes --json stdout)."""
        from rich.console import Console

        return Console(stderr=True, emoji=False)

    def emit(self, doc: dict, render: Callable[[dict], None] | None = None,
             stored: str | None = None) -> None:
        """Print ``doc`` as JSON with ``--json``, else through ``render`` (or as JSON), and
        flush it. A command emits once, after its work is committed: ``stored`` says what
        it stored (``"decision 12 on trial 5"``). When stdout fails the failure is kept in
        :attr:`not_written` (not raised: a failure the command reports after its report,
        such as ``check``'s damage, is the one its exit code gives); a closed pipe stays a
        :class:`BrokenPipeError` (141)."""
        self.stored = stored
        try:
            if sys.stdout is None:  # started with stdout closed (>&-)
                raise ReportNotWritten(stored, "stdout is closed")
            try:
                if self.as_json or render is None:
                    sys.stdout.write(json.dumps(jsonable(doc),
                                                indent=None if self.as_json else 2))
                    sys.stdout.write("\n")
                else:
                    render(doc)
            except BrokenPipeError:
                raise
            except OSError as exc:
                raise ReportNotWritten(stored, exc.strerror or str(exc)) from exc
            self.flush()
        except ReportNotWritten as exc:
            self.not_written = exc

    def flush(self) -> None:
        """Flush stdout; :class:`ReportNotWritten` naming what was stored when it fails (or
        failed in :meth:`emit`)."""
        if self.not_written is not None:
            raise self.not_written
        try:
            if sys.stdout is not None:
                sys.stdout.flush()
        except BrokenPipeError:
            raise
        except OSError as exc:
            raise ReportNotWritten(self.stored, exc.strerror or str(exc)) from exc


def _stdout_console():
    """A rich console on stdout that lets a closed pipe (``| head``) reach ``lim-core``'s
    main, which exits quietly with 141; rich's own handling exits 1."""
    from rich.console import Console

    class PipedConsole(Console):
        def on_broken_pipe(self) -> None:
            self.quiet = True
            raise BrokenPipeError

    return PipedConsole(emoji=False)  # stored text shown as written


def plant_for(args: argparse.Namespace):
    """The plant a command works on: ``--plant``; else, when ``--db`` names a database
    holding trials of exactly one plant with a known reference, that plant; else the
    built-in plant."""
    if getattr(args, "plant", None):
        return load_plant(args.plant)
    if getattr(args, "db", None) is not None:
        from lim.data import MissingDatabase, Store  # lazy: sqlite-utils (0.5 s), with --db

        plants = []
        try:
            with Store.open(db_path(args), create=False) as store:
                plants = [p for p in store.plants.list() if p["trials"]]
        except MissingDatabase:  # none yet, or an empty file: the built-in plant
            pass
        if len(plants) > 1:
            names = ", ".join(f"{p['name']} ({p['hash']})" for p in plants)
            raise BadInput(f"the database holds trials of several plants ({names}); name "
                           "the one with --plant", param="plant")
        if plants and plants[0]["ref"]:
            return load_plant(plants[0]["ref"])
    return load_plant(None)


def step_for(args: argparse.Namespace, plant) -> float:
    """The simulation step [s]: ``--dt``, else the one the plant declares (``dt_s``)."""
    given = getattr(args, "dt", None)
    return float(given) if given is not None else float(plant.info().dt_s)


def shown(text) -> str:
    """User or stored text for a rich console: control characters removed, markup escaped."""
    from rich.markup import escape

    return escape(clean(text))


def whole_number(minimum: int = 1, maximum: int = 2**63 - 1) -> Callable[[str], int]:
    """argparse type: a whole number within ``minimum .. maximum`` (SQLite integers)."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
        if not minimum <= v <= maximum:
            raise argparse.ArgumentTypeError(f"must be from {minimum} to {maximum}, got "
                                             f"{text!r}")
        return v
    return parse


def require(condition: bool, message: str) -> None:
    """Raise :class:`BadInput` with ``message`` unless ``condition``."""
    if not condition:
        raise BadInput(message)


def id_list(text: str) -> list[int]:
    """argparse type: record ids and ranges, e.g. ``3,7-12`` (ranges inclusive)."""
    out: list[int] = []
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        lo, sep, hi = item.partition("-")
        try:
            a, b = int(lo), int(hi) if sep else int(lo)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an id or a range: {item!r}") from None
        if a < 1 or b < a or b > 2**63 - 1:
            raise argparse.ArgumentTypeError(f"bad id or range {item!r} (ids start at 1, "
                                             "ranges go up)")
        if b - a > 10_000_000:
            raise argparse.ArgumentTypeError(f"range {item!r} is too long")
        out.extend(range(a, b + 1))
    if not out:
        raise argparse.ArgumentTypeError(f"empty list {text!r}")
    return sorted(set(out))


def check_periods(command: str, plant, channel: str, stds, periods_s, criteria, dt_s: float,
                  strict: bool, key: str) -> list[dict]:
    """The periods of a grid against the channel's dynamics (:func:`lim.core.study.design.
    period_warnings`): one line on stderr per period below the delay or above a std's
    admissible bound, or, with ``strict``, a :class:`BadInput` of ``param`` ``key`` (the
    parameter or config key the periods came from) before anything is stored. Used by
    ``lim-core sweep`` and ``lim-core batch``. Returns the warnings as JSON rows."""
    # lazy: the design module loads the screening's numba kernels (0.4 s)
    from lim.core.study.design import period_warnings

    try:
        found = period_warnings(plant, channel, stds, periods_s, criteria, dt_s)
    except LimError as exc:  # the analysis cannot run: the periods stay unchecked
        if strict:
            raise BadInput(f"the periods of channel {channel} cannot be checked: {exc}",
                           param="strict") from None
        print(f"lim-core {command}: warning: channel {channel}: periods not checked "
              f"against the dynamics: {exc}", file=sys.stderr)
        return [{"channel": channel, "kind": "unchecked", "message": str(exc)}]
    if found and strict:
        raise BadInput(f"{found[0].message} (refused by --strict)", param=key,
                       value=list(periods_s))
    for w in found:
        print(f"lim-core {command}: warning: {w.message}", file=sys.stderr)
    return [w.to_dict() for w in found]


def no_combined_warning(command: str, combined_trials: int) -> list[dict]:
    """One line on stderr when a MIMO model is validated on no combined trial: its figures
    are then the channels' own, blind to the coupling of the inputs. Returns the warning as
    JSON rows (none when there were combined trials)."""
    if combined_trials:
        return []
    message = ("the MIMO model is validated on 0 combined trials: its fits are the "
               "channels' own, blind to the inputs' coupling (make some with lim-core sweep "
               "--channel both)")
    print(f"lim-core {command}: warning: {message}", file=sys.stderr)
    return [{"kind": "no_combined_trials", "message": message}]
