"""Benchmark: the MPC-grade model checks of the batch's LIMs, per seed block (issue 9).

For each seed block (default first_seed 7000, 14000, 21000: none of them tuned on; the one
tuned number of the method, the order rule's 0.5-point tolerance, was set on block 0) this runs
``lim-core batch``'s pipeline in a temporary database (the Table 1 grid, 20 seeds a cell,
auto-approval, every 5th approved trial held out) and prints every check of each model:

- channel models n and delta (structured: exact integrators, stable rate dynamics; n through
  the pair map, delta through the pod angle command and the servo's identified lag),
  checked on their held-out trials;
- beside them, the paper's plain model of channel n (``--input-map none``: linear in dn), on
  the same trials;
- the MIMO model (block-diagonal merge) and the coupled refinement, both on the same 40
  combined validation trials, and which one the batch wrote as its main file (and why);
- combined held steps of both MIMO models against the plant (every input at once: dn +-0.25
  and +-0.5 with ddelta +-2.5 and +-5 deg, the four sign combinations of each, at 200 and
  400 s; error in % of the output's largest plant deviation over the steps of one size),
  and the worst combined trial beside each pooled fit.

Checks: fit from rest (pooled, worst trial), k steps ahead at 10, 30, 60 s (moving-horizon
observer over the preceding 60 s), poles (spectral radius, largest non-integrator, integrators,
unstable), held steps against the plant (n +-1, delta +-2 deg at 100, 200, 400 s), and the
MATLAB-``compare`` fit with x0 estimated (labelled). Time to identify: per channel the
identification record's timings (initial poles by subspace, variable-projection refinement,
order scan); plus one channel from 100 trials (600 samples at 1 s) with the automatic order and
with a fixed order (the issue's "100 trials under 1 s with refinement"); and the batch's wall
time (target: under a minute).

Command-fed checks of channel delta (the MPC sends commands; ``docs/actuator.md``): the
batch's delta model (``servo``: the pod angle command through the servo's identified lag)
beside the achieved-angle variant (``actuated``) fed the same commands, from rest and 60 s
ahead, on fresh trials of the block (seeds from first_seed + 500, screened by the plant's
criteria, 4 per design): the Table 1 designs (in-grid) and off-grid designs within the
admissible range (std 1.5-5 deg, periods 1-5 s; BLWN, RBS and PRBS), each design's share of
servo samples on the 15 deg/s rate limit beside; and held steps of the pod angle of +-5 deg
(100, 200, 400 s).

Operating points (``--operating-points`` alone): per block a family of LIMs at n = 6, 6.5, 7,
7.5, 8 (``lim-core batch --band n=5:9 --operating-points ...``) and, on each point's combined
trials, the n0 = 7 LIM beside the point's own LIM, from rest and 60 s ahead.

Usage: ``python bench/model_checks.py [--json] [--blocks 7000,14000,21000] [--skip-timing]
[--skip-command-fed]`` (the MIMO and combined-step figures alone: ``--skip-timing
--skip-command-fed``; the servo map was tuned on block 3000: ``--blocks 3000``);
``--rate-limit-ablation`` alone: a servo model fed commands on large designs with and
without the servo's rate limit.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path


def run_block(first_seed: int, command_fed: bool = True) -> dict:
    from lim.core.ident.checks import headline
    from lim.core.pipeline.batch import run_batch
    from lim.core.pipeline.batch_config import load_batch_config
    from lim.core.pipeline.workflow import identify_trials, model_from_store
    from lim.data import Store

    with tempfile.TemporaryDirectory() as folder:
        config = replace(load_batch_config(None), first_seed=first_seed,
                         model_path=str(Path(folder) / "lim-model.json"))
        t0 = time.perf_counter()
        with Store.open(Path(folder) / "lim.db") as store:
            result = run_batch(store, config)
            wall = time.perf_counter() - t0
            out = {"first_seed": first_seed, "batch_wall_s": wall, "models": {},
                   "main": result.main}
            for name, m in result.models.items():
                checks = m["checks"]
                _, model = model_from_store(store, m["model_id"])
                entry = {"model_id": m["model_id"], "order": m["order"],
                         "inputs": list(model.input_names), "headline": headline(checks),
                         "checks": checks}
                if name in ("n", "delta"):
                    entry["timings_s"] = model.identification.get("timings", {})
                    entry["order_reason"] = model.identification.get("order_reason")
                out["models"][name] = entry
            if command_fed:
                delta_ids = store.models.get(result.models["delta"]["model_id"]
                                             )["provenance"]["trial_ids"]
                achieved = identify_trials(store, "delta", delta_ids,
                                           **{**config.identification.for_channel("delta"),
                                              "input_map": "actuated"}).model
                _, servo = model_from_store(store, result.models["delta"]["model_id"])
                out["command_fed"] = command_fed_checks(servo, achieved, first_seed)
            # the paper's plain dn model, on the same approved trials and hold-out
            ids = store.models.get(result.models["n"]["model_id"])["provenance"]["trial_ids"]
            plain = identify_trials(store, "n", ids,
                                    **{**config.identification.for_channel("n"),
                                       "input_map": "none"})
            out["models"]["n_plain_dn"] = {"model_id": plain.model_id,
                                           "order": plain.model.order,
                                           "inputs": list(plain.model.input_names),
                                           "headline": headline(plain.model.checks),
                                           "checks": plain.model.checks}
    return out


IN_GRID = tuple(("blwn", s, p) for s in (1.5, 2.0, 5.0) for p in (1.0, 2.0, 5.0))
"""Table 1's delta designs (kind, std or amplitude [deg], period [s])."""
OFF_GRID = (("blwn", 2.5, 1.5), ("blwn", 3.0, 3.0), ("blwn", 3.5, 4.0), ("blwn", 4.5, 2.5),
            ("rbs", 2.0, 2.0), ("rbs", 3.0, 3.0), ("prbs", 2.5, 1.0), ("prbs", 3.5, 4.0))
