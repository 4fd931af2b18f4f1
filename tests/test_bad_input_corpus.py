"""A corpus of bad input (options, plants, criteria, configs, CSV files): every case is refused
with exit 2 and ONE line on stderr, no traceback, nothing stored (the database of the case is
untouched, no new file appears), and the line names the input at fault where it belongs:
``lim-core CMD: error: NAMES: message``. ``NAMES`` is a flag or positional of the command, a
config key, a file position or nothing (:class:`Case`); for an error of the library it is the
CLI's rendering of the error's ``param`` and ``source`` (:mod:`lim.core.cli.flags`), checked
on the exception itself, with no assertion on the words of the message.

Cases run in-process through ``lim.core.cli.main.main`` (a few ms each); a sample of them
also runs as real processes, where a plant calling ``sys.exit`` or raising
``KeyboardInterrupt`` would otherwise end the program with its own exit code.
"""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import textwrap
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from lim.core.base.errors import BadInput
from lim.core.cli import flags
from lim.core.cli.main import main

NEW_DB = "{dir}/new.db"   # a database the case must not create
DB = "{db}"               # the shared, populated database the case must not change


@dataclass(frozen=True)
class Case:
    """A bad input: its command line, what its error line names, the files it needs.

    ``names`` is what follows ``error:``: a flag or positional argument of the command
    (``--period``, ``ID``), a config key (``campaign.seeds``), a file position
    ``FILE[:LINE[:COLUMN]][: KEY]`` (``{dir}/crit3.toml: n.dx.min_abs``; ``@csvK``: the
    position of CSV case K), or None when the message alone says what is wrong.
    """
    argv: tuple[str, ...]
    names: str | None
    files: tuple[tuple[str, bytes], ...] = ()

    @property
    def id(self) -> str:
        text = " ".join(self.argv)
        for a, b in (("{dir}/", ""), ("{db}", "DB")):
            text = text.replace(a, b)
        return text[:90]


CASES: list[Case] = []


def case(argv, names, files=()):
    CASES.append(Case(tuple(argv), names, tuple((n, c if isinstance(c, bytes) else
                                                  c.encode()) for n, c in files)))


# ------------------------------------------------------------------ plants

PLANT_BASE = textwrap.dedent('''
    import numpy as np
    from lim.core.plant import OperatingPoint, Plant, Variable

    class P(Plant):
        name = "corpus"
        inputs = (Variable("n", "-"), Variable("delta", "deg"))
        states = (Variable("x", "m"), Variable("y", "m"), Variable("psi", "rad"),
                  Variable("u", "m/s"))
        def __init__(self):
            self.operating_point = OperatingPoint({"n": 1.0, "delta": 0.0}, 1.0)
            self.input_lower = np.array([0.0, -30.0])
            self.input_upper = np.array([10.0, 30.0])
        def parameters(self):
            return {}
        def initial_state(self):
            return np.array([0.0, 0.0, 0.0, 1.0])
        def derivatives(self, s, c):
            u = s[:, 3]
            return np.stack([u * np.cos(s[:, 2]), u * np.sin(s[:, 2]),
                             0.1 * np.radians(c[:, 1]), (c[:, 0] - u) / 5.0], axis=1)
        def pose(self, s):
            return s[..., 0], s[..., 1], s[..., 2]
        outputs = (Variable("dx", "m"), Variable("dy", "m"), Variable("dpsi", "deg"))
        def channel_defaults(self):
            from lim.core.plant.info import ChannelInfo
            return {c: ChannelInfo(c, (1.0,), (2.0,), 20.0, 1.0, "dx", "dx")
                    for c in ("n", "delta")}
''')

PLANTS = {
    "exits_at_import": "import sys\nsys.exit(3)\n",
    "kbint_factory": PLANT_BASE + "def make():\n    raise KeyboardInterrupt\n",
    "raises_factory": PLANT_BASE + "def make():\n    raise ValueError('no licence')\n",
    "exit_factory": PLANT_BASE + "def make():\n    import sys\n    sys.exit(0)\n",
    "not_plant": "def make():\n    return 42\n",
    "bad_json": PLANT_BASE + "class Q(P):\n    def parameters(self):\n        return "
                             "{'x': object()}\ndef make():\n    return Q()\n",
    "wrong_shape": PLANT_BASE + "class Q(P):\n    def derivatives(self, s, c):\n        return "
                                "np.zeros((1, 2))\ndef make():\n    return Q()\n",
    "nan_deriv": PLANT_BASE + "class Q(P):\n    def derivatives(self, s, c):\n        return "
                              "np.full((len(s), 4), np.nan)\ndef make():\n    return Q()\n",
    "limits_swapped": PLANT_BASE + "def make():\n    p = P()\n    p.input_lower = "
                                   "np.array([5.0, 30.0])\n    p.input_upper = np.array([1.0, "
                                   "-30.0])\n    return p\n",
    "op_outside": PLANT_BASE + "def make():\n    p = P()\n    p.operating_point = "
                               "OperatingPoint({'n': 50.0, 'delta': 0.0}, 1.0)\n    return p\n",
    "dup_inputs": PLANT_BASE + "class Q(P):\n    inputs = (Variable('n', '-'), Variable('n', "
                               "'-'))\ndef make():\n    return Q()\n",
    "op_missing": PLANT_BASE + "def make():\n    p = P()\n    p.operating_point = "
                               "OperatingPoint({'n': 1.0}, 1.0)\n    return p\n",
    "bad_pose": PLANT_BASE + "class Q(P):\n    def pose(self, s):\n        return s[..., 0], "
                             "s[..., 1]\ndef make():\n    return Q()\n",
    "deriv_raises": PLANT_BASE + "class Q(P):\n    def derivatives(self, s, c):\n        raise "
                                 "RuntimeError('solver')\ndef make():\n    return Q()\n",
    "raises_later": PLANT_BASE + "class Q(P):\n    def derivatives(self, s, c):\n        if "
                                 "(c[:, 1] != 0).any():\n            raise ZeroDivisionError('x')"
                                 "\n        return super().derivatives(s, c)\n"
                                 "def make():\n    return Q()\n",
    "syntax_error": "def make(:\n",
}
PLANT_REFS = [f"corpus_{name}:make" for name in PLANTS] + [
    "corpus_raises_factory:missing", "no_colon_here", "no_such_module_xyz:make"]
