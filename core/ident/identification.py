"""Identification of one channel from its approved trials (SPEC sections 2 and 4).

Pipeline of :func:`identify_channel_model`:

1. **Input map** (:mod:`lim.core.ident.input_map`) of every trial at its simulation step: the
   model's inputs from the plant's command deviations and, where recorded, the inputs the
   actuators achieved (the channel's preset, e.g. the ship's set-point pair
   ``[dn, dn^2 / (2 n0)]`` or, for ``servo``, the pod angle the servo reached: the ship part
   is estimated from it and the servo's lag prepended after step 5, so the model's input is
   the command, :mod:`lim.core.ident.actuator`).
2. **Decimation** (:func:`decimate`) from the simulation step ``dt_s`` to the identification
   sample time ``ts_s`` (an integer ratio ``q``):

   - inputs are piecewise-constant holds, so each identification sample is the mean of the
     input over its hold interval ``[k ts, (k+1) ts)`` (the zero-order-hold equivalent; exact when
     the holds change on multiples of ``ts``, the boxcar is the anti-aliasing filter);
   - outputs go through a zero-phase FIR low-pass (``scipy.signal.firwin``, Hamming window,
     ``8 q + 1`` taps, cutoff 0.8 of the new Nyquist frequency, unit gain at 0 Hz), with the
     signal extended at both ends by odd reflection, then every ``q``-th sample is kept. A
     symmetric kernel of unit DC gain with odd-reflected ends passes a ramp unchanged, so an
     integrating output keeps its trend up to the last sample (no detrending, no edge droop).

3. **Outputs fitted**: those the plant declares the channel drives (not in
   :attr:`~lim.core.plant.info.ChannelInfo.not_excited`), of which those whose RMS over the
   channel's trials stays within ``excitation_factor`` times their noise floor are not excited
   either (:func:`excited_outputs`); a not-excited output's ``C`` row is zero and its checks
   ``None``.
4. **Hold-out split** (:func:`holdout_split`, rule :data:`HOLDOUT_RULE`): the trials ranked
   by a hash of their content key (:attr:`~lim.core.ident.data.ChannelTrial.key`), every
   ``holdout_every``-th of that ranking held out for the model checks, never used to
   estimate. Every fit and check takes its trials in content-key order
   (:func:`~lim.core.ident.data.content_order`): the model is a function of its trials,
   never of their store ids or of the order they were stored in.
5. **Estimation** on the rest, by one of two methods:

   - ``"structured"`` (the default for a plant whose outputs integrate): exact integrators
     with the plant's known kinematic coupling, stable rate dynamics by parametrisation,
     estimated on the multi-trial simulation error from rest
     (:mod:`lim.core.ident.structured`), the order chosen by the hold-out k-step fit;
   - ``"subspace"``: black-box multi-trial MOESP/N4SID/CVA (:mod:`lim.core.ident.subspace`), the
     order from the singular values, initial states estimated, optional prediction-error
     refinement; nothing makes its poles stable or its integrators exact (its pole report
     says so).

   Trials that start at rest (every simulated trial; a measured one whose first samples show
     no motion, :func:`at_rest`) are estimated from ``x0 = 0``; others get their initial state
     estimated (``x0="auto"``, the choice reported).
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from lim.core.base.errors import BadInput, Hint, LimError
from lim.core.ident import subspace
from lim.core.ident.actuator import ActuatorLag, fit_lag, with_actuator
from lim.core.ident.checks import check_horizons
from lim.core.ident.data import ChannelTrial, content_order, decimation_factor, model_data
from lim.core.ident.input_map import InputMap, channel_map
from lim.core.ident.model import LimModel
from lim.core.ident.structured import MAX_RATE_ORDER, Kinematics
from lim.core.ident.structured import identify_channel as fit_channel
from lim.core.plant.info import PlantInfo

DEFAULT_NOISE_FLOOR = (1e-3, 1e-3, 1e-3)
"""Noise floor of the three output deviations (output units) for the not-excited rule."""

HOLDOUT_RULE = "content-key-v1"
"""The hold-out and trial-order rule models are identified under, recorded with each model
(``identification.holdout_rule``): :func:`holdout_split` on the trials' content keys."""

