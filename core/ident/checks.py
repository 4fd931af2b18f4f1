"""Model checks of a LIM, the way MPC uses it (issue 9).

Every check takes plain matrices of ``x[k+1] = A x[k] + B u[k]``, ``y[k] = C x[k] + D u[k]``
(sample time ``ts_s``) and multi-trial data at that sample time, so it applies to any model
(structured or black-box, a channel's or merged). Shapes: ``A`` (n, n), ``B`` (n, m), ``C``
(p, n), ``D`` (p, m); each trial ``u`` (K_i, m) in the model's input units (after its input
map), ``y`` (K_i, p) in output units. :func:`check_model` runs them all on a
:class:`~lim.core.ident.model.LimModel` and trials at their simulation step, as one JSON-ready
document: what ``identify``, ``validate``, ``batch``, the TUI and the export show.

Fit formula (MATLAB ``compare``): ``100 (1 - ||y - yhat|| / ||y - mean(y)||)`` per output.
*Pooled*: errors of all trials stacked, and each trial's data centred on its own mean stacked.
*Worst*: the lowest per-trial fit, and which trial it is (``worst_trial``: output -> trial id,
shown beside every pooled figure: a pooled fit can hide one trial far below it).

The checks feed the model what its input map reads: the commands, for a command-driven model
(the ``servo`` map, :mod:`lim.core.ident.actuator`, and every map without an ``actuated``
term); the ``actuated`` variant is fed the achieved positions, labelled
(``"inputs": "achieved"``), and its from-rest fit fed the commands instead (what an MPC
would feed it) is shown beside, with a warning.

Checks, in the order they are shown:

1. :func:`from_rest_fit` -- simulation from ``x0 = 0`` (every simulated trial starts at rest);
2. :func:`kstep_fit` -- k-step-ahead prediction (default 10, 30, 60 s) with the state estimated
   by a moving-horizon least-squares observer over the preceding window (default 60 s);
3. :func:`pole_report` -- spectral radius, each pole an integrator (exactly 1, within 1e-12),
   stable or unstable;
4. :func:`held_steps` -- held steps of each channel's input (its declared typical deviation,
   +- ; the ship: n +-1, delta +-2 deg) of model and plant at the channel's declared times
   (default 100, 200, 400 s), gain error in percent of the plant's deviation, on the outputs
   the channel drives;
5. :func:`compare_fit` -- MATLAB ``compare`` with ``x0`` estimated per trial, labelled as such;
6. :func:`combined_held_steps` (a merged model) -- held steps of every input at once (the
   ship: dn +-0.25 and +-0.5 with ddelta +-2.5 and +-5 deg, the four sign combinations of
   each size) against the plant at 200 and 400 s, per output: what the single steps cannot
   show (the pods' yaw moment growing with the thrust, the speed lost in a turn).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import scipy.linalg as sla
from numpy.lib.stride_tricks import sliding_window_view

from lim.core.base.errors import BadInput
from lim.core.ident import subspace
from lim.core.ident.data import content_order, decimate_inputs, decimation_factor, model_data
from lim.core.ident.input_map import InputMap
from lim.core.plant.info import DEFAULT_STEP_TIMES_S
from lim.core.sim.simulate import simulate_commands

INTEGRATOR_TOL = 1e-12
"""A pole within this of 1 is an integrator."""


# ---------------------------------------------------------------- helpers

def pooled_centred_rms(ys: Sequence[np.ndarray]) -> np.ndarray:
    """RMS per output of the trials, each centred on its own mean, pooled; shape (p,)."""
    num = sum(np.sum((y - y.mean(axis=0)) ** 2, axis=0) for y in ys)
    cnt = sum(y.shape[0] for y in ys)
    rms = np.sqrt(num / cnt)
    return np.where(rms > 0, rms, 1.0)



def _check_model(A, B, C, D):
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    if A.shape != (n, n):
        raise BadInput(f"must be square, got shape {A.shape}", param="A")
    B = np.asarray(B, dtype=float).reshape(n, -1)
    C = np.asarray(C, dtype=float).reshape(-1, n)
    D = np.asarray(D, dtype=float).reshape(C.shape[0], B.shape[1])
    return A, B, C, D


def _check_data(us, ys, m, p):
    us, ys = subspace.check_trials(us, ys)
    if us[0].shape[1] != m or ys[0].shape[1] != p:
        raise BadInput(f"data have {us[0].shape[1]} inputs and {ys[0].shape[1]} outputs, "
                       f"the model {m} and {p}", param="us")
    return us, ys


class _FitAccumulator:
    """Pooled and per-trial fits of paired (y, yhat) series."""
    def __init__(self, p: int):
        self.num = np.zeros(p)
        self.den = np.zeros(p)
        self.per: list[np.ndarray] = []

    def add(self, y: np.ndarray, yhat: np.ndarray) -> None:
        err = np.sum((y - yhat) ** 2, axis=0)
        cen = np.sum((y - y.mean(axis=0)) ** 2, axis=0)
        self.num += err
        self.den += cen
        with np.errstate(divide="ignore", invalid="ignore"):
            self.per.append(np.where(cen > 0, 100.0 * (1.0 - np.sqrt(err / cen)), np.nan))

    def result(self) -> dict:
        with np.errstate(divide="ignore", invalid="ignore"):
            pooled = np.where(self.den > 0, 100.0 * (1.0 - np.sqrt(self.num / self.den)),
                              np.nan)
        per = np.array(self.per) if self.per else np.zeros((0, self.num.size))
        worst = np.full(self.num.size, np.nan)
        if per.size:  # per output, the lowest trial fit (NaN for an output never varying)
            seen = ~np.all(np.isnan(per), axis=0)
            worst[seen] = np.nanmin(per[:, seen], axis=0)
        return {"pooled": pooled, "worst": worst, "per_trial": per,
                "worst_index": worst_index(per)}


def worst_index(per_trial: np.ndarray) -> list[int | None]:
    """Per output, the row of the lowest per-trial fit (``None`` for an output that never
    varies); ``per_trial`` (T, p)."""
    out: list[int | None] = []
    for j in range(per_trial.shape[1] if per_trial.ndim == 2 else 0):
        col = per_trial[:, j]
        out.append(None if np.all(np.isnan(col)) else int(np.nanargmin(col)))
    return out


# ---------------------------------------------------------------- 1. from rest

def from_rest_fit(A, B, C, D, us: Sequence[np.ndarray], ys: Sequence[np.ndarray]) -> dict:
    """Fit of the simulation from rest (``x0 = 0``), pooled and worst trial.

    Returns
    -------
    dict
        ``pooled`` (p,), ``worst`` (p,) [%], ``per_trial`` (T, p).
    """
    A, B, C, D = _check_model(A, B, C, D)
    us, ys = _check_data(us, ys, B.shape[1], C.shape[0])
    acc = _FitAccumulator(C.shape[0])
    for u, y in zip(us, ys, strict=True):
        acc.add(y, subspace.simulate(A, B, C, D, u))
    return acc.result()


# ---------------------------------------------------------------- 2. k steps ahead

def mhe_gain(A, C, window: int, k: int, weights: np.ndarray, rcond: float = 1e-10
             ) -> np.ndarray:
    """Matrix mapping a window of output errors to the k-step-ahead output correction.

    The moving-horizon observer estimates the deviation ``dx`` of the state from its forced
    (from-rest) trajectory at the start of the window by weighted least squares,
    ``min || W (e[j..j+window] - O dx) ||`` with ``O = [C; C A; ...; C A^window]`` and ``W`` the
    output weights, and predicts ``C A^(window + k) dx``.

    Returns
    -------
    ndarray, shape (p, (window + 1) p)
    """
    n, p = A.shape[0], C.shape[0]
    obs = np.empty(((window + 1) * p, n))
    ak = np.eye(n)
    for i in range(window + 1):
        obs[i * p:(i + 1) * p] = C @ ak
        ak = A @ ak
    w = np.tile(np.asarray(weights, dtype=float), window + 1)
    pinv = sla.pinv(obs * w[:, None], rtol=rcond) * w[None, :]
    return C @ np.linalg.matrix_power(A, window + k) @ pinv


def kstep_fit(A, B, C, D, us: Sequence[np.ndarray], ys: Sequence[np.ndarray],
              horizons_s: Sequence[float] = (10.0, 30.0, 60.0), window_s: float = 60.0,
              ts_s: float = 1.0, weights: np.ndarray | None = None,
              drift_states: bool = False, output_map=None) -> dict:
    """k-step-ahead prediction fit, state from a moving-horizon observer.

    At each time ``t`` (from ``window`` on) the state is estimated from the outputs and inputs
    of ``[t - window, t]`` (:func:`mhe_gain`: weighted least squares of the state at the window
    start, no process noise: the model is trusted over the window), then the output is
    predicted ``k`` samples ahead with the known future input. The predictions ``yhat(t + k)``
    are compared with ``y(t + k)`` for every ``t`` where both exist.

    Parameters
    ----------
    horizons_s : sequence of float
        Prediction horizons [s], multiples of ``ts_s``.
    window_s : float
        Observer window [s].
    weights : ndarray, shape (p,), optional
        Output weights of the observer (default: inverse pooled centred RMS of ``ys``).
    drift_states : bool
        Augment the model with ``p`` constant disturbance states added to the increments of
        the first ``p`` states (the integrators of a structured model: a constant current or
        turn-rate offset), estimated by the observer as an offset-free MPC does. The states of
        the model must start with its ``p`` integrators, ``C = [I 0]``.
    output_map : callable, optional
        Applied to the simulated outputs from rest (K, p) before the observer sees their
        errors: a merged model's turn loss
        (:meth:`lim.core.ident.model.LimModel.with_turn_loss`).

    Returns
    -------
    dict
        horizon [s] -> ``{"pooled", "worst", "per_trial"}`` as :func:`from_rest_fit`.
    """
    A, B, C, D = _check_model(A, B, C, D)
    us, ys = _check_data(us, ys, B.shape[1], C.shape[0])
    p = C.shape[0]
    win = int(round(window_s / ts_s))
    if win < 1 or abs(win * ts_s - window_s) > 1e-9 * window_s:
        raise BadInput(f"{window_s!r} s must be a positive multiple of ts {ts_s} s",
                       param="window_s", value=window_s)
    ks = {}
    for h in horizons_s:
        k = int(round(h / ts_s))
        if k < 1 or abs(k * ts_s - h) > 1e-9 * h:
            raise BadInput(f"{h!r} s must be a positive multiple of ts {ts_s} s",
                           param="horizons_s", value=h)
        if any(len(u) <= win + k for u in us):
            raise BadInput(f"{h:g} s plus the {window_s:g}-s window is not shorter than a trial "
                           f"({min(len(u) for u in us)} samples)", param="horizons_s", value=h)
        ks[h] = k
    if weights is None:
        weights = 1.0 / pooled_centred_rms(ys)
    Ao, Co = A, C
    if drift_states:
        n = A.shape[0]
        Ao = np.zeros((n + p, n + p))
        Ao[:n, :n] = A
        Ao[:p, n:] = np.eye(p)
        Ao[n:, n:] = np.eye(p)
        Co = np.hstack([C, np.zeros((p, p))])
    gains = {h: mhe_gain(Ao, Co, win, k, weights) for h, k in ks.items()}
    accs = {h: _FitAccumulator(p) for h in ks}
    for u, y in zip(us, ys, strict=True):
        yf = subspace.simulate(A, B, C, D, u)
        yf = yf if output_map is None else output_map(yf)
        e = y - yf
        windows = sliding_window_view(e, win + 1, axis=0)  # (K - win, p, win + 1)
        flat = windows.transpose(0, 2, 1).reshape(windows.shape[0], -1)  # sample-major
        for h, k in ks.items():
            last = len(u) - k  # window ends t = win .. K-1-k
            corr = flat[: last - win] @ gains[h].T
            yhat = yf[win + k:] + corr
            accs[h].add(y[win + k:], yhat)
    return {h: a.result() for h, a in accs.items()}


# ---------------------------------------------------------------- 3. poles

def pole_report(A, integrator_states: Sequence[int] | None = None,
                tol: float = INTEGRATOR_TOL) -> dict:
    """Poles of ``A`` with their class and the spectral radius.

    Parameters
    ----------
    integrator_states : sequence of int, optional
        States that a structured model declares as its exact integrators. When given and the
        matrix has the structure exactly (those states receive nothing from the others and
        their own block is upper triangular with unit diagonal), their poles are reported as
        exactly 1 and the others are the eigenvalues of the remaining block: this avoids the
        rounding split (about sqrt(eps)) that eigenvalue solvers give to a Jordan block of an
        integrator chain (dpsi -> dy). Otherwise all poles come from ``eigvals(A)``.
    tol : float
        A pole within ``tol`` of 1 is an integrator.

    Returns
    -------
    dict
        ``poles`` (n,) complex, ``classes`` list of "integrator"/"stable"/"unstable",
        ``spectral_radius``, ``max_non_integrator`` (largest modulus of the others),
        ``integrators``, ``unstable`` (counts), ``structural`` (bool).
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    structural = False
    if integrator_states is not None:
        ints = np.asarray(sorted(set(int(i) for i in integrator_states)), dtype=int)
        if ints.size and (ints.min() < 0 or ints.max() >= n):
            raise BadInput(f"indices must be within 0..{n - 1}", param="integrator_states",
                           value=list(integrator_states))
        rest = np.setdiff1d(np.arange(n), ints)
        Aii = A[np.ix_(ints, ints)]
        if (np.all(A[np.ix_(ints, rest)] * 0 == 0) and np.all(A[np.ix_(rest, ints)] == 0)
                and np.all(np.diag(Aii) == 1.0) and np.all(np.tril(Aii, -1) == 0)):
            structural = True
            poles = np.concatenate([np.ones(ints.size, dtype=complex),
                                    np.linalg.eigvals(A[np.ix_(rest, rest)])
                                    if rest.size else np.zeros(0, complex)])
    if not structural:
        poles = np.linalg.eigvals(A).astype(complex)
    mod = np.abs(poles)
    is_int = np.abs(poles - 1.0) <= tol
    classes = ["integrator" if i else ("stable" if r < 1.0 else "unstable")
               for i, r in zip(is_int, mod, strict=True)]
    others = mod[~is_int]
    return {"poles": poles, "classes": classes, "spectral_radius": float(mod.max()),
            "max_non_integrator": float(others.max()) if others.size else 0.0,
            "integrators": int(is_int.sum()), "unstable": classes.count("unstable"),
            "structural": structural}