"""Plants that fail (raise, exit, misbehave) or cannot be found: every error names --plant."""


# ------------------------------------------------------------------ criteria files

CRITERIA = [  # a criteria file and the key (or :LINE:COLUMN) at fault (None: the whole file)
    ("[n\n", ":1:3"), ("[z]\n", "z"), ("[n]\nfoo = 1\n", "n.foo"),
    ("[n.dx]\nmin_abs = -1\n", "n.dx.min_abs"), ("[n.dx]\nmin_abs = 'a'\n", "n.dx.min_abs"),
    ("[n.dx]\nmax_abs = nan\n", "n.dx.max_abs"), ("[n.dx]\nmin_abs = 8\nmax_abs = 7\n",
                                                   "n.dx"),
    ("[n.dx]\noscillates = 1\n", "n.dx.oscillates"), ("[n.dx]\nquiet_abs = -1\n",
                                                       "n.dx.quiet_abs"),
    ("[oscillation]\nmax_sign_balance = 2\n", "oscillation.max_sign_balance"),
    ("[oscillation]\nmax_monotonic_share = 0\n", "oscillation.max_monotonic_share"),
    ("[oscillation]\nhysteresis_fraction = 1\n", "oscillation.hysteresis_fraction"),
    ("[oscillation]\nfoo = 1\n", "oscillation.foo"),
    ("[n.oscillation]\nmin_crossings = -1\n", "n.oscillation.min_crossings"),
    ("[delta]\ncirculation_deg = -5\n", "delta.circulation_deg"), ("n = 5\n", "n"),
    ("[n.dx.oscillation]\nfoo = 1\n", "n.dx.oscillation.foo"),
    (b"\xff\xfe\x00[n]", None),
]


def in_file(path: str, key: str | None) -> str:
    """What an error at ``key`` (or at the position ``:LINE:COLUMN``) of the file ``path``
    names (the file alone for None)."""
    if key is None or key.startswith(":"):
        return path + (key or "")
    return f"{path}: {key}"


def criteria_cases(prefix, suffix, limit=None):
    chosen = CRITERIA if limit is None else CRITERIA[:limit]
    for k, (text, key) in enumerate(chosen):
        case([*prefix, "--criteria", f"{{dir}}/crit{k}.toml", *suffix],
             in_file(f"{{dir}}/crit{k}.toml", key), [(f"crit{k}.toml", text)])
    case([*prefix, "--criteria", "{dir}/no-such.toml", *suffix], "{dir}/no-such.toml")
    case([*prefix, "--criteria", "{dir}", *suffix], "{dir}")


# ------------------------------------------------------------------ simulate

SIM = ["simulate", "--channel", "n", "--std", "1", "--period", "10", "--seed", "1",
       "--duration", "20", "--db", NEW_DB]


def with_option(base, option, value):
    argv = list(base)
    if option in argv:
        argv[argv.index(option) + 1] = value
    else:
        argv += [option, value]
    return argv


for opt, values in {
    "--channel": ["x", "both", "", "N"],
    "--std": ["-1", "nan", "inf", "abc", ""],
    "--period": ["0", "-1", "nan", "inf", "abc", "", "0.01"],
    "--seed": ["-1", "abc", "1.5", "", str(2**63), str(2**64)],
    "--duration": ["0", "-1", "nan", "inf", "abc", "", "0.15", "1e12"],
    "--dt": ["0", "-1", "nan", "inf", "abc", ""],
    "--signal": ["xyz", "", "BLWN"],
}.items():
    for v in values:
        case(with_option(SIM, opt, v), opt)
criteria_cases(SIM, [])
for ref in PLANT_REFS:  # the plant that fails only when turned: on channel delta
    base = with_option(SIM, "--channel", "delta") if "raises_later" in ref else SIM
    case([*base, "--plant", ref], "--plant")
case([*SIM, "--out", "{dir}"], "--out")
case([*SIM, "--out", "{dir}/missing/a.npz"], "--out")
case(with_option(SIM, "--db", ""), "--db")

# ------------------------------------------------------------------ sweep

SWEEP = ["sweep", "--channel", "delta", "--std", "2", "--period", "2", "--seeds", "2",
         "--duration", "20", "--db", NEW_DB]