LEGACY_HOLDOUT_RULE = "id-order-v0"
"""The rule of a model recorded without ``holdout_rule`` (lim 0.2.0 and before): every
``holdout_every``-th trial by store id held out, trials fitted in id order."""

METHODS = ("structured", "subspace")
X0_POLICIES = ("auto", "zero", "estimate")

def check_options(duration_s: float, dt_s: float, ts_s: float = 1.0, horizon: int = 20,
                  order: int | None = None, holdout_every: int = 5, method: str = "structured",
                  n_outputs: int = 3, subspace_method: str = "moesp",
                  horizons_s: Sequence[float] | None = (10.0, 30.0, 60.0),
                  window_s: float = 60.0) -> None:
    """Refuse identification options no data set of such trials could satisfy.

    What can be known before any trial exists: ``ts_s`` a whole multiple of ``dt_s`` and
    short enough for the trials, check horizons that fit in a trial, a valid hold-out rule
    and method, subspace settings (``horizon``: at least one Hankel column per trial;
    ``subspace_method``) whatever the method, and an order the method allows. Used by
    ``lim-core batch`` before it sweeps, so a bad setting never costs a campaign.

    Raises
    ------
    BadInput
        ``param`` the option (``ts_s``, ``horizons_s``, ``horizon``, ``order``,
        ``holdout_every``, ``method``, ``subspace_method``).
    """
    if method not in METHODS:
        raise BadInput(f"unknown {method!r} (expected one of {', '.join(METHODS)})",
                       param="method", value=method)
    q = decimation_factor(dt_s, ts_s)
    n_samples = int(round(duration_s / dt_s)) + 1
    if 8 * q + 1 > n_samples:
        raise BadInput(f"{ts_s:g} s is too long for {duration_s:g}-s trials (at most "
                       f"{dt_s * ((n_samples - 1) // 8):g} s)", param="ts_s", value=ts_s)
    _check_holdout_every(holdout_every)
    # the subspace settings are checked whatever the method: a config may carry them
    m_samples = (n_samples - 1) // q + 1
    if int(horizon) != horizon or horizon < 2:
        raise BadInput(f"must be a whole number >= 2, got {horizon!r}", param="horizon",
                       value=horizon)
    if m_samples < 2 * horizon:
        raise BadInput(f"{horizon} needs trials of at least {2 * horizon} samples at ts "
                       f"{ts_s:g} s; {duration_s:g}-s trials give {m_samples}",
                       param="horizon", value=horizon)
    if subspace_method not in subspace.METHODS:
        raise BadInput(f"unknown {subspace_method!r} (expected one of "
                       f"{', '.join(subspace.METHODS)})", param="subspace_method",
                       value=subspace_method)
    if horizons_s is not None:
        check_horizons(horizons_s, ts_s, duration_s, window_s)
    if method == "structured":
        if order is not None and (int(order) != order or not 1 <= order <= MAX_RATE_ORDER):
            raise BadInput(f"the rate order must be a whole number from 1 to "
                           f"{MAX_RATE_ORDER}, got {order!r}", param="order", value=order)
        return
    nmax = subspace.max_order(horizon, n_outputs)
    if order is not None and (int(order) != order or not 1 <= order <= nmax):
        raise BadInput(f"must be a whole number from 1 to {nmax} (max order = (horizon - 1) "
                       f"x outputs for horizon {horizon}), got {order!r}", param="order",
                       value=order)


def _check_holdout_every(holdout_every) -> None:
    if int(holdout_every) != holdout_every or holdout_every < 0 or holdout_every == 1:
        raise BadInput(f"must be 0 (none) or a whole number >= 2, got {holdout_every!r}",
                       param="holdout_every", value=holdout_every)


# ---------------------------------------------------------------- split, excitation, fit

def holdout_rank(key: str) -> str:
    """Where a trial of content key ``key`` ranks in the hold-out split: SHA-256 of the rule
    and the key (a user's labels as keys, ``run-01``, ``run-02``, ..., rank at random too)."""
    return hashlib.sha256(f"{HOLDOUT_RULE}:{key}".encode()).hexdigest()