# ---------------------------------------------------------------- 4. held steps

def plant_step(plant, channel, amplitude: float | None, duration_s: float = 400.0,
               dt_s: float = 0.1) -> tuple[np.ndarray, np.ndarray | None]:
    """Deviations (K, 3) of the plant after a held step of one input, from rest, and the
    achieved input deviations (K, n_inputs) when the plant records them.

    Parameters
    ----------
    plant : lim.core.plant.Plant
    channel : str or dict
        The input stepped, or input name -> step for several inputs at once (``amplitude``
        then ``None``).
    amplitude : float
        Step from the operating point (input unit).
    """
    step = _step_dict(channel, amplitude)
    steps = int(round(duration_s / dt_s))
    cmd = np.tile(plant.operating_inputs(), (1, steps, 1)).astype(float)
    for name, amp in step.items():
        cmd[0, :, plant.input_index(name)] += amp
    out = simulate_commands(plant, cmd, dt_s)
    if out.status[0] != "ok":
        shown = ", ".join(f"{a:g} on {n}" for n, a in step.items())
        raise BadInput(f"the step of {shown} failed: {out.reason[0]}", param="plant")
    act = None if out.actuated is None else out.actuated[0] - plant.operating_inputs()
    return out.deviations[0], act


def _step_dict(channel, amplitude) -> dict[str, float]:
    """A step as input name -> amplitude (one input, or several given as a dict)."""
    return dict(channel) if isinstance(channel, dict) else {channel: float(amplitude)}