for opt, values in {
    # both: combined trials, refused for lists that are not one value per input
    "--channel": ["x", ("both", "--std"), ""],
    "--std": ["-1", "0", "abc", "", "1,,x", "nan", "inf", "1;-2", "delta=2,delta=3",
              "n=1,x"],
    "--period": ["0", "-1", "abc", "nan", "0.01"],
    "--seeds": ["0", "-1", "abc", "1.5", "", ("100000000000", None)],
    "--first-seed": ["-1", "abc", str(2**63)],
    "--duration": ["0", "-1", "nan", "abc", "0.15", ("1e9", None)],
    "--dt": ["0", "-1", "nan", "abc"],
    "--signal": ["xyz"],
    "--workers": ["0", "-1", "abc", "100000"],
    "--scheduler": ["nowhere", "tcp://127.0.0.1:1", "http://x:1", ":"],
    "--batch-size": ["0", "-1", "abc"],
}.items():
    for v in values:  # (value, None): the memory the sweep needs, the message names why
        v, names = v if isinstance(v, tuple) else (v, opt)
        case(with_option(SWEEP, opt, v), names)
criteria_cases(SWEEP, [], limit=8)
for ref in PLANT_REFS[:6]:
    case([*SWEEP, "--plant", ref], "--plant")
case(with_option(SWEEP, "--db", ""), "--db")

# ------------------------------------------------------------------ trials, decide

for v in ["-1", "abc", str(2**64), "1.5"]:
    case(["trials", "--limit", v, "--db", DB], "--limit")
case(["trials", "--channel", "x;y", "--db", DB], "--channel")
case(["trials", "--passed", "maybe", "--db", DB], "--passed")
case(["trials", "--decision", "x", "--db", DB], "--decision")
for db in ["{dir}/missing.db", "{dir}", "{dir}/notes.db", "{dir}/newer.db"]:
    case(["trials", "--db", db], db)  # the file itself: missing, a folder, not lim's, newer
case(["trials", "--db", ""], "--db")
for cmd in (["decide", "1", "approve"], ["identify", "--channel", "n"], ["merge"],
            ["validate"], ["export", "1", "-o", "{dir}/m.json"], ["check"],
            ["backup", "-o", "{dir}/b.db"]):
    case([*cmd, "--db", "{dir}/notes.db"], "{dir}/notes.db")

for v in ["0", "-1", "abc", str(2**63), "999999"]:
    case(["decide", v, "approve", "--reviewer", "x", "--db", DB], "ID")
for v in ["maybe", ""]:
    case(["decide", "1", v, "--reviewer", "x", "--db", DB], "VERDICT")
for v in ["", "  "]:
    case(["decide", "1", "approve", "--reviewer", v, "--db", DB], "--reviewer")
case(["decide", "1", "approve", "--event", "3", "--reviewer", "x", "--db", DB], "--event")
case(["decide", "1", "undo", "--event", "abc", "--reviewer", "x", "--db", DB], "--event")
case(["decide", "1", "undo", "--event", "0", "--reviewer", "x", "--db", DB], "--event")
# the message names the trial: not the reviewer's, taken over since, nothing to undo
case(["decide", "1", "undo", "--reviewer", "ann", "--db", DB], None)
case(["decide", "1", "undo", "--event", "999999", "--reviewer", "ann", "--db", DB], None)
case(["decide", "2", "undo", "--reviewer", "ann", "--db", DB], None)

# ------------------------------------------------------------------ identify, merge, ...

IDENT = ["identify", "--channel", "n", "--db", DB]
for opt, values in {
    "--channel": ["x", "both", ""],
    "--order": ["0", "-1", "abc", "10000"],
    "--ts": ["0", "-1", "nan", "1000", "0.15", "abc"],
    "--not-excited": ["zz", "dx,dy,dpsi"],
    "--method": ["x"],
    "--holdout-every": ["1", "-1", "abc"],
}.items():
    for v in values:
        case(with_option(IDENT, opt, v), opt)
SUBSPACE = IDENT + ["--method", "subspace"]
for v in ["0", "1", "-1", "abc", "100000"]:
    case(with_option(SUBSPACE, "--horizon", v), "--horizon")
case(with_option(SUBSPACE, "--order", "200"), "--order")
for opt in (["--horizon", "5"], ["--subspace-method", "cva"], ["--refine"]):
    case(IDENT + opt, opt[0])  # an option of the subspace method alone
for opt, v in (("--input-map", "nope"), ("--horizons", "0"), ("--horizons", "7.5,10"),
               ("--horizons", "abc"), ("--horizons", "10000"), ("--x0", "maybe")):
    case(with_option(IDENT, opt, v), opt)
for v in ["0", "-1", "nan", "abc"]:
    case(["merge", "--reduce", v, "--db", DB], "--reduce")
for v in ["0", "abc", "99999", str(2**64)]:
    case(["validate", v, "--db", DB], "MODEL_ID")
for v in ["99999", "0", "abc"]:
    case(["export", v, "-o", "{dir}/m.json", "--db", DB], "MODEL_ID")
for fmt in ["csv", "x"]:
    case(["export", "1", "--format", fmt, "-o", "{dir}/m.json", "--db", DB], "--format")
case(["export", "1", "-o", "{dir}", "--db", DB], "-o")
case(["export", "1", "-o", "{dir}/missing/m.json", "--db", DB], "-o")
case(["export", "1", "--format", "mat", "-o", "{dir}/m.json", "--db", DB], "-o")
case(["export", "1", "-o", "{dir}/existing.json", "--db", DB], "-o")  # use --force

# ------------------------------------------------------------------ batch