def holdout_split(trial_ids: Sequence, holdout_every: int = 5,
                  keys: Sequence[str] | None = None) -> tuple[list, list]:
    """The hold-out split of :data:`HOLDOUT_RULE`: by content key, never by id or order.

    The trials are ranked by :func:`holdout_rank` of their keys and every
    ``holdout_every``-th of the ranking is held out (the last one when that leaves none).
    So the split is a function of the set of keys alone: the same trials give the same split
    whatever ids the store gave them and whatever order they finished in, as a sweep on
    worker processes or a Dask cluster stores them. Ranking, rather than holding out each
    trial whose hash alone falls in one slot of ``holdout_every``, keeps the held-out count
    at exactly one in ``holdout_every`` (a per-trial draw holds out from none to half of a
    dozen trials); the price is that a trial added to the set shifts the slots of those
    ranked after it, and only those.

    Parameters
    ----------
    trial_ids : sequence
        Unique names of the trials (store ids), returned in the split.
    holdout_every : int
        0: hold out none; else a whole number >= 2.
    keys : sequence of str, optional
        The trials' content keys, in the order of ``trial_ids``; default ``str`` of each
        id (for trials whose ids are their content, as in a test).

    Returns
    -------
    estimation_ids, holdout_ids : list
        Each in the order of the keys (the order the fits take).

    Examples
    --------
    >>> est, held = holdout_split([7, 3, 9], 2, keys=["c", "a", "b"])
    >>> est, held
    ([9, 7], [3])
    >>> holdout_split([9, 3, 7], 2, keys=["b", "a", "c"]) == (est, held)
    True
    """
    ids = list(trial_ids)
    keys = [str(i) for i in ids] if keys is None else [str(k) for k in keys]
    if len(keys) != len(ids):
        raise BadInput(f"{len(keys)} keys for {len(ids)} trials", param="keys")
    if len(set(ids)) != len(ids) or len(set(keys)) != len(keys):
        raise BadInput("must be unique for the hold-out split", param="trial_ids")
    _check_holdout_every(holdout_every)
    by_key = [i for _, i in sorted(zip(keys, ids, strict=True), key=lambda p: p[0])]
    if holdout_every == 0:
        return by_key, []
    if len(ids) < 2:
        raise BadInput(f"a hold-out split needs at least 2 approved trials, got {len(ids)}",
                       param="holdout_every", value=holdout_every,
                       hint=Hint("holdout_every", "to validate on the estimation trials", 0))
    key_of = dict(zip(ids, keys, strict=True))
    ranked = sorted(ids, key=lambda i: holdout_rank(key_of[i]))
    held = set(ranked[holdout_every - 1::holdout_every] or ranked[-1:])
    return [i for i in by_key if i not in held], [i for i in by_key if i in held]


def excited_outputs(dys: Sequence[np.ndarray], noise_floor: Sequence[float],
                    excitation_factor: float = 3.0) -> tuple[bool, ...]:
    """Which outputs the channel excites: RMS over all trials above ``factor * floor``.

    Parameters
    ----------
    dys : sequence of ndarray, each shape (K_i, p)
    noise_floor : sequence of float, length p
        Per output, in its unit.
    """
    total = sum(np.sum(np.square(y), axis=0) for y in dys)
    count = sum(y.shape[0] for y in dys)
    rms = np.sqrt(total / count)
    floor = np.asarray(noise_floor, dtype=float)
    if floor.shape != rms.shape:
        raise BadInput(f"needs {rms.size} values, got {floor.size}", param="noise_floor")
    return tuple(bool(r > excitation_factor * f) for r, f in zip(rms, floor, strict=True))


# ---------------------------------------------------------------- the channel

