"""``lim-core identify``: a channel's model from its approved trials, with its checks."""

from __future__ import annotations

from lim.core.cli.common import db_path, float_list, positive_float, shown, whole_number


def add_parser(sub, parents) -> None:
    p = sub.add_parser("identify", parents=[parents["json"], parents["db"]],
                       help="identify a channel's model from its approved trials",
                       description="Identify one channel from its approved trials (every "
                                   "5th held out) and check the model as an MPC uses it: "
                                   "from rest, k steps ahead, poles, held steps against the "
                                   "plant. Default method: exact integrators and stable rate "
                                   "dynamics (structured), order by the held-out 60-s fit.")
    p.add_argument("--channel", required=True, help="the channel (an input of the plant)")
    p.add_argument("--method", choices=("structured", "subspace"), default="structured",
                   help="structured (default) or black-box subspace")
    p.add_argument("--order", type=whole_number(1, 10_000),
                   help="model order (structured: of the rate dynamics); default automatic")
    p.add_argument("--input-map", metavar="MAP",
                   help="none or identity (the paper's plain model), thrust, pair, servo "
                        "(the command, actuator lag identified) or actuated (the achieved "
                        "position, not for an MPC) (default: the channel's)")
    p.add_argument("--ts", type=positive_float, default=1.0,
                   help="identification sample time [s] (default 1)")
    p.add_argument("--horizons", type=float_list(0.0, strict=True),
                   metavar="LIST",
                   help="k-step horizons of the checks [s] (default 10,30,60)")
    p.add_argument("--x0", choices=("auto", "zero", "estimate"), default="auto",
                   help="initial states: from the rest test (auto), zero, or estimated")
    p.add_argument("--not-excited", metavar="LIST",
                   help="outputs not to fit, comma separated (default: the channel's)")
    p.add_argument("--drift", action="store_true",
                   help="estimate a constant drift per trial (a current, a mean wind) as a "
                        "nuisance, not as dynamics")
    p.add_argument("--highpass", type=positive_float, metavar="S",
                   help="weight the simulation error by a first-order high-pass of time "
                        "constant S [s] (input and output prefiltered alike): for measured "
                        "trials whose positions accumulate gusts (e.g. 60)")
    p.add_argument("--holdout-every", type=whole_number(0, 10_000),
                   default=5, help="hold out one in k approved trials for the checks, chosen by "
                                   "content key (0: none)")
    p.add_argument("--horizon", type=whole_number(1, 10_000),
                   help="subspace: block rows of the Hankel matrices (default 20)")
    p.add_argument("--subspace-method", choices=("moesp", "n4sid", "cva"),
                   help="subspace: the algorithm (default moesp)")
    p.add_argument("--refine", action="store_true", default=None,
                   help="subspace: prediction-error refinement")
    p.add_argument("--any-decision", action="store_true",
                   help="four-eyes campaigns: use every trial whose current decision is "
                        "approve (default: only those both reviewers agreed on, or resolved)")
    p.set_defaults(handler=run)


SUBSPACE_ONLY = ("horizon", "subspace_method", "refine")
"""Options of the subspace method alone (named as the library's parameters)."""


def run(args, out) -> dict:
    from lim.core.base.errors import BadInput
    from lim.core.cli.progress import progress_bar, stage_progress
    from lim.core.pipeline.workflow import identify_channel
    from lim.data import Store

    if args.method != "subspace":
        for attr in SUBSPACE_ONLY:
            if getattr(args, attr) is not None:
                raise BadInput("applies to --method subspace only", param=attr,
                               value=getattr(args, attr))

    not_excited = (None if args.not_excited is None
                   else [s for s in args.not_excited.split(",") if s])
    with Store.open(db_path(args), create=False) as store, \
            progress_bar(f"identify {args.channel}") as update:
        ident = identify_channel(store, args.channel, method=args.method, order=args.order,
                                 input_map=args.input_map, ts_s=args.ts,
                                 horizons_s=args.horizons, x0=args.x0,
                                 not_excited=not_excited, holdout_every=args.holdout_every,
                                 horizon=args.horizon or 20,
                                 subspace_method=args.subspace_method or "moesp",
                                 refine=bool(args.refine), drift=args.drift,
                                 highpass_s=args.highpass, progress=stage_progress(update),
                                 any_decision=args.any_decision)
    m = ident.model
    rec = m.identification
    doc = {"model_id": ident.model_id, "channel": args.channel, "order": m.order,
           "rate_order": rec["order"] if rec["method"] == "structured" else None,
           "integrator_states": list(m.integrator_states),
           "method": rec["method"], "order_reason": rec.get("order_reason"),
           "fit": m.checks["from_rest"]["pooled"], "checks": m.checks,
           "trials_used": len(ident.trial_ids), "estimation_ids": rec["estimation_ids"],
           "holdout_ids": rec["holdout_ids"], "input_map": rec["input_map"],
           "x0_estimated_ids": rec.get("x0_estimated_ids", []),
           "timings_s": rec.get("timings", {}), "warnings": m.checks["warnings"]}
    if "singular_values" in rec:
        doc["singular_values"] = rec["singular_values"]
    out.emit(doc, lambda d: _render(out.console, d), stored=f"model {ident.model_id}")
    return doc


def _render(console, d: dict) -> None:
    from lim.core.cli.checks_table import render_checks

    inputs = ", ".join(t["name"] for t in d["input_map"]["terms"])
    console.print(f"model {d['model_id']}: channel {shown(d['channel'])}, {d['method']}, "
                  f"order {d['order']}, inputs {shown(inputs)}, {d['trials_used']} trials "
                  f"({len(d['holdout_ids'])} held out)")
    console.print(f"order: {shown(d['order_reason'])}")
    render_checks(console, d["checks"], f"checks on the {d['checks']['on']} trials")