BATCH = ["batch", "--db", NEW_DB, "-o", "{dir}/bm.json"]
CONFIGS = [  # a config and what its error names: a key in the file, a key checked after
    ("[campaign]\nseedz = 3\n", "@: campaign.seedz"), ("[campaign]\nseeds = 0\n",
                                                        "@: campaign.seeds"),
    ("[campaign]\nseeds = 'a'\n", "@: campaign.seeds"), ("[campaign]\nseeds = 1.5\n",
                                                          "@: campaign.seeds"),
    ("[campaign]\nfirst_seed = -1\n", "@: campaign.first_seed"),
    ("[campaign]\nsignal = 'xyz'\n", "@: campaign.signal"), ("[campaign]\ndt_s = 0\n",
                                                            "@: campaign.dt_s"),
    ("[campaign]\ndt_s = -1\n", "@: campaign.dt_s"), ("[campaign]\ndt_s = 'a'\n",
                                                       "@: campaign.dt_s"),
    ("[channel.z]\nstds = [1]\n", "@: channel.z"), ("[channel.n]\nstds = []\n",
                                                      "@: channel.n.stds"),
    ("[channel.n]\nstds = [1, -1]\n", "@: channel.n.stds"), ("[channel.n]\nstds = 'a'\n",
                                                             "@: channel.n.stds"),
    ("[channel.n]\nperiods_s = [0]\n", "@: channel.n.periods_s"),
    ("[channel.n]\nperiods_s = [0.05]\n", "channel.n.periods_s"),  # the trials refuse it
    ("[channel.n]\nduration_s = 0\n", "@: channel.n.duration_s"),
    ("[channel.n]\nduration_s = 0.15\n", "channel.n.duration_s"),
    ("[channel.n]\nfoo = 1\n", "@: channel.n.foo"),
    ("[validation]\nseeds = -1\n", "@: validation.seeds"),
    ("[validation]\nduration_s = 0\n", "@: validation.duration_s"),
    ("[validation]\nn = 5\n", "@: validation.n"), ("[validation.n]\nstd = -1\n",
                                                    "@: validation.n.std"),
    ("[validation.delta]\nperiod_s = 0\n", "@: validation.delta.period_s"),
    ("[validation.n]\nfoo = 1\n", "@: validation.n.foo"), ("[criteria]\nfile = 5\n",
                                                           "@: criteria.file"),
    ("[criteria]\nfile = 'missing.toml'\n", "{dir}/cfg{k}/missing.toml"),
    ("[criteria]\nfile = ''\n", "@: criteria.file"),
    ("[identification]\nts_s = 0.35\n", "identification.ts_s"),
    ("[identification]\nts_s = 1000\n", "identification.ts_s"),
    ("[identification]\nhorizon = 1\n", "@: identification.horizon"),
    ("[identification]\nhorizon = 1000\n", "identification.horizon"),
    ("[identification]\nmethod = 'x'\n", "@: identification.method"),
    ("[identification]\nholdout_every = 1\n", "identification.holdout_every"),
    ("[identification]\norder = { n = 0 }\n", "@: identification.order.n"),
    ("[identification]\norder = { n = 1000 }\n", "identification.order.n"),
    ("[identification]\norder = { z = 3 }\n", "@: identification.order"),
    ("[identification]\nrefine = { n = 1 }\n", "@: identification.refine.n"),
    ("[identification]\nnot_excited = { delta = ['zz'] }\n",
     "@: identification.not_excited.delta"),
    ("[identification]\nnot_excited = { delta = 5 }\n",
     "@: identification.not_excited.delta"),
    # every output left out: refused when read, not after the campaign has stored its trials
    ("[identification]\nnot_excited = { delta = ['dx', 'dy', 'dpsi'] }\n",
     "@: identification.not_excited.delta"),
    ("[output]\nmodel = 5\n", "@: output.model"), ("[output]\nmodel = ''\n",
                                                    "@: output.model"),
    ("[output]\nmodel = '/nonexistent/m.json'\n", "output.model"),
    ("[output]\nmodel = '../outside.json'\n", "output.model"),  # leaves the folder
    ("[unknown]\n", "@: unknown"), ("campaign = 5\n", "@: campaign"),
    ("[campaign\n", "@:1:10"),  # a syntax error: its position
]
"""``@``: the config file itself (``{dir}/cfgK/c.toml``)."""
for k, (text, names) in enumerate(CONFIGS):
    argv = ["batch", "--db", NEW_DB, "--config", f"{{dir}}/cfg{k}/c.toml"]
    names = names.replace("@", f"{{dir}}/cfg{k}/c.toml").replace("{k}", str(k))
    case(argv, names, [(f"cfg{k}/c.toml", text)])
case([*BATCH, "--config", "{dir}/none.toml"], "{dir}/none.toml")
case([*BATCH, "--config", "{dir}"], "{dir}")
case([*BATCH, "--config", "{dir}/bin.toml"], "{dir}/bin.toml", [("bin.toml", b"\xff\xfe")])
for v in ["0", "-1", "abc"]:
    case([*BATCH, "--workers", v], "--workers")
case(["batch", "--db", NEW_DB, "-o", "{dir}/missing/m.json"], "output.model")
case(["batch", "--db", NEW_DB, "-o", "{dir}"], "output.model")
case(["batch", "--db", NEW_DB, "-o", "{dir}/existing.json"], "output.model")  # use --force
for ref in PLANT_REFS[:4]:
    case([*BATCH, "--plant", ref], "--plant")

# ------------------------------------------------------------------ dynamics, plant, ...

DYN = ["dynamics", "--channel", "n", "--duration", "60"]
for opt, values in {
    "--channel": ["x", "both"],
    "--std": ["-1", "0", "abc"],
    "--step": ["0", "-1", "nan", "abc"],
    "--duration": ["0", "-1", "nan", "1e9", "1"],
    "--dt": ["0", "-1", "abc"],
}.items():
    for v in values:
        case(with_option(DYN, opt, v), opt)