def identify_channel_model(trials: Sequence[ChannelTrial], plant: PlantInfo, channel: str,
                           *, dt_s: float = 0.1, ts_s: float = 1.0, method: str | None = None,
                           input_map: str | InputMap | None = None, order: int | None = None,
                           horizon: int = 20, subspace_method: str = "moesp",
                           order_rule: str = "gap", refine: bool = False,
                           holdout_every: int = 5, not_excited: Sequence[str] | None = None,
                           noise_floor: Sequence[float] = DEFAULT_NOISE_FLOOR,
                           excitation_factor: float = 3.0, x0: str = "auto",
                           score_horizon_s: float = 60.0, max_nfev: int | None = None,
                           drift: bool = False, highpass_s: float | None = None,
                           progress: Callable[[str, int, int], None] | None = None
                           ) -> LimModel:
    """Identify a channel's model from its approved trials.

    Parameters
    ----------
    trials : sequence of ChannelTrial
        The channel's approved trials at step ``dt_s``.
    plant : PlantInfo
        Names, units, the channel's defaults, the kinematic coupling.
    channel : str
        The channel (an input of ``plant``).
    dt_s, ts_s : float
        Trial step and identification sample time [s]; ``ts_s`` a whole multiple of ``dt_s``.
    method : {"structured", "subspace"}, optional
        Default: ``structured``.
    input_map : str or InputMap, optional
        A preset (``identity``, ``thrust``, ``pair``, ``servo``, ``actuated``) or a map;
        default the channel's declaration. ``servo``: the ship part is estimated from the
        achieved input, the actuator's lag identified and prepended as the model's last
        state (:mod:`lim.core.ident.actuator`), so the model's input is the command.
    order : int, optional
        Manual order (structured: of the rate dynamics; subspace: of the whole model);
        default automatic.
    horizon, subspace_method, order_rule, refine
        Of the subspace method (:func:`lim.core.ident.subspace.identify`).
    holdout_every : int
        See :func:`holdout_split`.
    not_excited : sequence of str, optional
        Outputs not to fit (default: the channel's declaration); the data-driven rule
        (``noise_floor``, ``excitation_factor``) drops the others that stay at noise level.
    x0 : {"auto", "zero", "estimate"}
        Initial states in estimation: from the trials' rest test (auto), zero for every trial,
        or estimated for every trial.
    score_horizon_s : float
        Prediction horizon of the automatic order's score (structured) [s].
    drift : bool
        Structured method: estimate a constant drift rate per trial and output (a current or
        a mean wind moves the positions at a constant rate whatever the inputs do) as a
        nuisance, so it is not fitted into the dynamics; trials of equal length.
    highpass_s : float, optional
        Structured method: weight the simulation error by a first-order high-pass of this
        time constant [s], input and output prefiltered alike
        (:func:`lim.core.ident.structured.highpass`): for measured trials whose integrating outputs
        accumulate a slow disturbance (gusts, a reference speed slightly off); default none.
    progress : callable(stage, done, total), optional
        Structured method: called before each order of the scan and before the final fit.

    Returns
    -------
    LimModel
        All plant outputs (not-excited rows zero), ``identification`` filled.

    Raises
    ------
    BadInput
        No trials, bad options, a forced ``x0="zero"`` on a trial that is not at rest.
    LimError
        No output excited above its noise floor.

    Examples
    --------
    Channel delta of the ship from 12 trials (2 held out for the checks): two exact
    integrators (dy, dpsi), stable rate dynamics and, last, the pods' servo (the ``servo``
    map: the model's input is the angle command, the servo's lag identified from the angle
    it reached):

    >>> import numpy as np
    >>> from lim.core import (ChannelTrial, TrialSpec, identify_channel_model, load_plant,
    ...                       simulate_trials)
    >>> ship = load_plant(None)
    >>> specs = [TrialSpec.single("delta", 2.0, 2.0, seed, 200.0) for seed in range(12)]
    >>> trials = [ChannelTrial(k, r.du, r.dy, r.ua)
    ...           for k, r in enumerate(simulate_trials(ship, specs))]
    >>> model = identify_channel_model(trials, ship.info(), "delta")
    >>> model.order, model.input_names, model.integrator_states
    (5, ('ddelta',), (0, 1))
    >>> servo = model.identification["actuator"]
    >>> servo["state"], round(servo["time_constant_s"], 3), model.input_map.inputs_are
    (4, 0.5, 'commands')
    >>> bool(np.abs(np.linalg.eigvals(model.A)).max() <= 1.0)
    True
    """
    t_start = time.perf_counter()
    info = plant.channel(channel)
    method = method or "structured"
    if method not in METHODS:
        raise BadInput(f"unknown {method!r} (expected one of {', '.join(METHODS)})",
                       param="method", value=method)
    if x0 not in X0_POLICIES:
        raise BadInput(f"expected one of {', '.join(X0_POLICIES)}, got {x0!r}", param="x0",
                       value=x0)
    if not trials:
        raise BadInput(f"no approved trials for channel {channel}", param="channel",
                       value=channel)
    shortest_s = dt_s * (min(len(t.dy) for t in trials) - 1)
    check_options(shortest_s, dt_s, ts_s, horizon, order, holdout_every, method,
                  len(plant.outputs), subspace_method, horizons_s=None)
    inp = plant.input(channel)
    preset = None
    if isinstance(input_map, InputMap):
        imap = input_map
    else:
        preset = input_map or info.input_map
        imap = channel_map(preset, channel, inp.operating, plant.input_names, inp.unit)
    trials = content_order(trials)  # before the lag's fit too: its sums run in this order
    lag = None
    if preset == "servo":
        lag, trials = servo_trials(trials, plant, channel, dt_s)
    est_ids, held_ids = holdout_split([t.trial_id for t in trials], holdout_every,
                                      keys=[t.key for t in trials])
    by_id = {t.trial_id: t for t in trials}
    if x0 == "zero":
        moving = [t.trial_id for t in trials if not t.at_rest]
        if moving:
            raise BadInput(f"zero was forced, but trial {moving[0]} does not start at rest",
                           param="x0", value=x0)
    rest_flags = {t.trial_id: (False if x0 == "estimate" else t.at_rest) for t in trials}
    vs, ys = model_data([by_id[i] for i in est_ids], imap, dt_s, ts_s)
    p = len(plant.outputs)
    skip = set(info.not_excited if not_excited is None else not_excited)
    unknown = sorted(skip - set(plant.output_names))
    if unknown:
        raise BadInput(f"unknown output {unknown[0]!r} (outputs: "
                       f"{', '.join(plant.output_names)})", param="not_excited",
                       value=unknown[0])
    if skip >= set(plant.output_names):
        raise BadInput(f"leaves no output of {', '.join(plant.output_names)} to fit",
                       param="not_excited", value=sorted(skip))
    by_data = excited_outputs(ys, noise_floor, excitation_factor)
    excited = tuple(bool(e) and o not in skip
                    for o, e in zip(plant.output_names, by_data, strict=True))
    if not any(excited):
        raise LimError(f"channel {channel} excites no output above its noise floor "
                       f"({excitation_factor:g} x {list(noise_floor)}) that it is declared "
                       "to drive: nothing to identify")
    cols = [j for j in range(p) if excited[j]]
    rest = [rest_flags[i] for i in est_ids]
    record: dict[str, Any]
    record = {"method": method, "channel": channel, "holdout_rule": HOLDOUT_RULE,
              "estimation_ids": list(est_ids), "holdout_ids": list(held_ids),
              "estimation_keys": [by_id[i].key for i in est_ids],
              "holdout_keys": [by_id[i].key for i in held_ids], "input_map": imap.to_dict(),
              "x0": x0, "x0_estimated_ids": [i for i, r in zip(est_ids, rest, strict=True)
                                             if not r],
              "options": {"dt_s": dt_s, "ts_s": ts_s, "order": order, "holdout_every":
                          holdout_every, "not_excited": sorted(skip), "drift": bool(drift),
                          "highpass_s": None if highpass_s is None else float(highpass_s)}}
    if drift and method != "structured":
        raise BadInput("the per-trial drift is estimated by the structured method only",
                       param="drift", value=drift)
    if highpass_s is not None and method != "structured":
        raise BadInput("the prefiltered error is the structured method's only",
                       param="highpass_s", value=highpass_s)
    if method == "structured":
        model = _structured(vs, [y[:, cols] for y in ys], plant, cols, excited, ts_s, order,
                            rest, score_horizon_s, record, max_nfev, drift, highpass_s,
                            progress=progress)
    else:
        model = _subspace(vs, [y[:, cols] for y in ys], p, cols, excited, ts_s, order,
                          horizon, subspace_method, order_rule, refine, rest, record, max_nfev)
    record["timings"]["total"] = time.perf_counter() - t_start
    lim = LimModel(model[0], model[1], model[2], model[3], ts_s,
                   output_names=plant.output_names, output_units=plant.output_units,
                   input_map=imap, integrator_states=model[4], excited=excited,
                   channel=channel, identification=record)
    return lim if lag is None else with_actuator(lim, lag, dt_s)


