"""Coupled refinement of the merged LIM on combined trials (every input varies).

Each channel model is identified with the other inputs held at the operating point, so a
product of two input deviations is invisible to it. A plant declares such products
(:attr:`lim.core.plant.info.CombinedInfo.scheduled`): ``(channel, by)`` means the channel's
gain grows with input ``by``'s thrust ratio ``s = (b|b| - b0^2) / b0^2`` (the ship: the pods
steer by vectoring their thrust, so the yaw and sway response to the pod angle goes with
``n^2``). The refinement adds, per pair, the model input ``w = s * (u - u0)`` (a ``scaled``
term of :mod:`lim.core.ident.input_map`, from the same source as the channel's own term, e.g. the
pod angle command) driving a copy of the channel's rate dynamics (same poles: the stability
margin carries over; a command-driven channel's copy includes its actuator's lag) into the
channel's integrators. Only the copy's gains are estimated, by linear least squares on the
simulation error from rest of the combined estimation trials, the merged model's own response
subtracted; every other matrix is kept as identified.

Lemma behind the structure (:mod:`lim.core.ident.structured`): a channel model is
``[[J, Cr], [0, Ar]]`` with the integrators ``J`` first; the copy adds states ``x_w`` with
``x_w[k+1] = Ar x_w + Br_j w`` and unknown ``Cr_w`` (integrator rows x rate states) and ``Dr_w``
(integrator rows) in ``z[k+1] = J z + Cr x_r + Cr_w x_w + Dr u + Dr_w w``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import scipy.signal as ss

from lim.core.base.errors import BadInput
from lim.core.ident.data import ChannelTrial, content_order, model_data
from lim.core.ident.input_map import InputMap, MapTerm
from lim.core.ident.model import LimModel, merge
from lim.core.plant.info import PlantInfo


def _input_map(model: LimModel) -> InputMap:
    if model.input_map is None:
        raise BadInput("every channel model needs its input map (this one has none)",
                       param="model")
    return model.input_map


def scheduled_term(model: LimModel, channel: str, by: str, b0: float) -> MapTerm:
    """The product term of ``channel``'s primary input scheduled by ``by``."""
    terms = [t for t in _input_map(model).terms if t.input == channel
             and t.kind in ("deviation", "thrust")]
    if not terms:
        raise BadInput(f"the model has no deviation term of {channel!r} to couple",
                       param="model")
    t = terms[0]
    return MapTerm(f"s{by}_{t.name}", "scaled", channel, t.u0, t.source, by=by, b0=float(b0),
                   unit=t.unit)