criteria_cases(DYN, [], limit=3)
for ref in PLANT_REFS[:3]:
    case([*DYN, "--plant", ref], "--plant")
for ref in PLANT_REFS:  # (raises_later is a sound plant until it is turned)
    if "raises_later" not in ref:
        case(["plant", "--plant", ref], "--plant")
# plant settings: operating point, bands, parameters (plant, sweep and batch share them)
for cmd in (["plant"], ["sweep", "--channel", "n", "--std", "1", "--period", "10", "--seeds",
                        "1", "--duration", "20", "--db", NEW_DB], ["batch", "--db", NEW_DB]):
    for opt, value in (("--band", "n=5:11"), ("--band", "n=7"), ("--band", "n=8:6"),
                       ("--band", "q=6:8"), ("--band", "n=7.5:8"),
                       ("--operating-point", "n=11"), ("--operating-point", "q=1"),
                       ("--operating-point", "n=abc"), ("--set", "foo=1"),
                       ("--set", "n0=abc"), ("--set", "noequals")):
        case([*cmd, opt, value], opt)
    # a point the default band excludes: the band is at fault
    case([*cmd, "--operating-point", "n=9"], "--band")
# another built-in plant: names, criteria and configs of the ship are refused for it
for argv, names in (
        (["plant", "--plant", "robots"], "--plant"),
        (["plant", "--plant", "Robot"], "--plant"),
        (["sweep", "--plant", "robot", "--channel", "n", "--std", "1", "--period", "2",
          "--seeds", "2", "--db", NEW_DB], "--channel"),
        (["dynamics", "--plant", "robot", "--channel", "delta"], "--channel"),
        (["simulate", "--plant", "robot", "--channel", "both", "--std", "1", "--period", "2",
          "--seed", "1", "--db", NEW_DB], "--channel")):
    case(argv, names)
case(["sweep", "--plant", "robot", "--channel", "w_cmd", "--std", "0.1", "--period", "2",
      "--seeds", "2", "--db", NEW_DB, "--criteria", "{dir}/shipcrit.toml"],
     "{dir}/shipcrit.toml: n", [("shipcrit.toml", "[n.dx]\nmax_abs = 3\n")])
case(["batch", "--plant", "robot", "--db", NEW_DB, "--config", "{dir}/cfgrobot/c.toml"],
     "{dir}/cfgrobot/c.toml: channel.n", [("cfgrobot/c.toml", "[channel.n]\nstds = [1]\n")])
case(["check", "--db", "{dir}/missing.db"], "{dir}/missing.db")
case(["check", "--db", ""], "--db")
for target in ("{dir}", "{dir}/missing/b.db", "{dir}/existing.json", DB):
    case(["backup", "-o", target, "--db", DB], "-o")  # a folder, none, it exists, the db
case(["backup", "-o", "{dir}/b.db", "--db", "{dir}/missing.db"], "{dir}/missing.db")
for cmd in (["trials"], ["decide", "1", "approve"], ["identify", "--channel", "n"],
            ["merge"], ["validate"], ["export", "1", "-o", "{dir}/m.json"],
            ["import", "{dir}/x.csv"], ["backup", "-o", "{dir}/b.db"]):
    case([*cmd, "--db", ""], "--db")

# ------------------------------------------------------------------ import (CSV)


def _trial_rows():
    """A plausible 60-s trial of the default plant (rows of trial,t,n,delta,x,y,psi)."""
    from lim.core.plant import load_plant
    from lim.core.sim.simulate import simulate_commands

    plant = load_plant(None)
    k = 240
    cmd = np.tile(plant.operating_inputs(), (1, k, 1))
    cmd[0, :, 1] = 5.0 * np.sign(np.sin(2 * np.pi * np.arange(k) * 0.25 / 20))
    out = simulate_commands(plant, cmd, 0.25, pose0=(0.0, 0.0, 30.0), keep_states=True)
    s = out.states[0]
    u = np.concatenate([cmd[0], cmd[0, -1:]])
    return [["A", f"{t:.6g}", f"{u[i, 0]:.6g}", f"{u[i, 1]:.6g}", f"{s[i, 0]:.6f}",
             f"{s[i, 1]:.6f}", f"{np.degrees(s[i, 2]):.6f}"] for i, t in enumerate(out.t_s)]


HEADER = ["trial", "t", "n", "delta", "x", "y", "psi"]


def _csv(rows, header=HEADER):
    return "\n".join([",".join(header)] + [",".join(r) for r in rows]) + "\n"