def servo_trials(trials: Sequence[ChannelTrial], plant: PlantInfo, channel: str, dt_s: float
                 ) -> tuple[ActuatorLag, list[ChannelTrial]]:
    """The channel's actuator lag and the trials its ship part is estimated from.

    The lag is fitted on the trials that record the achieved input
    (:func:`lim.core.ident.actuator.fit_lag`), else the plant's declared time constant
    stands in; a trial without a recorded achieved input gets the lag's response to its
    command in its place.

    Raises
    ------
    BadInput
        No trial records the achieved input and the plant declares no time constant
        (``param`` ``input_map``).
    """
    k = plant.input_names.index(channel)
    recorded = [t for t in trials if t.ua is not None]
    declared = plant.channel(channel).actuator_time_constant_s
    if recorded:
        lag = fit_lag([t.du[:, k] for t in recorded], [t.ua[:, k] for t in recorded
                                                       if t.ua is not None], dt_s, channel)
    elif declared is not None:
        lag = ActuatorLag(channel, float(declared), "declared")
    else:
        raise BadInput(f"{channel}: no trial records the achieved input and the plant "
                       "declares no actuator time constant, so the actuator's lag is unknown",
                       param="input_map", value="servo",
                       hint=Hint("input_map", "to identify from the commands as they are",
                                 "identity"))
    out = []
    for t in trials:
        if t.ua is None:
            ua = np.zeros_like(np.asarray(t.du, dtype=float))
            ua[:, k] = lag.respond(t.du[:, k], dt_s)
            t = replace(t, ua=ua)  # keeps its content key
        out.append(t)
    return lag, out