"""Designs off Table 1's grid, within its admissible range."""
CHECK_SEED_OFFSET = 500
"""Command-fed check trials draw seeds from first_seed + this (the batch uses fewer)."""
PER_DESIGN = 4
STEP_DEG = 5.0
RATE_DEG_S = 15.0
"""The ship's servo rate limit [deg/s] (its parameters)."""


def in_servo_range(kind: str, amplitude: float, period_s: float) -> bool:
    """Designs where the servo's rate limit leaves the command-driven model exact enough
    (docs/actuator.md): BLWN std <= 2.5 deg at periods 1-5 s; RBS/PRBS amplitude <= 3.5 deg
    (jumps <= 7 deg, below rate x lag = 7.5 deg)."""
    if kind == "blwn":
        return amplitude <= 2.5
    return amplitude <= 3.5


def _fed_commands(model):
    """The model with every input map term read as the command (what an MPC feeds it)."""
    imap = model.input_map
    return replace(model, input_map=replace(imap, terms=tuple(
        replace(t, source="command") for t in imap.terms)))


def _design_trials(plant, criteria, design, first_seed):
    from lim.core.base.trial import TrialSpec
    from lim.core.ident.data import ChannelTrial
    from lim.core.screening.screen import screen
    from lim.core.sim.simulate import simulate_trials

    kind, amp, period = design
    specs = [TrialSpec.single("delta", amp, period, first_seed + k, 200.0, kind=kind)
             for k in range(PER_DESIGN)]
    return [ChannelTrial(r.spec.seed, r.du, r.dy, r.ua) for r in simulate_trials(plant, specs)
            if r.ok and screen(r, criteria).passed]


def _fits(model, trials) -> dict:
    from lim.core.ident.checks import from_rest_fit, kstep_fit
    from lim.core.ident.data import model_data

    vs, ys = model_data(trials, model.input_map, 0.1, model.ts_s)
    rest = from_rest_fit(model.A, model.B, model.C, model.D, vs, ys)
    ahead = kstep_fit(model.A, model.B, model.C, model.D, vs, ys, (60.0,), 60.0, model.ts_s)
    names = model.output_names
    return {"from_rest": {o: float(v) for o, v, e in zip(names, rest["pooled"], model.excited,
                                                       strict=True) if e},
            "worst_from_rest": {o: float(v) for o, v, e in zip(names, rest["worst"],
                                                             model.excited, strict=True) if e},
            "kstep_60": {o: float(v) for o, v, e in zip(names, ahead[60.0]["pooled"],
                                                      model.excited, strict=True) if e}}