def csv_cases():
    """(content, position) of each bad CSV file: what its error names after the file's name
    (``:LINE:COLUMN: column``, ``:LINE`` or the file alone)."""
    rows = _trial_rows()

    def mutate(fn):
        copy = [list(r) for r in rows]
        fn(copy)
        return copy

    out = []
    for col in HEADER:
        header = [h if h != col else col + "_x" for h in HEADER]
        out.append((_csv(rows, header), f":1: {col}"))  # the missing column
    for i in range(1, len(HEADER)):
        out.append((_csv(mutate(lambda r, i=i: r[9].__setitem__(i, "nan"))),
                    f":11:{i + 1}: {HEADER[i]}"))
    out += [
        (_csv(mutate(lambda r: r[5].__setitem__(4, "abc"))), ":7:5: x"),
        (_csv(mutate(lambda r: r[5].__setitem__(4, ""))), ":7:5: x"),
        (_csv(mutate(lambda r: r[5].__setitem__(6, "inf"))), ":7:7: psi"),
        (_csv(mutate(lambda r: r.__setitem__(slice(20, 22), [r[21], r[20]]))), ":23:2: t"),
        (_csv(mutate(lambda r: r.pop(30))), ":32:2: t"),               # a step too long
        (_csv(mutate(lambda r: [x.__setitem__(1, f"{float(x[1]) * 1e6:.9g}") for x in r])),
         ":3:2: t"),                                                   # t in microseconds
        (_csv(rows[:10]), ":2:2"),                                     # too few samples
        (_csv(mutate(lambda r: r[40].__setitem__(2, "20"))), ":42:3: n"),
        (_csv(mutate(lambda r: r[40].__setitem__(3, "50"))), ":42:4: delta"),
        (_csv(mutate(lambda r: [x.__setitem__(6, f"{np.radians(float(x[6])):.6f}")
                                for x in r])), ":2:7: psi"),           # in radians
        (_csv(mutate(lambda r: [x.__setitem__(6, f"{100 * float(x[6]):.6f}") for x in r])),
         ":2:7: psi"),                                                 # off the course
        (_csv(mutate(lambda r: [x.__setitem__(6, f"{float(x[6]) + 90:.6f}") for x in r])),
         ":2:7: psi"),
        (_csv(mutate(lambda r: [x.__setitem__(6, f"{-float(x[6]):.6f}") for x in r])),
         ":2:7: psi"),                                                 # the opposite sign
        (_csv(mutate(lambda r: r[3].__setitem__(4, "1e30"))), ":5:5: x"),  # not a position
        (_csv(mutate(lambda r: [x.__setitem__(4, f"{1000 * float(x[4]):.3f}") for x in r])),
         ":22:5"),                                                     # x, y not in metres
        (_csv(mutate(lambda r: [x.__setitem__(0, "B") for x in r[60:120]])),
         ":122:1"),                                                    # not contiguous
        (_csv(mutate(lambda r: r[0].__setitem__(0, ""))), ":2:1"),     # empty trial label
        (_csv(mutate(lambda r: r[7].append("extra"))), ":9"),          # 8 fields
        ("", ""),                                                      # empty file
        (",".join(HEADER) + "\n", ""),                                 # no data rows
        (_csv([[*r, "bogus"] for r in rows], [*HEADER, "channel"]), ":2:8: channel"),
        (_csv([[*r, "n"] for r in rows], [*HEADER, "channel"]), ":2:8: channel"),
        (_csv([[*r, "delta" if i < 100 else "both"] for i, r in enumerate(rows)],
              [*HEADER, "channel"]), ":2:8: channel"),                 # several channels
        (_csv(mutate(lambda r: [x.__setitem__(3, "0") for x in r])), ":2"),  # no input moves
        (b"\xff\xfe" + _csv(rows).encode("utf-16-le"), ""),            # cannot read CSV
    ]
    return out


CSV_COUNT = 38  # len(csv_cases()), known without simulating at import time
for k in range(CSV_COUNT):
    case(["import", f"{{dir}}/csv{k}.csv", "--db", NEW_DB], f"@csv{k}")
case(["import", "{dir}/no-such.csv", "--db", NEW_DB], "{dir}/no-such.csv")
case(["import", "{dir}", "--db", NEW_DB], "{dir}")
for v in ["0", "-1", "abc", "nan"]:
    case(["import", "{dir}/x.csv", "--heading-tolerance", v, "--db", NEW_DB],
         "--heading-tolerance")
criteria_cases(["import", "{dir}/x.csv"], ["--db", NEW_DB], limit=3)
for ref in PLANT_REFS[:3]:
    case(["import", "{dir}/x.csv", "--db", NEW_DB, "--plant", ref], "--plant")


# ------------------------------------------------------------------ mpc (issue 11)

