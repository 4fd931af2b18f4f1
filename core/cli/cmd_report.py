"""``lim-core report``: a campaign as one self-contained HTML file."""

from __future__ import annotations

from lim.core.cli.common import db_path, positive_float, shown, whole_number


def add_parser(sub, parents) -> None:
    p = sub.add_parser("report", parents=[parents["json"], parents["db"]],
                       help="write a self-contained HTML report of the campaign",
                       description="One HTML file that opens offline (figures embedded): the "
                                   "design grid and acceptance per cell with Wilson 95 % "
                                   "intervals, example accepted and rejected trials with their "
                                   "limits, reviewers against the screening (confusion matrix, "
                                   "Cohen's kappa), each model's checks (fits, poles, held "
                                   "steps against the plant, frequency response) and the MPC "
                                   "scenarios on the newest MIMO model.")
    p.add_argument("-o", "--output", metavar="FILE", default="report.html",
                   help="the HTML file (default report.html)")
    p.add_argument("--force", action="store_true", help="replace FILE if it exists")
    p.add_argument("--pdf", metavar="PDF", help="also print the report to this PDF file "
                                               "(A4, by a headless Chromium on the PATH)")
    p.add_argument("--mpc", action="store_true", default=True,
                   help="run the MPC scenarios on the newest MIMO model (the default)")
    p.add_argument("--no-mpc", dest="mpc", action="store_false", help="leave the MPC runs out")
    p.add_argument("--mpc-duration", metavar="S", type=positive_float,
                   help="length of each MPC run [s] (default: the scenario's, 1,200 s)")
    p.add_argument("--all-models", action="store_true",
                   help="figures for every stored model (default: the newest of each channel "
                        "and the newest MIMO model)")
    p.add_argument("--examples", type=whole_number(0, 10), default=2,
                   help="accepted and rejected example trials per channel, each (default 2)")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.cli.progress import progress_bar
    from lim.core.report import check_output, write_report
    from lim.data import Store

    db = db_path(args)
    target = check_output(args.output, args.force, [db])  # before the database is opened
    if args.pdf:  # both refusals before any work
        from lim.core.base.errors import LimError
        from lim.core.base.output_file import check_output as check_file
        from lim.core.report.pdf import BROWSERS, find_browser

        check_file(args.pdf, overwrite=args.force, protected=[db], param="pdf_path")
        if find_browser() is None:
            raise LimError("no Chromium to print the PDF with (looked for "
                           + ", ".join(BROWSERS) + " on the PATH); leave the PDF out or "
                           "print the HTML from a browser")
    with Store.open(db, create=False) as store, progress_bar("report") as update:
        doc = write_report(store, target, overwrite=args.force, mpc=args.mpc,
                           mpc_duration_s=args.mpc_duration, all_models=args.all_models,
                           examples_per_channel=args.examples,
                           progress=lambda stage, done, total: update(done, total, stage))
    if args.pdf:
        from lim.core.report.pdf import print_pdf

        doc["pdf"] = print_pdf(target, args.pdf, overwrite=args.force, protected=[db])
    pdf = f" and its PDF in {doc['pdf']['path']}" if doc.get("pdf") else ""
    out.emit(doc, lambda d: out.console.print(_line(d)),
             stored=f"the report in {doc['path']}{pdf}")
    return doc


def _line(d: dict) -> str:
    return (f"report written to {shown(d['path'])}: {d['bytes'] / 1e6:.2f} MB, {d['figures']} "
            f"figures, {d['trials']} trials{'' if d['mpc'] else ', no MPC runs'}"
            + (f"; PDF {shown(d['pdf']['path'])}: {d['pdf']['bytes'] / 1e6:.2f} MB"
               if d.get("pdf") else ""))