def command_fed_checks(servo, achieved, first_seed: int) -> dict:
    """Both delta models fed commands on fresh in-grid and off-grid trials, and held steps."""
    from lim.core.ident.actuator import rate_limited_share
    from lim.core.ident.checks import held_steps
    from lim.core.plant import load_plant
    from lim.core.screening.screen import load_criteria

    plant = load_plant(None)
    criteria = load_criteria(None, plant.info())
    models = {"servo": servo, "achieved_fed_commands": _fed_commands(achieved)}
    k = plant.input_index("delta")
    out: dict = {"designs": [], "groups": {}}
    groups: dict = {"in_grid": [], "in_grid_in_range": [], "off_grid": [],
                    "off_grid_in_range": []}
    seed = first_seed + CHECK_SEED_OFFSET
    for group, designs in (("in_grid", IN_GRID), ("off_grid", OFF_GRID)):
        for design in designs:
            trials = _design_trials(plant, criteria, design, seed)
            seed += PER_DESIGN
            if not trials:
                continue
            on_limit = rate_limited_share([t.ua[:, k] for t in trials], 0.1, RATE_DEG_S)
            groups[group].extend(trials)
            if in_servo_range(*design):
                groups[f"{group}_in_range"].extend(trials)
            out["designs"].append({"group": group, "kind": design[0], "amplitude": design[1],
                                   "period_s": design[2], "trials": len(trials),
                                   "in_range": in_servo_range(*design),
                                   "on_rate_limit": on_limit,
                                   **{n: _fits(m, trials) for n, m in models.items()}})
    for group, trials in groups.items():
        out["groups"][group] = {"trials": len(trials),
                                **{n: _fits(m, trials) for n, m in models.items()}}
    outputs = [j for j, o in enumerate(servo.output_names) if o in ("dy", "dpsi")]
    out["held_steps_5deg"] = {n: held_steps(m, plant, "delta", (STEP_DEG, -STEP_DEG), outputs
                                            )["max_abs_error_pct"] for n, m in models.items()}
    out["actuator"] = servo.identification.get("actuator")
    return out


ABLATION_DESIGNS = (("blwn", 3.0, 1.0), ("blwn", 5.0, 1.0), ("blwn", 5.0, 2.0),
                    ("blwn", 5.0, 5.0), ("blwn", 7.0, 2.0))


def rate_limit_ablation(first_seed: int = 3000) -> dict:
    """Is the command-fed loss the rate limit's? A servo model from 12 trials of std 2 deg x
    2 s, fed commands on large designs of the ship as it is and with the rate limit lifted
    (1000 deg/s); trials not screened (the question is the model's, not the selection's)."""
    from lim.core.base.trial import TrialSpec
    from lim.core.ident.data import ChannelTrial
    from lim.core.ident.identification import identify_channel_model
    from lim.core.plant import load_plant
    from lim.core.sim.simulate import simulate_trials

    ship = load_plant(None)
    plants = {"rate 15 deg/s": ship, "rate 1000 deg/s": ship.with_parameters(
        delta_rate_deg_s=1000.0)}

    def trials(plant, kind, amp, period, seeds):
        specs = [TrialSpec.single("delta", amp, period, s, 200.0, kind=kind) for s in seeds]
        return [ChannelTrial(r.spec.seed, r.du, r.dy, r.ua)
                for r in simulate_trials(plant, specs) if r.ok]

    est = trials(ship, "blwn", 2.0, 2.0, range(first_seed, first_seed + 12))
    model = identify_channel_model(est, ship.info(), "delta", holdout_every=0)
    seeds = range(first_seed + 600, first_seed + 604)
    return {"designs": [{"kind": d[0], "amplitude": d[1], "period_s": d[2],
                         **{name: _fits(model, trials(p, *d, seeds))["from_rest"]
                            for name, p in plants.items()}} for d in ABLATION_DESIGNS]}