def coupled_merge(models: Sequence[LimModel], trials: Sequence[ChannelTrial], dt_s: float,
                  plant: PlantInfo, operating_point: dict | None = None,
                  provenance: dict | None = None,
                  progress: Callable[[str, int, int], None] | None = None) -> LimModel:
    """The merged LIM with the plant's scheduled products, their gains fitted on ``trials``.

    Parameters
    ----------
    models : sequence of LimModel
        One structured channel model per input, in the plant's input order (as
        :func:`lim.core.ident.model.merge` takes them).
    trials : sequence of ChannelTrial
        Combined estimation trials (every input varies), at ``dt_s``.
    plant : PlantInfo
        Declares the scheduled pairs (``combined.scheduled``) and the inputs' operating
        values.
    progress : callable(stage, done, total), optional
        Called per trial fitted (``total``: trials times scheduled pairs); an exception it
        raises stops the refinement.

    Returns
    -------
    LimModel
        Order: the merge's plus one copy of each scheduled channel's rate states; inputs: the
        merge's plus one per pair; ``identification["coupled"]`` records the pairs, the trial
        ids and the fit's cost.

    Raises
    ------
    BadInput
        No pair declared, no trials, a channel model without the integrator-first
        structure, or trials that start moving (the fit is from rest).
    """
    pairs = tuple(plant.combined.scheduled) if plant.combined else ()
    if not pairs:
        raise BadInput(f"plant {plant.name!r} declares no scheduled inputs to couple",
                       param="plant", value=plant.name)
    if not trials:
        raise BadInput("no combined estimation trials for the coupled refinement",
                       param="trials")
    trials = content_order(trials)  # the fit's sums never depend on the storage order
    if not all(t.at_rest for t in trials):
        raise BadInput("every combined estimation trial of the coupled refinement must start "
                       "at rest", param="trials")
    base = merge(models, operating_point, provenance)
    by_channel = {m.channel: (m, off) for m, off in zip(
        models, np.cumsum([0] + [m.order for m in models])[:-1], strict=True)}
    A, B, C = base.A, base.B, base.C
    terms = list(_input_map(base).terms)
    blocks = []
    for channel, by in pairs:
        if channel not in by_channel:
            raise BadInput(f"no channel model of {channel!r} to couple", param="models")
        m, off = by_channel[channel]
        ints = list(m.integrator_states)
        rate = [i for i in range(m.order) if i not in ints]
        if not ints or ints != list(range(len(ints))) or np.any(m.A[np.ix_(rate, ints)]):
            raise BadInput(f"channel {channel}'s model lacks the integrator-first structure of "
                           "the structured method (the coupled refinement needs it)",
                           param="models")
        term = scheduled_term(m, channel, by, plant.input(by).operating)
        col = [t.name for t in _input_map(m).terms].index(
            next(t.name for t in _input_map(m).terms if t.input == channel
                 and t.kind in ("deviation", "thrust")))
        blocks.append((m, off, ints, rate, col))
        terms.append(term)
    imap = InputMap(tuple(terms), _input_map(base).plant_inputs)
    vs, ys = model_data(trials, imap, dt_s, base.ts_s)
    width0 = B.shape[1]
    # what the merge already explains, from rest
    resid = [y - _simulate(A, B, C, v[:, :width0]) for v, y in zip(vs, ys, strict=True)]
    n_new = sum(len(r) for _, _, _, r, _ in blocks)
    A2 = np.zeros((A.shape[0] + n_new, A.shape[0] + n_new))
    A2[:A.shape[0], :A.shape[0]] = A
    B2 = np.zeros((A2.shape[0], width0 + len(blocks)))
    B2[:A.shape[0], :width0] = B
    C2 = np.hstack([C, np.zeros((C.shape[0], n_new))])
    at = A.shape[0]
    record = []
    for k, (m, off, ints, rate, col) in enumerate(blocks):
        Ar = m.A[np.ix_(rate, rate)]
        Br = m.B[rate, col]
        J = m.A[np.ix_(ints, ints)]
        rows = off + np.array(ints)          # the channel's integrators in the merge
        outs = [j for j in range(C.shape[0]) if np.any(C[j, rows])]
        new = at + np.arange(len(rate))
        A2[np.ix_(new, new)] = Ar
        B2[new, width0 + k] = Br
        def tick(done, k=k, channel=m.channel):
            if progress:
                progress(f"fit the scheduled gains of {channel}", k * len(vs) + done,
                         len(blocks) * len(vs))

        gains, cost = _fit_gains(Ar, Br, J, C[np.ix_(outs, rows)],
                                 [v[:, width0 + k] for v in vs], [r[:, outs] for r in resid],
                                 tick)
        A2[np.ix_(rows, new)] = gains[:, :-1]
        B2[rows, width0 + k] = gains[:, -1]
        record.append({"channel": m.channel, "by": terms[width0 + k].by,
                       "input": terms[width0 + k].name, "cost": cost,
                       "rate_states": len(rate)})
        at += len(rate)
    ident = {"coupled": {"pairs": record, "trial_ids": [t.trial_id for t in trials],
                         "trial_keys": [t.key for t in trials],
                         "method": "linear least squares of the scheduled copy's gains on the "
                                   "from-rest simulation error of combined trials"}}
    prov = dict(base.provenance)
    prov["coupled_trial_ids"] = [t.trial_id for t in trials]
    prov["coupled_trial_keys"] = [t.key for t in trials]
    return LimModel(A=A2, B=B2, C=C2, D=np.zeros((C2.shape[0], B2.shape[1])), ts_s=base.ts_s,
                    output_names=base.output_names, output_units=base.output_units,
                    operating_point=base.operating_point, provenance=prov, input_map=imap,
                    integrator_states=base.integrator_states, excited=base.excited,
                    identification=ident)


def _simulate(A, B, C, v) -> np.ndarray:
    sys = ss.dlti(A, B, C, np.zeros((C.shape[0], B.shape[1])), dt=1.0)
    return ss.dlsim(sys, v)[1] if v.shape[0] > 1 else np.zeros((v.shape[0], C.shape[0]))


def _fit_gains(Ar, Br, J, Cz, ws, targets, tick=None) -> tuple[np.ndarray, float]:
    """Least-squares ``[Cr_w, Dr_w]`` (integrators x (rate states + 1)) of the increments
    ``Cr_w x_w + Dr_w w`` that, integrated by ``J`` and read by ``Cz``, best match
    ``targets`` from rest (outputs weighted by 1 / their RMS)."""
    ni, nr = J.shape[0], Ar.shape[0]
    cols, rhs = [], []
    scale = np.sqrt(np.mean(np.concatenate(targets) ** 2, axis=0))
    scale = np.where(scale > 0, scale, 1.0)
    for done, (w, target) in enumerate(zip(ws, targets, strict=True)):
        if tick:
            tick(done)
        xw = _simulate(Ar, Br[:, None], np.eye(nr), w[:, None])     # (T, nr)
        signals = np.column_stack([xw, w])                          # (T, nr + 1)
        block = np.empty((target.size, ni * (nr + 1)))
        for r in range(ni):
            e = np.zeros((ni, 1))
            e[r] = 1.0
            for i in range(nr + 1):
                resp = _simulate(J, e, Cz, signals[:, i:i + 1])       # (T, outputs)
                block[:, r * (nr + 1) + i] = (resp / scale).reshape(-1)
        cols.append(block)
        rhs.append((target / scale).reshape(-1))
    Phi, b = np.vstack(cols), np.concatenate(rhs)
    if tick:
        tick(len(ws))
    g, *_ = np.linalg.lstsq(Phi, b, rcond=None)
    cost = float(np.sum((b - Phi @ g) ** 2) / max(1, b.size))
    return g.reshape(ni, nr + 1), cost
