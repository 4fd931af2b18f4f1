"""Benchmark of lim-tui's model board: 200 stored models open in <= 300 ms (issue 10).

The database: ``lim-core batch`` in a temporary folder (real models: both channel models, the
merge and the coupled merge, with their validations), whose four models and their
validations are copied until there are ``--models`` (200) of them. Reused from ``--db``.

Figures, each the median of ``--repeat`` runs (and the worst):

- ``summaries_ms``: ``store.views.model_summaries()``, what the board reads (JSON parts through
  SQLite's ``json_extract``, no matrix decoded);
- ``old_list_ms`` (peer): what a board built on the existing calls would read:
  ``store.models.list()`` (every payload decoded), each model rebuilt
  (``workflow.model_from_row``) with its poles (``pole_report``) and
  ``store.models.validations``;
- ``board_open_ms``: in Textual's pilot (120x40, headless), from pressing ``m`` on the
  trials screen to the board painted (a fresh app each run: the board's first open, module
  import included); the first screenful of rows is in that frame, and
  ``board_all_rows_ms`` is when all of them are in the table (the rest follow the frame);
- ``board_reopen_ms``: back to the trials (``h``) and ``m`` again (the board reloads);
- ``board_work_ms`` / ``board_work_reopen_ms``: the same opens measured as ``bench/tui.py``
  measures its redraw target, without the pilot's idle polling (``pilot.press`` sleeps in
  20-ms steps until the process has been idle for one, 40-60 ms of any figure above): from
  running ``m``'s action to the board painted with every row (every message it caused
  handled, the prefetch taken, then the compositor run), in a fresh app of its own;
- peers in the same runs: ``trials_switch_ms`` (``h``, the trials screen already built) and
  ``identify_open_ms`` (``i``, the identification screen's first open). The machine's load
  average is printed with them: wall times scale with it, so each pilot figure is also
  given in process CPU time (``*_cpu_ms``: the wall time of an idle machine, about).

    python bench/tui_models.py [--json] [--db PATH] [--models 200] [--repeat 5]
                               [--baseline TREE] [--rounds 2]

``--baseline TREE`` measures another source tree too (a checkout holding core/, data/ and
tui/), each tree in a process of its own, interleaved round by round with this checkout so
both see the same machine load (as ``bench/tui.py --baseline``); the figures are printed side
by side.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def build_db(path: Path, models: int) -> None:
    """``lim-core batch`` into ``path``, then its models copied up to ``models``."""
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, "-m", "lim.core.cli.main", "batch", "--db", str(path)],
                       cwd=tmp, check=True, capture_output=True)
    conn = sqlite3.connect(path)
    with conn:
        base = conn.execute("SELECT * FROM models ORDER BY id").fetchall()
        names = [d[0] for d in conn.execute("SELECT * FROM models").description]
        vals = conn.execute("SELECT model_id, label, fit, trial_ids, created_at "
                            "FROM validations ORDER BY id").fetchall()
        count = len(base)
        while count < models:
            for row in base:
                if count >= models:
                    break
                rec = dict(zip(names, row, strict=True))
                rec.pop("id")
                cur = conn.execute(f"INSERT INTO models ({', '.join(rec)}) VALUES "
                                   f"({', '.join('?' * len(rec))})", list(rec.values()))
                for v in vals:
                    if v[0] == row[0]:
                        conn.execute("INSERT INTO validations (model_id, label, fit, trial_ids, "
                                     "created_at) VALUES (?, ?, ?, ?, ?)",
                                     (cur.lastrowid, *v[1:]))
                count += 1
    conn.close()


def old_list(store) -> int:
    from lim.core.ident.checks import pole_report
    from lim.core.pipeline.workflow import model_from_row

    n = 0
    for row in store.models.list():
        model = model_from_row(row)
        pole_report(model.A, model.integrator_states or None)
        store.models.validations(row["id"])
        n += 1
    return n


def timed(fn, repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(1000 * (time.perf_counter() - t0))
    return out


class Clock:
    """Wall and process CPU time [ms] from construction (CPU time is what the wall time
    would be on an idle machine: the work is the app's, on one thread)."""

    def __init__(self) -> None:
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def stop(self) -> tuple[float, float]:
        return (1000 * (time.perf_counter() - self.wall),
                1000 * (time.process_time() - self.cpu))


@contextlib.asynccontextmanager
async def _on_trials_screen(db: Path):
    """A fresh lim-tui in the pilot (120x40) on ``db``, once its trials screen is up."""
    from lim.tui.app import LimApp

    app = LimApp(db, reviewer="bench", offer_create=False)
    async with app.run_test(size=(120, 40)) as pilot:
        while app.screen.__class__.__name__ != "HomeScreen":
            await pilot.pause()
        await pilot.pause()
        yield app, pilot


async def _board(db: Path, models: int) -> tuple:
    async with _on_trials_screen(db) as (app, pilot):

        async def press_m() -> tuple[tuple[float, float], tuple[float, float]]:
            clock = Clock()
            await pilot.press("m")  # returns once the app is idle and has painted
            board = app.screen
            assert board.__class__.__name__ == "ModelBoardScreen"
            table = board.query_one("#board-table")
            shown = clock.stop()
            while table.row_count < models:
                await pilot.pause()
            await pilot.pause()  # the repaint
            return shown, clock.stop()

        first, first_all = await press_m()
        clock = Clock()
        await pilot.press("h")  # peer: back to the trials screen (already built)
        await pilot.pause()
        home = clock.stop()
        again, _ = await press_m()
        clock = Clock()
        await pilot.press("i")  # peer: the identification screen's first open
        while app.screen.__class__.__name__ != "IdentifyScreen":
            await pilot.pause()
        await pilot.pause()
        ident = clock.stop()
    return first, again, home, ident, first_all


async def _board_work(db: Path, models: int) -> tuple:
    """First open and reopen of the board, key action to painted (module docstring)."""
    async with _on_trials_screen(db) as (app, pilot):

        async def open_board() -> tuple[float, float]:
            clock = Clock()
            await app.run_action("goto('models')")
            await pilot._wait_for_screen()
            board = app.screen
            table = board.query_one("#board-table")
            while table.row_count < models or board._reload_pending:
                await asyncio.sleep(0)
            await pilot._wait_for_screen()
            app.screen._on_timer_update()  # the compositor run: the frame painted
            return clock.stop()

        first = await open_board()
        await pilot.press("h")
        await pilot.pause()
        again = await open_board()
    return first, again


LABELS = (("summaries_ms", "store.views.model_summaries"),
          ("old_list_ms", "models.list + decode + poles + validations (peer)"),
          ("board_open_ms", "board open: m to painted (first)"),
          ("board_all_rows_ms", "  ... and every row in the table"),
          ("board_reopen_ms", "board reopen: h, m to painted"),
          ("board_work_ms", "board open, action to painted (no polling)"),
          ("board_work_reopen_ms", "  ... reopen"),
          ("trials_switch_ms", "peer: h, back to the trials screen"),
          ("identify_open_ms", "peer: i, identification first open"))


def measure(db: Path, repeat: int) -> dict:
    """Every figure's samples [ms] on ``db``: ``{figure: [value per run]}``."""
    from lim.data import Store

    with Store.open(db, create=False) as store:
        n = len(store.views.model_summaries())
        runs = {"summaries_ms": timed(store.views.model_summaries, repeat),
                "old_list_ms": timed(lambda: old_list(store), repeat)}
    opens = [asyncio.run(_board(db, n)) for _ in range(repeat)]
    works = [asyncio.run(_board_work(db, n)) for _ in range(repeat)]
    for k, key in enumerate(("board_open", "board_reopen", "trials_switch", "identify_open",
                             "board_all_rows")):
        runs[f"{key}_ms"] = [o[k][0] for o in opens]
        runs[f"{key}_cpu_ms"] = [o[k][1] for o in opens]
    for k, key in enumerate(("board_work", "board_work_reopen")):
        runs[f"{key}_ms"] = [w[k][0] for w in works]
        runs[f"{key}_cpu_ms"] = [w[k][1] for w in works]
    runs["models"] = n
    return runs


def measure_in_child(db: Path, repeat: int, tree: Path | None) -> dict:
    """:func:`measure` in a new process on ``tree``'s code (``None``: this checkout)."""
    import tui as tui_bench  # bench/tui.py: the environment that puts a tree first

    out = subprocess.run([sys.executable, __file__, "--child", "--db", str(db), "--repeat",
                          str(repeat)], env=tui_bench._env(tree), capture_output=True,
                         text=True, check=False, timeout=1800)
    if out.returncode != 0:
        raise SystemExit(f"child failed on {tree or 'this checkout'}:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def summary(runs: dict, repeat: int) -> dict:
    def fig(values) -> dict:
        return {"median": statistics.median(values), "max": max(values)}

    doc = {"models": runs["models"], "repeat": repeat}
    doc.update({key: fig(values) for key, values in runs.items() if key.endswith("_ms")})
    return doc


def report(doc: dict, label: str = "") -> None:
    print(f"{label}{doc['models']} models, median (max) of {doc['repeat']} runs")
    for key, text in LABELS:
        cpu = doc.get(key.replace("_ms", "_cpu_ms"))
        print(f"  {text:52s} {doc[key]['median']:8.1f} ms ({doc[key]['max']:.1f})"
              + (f"  cpu {cpu['median']:7.1f} ms ({cpu['max']:.1f})" if cpu else ""))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON document")
    ap.add_argument("--db", type=Path, help="database to build once and reuse")
    ap.add_argument("--models", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--baseline", metavar="TREE", help="another source tree to measure too")
    ap.add_argument("--rounds", type=int, default=2,
                    help="with --baseline: rounds of (this, baseline), interleaved")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()

    if args.child:
        print(json.dumps(measure(args.db, args.repeat)))
        return 0
    tmp = None
    db = args.db
    if db is None:
        tmp = tempfile.TemporaryDirectory()
        db = Path(tmp.name) / "models.db"
    if not db.exists():
        build_db(db, args.models)
    if args.baseline:
        trees = {"this": None, "baseline": Path(args.baseline)}
        got: dict = {name: {} for name in trees}
        for _ in range(max(1, args.rounds)):
            for name, tree in trees.items():
                for key, values in measure_in_child(db, args.repeat, tree).items():
                    if key == "models":
                        got[name]["models"] = values
                    else:
                        got[name].setdefault(key, []).extend(values)
        repeat = args.repeat * max(1, args.rounds)
        docs = {name: summary(runs, repeat) for name, runs in got.items()}
    else:
        docs = {"this": summary(measure(db, args.repeat), args.repeat)}
    load = {"load_average_1min": os.getloadavg()[0], "cpus": os.cpu_count(),
            "target_open_ms": 300}
    if args.json:
        print(json.dumps({**(docs if args.baseline else docs["this"]), **load}))
    else:
        for name, doc in docs.items():
            label = ("" if not args.baseline else
                     "[this checkout] " if name == "this" else f"[baseline {args.baseline}] ")
            report(doc, label)
        print(f"  target: board open <= {load['target_open_ms']} ms; load average "
              f"{load['load_average_1min']:.1f} on {load['cpus']} CPUs")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