def timing_100_trials() -> dict:
    """One channel from 100 trials of 600 samples at 1 s (60,000 samples), as the issue
    states the target: automatic order (scan + final fit) and a fixed rate order."""
    import numpy as np

    from lim.core.base.trial import TrialSpec
    from lim.core.ident.data import ChannelTrial
    from lim.core.ident.identification import identify_channel_model
    from lim.core.plant import load_plant
    from lim.core.sim.simulate import simulate_trials

    plant = load_plant(None)
    info = plant.info()
    out = {}
    for channel, std, period in (("n", 0.8, 20.0), ("delta", 2.0, 2.0)):
        specs = [TrialSpec.single(channel, std, period, 900_000 + k, 600.0) for k in range(100)]
        trials = [ChannelTrial(k, r.du, r.dy, r.ua, True)
                  for k, r in enumerate(simulate_trials(plant, specs)) if r.ok]
        row = {"trials": len(trials), "samples_at_1s": int(sum(len(t.dy) // 10 for t in trials))}
        for label, order in (("auto_order", None), ("fixed_order", 2)):
            t0 = time.perf_counter()
            model = identify_channel_model(trials, info, channel, holdout_every=0, order=order)
            row[f"{label}_s"] = time.perf_counter() - t0
            row[f"{label}_timings_s"] = {k: float(v) for k, v in
                                         model.identification["timings"].items()}
            row[f"{label}_rate_order"] = model.identification["order"]
        row["max_non_integrator_pole"] = float(np.max(np.abs(np.linalg.eigvals(model.A))
                                                      [np.abs(np.linalg.eigvals(model.A))
                                                       < 1 - 1e-9]))
        out[channel] = row
    return out


ENVELOPE_POINTS = (6.0, 6.5, 7.0, 7.5, 8.0)
"""The family's grid of n [rev/s] (the paper's band 6..8); the home point is the plant's."""
ENVELOPE_BAND = {"n": (5.0, 9.0)}
"""The design band of n widened for the family: the band n 6..8 clips half of each input at
its ends (at n = 8 none of Table 1's 240 channel-n trials passes screening)."""


def operating_point_checks(first_seed: int, points=ENVELOPE_POINTS,
                           families: str | None = None) -> dict:
    """The n0 = 7 LIM against the local LIM at each other point of the family (``lim-core
    batch --band n=5:9 --operating-points n=6,...,8`` of the block): both checked on the
    point's combined trials (deviations from the point's trim; the local model's refinement
    trials left out), from rest and 60 s ahead. ``families``: a folder of ``BLOCK/lim.db`` and
    its model files (``bench/envelope.py --families``) reused, or written when missing."""
    from lim.core.ident.checks import check_model, headline
    from lim.core.ident.export import load_json
    from lim.core.pipeline.batch import family_file, family_path, run_family
    from lim.core.pipeline.batch_config import load_batch_config
    from lim.core.pipeline.workflow import combined_trial_ids, load_trials
    from lim.core.plant import load_plant, plant_ref, ref_with
    from lim.data import Store

    ref = plant_ref(None, bands=ENVELOPE_BAND)
    home_n = load_plant(ref).operating_point.inputs["n"]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(families) / str(first_seed) if families else Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        config = replace(load_batch_config(None, load_plant(ref).info()),
                         first_seed=first_seed, model_path=str(folder / "lim-model.json"),
                         operating_points=tuple({"n": p} for p in points))
        t0 = time.perf_counter()
        with Store.open(folder / "lim.db") as store:
            if not Path(family_file(config.model_path)).exists():
                run_family(store, config, plant_ref=ref, overwrite=True)
            wall = time.perf_counter() - t0
            files = {n: family_path(config.model_path, {"n": n}) for n in points}
            home = load_json(files[home_n])
            rows = {}
            for n, path in files.items():
                local = load_json(path)
                plant = load_plant(ref_with(ref, {"n": n}))
                ids, _ = combined_trial_ids(store, plant.parameter_hash())
                skip = set(local.provenance.get("coupled_trial_ids") or ())
                data = load_trials(store, [i for i in ids if i not in skip])
                rows[f"{n:g}"] = {"trials": len(data.trials), **{
                    label: headline(check_model(model, data.trials, data.dt_s,
                                                horizons_s=(60.0,)))
                    for label, model in (("home", home), ("local", local))}}
    return {"first_seed": first_seed, "home_n": home_n, "family_wall_s": wall,
            "points": rows}


def render_operating_points(blocks: list) -> None:
    for b in blocks:
        print(f"block first_seed {b['first_seed']}: family of {len(b['points'])} points in "
              f"{b['family_wall_s']:.0f} s; n0 = {b['home_n']:g} model | local model, "
              "from rest / 60 s ahead")
        for n, row in b["points"].items():
            h, loc = row["home"], row["local"]
            print(f"  n0 = {n:>3s} ({row['trials']:2d} combined trials): " + "  ".join(
                f"{o} {h['from_rest'][o]:5.1f}/{h['kstep'][o]:5.1f} | "
                f"{loc['from_rest'][o]:5.1f}/{loc['kstep'][o]:5.1f}"
                for o in h["from_rest"]))


def render(doc: dict) -> None:
    for block in doc["blocks"]:
        print(f"block first_seed {block['first_seed']}: batch {block['batch_wall_s']:.1f} s")
        for name, m in block["models"].items():
            h = m["headline"]

            def f(d):
                return " ".join(f"{o} {v:.1f}" for o, v in d.items() if v is not None)

            print(f"  {name:12s} order {m['order']:2d}  from rest: {f(h['from_rest'])}  |  "
                  f"{h['kstep_horizon_s']:.0f} s ahead: {f(h['kstep'])}  |  max pole "
                  f"{h['max_non_integrator_pole']:.4f}, unstable {h['unstable_poles']}  |  "
                  f"step err {h['worst_step_error_pct'] or 0:.1f} %")
        _render_combined(block)
        cf = block.get("command_fed")
        if cf:
            _render_command_fed(cf)
    if len(doc["blocks"]) > 1:
        if all("command_fed" in b for b in doc["blocks"]):
            _render_spread(doc["blocks"])
        _render_combined_spread(doc["blocks"])
    for ch, row in (doc.get("timing_100_trials") or {}).items():
        print(f"100 trials of channel {ch}: automatic order {row['auto_order_s']:.2f} s "
              f"(rate order {row['auto_order_rate_order']}), fixed order "
              f"{row['fixed_order_s']:.2f} s")


def _f(d: dict) -> str:
    return " ".join(f"{o} {v:5.1f}" for o, v in d.items())


def _render_command_fed(cf: dict) -> None:
    act = cf["actuator"] or {}
    print(f"  delta fed commands (servo lag {act.get('time_constant_s', float('nan')):.3f} s, "
          f"rate limit {act.get('rate_limit_per_s') or 0:.1f} deg/s); from rest | 60 s ahead")
    for d in cf["designs"]:
        s, a = d["servo"], d["achieved_fed_commands"]
        print(f"    {d['group']:8s} {d['kind']:4s} {d['amplitude']:3.1f} deg {d['period_s']:3.1f} s"
              f" ({d['trials']}, {100 * d['on_rate_limit']:4.1f} % on the rate limit"
              f"{'' if d['in_range'] else ', out of range'}): servo "
              f"{_f(s['from_rest'])} | {_f(s['kstep_60'])};  achieved {_f(a['from_rest'])}")
    for g, v in cf["groups"].items():
        print(f"    {g:17s} pooled ({v['trials']} trials): servo {_f(v['servo']['from_rest'])} "
              f"| {_f(v['servo']['kstep_60'])};  achieved "
              f"{_f(v['achieved_fed_commands']['from_rest'])}")
    for n, per in cf["held_steps_5deg"].items():
        print(f"    held steps +-5 deg, {n}: " + "; ".join(
            f"{o} " + " ".join(f"{t} s {v:.2f} %" for t, v in ts.items())
            for o, ts in per.items()))


def _render_combined(block: dict) -> None:
    main = block.get("main") or {}
    print(f"  main file: {main.get('model')} ({main.get('reason')})")
    for name in ("mimo", "mimo_coupled"):
        m = block["models"].get(name)
        if not m:
            continue
        c = m["checks"]
        both = (c.get("combined_steps") or {}).get("max_abs_error_pct") or {}
        worst, ids = c["from_rest"]["worst"], c["from_rest"].get("worst_trial") or {}
        print(f"    {name:12s} {c['trials']} combined trials, from rest pooled "
              f"{_f(c['from_rest']['pooled'])}; worst trial " + " ".join(
                  f"{o} {v:.1f} (#{ids.get(o)})" for o, v in worst.items() if v is not None))
        print(f"    {'':12s} combined held steps |error|: " + "; ".join(
            f"{o} " + " ".join(f"{t} s {v:.1f} %" for t, v in per.items())
            for o, per in both.items()))


def _render_combined_spread(blocks: list) -> None:
    import numpy as np

    print("combined held steps over the blocks (worst |error| %, mean / max), and fits:")
    for name in ("mimo", "mimo_coupled"):
        for o in ("dx", "dy", "dpsi"):
            for t in ("200", "400"):
                v = np.array([b["models"][name]["checks"]["combined_steps"]
                              ["max_abs_error_pct"][o][t] for b in blocks
                              if name in b["models"]])
                if v.size:
                    print(f"  {name:12s} {o:4s} {t} s: {v.mean():5.1f} / {v.max():5.1f}")
        fits = np.array([[b["models"][name]["checks"]["from_rest"]["pooled"][o]
                          for o in ("dx", "dy", "dpsi")] for b in blocks if name in b["models"]])
        if fits.size:
            print(f"  {name:12s} from rest dx dy dpsi: "
                  + " ".join(f"{fits[:, j].min():.1f}-{fits[:, j].max():.1f}" for j in range(3)))
    print("  main file per block: " + ", ".join(f"{b['first_seed']} {b['main']['model']}"
                                                for b in blocks))


def _render_spread(blocks: list) -> None:
    import numpy as np

    print("command-fed spread over the blocks (mean +- std, min), servo model:")
    for g in ("in_grid", "in_grid_in_range", "off_grid", "off_grid_in_range"):
        for o in ("dy", "dpsi"):
            v = np.array([b["command_fed"]["groups"][g]["servo"]["from_rest"][o]
                          for b in blocks if "command_fed" in b])
            print(f"  {g:17s} {o:4s} from rest {v.mean():5.1f} +- {v.std():.1f} "
                  f"(min {v.min():.1f})")
    steps = [max(ts["200"] for ts in b["command_fed"]["held_steps_5deg"]["servo"].values())
             for b in blocks if "command_fed" in b]
    print(f"  held step +-5 deg at 200 s: worst {max(steps):.2f} %")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--blocks", default="7000,14000,21000")
    ap.add_argument("--skip-timing", action="store_true",
                    help="leave out the 100-trial identification timing")
    ap.add_argument("--skip-command-fed", action="store_true",
                    help="leave out the command-fed checks of channel delta")
    ap.add_argument("--rate-limit-ablation", action="store_true",
                    help="only: a servo model fed commands with and without the rate limit")
    ap.add_argument("--operating-points", action="store_true",
                    help="only: the n0 = 7 LIM against the local LIM at n = 6, 6.5, 7.5, 8 "
                         "(a family per block)")
    ap.add_argument("--families", metavar="DIR",
                    help="with --operating-points: reuse DIR/BLOCK (bench/envelope.py "
                         "--families), written when missing")
    args = ap.parse_args(argv)
    if args.operating_points:
        doc = {"operating_points": [operating_point_checks(int(b), families=args.families)
                                    for b in args.blocks.split(",") if b.strip()]}
        if args.json:
            json.dump(doc, sys.stdout, default=float)
            print()
        else:
            render_operating_points(doc["operating_points"])
        return 0
    if args.rate_limit_ablation:
        doc = rate_limit_ablation()
        if args.json:
            json.dump(doc, sys.stdout, default=float)
            print()
        else:
            for d in doc["designs"]:
                print(f"{d['kind']} {d['amplitude']:g} deg x {d['period_s']:g} s: " + "; ".join(
                    f"{k} {_f(v)}" for k, v in d.items() if isinstance(v, dict)))
        return 0
    blocks = [int(b) for b in args.blocks.split(",") if b.strip()]
    doc = {"blocks": [run_block(b, not args.skip_command_fed) for b in blocks],
           "timing_100_trials": None if args.skip_timing else timing_100_trials()}
    if args.json:
        json.dump(doc, sys.stdout, default=float)
        print()
    else:
        render(doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