def _mpc_cases():
    import json

    from lim.core.plants.lng_carrier import LngCarrier

    ideal = LngCarrier().reference_model()
    psi = json.dumps({**ideal, "output_names": ["dx", "dy", "psi"]})
    base = '[scenario]\nname = "x"\nduration_s = 100.0\ntransient_s = 10.0\n'
    run = ["mpc", "--models", "ideal", "--db", NEW_DB]
    case(["mpc", "999", "--db", DB], "MODEL_ID")                     # unknown model id
    case(["mpc", "1", "--db", DB], "--models")                       # a channel model
    case(["mpc", "--models", "{dir}/psi.json", "--db", DB], "--models",
         files=(("psi.json", psi),))                                  # other outputs
    case(["mpc", "--models", "{dir}/psi.json", "--plant", "robot", "--db", DB],
         "--models", files=(("psi.json", psi),))                      # another plant
    case(["mpc", "--plant", "robot", "--models", "ideal", "--db", NEW_DB],
         None)                                                        # no linearised model
    case(["mpc", "--models", "{dir}/absent.json", "--db", NEW_DB], "--models")
    case(["mpc", "--models", "{dir}/broken.json", "--db", NEW_DB], "--models",
         files=(("broken.json", "{"),))
    case(["mpc", "--models", "nope", "--db", NEW_DB], "--models")   # not a model id
    case([*run, "--scenario", "nope"], "nope")                       # no such file
    case([*run, "--duration", "-1"], "--duration")
    case([*run, "--duration", "30", "--scenario", "approach"], "mpc.horizon_s")
    for k, (text, names) in enumerate([  # @: the scenario file; else a key of the settings
            ('[scenario]\nname = "x"\nduration_s = 100.0\n', "@: scenario.transient_s"),
            ('[scenario]\nname = "x"\nduration_s = "long"\ntransient_s = 1.0\n',
             "@: scenario.duration_s"),
            ("[scenario\n", "@:1:10"),
            (base + "[reference]\ndz = [[0.0, 1.0]]\n", "@: reference.dz"),
            (base + "[reference]\ndx = 5\n", "@: reference.dx"),
            (base + "[noise]\ndz = 0.1\n", "@: noise.dz"),
            (base + "[noise]\ndx = -0.1\n", "@: noise"),
            (base + "[current]\nspeed_mps = -1\n", "@: current.speed_mps"),
            (base + "settle_tolerance_rad = 1.0\n", "@: scenario.settle_tolerance_rad"),
            (base + "[mpc]\nhorizon_s = 'x'\n", "@: mpc.horizon_s"),
            (base + "[mpc]\nhorizon_s = 0.5\n", "mpc.horizon_s"),   # shorter than a sample
            (base + "[mpc]\nhorizon = 60\n", "@: mpc"),               # unknown key
            (base + "[mpc]\ndisturbance_model = 'x'\n", "mpc.disturbance_model"),
            (base + "[mpc.command_bounds]\nn = [7.5, 8.0]\n", "mpc.command_bounds.n"),
            (base + "[mpc.command_bounds]\nn = [11.0, 12.0]\n", "mpc.command_bounds.n"),
            (base + "[mpc.output_bounds]\ndx = [1.0, 2.0]\n", "mpc.output_bounds.dx"),
            (base + "[mpc.output_scale]\ndz = 1.0\n", "@: mpc.output_scale"),
            (base + "[mpc.rate_limits_per_s]\nn = 0\n", "mpc.rate_limits_per_s.n"),
            (base + "[mpc.move_scale]\nrudder = 1.0\n", "@: mpc.move_scale"),
            (base + "[wind]\nmean_speed_mps = -1\n", "@: wind.mean_speed_mps")]):
        case([*run, "--scenario", f"{{dir}}/sc{k}.toml"],
             names.replace("@", f"{{dir}}/sc{k}.toml"), files=((f"sc{k}.toml", text),))


_mpc_cases()


# ------------------------------------------------------------------ devices, sizes, numbers

# a device given as a file: refused before it is read (it never ends)
DEVICE = "/dev/zero"
for argv in (SIM, SWEEP, DYN, ["import", "{dir}/x.csv", "--db", NEW_DB],
             ["rescreen", "--db", DB]):
    case([*argv, "--criteria", DEVICE], DEVICE)
case(["batch", "--db", NEW_DB, "--config", DEVICE], DEVICE)
case(["import", DEVICE, "--db", NEW_DB], DEVICE)
case(["mpc", "--models", "ideal", "--db", NEW_DB, "--scenario", DEVICE], DEVICE)
case(["mpc", "--models", DEVICE, "--db", NEW_DB], "--models")
# absurd numbers: refused naming the admissible range, before anything is stored
for argv, opt, value in ((SIM, "--std", "1e308"), (SWEEP, "--std", "1e308"),
                         (SIM, "--period", "1e308"), (SWEEP, "--period", "1e308"),
                         (SWEEP, "--set", "wind_speed_mps=-5"),
                         (SWEEP, "--set", "wind_speed_mps=1e308"),
                         (SIM, "--set", "u_max_mps=-1"), (["plant"], "--set", "wind_speed_mps=-5")):
    case(with_option(argv, opt, value), opt)
# 100 kB of text where a line is stored: refused, nothing decided
LONG = "x" * 100_000
for opt in ("--comment", "--reviewer"):
    case(["decide", "1", "approve", "--reviewer", "x", "--db", DB, opt, LONG], opt)
case(["decide", "1-2", "approve", "--reviewer", "x", "--db", DB, "--comment", LONG], "--comment")
# a zero-length file as --db of a command that reads stored work: refused, left empty
for cmd in (["trials"], ["decide", "1", "approve", "--reviewer", "x"], ["plant"],
            ["rescreen", "--criteria", "{dir}/crit0.toml"], ["identify", "--channel", "n"],
            ["merge"], ["validate"], ["export", "1", "-o", "{dir}/m.json"], ["mpc"],
            ["plan", "--channel", "n", "-o", "{dir}/plan.csv"],
            ["report", "-o", "{dir}/r.html"], ["backup", "-o", "{dir}/b.db"]):
    case([*cmd, "--db", "{dir}/empty.db"], "{dir}/empty.db")


