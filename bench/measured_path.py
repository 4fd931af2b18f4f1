"""Benchmark: the real-ship path on simulated measurements (issue 12 target).

Per channel and seed block: the channel's Table 1 grid is swept in calm water (``--seeds``
seeds a cell), the trials that pass screening are approved, and the noise-free LIM is
identified from them (``lim-core identify``). Their test plan (``lim-core plan`` at 1 s with a
60-s run-in) is sailed by the plant in a current of 0.1 m/s towards 30 deg and the ship's
gusts preset (wind 0.3 m/s from 60 deg, Gauss-Markov gusts 0.1 m/s over 12 s, 9 discrete
gusts an hour up to 1 m/s), logged at 10 Hz (``--sample``) with GPS noise 0.5 m and
compass noise 0.5 deg (white, per sample) and the actuators' positions, after the ship has
sailed ``--settle`` (300 s, about 8 surge time constants; not logged) at the operating point
in that environment (a real ship has been sailing in the wind before its run-in; without it
the wind would switch on at the first logged sample and every trial would start in the
surge transient of its onset), written as a measured CSV (absolute format), imported with
the reference from the run-in, screened (``measured_criteria``: 2-s prefilter, the limits on
outputs a channel does not excite off), the passing ones approved, identified at the
noise-free LIM's order with the high-pass weighted error (``--highpass``, 60 s) and the
per-trial drift where ``DRIFT`` says, and both LIMs checked on the same clean held-out
simulated trials. Printed per channel: trials planned, imported, passed; from-rest and
60-s-ahead fits of both LIMs and the gap (target: within 5 points); the worst held step error
of both.

Usage: ``python bench/measured_path.py [--seeds 20] [--blocks 7000,14000,21000]
[--channels n,delta] [--gps 0.5] [--compass 0.5] [--current 0.1] [--no-gusts]
[--settle 300] [--highpass 60] [--drift auto|on|off] [--sample 0.1] [--no-actual]
[--x0 auto] [--json]``
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the simulated sea trial

DRIFT = {"n": False, "delta": True}
"""Per-trial drift of the measured LIM per channel (``--drift auto``). Channel delta: the
ship has no autopilot, so the wind's yaw moment turns it at a rate the run-in's straight
line does not contain: a constant turn rate per trial, a nuisance. Channel n: the run-in
reference already holds the steady speed in the current and the wind; a free drift per trial
would also take the mean thrust's response (the same shape once the surge lag has passed:
the n^2 gain is then left to the gusts), so it is not estimated."""


def run_block(channel: str, seeds: int, first_seed: int, args, folder: Path) -> dict:
    from measured_sim import Logger, environment, measured_criteria, measured_path

    from lim.core.cli.main import main
    from lim.core.plant import load_plant
    from lim.data import Store

    plant = load_plant(None)
    info = plant.info()
    ch = info.channel(channel)
    sim_db, meas_db = folder / f"sim-{channel}-{first_seed}.db", folder / f"m-{channel}.db"
    for p in (sim_db, meas_db):
        p.unlink(missing_ok=True)
    argv = ["sweep", "--db", str(sim_db), "--channel", channel,
            "--std", ",".join(f"{s:g}" for s in ch.stds),
            "--period", ",".join(f"{p:g}" for p in ch.periods_s),
            "--seeds", str(seeds), "--first-seed", str(first_seed), "--json"]
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        if main(argv) != 0:
            raise SystemExit(f"sweep failed: {argv}")
    disturbed = environment(plant, args.current, 30.0, gusts=not args.no_gusts)
    criteria = measured_criteria(plant)
    t0 = time.perf_counter()
    with Store.open(str(sim_db)) as sim, Store.open(str(meas_db)) as meas:
        passing = [r["id"] for r in sim.trials.list(channel=channel, passed=True)]
        sim.decisions.approve_pending(passing, "bench")
        doc = measured_path(sim, meas, plant, disturbed, channel, folder,
                            logger=Logger(args.gps, args.compass, args.sample, 60.0, 30.0,
                                          not args.no_actual, args.settle),
                            seed=first_seed, criteria=criteria,
                            measured_options={
                                "drift": (DRIFT.get(channel, True) if args.drift == "auto"
                                          else args.drift == "on"),
                                "highpass_s": args.highpass or None, "x0": args.x0})
    doc["elapsed_s"] = time.perf_counter() - t0
    doc["first_seed"] = first_seed
    doc.pop("measured_own_checks", None)
    return doc


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--blocks", default="7000,14000,21000")
    ap.add_argument("--channels", default="n,delta")
    ap.add_argument("--gps", type=float, default=0.5)
    ap.add_argument("--compass", type=float, default=0.5)
    ap.add_argument("--current", type=float, default=0.1)
    ap.add_argument("--no-gusts", action="store_true")
    ap.add_argument("--drift", default="auto", choices=("auto", "on", "off"),
                    help="per-trial drift (auto: per channel, see DRIFT)")
    ap.add_argument("--highpass", type=float, default=60.0,
                    help="time constant of the high-pass weighting of the measured "
                         "identification's error [s] (0: none)")
    ap.add_argument("--settle", type=float, default=300.0,
                    help="time sailed in the environment before the log starts [s]")
    ap.add_argument("--sample", type=float, default=0.1,
                    help="logging step [s] (default 0.1: 10 Hz; 1 for a 1-Hz logger)")
    ap.add_argument("--no-actual", action="store_true",
                    help="do not log the actuator positions (INPUT_actual columns)")
    ap.add_argument("--x0", default="auto", choices=("auto", "zero", "estimate"),
                    help="initial states of the measured trials (identify --x0)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for block in (int(b) for b in args.blocks.split(",")):
            for channel in args.channels.split(","):
                runs.append(run_block(channel, args.seeds, block, args, Path(tmp)))
                r = runs[-1]
                if not args.json:
                    print(f"block {block} channel {channel}: {r['plan_trials']} planned, "
                          f"{r['imported']} imported, {r['passed']} passed "
                          f"({r['elapsed_s']:.1f} s)")
                    for check in ("from_rest", "kstep_60"):
                        for o in r["outputs"]:
                            print(f"  {check:9s} {o:5s} noise-free {r['noise_free'][check][o]:6.2f}"
                                  f"  measured {r['measured'][check][o]:6.2f}"
                                  f"  gap {r['gap'][check][o]:+6.2f}")
                    print(f"  worst held step: noise-free "
                          f"{r['noise_free']['worst_step_error_pct']:.2f} %, measured "
                          f"{r['measured']['worst_step_error_pct']:.2f} %")
                    sys.stdout.flush()
    if args.json:
        print(json.dumps({"runs": runs}, default=float))
    else:
        worst = max(abs(v) for r in runs for c in r["gap"].values() for v in c.values())
        print(f"largest gap over every block, channel, check and output: {worst:.2f} points "
              f"(target <= 5)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
