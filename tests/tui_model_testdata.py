"""A small deterministic database of models for the model-board tests.

Trials: channel n and delta trials whose outputs come from known first-order rate dynamics
with exact integrators (seeded holds in, Euler at 0.1 s), so a model's fits are meaningful
and the same on every run. Models: written by hand (no identification: nothing tuned can
move the snapshots), checked with the real :func:`lim.core.ident.checks.check_model` on
their held-out trials, and stored as ``lim-core identify`` stores them; one of them has a
growing mode. The merge goes through :func:`lim.core.pipeline.workflow.merge_models` and
:func:`~lim.core.pipeline.workflow.validate_model`, as on the board.
"""

from __future__ import annotations

import numpy as np

from lim.core.base.trial import TrialResult, TrialSpec
from lim.core.base.verdict import CriterionResult, Verdict
from lim.core.ident.checks import check_model, headline
from lim.core.ident.data import ChannelTrial
from lim.core.ident.export import model_to_dict
from lim.core.ident.input_map import channel_map
from lim.core.ident.model import LimModel
from lim.data import Store

PLANT_NAME = "lng_carrier_1to24"
PLANT_HASH = "synthetic-models"
DT_S = 0.1
DURATION_S = 200.0
OUTPUTS = ("dx", "dy", "dpsi")
UNITS = ("m", "m", "deg")
U0_MPS = 1.1


def _trial(channel: str, seed: int) -> TrialResult:
    """Seeded holds of the channel's input through rate dynamics and exact integrators."""
    spec = TrialSpec.single(channel, 1.0 if channel == "n" else 2.0,
                            15.0 if channel == "n" else 3.0, seed, DURATION_S, DT_S)
    t = np.arange(spec.n_steps + 1) * DT_S
    rng = np.random.default_rng([seed, 11])
    period = 15.0 if channel == "n" else 3.0
    holds = rng.normal(0.0, 1.0 if channel == "n" else 2.0,
                       size=int(np.ceil(DURATION_S / period)) + 1)
    u = holds[(t // period).astype(int)]
    du = np.zeros((t.size, 2))
    dy = np.zeros((t.size, 3))
    if channel == "n":
        du[:, 0] = u
        speed = 0.0
        for k in range(1, t.size):  # surge: 20-s lag, gain 0.15 m/s per unit
            speed += DT_S * (0.15 * u[k - 1] - speed) / 20.0
            dy[k, 0] = dy[k - 1, 0] + DT_S * speed
    else:
        du[:, 1] = u
        rate = 0.0
        for k in range(1, t.size):  # yaw: 10-s lag, gain 0.03 (deg/s)/deg
            rate += DT_S * (0.03 * u[k - 1] - rate) / 10.0
            dy[k, 2] = dy[k - 1, 2] + DT_S * rate
            dy[k, 1] = dy[k - 1, 1] + DT_S * U0_MPS * np.deg2rad(dy[k - 1, 2])
    noise = np.random.default_rng([seed, 12]).normal(0.0, 0.002, dy.shape)
    return TrialResult(t, du, dy + noise, (0.0, 0.0, 0.0), spec)


def _verdict(channel: str) -> Verdict:
    out = "dx" if channel == "n" else "dpsi"
    return Verdict((CriterionResult(f"max_abs_{out}", 1.0, "0.5..7", True, low=0.5,
                                    high=7.0, output=out),))


def _n_model(gain: float, pole: float) -> tuple:
    """Surge rate state and dx integrator at 1 s."""
    A = [[pole, 0.0], [1.0, 1.0]]
    B = [[gain * (1 - pole)], [0.0]]
    C = [[0.0, 1.0], [0.0, 0.0], [0.0, 0.0]]
    return A, B, C, (1,), (True, False, False)


def _delta_model(gain: float, pole: float) -> tuple:
    """Yaw-rate state, dpsi and dy integrators at 1 s."""
    k = U0_MPS * np.pi / 180.0
    A = [[pole, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, k, 1.0]]
    B = [[gain * (1 - pole)], [0.0], [0.0]]
    C = [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]
    return A, B, C, (1, 2), (False, True, True)


def _store_channel(store, channel, matrices, est, held, trials, steps_pct) -> int:
    A, B, C, ints, excited = matrices
    u0 = 7.0 if channel == "n" else 0.0
    imap = channel_map("identity", channel, u0, ("n", "delta"),
                       unit="" if channel == "n" else "deg")
    model = LimModel(A, B, C, np.zeros((3, 1)), 1.0, output_names=OUTPUTS,
                     output_units=UNITS, input_map=imap, integrator_states=ints,
                     excited=excited, channel=channel,
                     operating_point={"n": 7.0, "delta": 0.0, "u_mps": U0_MPS},
                     identification={"method": "hand-written (tests)", "order": len(A),
                                     "estimation_ids": est, "holdout_ids": held})
    checks = check_model(model, [trials[i] for i in held], DT_S)
    # the held steps need the plant's code: stated here, so the column has figures
    out = next(o for o, e in zip(OUTPUTS, excited, strict=True) if e)
    checks["steps"] = {channel: {"max_abs_error_pct": {out: {"100": steps_pct / 2,
                                                             "400": steps_pct}}}}
    checks["on"] = "holdout"
    model.checks = checks
    model.provenance.update({"trial_ids": est + held, "dt_s": DT_S, "plant_name": PLANT_NAME,
                             "plant_hash": PLANT_HASH})
    return store.models.save("simo", channel, model.order, 1.0, model_to_dict(model),
                             provenance=model.provenance, fit=headline(model.checks))


def make_model_db(path, merge: bool = True) -> dict:
    """Trials (6 per channel) and models: #1 n (good), #2 delta (good), #3 n (poor gain),
    #4 n with a growing mode, then #5 the merge of #1 and #2 (validated) when ``merge``.
    Returns {"trials": {channel: ids}, "models": {name: id}}."""
    from lim.core.pipeline.workflow import merge_models, validate_model

    results = [_trial("n", k) for k in range(6)] + [_trial("delta", k) for k in range(6)]
    with Store.open(path) as store:
        ids = store.trials.add(results, [_verdict(r.spec.channel) for r in results],
                               PLANT_NAME, PLANT_HASH).ids
        for i in ids:
            store.decisions.decide(i, "approve", reviewer="anna")
        n_ids, d_ids = ids[:6], ids[6:]
        trials = {i: ChannelTrial(i, r.du, r.dy, None, True)
                  for i, r in zip(ids, results, strict=True)}
        pole_n, pole_d = float(np.exp(-1 / 20)), float(np.exp(-1 / 10))
        models = {
            "n": _store_channel(store, "n", _n_model(0.15, pole_n), n_ids[:4], n_ids[4:],
                                trials, 3.0),
            "delta": _store_channel(store, "delta", _delta_model(0.03, pole_d), d_ids[:4],
                                    d_ids[4:], trials, 1.5),
            "n_poor": _store_channel(store, "n", _n_model(0.11, 0.9), n_ids[:4], n_ids[4:],
                                     trials, 12.0),
            "n_unstable": _store_channel(store, "n", _n_model(0.15, 1.02), n_ids[:4],
                                         n_ids[4:], trials, 40.0),
        }
        if merge:
            models["mimo"], _ = merge_models(store, {"n": models["n"],
                                                     "delta": models["delta"]})
            validate_model(store, models["mimo"])
    return {"trials": {"n": n_ids, "delta": d_ids}, "models": models}