# ------------------------------------------------------------------ the run


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A populated database, files the cases name, and the plant modules on sys.path."""
    folder = tmp_path_factory.mktemp("corpus")
    db = folder / "world.db"
    cfg = folder / "small.toml"
    cfg.write_text("[campaign]\nseeds = 4\n[validation]\nseeds = 2\n")
    assert main(["batch", "--config", str(cfg), "--db", str(db), "-o",
                 str(folder / "existing.json"), "--json"]) == 0
    with sqlite3.connect(db) as conn:  # trial 2 pending, for the undo cases
        pending = conn.execute("SELECT count(*) FROM trials WHERE decision IS NULL "
                               "AND id = 2").fetchone()[0]
    assert pending == 1
    (folder / "notes.db").write_text("trial,t\n1,2\n")
    (folder / "empty.db").write_bytes(b"")  # zero-length: a reading command must not write it
    newer = sqlite3.connect(folder / "newer.db")
    newer.execute("PRAGMA user_version = 999")
    newer.execute("CREATE TABLE x (a)")
    newer.commit()
    newer.close()
    rows = _trial_rows()
    (folder / "x.csv").write_text(_csv(rows))
    csvs = csv_cases()
    assert len(csvs) == CSV_COUNT
    for k, (content, _) in enumerate(csvs):
        (folder / f"csv{k}.csv").write_bytes(content if isinstance(content, bytes)
                                             else content.encode())
    plants = folder / "plants"
    plants.mkdir()
    for name, code in PLANTS.items():
        (plants / f"corpus_{name}.py").write_text(code)
    sys.path.insert(0, str(plants))
    yield {"dir": folder, "db": db,
           "csv": {f"@csv{k}": f"{{dir}}/csv{k}.csv{at}" for k, (_, at) in enumerate(csvs)}}
    sys.path.remove(str(plants))


def _state(world) -> tuple:
    conn = sqlite3.connect(world["db"])
    try:
        counts = tuple(conn.execute(f"SELECT count(*) FROM {t}").fetchone()[0]
                       for t in ("campaigns", "trials", "decisions", "models", "validations"))
    finally:
        conn.close()
    files = sorted(str(p.relative_to(world["dir"])) for p in world["dir"].rglob("*")
                   if "__pycache__" not in p.parts and not p.name.startswith("cfg")
                   and not p.parent.name.startswith("cfg"))
    empty = world["dir"] / "empty.db"
    return counts, files, empty.stat().st_size if empty.exists() else None


def _argv(c: Case, world) -> list[str]:
    for name, content in c.files:
        path = world["dir"] / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(content)
    return [a.replace("{dir}", str(world["dir"])).replace("{db}", str(world["db"]))
            for a in c.argv]


def _names(c: Case, world) -> str | None:
    """What the error line of ``c`` must name, its paths those of ``world``."""
    names = world["csv"].get(c.names, c.names)
    if names is None:
        return None
    return names.replace("{dir}", str(world["dir"])).replace("{db}", str(world["db"]))


@contextmanager
def errors_reaching_main():
    """The errors ``lim-core`` renders while the block runs (its line's source)."""
    seen: list[tuple[str, BaseException]] = []
    render = flags.message

    def recording(command, exc):
        seen.append((command, exc))
        return render(command, exc)

    flags.message = recording
    try:
        yield seen
    finally:
        flags.message = render


def assert_names(c: Case, world, line: str, seen=()) -> None:
    """The line is ``lim-core CMD: error: NAMES: message`` (``NAMES`` as ``c`` says; the
    message alone for None); a library error is named by the CLI's rendering of its param
    and source, one of the deliberate ones (:func:`lim.core.cli.flags.deliberate`)."""
    command = c.argv[0]
    head = f"lim-core {command}: error: "
    assert line.startswith(head), line
    names = _names(c, world)
    for cmd, exc in seen:
        if isinstance(exc, BadInput):
            assert flags.deliberate(cmd, exc), (exc.param, exc.source)
            assert flags.where(cmd, exc) == names, (exc.param, exc.source, line)
            if exc.hint is not None:  # advice names an option of the command
                assert flags.flag(cmd, exc.hint.param), exc.hint
    if names is not None:
        assert line.startswith(f"{head}{names}: "), f"{names!r} not named first: {line!r}"


def test_the_corpus_is_large():
    assert len(CASES) >= 300, len(CASES)


def assert_refused(c: Case, world, capsys, state=None, new_db: bool = True) -> None:
    """Run case ``c`` in process: exit 2, one line on stderr naming what ``c.names`` says
    (:func:`assert_names`), nothing on stdout, no traceback, ``state(world)`` unchanged
    (nothing stored) and, with ``new_db``, no database created at the case's new path. The
    other corpora reuse it."""
    state = state or _state
    if new_db:
        (world["dir"] / "new.db").unlink(missing_ok=True)  # an earlier failure's leftover
    argv = _argv(c, world)
    before = state(world)
    with errors_reaching_main() as seen:
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse usage errors
            code = exc.code
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 2, f"exit {code}: {err}"
    assert len(lines) == 1, err
    assert "Traceback" not in err and "internal error" not in err
    assert_names(c, world, lines[0], seen)
    assert out == ""
    assert state(world) == before  # nothing stored, no file left behind
    if new_db:
        assert not (world["dir"] / "new.db").exists()


@pytest.mark.parametrize("c", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_one_line_exit_2_and_stores_nothing(c, world, capsys):
    assert_refused(c, world, capsys)


SAMPLE = [c for c in CASES if any(a.startswith("corpus_") for a in c.argv)][::3] + CASES[::40]


@pytest.mark.parametrize("c", SAMPLE, ids=[c.id for c in SAMPLE])
def test_in_a_real_process_too(c, world):
    argv = _argv(c, world)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(world["dir"] / "plants"), *sys.path]))
    proc = subprocess.run([sys.executable, "-m", "lim.core.cli.main", *argv],
                          capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert_names(c, world, lines[0])
    assert proc.stdout == "" and not (world["dir"] / "new.db").exists()


def test_lim_tui_usage_errors_are_one_line_exit_2(tmp_path, capsys):
    from lim.tui.main import main as tui_main

    for argv, needle in ((["--db", ""], "--db"), (["--bogus"], "--bogus")):
        with pytest.raises(SystemExit) as exc:
            tui_main(argv)
        err = capsys.readouterr().err
        assert exc.value.code == 2 and len(err.strip().splitlines()) == 1 and needle in err
    assert not Path("lim.db").exists()
