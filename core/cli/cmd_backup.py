"""``lim-core backup``: a consistent copy of the database while other processes write."""

from __future__ import annotations

from lim.core.cli.common import counted, db_path, shown


def add_parser(sub, parents) -> None:
    p = sub.add_parser("backup", parents=[parents["json"], parents["db"]],
                       help="copy the database consistently (SQLite online backup)",
                       description="Copy the whole database as of one instant with SQLite's "
                                   "online backup API, while the TUI, sweeps and other "
                                   "processes keep working on it.")
    p.add_argument("-o", "--output", metavar="FILE", required=True,
                   help="the copy")
    p.add_argument("--force", action="store_true", help="replace FILE if it exists")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    import time

    from lim.data import Store

    start = time.perf_counter()
    with Store.open(db_path(args), create=False) as store:
        path = store.backup(args.output, overwrite=args.force)
        counts = {"trials": store.trials.count()}
    doc = {"path": str(path), "bytes": path.stat().st_size, **counts,
           "elapsed_s": time.perf_counter() - start}
    out.emit(doc, stored=f"a backup of {counted(counts['trials'], 'trial')} in {path}",
             render=lambda d: out.console.print(
        f"backup written to {shown(d['path'])}: {d['bytes'] / 1e6:.1f} MB, {d['trials']} "
        f"trials, {d['elapsed_s']:.2f} s"))
    return doc