def held_step_response(model, plant, channel, amplitude: float | None, horizon_s: float,
                       dt_s: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """One held step of an input from rest: the plant's deviations and the model's outputs.

    The model is driven through its input map, decimated as identification data are: by the
    step's command (a command-driven model) or by the plant's achieved inputs when the map
    reads them (the ``actuated`` variant).

    Parameters
    ----------
    model : LimModel
    plant : lim.core.plant.Plant
    channel : str or dict
        The input stepped, or input name -> step for several inputs (``amplitude`` ``None``).
    amplitude : float or None
        Step from the operating point (input unit).
    horizon_s : float
        Length of the comparison [s] (a multiple of the model's ``ts_s``).
    dt_s : float
        Plant step [s].

    Returns
    -------
    plant_dev : ndarray, shape (K, p)
        The plant's output deviations at ``dt_s`` from 0 to ``horizon_s + ts_s``.
    model_y : ndarray, shape (horizon_s / ts_s + 1, p)
        The model's outputs at its ``ts_s`` from 0 to ``horizon_s``.
    """
    q = decimation_factor(dt_s, model.ts_s)
    k_model = int(round(horizon_s / model.ts_s)) + 1
    dev, act = plant_step(plant, channel, amplitude, horizon_s + model.ts_s, dt_s)
    n_fine = (k_model - 1) * q + 1
    du = np.zeros((n_fine, len(plant.inputs)))
    for name, amp in _step_dict(channel, amplitude).items():
        du[:, plant.input_index(name)] = amp
    ua = None if act is None else act[:n_fine]
    v = decimate_inputs(model.model_inputs(du, ua), q)[:k_model]
    return dev, model.simulate(v)


def held_steps(model, plant, channel: str, amplitudes: Sequence[float],
               outputs: Sequence[int], times_s: Sequence[float] = DEFAULT_STEP_TIMES_S,
               dt_s: float = 0.1) -> dict:
    """Held steps of one input: model (through its input map, decimated as the data are)
    against the plant, gain error in percent of the plant's deviation.

    Parameters
    ----------
    model : LimModel
    plant : lim.core.plant.Plant
    channel : str
        The input stepped.
    amplitudes : sequence of float
        Steps of the input (the channel's typical deviation, up and down).
    outputs : sequence of int
        Output columns compared (those the channel drives).
    times_s : sequence of float
        Times of comparison [s] (multiples of the model's ``ts_s``).

    Returns
    -------
    dict
        ``rows``: per (amplitude, output, time) ``plant``, ``model``,
        ``error_pct = 100 (model - plant) / |plant|``; ``max_abs_error_pct``:
        output name -> {time: worst over the amplitudes}.
    """
    horizon = max(times_s)
    rows = []
    for amp in amplitudes:
        dev, y = held_step_response(model, plant, channel, amp, horizon, dt_s)
        for o in outputs:
            for t in times_s:
                pv = float(dev[int(round(t / dt_s)), o])
                mv = float(y[int(round(t / model.ts_s)), o])
                err = 100.0 * (mv - pv) / abs(pv) if pv != 0 else None
                rows.append({"amplitude": amp, "output": model.output_names[o], "time_s": t,
                             "plant": pv, "model": mv, "error_pct": err})
    worst = {model.output_names[o]: {f"{t:g}": max((abs(r["error_pct"]) for r in rows
                                                    if r["output"] == model.output_names[o]
                                                    and r["time_s"] == t
                                                    and r["error_pct"] is not None),
                                                   default=None) for t in times_s}
             for o in outputs}
    return {"rows": rows, "max_abs_error_pct": worst}


COMBINED_STEP_TIMES_S = (200.0, 400.0)
"""Times of the combined held-step comparison [s]."""


def combined_step_set(info) -> list[dict[str, float]]:
    """The combined held steps of a plant: for each declared size, every sign combination of
    the inputs' steps together (``info.combined.step_sizes``; default each channel's typical
    step and half of it). The ship: dn 0.25 and 0.5 with ddelta 2.5 and 5 deg, 8 steps.

    Parameters
    ----------
    info : lim.core.plant.info.PlantInfo

    Returns
    -------
    list of dict
        Input name -> step from the operating point (input unit), one dict per step.
    """
    import itertools

    names = [i.name for i in info.inputs]
    declared = dict(info.combined.step_sizes) if info.combined else {}
    sizes = {n: tuple(declared.get(n) or (
        (0.5 * info.channels[n].step, info.channels[n].step) if n in info.channels else ()))
        for n in names}
    if any(not v for v in sizes.values()) or len({len(v) for v in sizes.values()}) != 1:
        return []
    steps = []
    for k in range(len(next(iter(sizes.values())))):
        for signs in itertools.product((1.0, -1.0), repeat=len(names)):
            steps.append({n: sg * sizes[n][k] for n, sg in zip(names, signs, strict=True)})
    return steps


def combined_held_steps(model, plant, steps: Sequence[dict[str, float]],
                        outputs: Sequence[int] | None = None,
                        times_s: Sequence[float] = COMBINED_STEP_TIMES_S,
                        dt_s: float = 0.1) -> dict:
    """Held steps of several inputs at once: model (through its input map, decimated as the
    data are) against the plant, error in percent of the plant's deviation.

    Parameters
    ----------
    model : LimModel
        A merged model (every plant input).
    plant : lim.core.plant.Plant
    steps : sequence of dict
        Input name -> step from the operating point (input unit); inputs left out are held.
    outputs : sequence of int, optional
        Output columns compared (default: those the model fits).
    times_s : sequence of float
        Times of comparison [s] (multiples of the model's ``ts_s``).

    Returns
    -------
    dict
        ``rows``: per (step, output, time) ``step`` (input -> amplitude), ``plant``,
        ``model``, ``error_pct = 100 (model - plant) / max |plant|`` (the largest plant
        deviation of that output and time over the steps of the same sizes: a sign
        combination where two effects cancel leaves the plant near 0); ``max_abs_error_pct``:
        output -> {time: worst over the steps}; ``steps``: the steps.
    """
    outputs = [j for j, e in enumerate(model.excited) if e] if outputs is None else outputs
    horizon = max(times_s)
    rows = []
    for step in steps:
        dev, y = held_step_response(model, plant, step, None, horizon, dt_s)
        for o in outputs:
            for t in times_s:
                rows.append({"step": dict(step), "output": model.output_names[o],
                             "time_s": t, "plant": float(dev[int(round(t / dt_s)), o]),
                             "model": float(y[int(round(t / model.ts_s)), o])})
    # effects that cancel (the speed a turn costs against the thrust added) leave the plant
    # near 0 in one sign combination: errors are in % of the output's largest deviation over
    # the steps of the same size, not of that one step's
    scale: dict = {}
    for r in rows:
        key = (_size(r["step"]), r["output"], r["time_s"])
        scale[key] = max(scale.get(key, 0.0), abs(r["plant"]))
    for r in rows:
        s = scale[(_size(r["step"]), r["output"], r["time_s"])]
        r["error_pct"] = 100.0 * (r["model"] - r["plant"]) / s if s > 0 else None
    return {"rows": rows, "steps": [dict(s) for s in steps],
            "max_abs_error_pct": _worst_rows(rows, [model.output_names[o] for o in outputs],
                                             times_s)}


def _size(step: dict) -> tuple:
    return tuple(sorted((k, abs(v)) for k, v in step.items()))


def _worst_rows(rows: list[dict], outputs: Sequence[str], times_s: Sequence[float]) -> dict:
    return {o: {f"{t:g}": max((abs(r["error_pct"]) for r in rows if r["output"] == o
                               and r["time_s"] == t and r["error_pct"] is not None),
                              default=None) for t in times_s} for o in outputs}


# ---------------------------------------------------------------- 5. compare (x0 estimated)

def compare_fit(A, B, C, D, us: Sequence[np.ndarray], ys: Sequence[np.ndarray],
                output_map=None) -> dict:
    """MATLAB ``compare`` fit with the initial state of each trial ESTIMATED (least squares).

    Shown only beside :func:`from_rest_fit`: a free initial state of slow modes can absorb
    drift the model does not explain.
    """
    A, B, C, D = _check_model(A, B, C, D)
    us, ys = _check_data(us, ys, B.shape[1], C.shape[0])
    acc = _FitAccumulator(C.shape[0])
    for u, y in zip(us, ys, strict=True):
        x0 = subspace.estimate_x0(A, B, C, D, u, y)
        yhat = subspace.simulate(A, B, C, D, u, x0)
        acc.add(y, yhat if output_map is None else output_map(yhat))
    return acc.result()


# ---------------------------------------------------------------- all of them

HORIZONS_S = (10.0, 30.0, 60.0)
"""Default k-step horizons [s]: the MPC's."""
WINDOW_S = 60.0
"""Default observer window [s]."""
STEP_TIMES_S = DEFAULT_STEP_TIMES_S
"""Default times of the held-step comparison [s] (a channel may declare its own)."""


def check_horizons(horizons_s: Sequence[float], ts_s: float, shortest_trial_s: float,
                   window_s: float = WINDOW_S) -> tuple[float, ...]:
    """Horizons as given, refused unless positive multiples of ``ts_s`` that, with the
    observer window, fit within the shortest trial (``param`` ``horizons_s``)."""
    out = []
    for h in horizons_s:
        h = float(h)
        k = int(round(h / ts_s)) if np.isfinite(h) else 0
        if k < 1 or abs(k * ts_s - h) > 1e-9 * max(h, 1.0):
            raise BadInput(f"{h!r} s must be a positive multiple of the sample time "
                           f"{ts_s:g} s", param="horizons_s", value=h)
        if h + window_s >= shortest_trial_s:
            raise BadInput(f"{h:g} s plus the {window_s:g}-s observer window exceeds the "
                           f"shortest trial ({shortest_trial_s:g} s)", param="horizons_s",
                           value=h)
        out.append(h)
    if not out:
        raise BadInput("give at least one", param="horizons_s")
    return tuple(out)


def _named(values, model, keep=None) -> dict:
    """Per-output values as {output: value}, ``None`` for outputs the model does not fit."""
    keep = model.excited if keep is None else keep
    return {o: (round(float(v), 4) if e and np.isfinite(v) else None)
            for o, v, e in zip(model.output_names, np.asarray(values, dtype=float), keep,
                               strict=True)}


def _fit_doc(result: dict, model, trials: Sequence) -> dict:
    """A fit's pooled and worst figures per output, and the worst trial beside: its store
    id (``worst_trial``, what a user looks up) and its content key (``worst_trial_key``, the
    same in every store of the same trials)."""
    rows = [i if i is not None and e else None
            for i, e in zip(result["worst_index"], model.excited, strict=True)]
    return {"pooled": _named(result["pooled"], model), "worst": _named(result["worst"], model),
            "worst_trial": {o: None if i is None else trials[i].trial_id
                            for o, i in zip(model.output_names, rows, strict=True)},
            "worst_trial_key": {o: None if i is None else trials[i].key
                                for o, i in zip(model.output_names, rows, strict=True)}}


def check_model(model, trials: Sequence, dt_s: float, plant=None, channels=None,
                horizons_s: Sequence[float] = HORIZONS_S, window_s: float = WINDOW_S,
                step_times_s: Sequence[float] | None = None) -> dict:
    """Every check of a model, as the MPC will use it (module docstring), on ``trials``.

    Parameters
    ----------
    model : LimModel
    trials : sequence of lim.core.ident.identification.ChannelTrial
        At their simulation step ``dt_s``, with every plant input's deviations.
    plant : lim.core.plant.Plant, optional
        For the held steps against the plant (left out, and said so, without it).
    channels : dict, optional
        Channel -> its :class:`~lim.core.plant.info.ChannelInfo` (step size) for the held
        steps; default the model's own channel, or every channel of ``plant``.
    horizons_s, window_s, step_times_s
        k-step horizons and observer window [s]; times of the held-step comparison [s]
        (default: each channel's declared ``step_times_s``).

    Returns
    -------
    dict
        ``trials``, ``trial_ids`` and ``trial_keys`` (in content-key order, the order they
        are checked in), ``from_rest`` / ``kstep`` [horizon] / ``compare_x0_estimated``
        each ``{"pooled": {output: %}, "worst": {output: %}, "worst_trial": {output: trial
        id}}``, ``poles``, ``steps``, ``combined_steps`` (a merged model of a plant with
        several inputs),
        ``warnings`` (an unstable pole, an output whose check could not run, ...).
        Trials that do not start at rest are simulated from their estimated initial state
        (``from_rest_x0_estimated`` counts them).

    Examples
    --------
    A channel model checked from rest on the trials held out from its estimation:

    >>> from lim.core import (ChannelTrial, TrialSpec, check_model, identify_channel_model,
    ...                       load_plant, simulate_trials)
    >>> ship = load_plant(None)
    >>> specs = [TrialSpec.single("delta", 2.0, 2.0, seed, 200.0) for seed in range(12)]
    >>> trials = [ChannelTrial(k, r.du, r.dy, r.ua)
    ...           for k, r in enumerate(simulate_trials(ship, specs))]
    >>> model = identify_channel_model(trials, ship.info(), "delta")
    >>> held = [trials[k] for k in model.identification["holdout_ids"]]
    >>> checks = check_model(model, held, dt_s=0.1)
    >>> pooled = checks["from_rest"]["pooled"]   # [%]; dx: not excited by the pods' angle
    >>> pooled["dx"] is None, pooled["dy"] > 95, pooled["dpsi"] > 95
    (True, True, True)
    >>> checks["poles"]["integrators"], checks["poles"]["stable"]
    (2, True)
    """
    if not trials:
        raise BadInput("model checks need at least one trial", param="trials")
    trials = content_order(trials)  # pooled sums: the same whatever order they were stored
    imap = model.input_map
    if imap is None:

        imap = InputMap.identity([n.removeprefix("d") for n in model.input_names],
                                 [0.0] * len(model.input_names))
    vs, ys = model_data(trials, imap, dt_s, model.ts_s)
    A, B, C, D = model.A, model.B, model.C, model.D
    warnings: list[str] = []
    acc = _FitAccumulator(C.shape[0])
    moving = 0
    # a merged model's turn loss, added to its linear part's outputs in every fit
    turn = model.with_turn_loss if getattr(model, "turn_geometry", None) else None
    for t, v, y in zip(trials, vs, ys, strict=True):
        x0 = None
        if not getattr(t, "at_rest", True):
            x0 = subspace.estimate_x0(A, B, C, D, v, y)
            moving += 1
        yhat = subspace.simulate(A, B, C, D, v, x0)
        acc.add(y, yhat if turn is None else turn(yhat))
    rest = acc.result()
    doc = {"trials": len(trials), "trial_ids": [t.trial_id for t in trials],
           "trial_keys": [t.key for t in trials],
           "from_rest": _fit_doc(rest, model, trials),
           "from_rest_x0_estimated": moving, "inputs": imap.inputs_are}
    if imap.uses_actuated:
        doc["from_rest_fed_commands"] = _fed_commands(model, imap, trials, dt_s, warnings)
    shortest = min(len(y) for y in ys) * model.ts_s
    try:
        hs = check_horizons(horizons_s, model.ts_s, shortest, window_s)
        ks = kstep_fit(A, B, C, D, vs, ys, hs, window_s, model.ts_s, output_map=turn)
        doc["kstep"] = {f"{h:g}": _fit_doc(r, model, trials) for h, r in ks.items()}
        doc["kstep_observer"] = (f"moving-horizon least squares over the preceding "
                                 f"{window_s:g} s (no process noise)")
    except BadInput as exc:
        doc["kstep"] = {}
        warnings.append(f"k-step checks not run: {exc}")
    cmp_ = compare_fit(A, B, C, D, vs, ys, output_map=turn)
    doc["compare_x0_estimated"] = {**_fit_doc(cmp_, model, trials),
                                   "label": "MATLAB compare, initial state estimated per "
                                            "trial (never quoted alone)"}
    poles = pole_report(A, model.integrator_states or None)
    doc["poles"] = {"stable": not poles["unstable"],
                    "spectral_radius": poles["spectral_radius"],
                    "max_non_integrator": poles["max_non_integrator"],
                    "integrators": poles["integrators"], "unstable": poles["unstable"],
                    "structural": poles["structural"],
                    "poles": [[float(z.real), float(z.imag)] for z in poles["poles"]],
                    "classes": poles["classes"]}
    if poles["unstable"]:
        warnings.append(f"{poles['unstable']} unstable pole(s): spectral radius "
                        f"{poles['spectral_radius']:.4f} (a growing mode, not an integrator)")
    doc["steps"] = _steps(model, plant, channels, step_times_s, dt_s, warnings)
    if model.channel is None and channels is None and plant is not None \
            and len(plant.inputs) > 1:  # a merged model on every channel: combined steps too
        doc["combined_steps"] = _combined_steps(model, plant, dt_s, warnings)
    doc["warnings"] = warnings
    return doc


def _fed_commands(model, imap: InputMap, trials, dt_s, warnings) -> dict:
    """From-rest fit of a model fed the achieved input when the commands stand in for it,
    as an MPC would feed it; a warning says so."""
    commanded = replace(imap, terms=tuple(replace(t, source="command") for t in imap.terms))
    vs, ys = model_data(trials, commanded, dt_s, model.ts_s)
    fit = from_rest_fit(model.A, model.B, model.C, model.D, vs, ys)
    pooled = _named(fit["pooled"], model)
    shown = ", ".join(f"{o} {v:.1f} %" for o, v in pooled.items() if v is not None)
    warnings.append(f"the model is fed the achieved actuator positions ('actuated'): an MPC "
                    f"sends commands, and fed them it fits from rest {shown}")
    return {"pooled": pooled, "worst": _named(fit["worst"], model)}


def _steps(model, plant, channels, times_s, dt_s, warnings) -> dict:
    if plant is None:
        warnings.append("held steps not run: the plant cannot be loaded (measured trials, or "
                        "a plant whose reference is unknown)")
        return {}
    info = plant.info()
    if channels is None:
        channels = ({model.channel: info.channel(model.channel)} if model.channel
                    else dict(info.channels))
    out = {}
    for ch, cinfo in channels.items():
        outputs = step_outputs(model, ch, cinfo)
        if not outputs:
            continue
        try:
            res = held_steps(model, plant, ch, (cinfo.step, -cinfo.step), outputs,
                             cinfo.step_times_s if times_s is None else times_s, dt_s)
        except BadInput as exc:
            warnings.append(f"held steps of {ch} not run: {exc}")
            continue
        out[ch] = {"amplitude": cinfo.step, "max_abs_error_pct": res["max_abs_error_pct"],
                   "rows": res["rows"]}
    return out


def _combined_steps(model, plant, dt_s, warnings) -> dict:
    """The plant's combined held steps (:func:`combined_step_set`) of a merged model."""
    steps = combined_step_set(plant.info())
    if not steps:
        return {}
    try:
        res = combined_held_steps(model, plant, steps, dt_s=dt_s)
    except BadInput as exc:
        warnings.append(f"combined held steps not run: {exc}")
        return {}
    return {"steps": res["steps"], "max_abs_error_pct": res["max_abs_error_pct"],
            "rows": res["rows"]}


def step_outputs(model, channel: str, cinfo, merged_driven: bool = True) -> list[int]:
    """Indices of the outputs a held step of ``channel`` is compared on.

    Parameters
    ----------
    model : LimModel
    channel : str
    cinfo : lim.core.plant.info.ChannelInfo
        The channel's declaration (its ``not_excited`` outputs are left out).
    merged_driven : bool
        For a merged model, keep only the outputs that channel drives (its identification's
        excited outputs).

    Returns
    -------
    list of int
        Output indices the model excites, in the model's order.
    """
    outputs = [j for j, o in enumerate(model.output_names)
               if model.excited[j] and o not in cinfo.not_excited]
    if merged_driven and model.channel is None:
        driven = _driven(model, channel)
        outputs = [j for j in outputs if model.output_names[j] in driven]
    return outputs


def _driven(model, channel: str) -> set:
    """Outputs a merged model's channel drives (its identification's excited outputs)."""
    info = (model.provenance.get("channels") or {}).get(channel) or {}
    excited = info.get("excited")
    if excited is None:
        return set(model.output_names)
    return {o for o, e in zip(model.output_names, excited, strict=True) if e}


def headline(checks: dict) -> dict:
    """The few numbers shown first: from-rest pooled fit, the longest horizon's k-step fit,
    the largest non-integrator pole, the worst held-step error."""
    ks = checks.get("kstep") or {}
    longest = max(ks, key=float) if ks else None
    steps = [v for ch in (checks.get("steps") or {}).values()
             for per in ch["max_abs_error_pct"].values() for v in per.values()
             if v is not None and np.isfinite(v)]
    combined = [v for per in ((checks.get("combined_steps") or {}).get("max_abs_error_pct")
                              or {}).values() for v in per.values()
                if v is not None and np.isfinite(v)]
    return {"from_rest": checks.get("from_rest", {}).get("pooled", {}),
            "worst_combined_step_error_pct": max(combined) if combined else None,
            "kstep_horizon_s": None if longest is None else float(longest),
            "kstep": ks[longest]["pooled"] if longest else {},
            "max_non_integrator_pole": (checks.get("poles") or {}).get("max_non_integrator"),
            "unstable_poles": (checks.get("poles") or {}).get("unstable"),
            "worst_step_error_pct": max(steps) if steps else None}