def _structured(vs, ys, plant, cols, excited, ts_s, order, rest, score_horizon_s, record,
                max_nfev, drift=False, highpass_s=None, progress=None):

    names = [plant.output_names[j] for j in cols]
    kin = Kinematics.of(names, plant.coupling, ts_s)
    sm = fit_channel(vs, ys, kin, ts_s, order=order, horizon_s=score_horizon_s,
                     max_nfev=max_nfev or 200, at_rest=rest, drift=drift,
                     highpass_s=highpass_s, progress=progress)
    p, n = len(plant.outputs), sm.A.shape[0]
    C = np.zeros((p, n))
    C[cols] = sm.C
    record.update(order=int(sm.rate.order), order_reason=sm.order_reason,
                  rate_poles=[[float(z.real), float(z.imag)] for z in
                              np.asarray(sm.info.get("rate_poles", []), dtype=complex)],
                  order_scan=sm.info.get("order_scan"), timings=dict(sm.timings),
                  cost=sm.cost)
    return sm.A, sm.B, C, np.zeros((p, sm.B.shape[1])), tuple(range(kin.p))


def _subspace(vs, ys, p, cols, excited, ts_s, order, horizon, method, order_rule, refine,
              rest, record, max_nfev):
    t0 = time.perf_counter()
    res = subspace.identify(vs, ys, order=order, horizon=horizon, method=method,
                            order_rule=order_rule)
    t_sub = time.perf_counter() - t0
    if refine:
        res = subspace.refine_model(res, vs, ys, max_nfev)
    C = np.zeros((p, res.order))
    C[cols] = res.C
    D = np.zeros((p, res.B.shape[1]))
    D[cols] = res.D
    record.update(order=int(res.order), order_reason=res.order_reason,
                  singular_values=[float(v) for v in res.singular_values],
                  refined=res.refined, horizon=int(res.horizon), subspace_method=method,
                  timings={"subspace": t_sub, "refinement": time.perf_counter() - t0 - t_sub},
                  cost=res.cost, note="initial states estimated on every trial")
    return res.A, res.B, C, D, ()
