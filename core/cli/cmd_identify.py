"""``lim-core identify``: a channel's SIMO model from its approved trials."""

from __future__ import annotations

from lim.core.cli.common import db_path, positive_float, shown


def add_parser(sub, parents) -> None:
    p = sub.add_parser("identify", parents=[parents["json"], parents["db"]],
                       help="identify a channel's SIMO model from its approved trials",
                       description="Multi-trial subspace identification of one channel from "
                                   "the approved trials (every 5th held out for the fit).")
    p.add_argument("--channel", required=True, help="the channel (an input of the plant)")
    p.add_argument("--order", type=int, help="model order (default: from the singular values)")
    p.add_argument("--ts", type=positive_float("--ts"), default=1.0,
                   help="identification sample time [s] (default 1)")
    p.add_argument("--horizon", type=int, default=20, help="block rows of the Hankel matrices")
    p.add_argument("--not-excited", metavar="LIST", default="",
                   help="outputs not to fit, comma separated (e.g. dx for channel delta)")
    p.add_argument("--method", choices=("moesp", "n4sid", "cva"), default="moesp")
    p.add_argument("--refine", action="store_true", help="prediction-error refinement")
    p.add_argument("--holdout-every", type=int, default=5,
                   help="hold out every k-th approved trial for the fit (0: none)")
    p.set_defaults(handler=run)


def run(args, out) -> dict:
    from lim.core.workflow import identify_channel
    from lim.data import Store

    with Store.open(db_path(args), create=False) as store:
        ident = identify_channel(store, args.channel, order=args.order, ts_s=args.ts,
                                 horizon=args.horizon, method=args.method, refine=args.refine,
                                 holdout_every=args.holdout_every,
                                 not_excited=[s for s in args.not_excited.split(",") if s])
    m = ident.model
    doc = {"model_id": ident.model_id, "channel": args.channel, "order": m.order,
           "order_reason": m.order_reason, "fit": m.fit, "fit_on": m.fit_on,
           "trials_used": len(ident.trial_ids), "estimation_ids": m.estimation_ids,
           "holdout_ids": m.holdout_ids, "singular_values": m.singular_values}
    out.emit(doc, lambda d: out.console.print(
        f"model {d['model_id']}: channel {shown(d['channel'])}, order {d['order']} "
        f"({d['order_reason']}), {d['trials_used']} trials; fit on {d['fit_on']} trials: "
        + ", ".join(f"{k} {'not excited' if v is None else f'{v:.1f} %'}"
                    for k, v in d["fit"].items())))
    return doc
