"""A model against data, as an analyst looks at it: simulated and predicted outputs, residuals
and their correlations (MATLAB's ``resid``), the frequency response.

Everything is arrays in, arrays out, at the model's sample time (the trials are mapped through
the model's input map and decimated as identification does, :func:`lim.core.ident.identification.
model_data`).

- :func:`trial_prediction`: for one trial the measured outputs, the simulation from rest (or
  from the estimated initial state for a trial that does not start at rest) and the
  k-step-ahead prediction with the moving-horizon observer of the model checks
  (:func:`lim.core.ident.checks.mhe_gain`), with their residuals and fits.
- :func:`residual_correlation`: the normalised autocorrelation of each output's residual and
  its cross-correlation with each model input, lags ``-L..L``, with the confidence band of
  white, independent residuals ``z / sqrt(N)`` (99 %: ``z = 2.576``, as ``resid``);
  :func:`residual_analysis` applies it to the residual of the simulation or of the k-step
  prediction.
- :func:`frequency_magnitude`: the magnitude [dB] of each input-output pair's frequency
  response up to the Nyquist frequency (python-control).
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtri

from lim.core.base.errors import BadInput
from lim.core.ident import subspace
from lim.core.ident.checks import mhe_gain, pooled_centred_rms
from lim.core.ident.data import model_data
from lim.core.ident.input_map import InputMap


def _map_of(model) -> InputMap:
    if model.input_map is not None:
        return model.input_map
    names = [n[1:] if n.startswith("d") and len(n) > 1 else n for n in model.input_names]
    return InputMap.identity(names, [0.0] * len(names))


def _fit(y: np.ndarray, yhat: np.ndarray) -> np.ndarray:
    """MATLAB ``compare``'s fit per output [%] over the finite rows."""
    ok = np.all(np.isfinite(yhat), axis=1)
    y, yhat = y[ok], yhat[ok]
    den = np.linalg.norm(y - y.mean(axis=0), axis=0)
    num = np.linalg.norm(y - yhat, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, 100.0 * (1.0 - num / den), np.nan)


def trial_prediction(model, trial, dt_s: float, horizon_s: float = 60.0,
                     window_s: float = 60.0) -> dict:
    """The model against one trial.

    Parameters
    ----------
    model : LimModel
    trial : ChannelTrial
        At the simulation step ``dt_s``; its ``at_rest`` flag decides between the simulation
        from rest and from the estimated initial state.
    horizon_s, window_s : float
        k-step horizon and observer window [s], multiples of the model's sample time.

    Returns
    -------
    dict
        ``t_s`` (K,), ``measured``, ``simulated``, ``predicted`` (K, p; the prediction NaN
        where no window precedes it), ``residual`` (measured - simulated),
        ``residual_predicted`` (measured - predicted, NaN as the prediction), ``inputs`` (K, m:
        the model inputs), ``fit_simulated`` and ``fit_predicted`` (p,) [%], ``x0_estimated``
        (bool), ``horizon_s``, ``output_names``, ``input_names``, ``excited`` (p,).

    Raises
    ------
    BadInput
        A horizon or window that is not a multiple of the sample time or does not fit in the
        trial.
    """
    ts = model.ts_s
    k, win = int(round(horizon_s / ts)), int(round(window_s / ts))
    if k < 1 or abs(k * ts - horizon_s) > 1e-9 * horizon_s:
        raise BadInput(f"{horizon_s!r} s must be a positive multiple of {ts:g} s",
                       param="horizon_s", value=horizon_s)
    if win < 1 or abs(win * ts - window_s) > 1e-9 * window_s:
        raise BadInput(f"{window_s!r} s must be a positive multiple of {ts:g} s",
                       param="window_s", value=window_s)
    (v,), (y,) = model_data([trial], _map_of(model), dt_s, ts)
    if len(y) <= win + k:
        raise BadInput(f"{horizon_s:g} s plus the {window_s:g}-s window do not fit in trial "
                       f"{trial.trial_id} ({(len(y) - 1) * ts:g} s)", param="horizon_s",
                       value=horizon_s)
    A, B, C, D = model.A, model.B, model.C, model.D
    x0 = None if getattr(trial, "at_rest", True) else subspace.estimate_x0(A, B, C, D, v, y)
    sim = subspace.simulate(A, B, C, D, v, x0)
    forced = subspace.simulate(A, B, C, D, v)
    excited = np.asarray(model.excited, dtype=bool)
    weights = np.where(excited, 1.0 / np.maximum(pooled_centred_rms([y]), 1e-12), 0.0)
    gain = mhe_gain(A, C, win, k, weights)
    e = y - forced
    pred = np.full_like(y, np.nan)
    for t in range(win, len(y) - k):
        pred[t + k] = forced[t + k] + gain @ e[t - win:t + 1].reshape(-1)
    return {"t_s": np.arange(len(y)) * ts, "measured": y, "simulated": sim, "predicted": pred,
            "residual": y - sim, "residual_predicted": y - pred, "inputs": v,
            "fit_simulated": _fit(y, sim), "fit_predicted": _fit(y, pred),
            "x0_estimated": x0 is not None, "horizon_s": float(horizon_s),
            "output_names": tuple(model.output_names),
            "input_names": tuple(model.input_names), "excited": excited}


def residual_correlation(residual: np.ndarray, inputs: np.ndarray, max_lag: int = 25,
                         confidence: float = 0.99) -> dict:
    """Residual analysis as MATLAB's ``resid``.

    Parameters
    ----------
    residual : ndarray, shape (K, p)
    inputs : ndarray, shape (K, m)
    max_lag : int
        Lags ``0..L`` for the autocorrelation and ``-L..L`` for the cross-correlation.
    confidence : float
        Of the band ``z / sqrt(K)`` around 0 (white residuals, independent of the inputs).

    Returns
    -------
    dict
        ``lags`` (2L + 1,), ``auto`` (p, L + 1: lag 0 is 1), ``cross`` (m, p, 2L + 1:
        ``cross[i, j, L + l]`` correlates input ``i`` at ``t`` with residual ``j`` at
        ``t + l``; positive lags: the residual follows the input), ``band``, and the share of
        lags outside it (``auto_outside`` per output without lag 0, ``cross_outside`` per
        pair).
    """
    e = np.asarray(residual, dtype=float)
    u = np.asarray(inputs, dtype=float)
    if e.ndim != 2 or u.ndim != 2 or e.shape[0] != u.shape[0]:
        raise BadInput(f"residual and inputs must be (K, p) and (K, m), got {e.shape}, "
                       f"{u.shape}", param="residual")
    K = e.shape[0]
    if int(max_lag) != max_lag or not 1 <= max_lag < K // 2:
        raise BadInput(f"must be a whole number from 1 to {K // 2 - 1}, got {max_lag!r}",
                       param="max_lag", value=max_lag)
    if not 0 < confidence < 1:
        raise BadInput(f"must be within (0, 1), got {confidence!r}", param="confidence",
                       value=confidence)
    e = e - e.mean(axis=0)
    u = u - u.mean(axis=0)
    se = np.sqrt(np.sum(e * e, axis=0))
    su = np.sqrt(np.sum(u * u, axis=0))
    L = int(max_lag)
    auto = np.full((e.shape[1], L + 1), np.nan)
    for j in range(e.shape[1]):
        if se[j] > 0:
            auto[j] = [np.dot(e[:K - lag, j], e[lag:, j]) / se[j] ** 2 for lag in range(L + 1)]
    lags = np.arange(-L, L + 1)
    cross = np.full((u.shape[1], e.shape[1], lags.size), np.nan)
    for i in range(u.shape[1]):
        for j in range(e.shape[1]):
            if su[i] > 0 and se[j] > 0:
                for n, lag in enumerate(lags):
                    a, b = (u[:K - lag, i], e[lag:, j]) if lag >= 0 else (u[-lag:, i],
                                                                          e[:K + lag, j])
                    cross[i, j, n] = np.dot(a, b) / (su[i] * se[j])
    band = float(ndtri(0.5 + confidence / 2) / np.sqrt(K))
    with np.errstate(invalid="ignore"):
        auto_out = np.mean(np.abs(auto[:, 1:]) > band, axis=1)
        cross_out = np.mean(np.abs(cross) > band, axis=2)
    return {"lags": lags, "auto": auto, "cross": cross, "band": band, "confidence": confidence,
            "auto_outside": auto_out, "cross_outside": cross_out}


RESIDUALS = ("simulated", "predicted")
"""The residuals :func:`residual_analysis` analyses: of the simulation (from rest, or from
the estimated initial state) or of the k-step-ahead prediction."""


def residual_analysis(prediction: dict, residuals: str = "simulated", max_lag: int = 25,
                      confidence: float = 0.99) -> dict:
    """MATLAB ``resid``'s analysis (:func:`residual_correlation`) of one of the residuals
    of :func:`trial_prediction`.

    Parameters
    ----------
    prediction : dict
        :func:`trial_prediction`'s result.
    residuals : {"simulated", "predicted"}
        ``simulated``: measured - the simulation from rest (or from the estimated initial
        state), every sample; ``predicted``: measured - the k-step-ahead prediction, over the
        samples the prediction covers (after the observer's window and the horizon). A
        k-step-ahead residual of even an exact model is a sum of k steps of disturbance, so
        its autocorrelation is expected outside the band up to lag k - 1; its
        cross-correlation with the input is what shows a missed input dynamic.
    max_lag : int
        At most this many lags; fewer when the samples analysed are few (below half of them).

    Returns
    -------
    dict
        :func:`residual_correlation`'s keys, and ``residuals``, ``samples`` (how many were
        analysed), ``start_s`` (the time of the first), ``horizon_s``.

    Raises
    ------
    BadInput
        An unknown ``residuals``, or fewer than four samples to analyse.
    """
    if residuals not in RESIDUALS:
        raise BadInput(f"expected one of {', '.join(RESIDUALS)}, got {residuals!r}",
                       param="residuals", value=residuals)
    y = np.asarray(prediction["measured"], dtype=float)
    yhat = np.asarray(prediction[residuals], dtype=float)
    rows = np.all(np.isfinite(yhat), axis=1)
    e, u = (y - yhat)[rows], np.asarray(prediction["inputs"], dtype=float)[rows]
    lags = min(int(max_lag), e.shape[0] // 2 - 1)
    if lags < 1:
        raise BadInput(f"{e.shape[0]} samples of the {residuals} residual, too few to "
                       "analyse", param="residuals", value=residuals)
    out = residual_correlation(e, u, max_lag=lags, confidence=confidence)
    t = np.asarray(prediction["t_s"], dtype=float)[rows]
    out.update(residuals=residuals, samples=int(e.shape[0]), start_s=float(t[0]),
               horizon_s=prediction.get("horizon_s"))
    return out


def frequency_magnitude(model, n_points: int = 200, low_rad_s: float = 1e-3) -> dict:
    """Magnitude [dB] of each input-output pair's frequency response, from ``low_rad_s`` to
    the Nyquist frequency ``pi / ts`` (log-spaced; python-control).

    Returns
    -------
    dict
        ``omega_rad_s`` (F,), ``magnitude_db`` (p, m, F), ``output_names``, ``input_names``.
    """
    if int(n_points) != n_points or n_points < 2:
        raise BadInput(f"must be a whole number >= 2, got {n_points!r}", param="n_points",
                       value=n_points)
    nyquist = np.pi / model.ts_s
    if not 0 < low_rad_s < nyquist:
        raise BadInput(f"must be within (0, {nyquist:g}), got {low_rad_s!r}",
                       param="low_rad_s", value=low_rad_s)
    omega = np.geomspace(low_rad_s, nyquist, int(n_points))
    mag = np.asarray(model.to_ss().frequency_response(omega).magnitude, dtype=float)
    mag = mag.reshape(model.C.shape[0], model.B.shape[1], omega.size)
    with np.errstate(divide="ignore"):
        db = 20.0 * np.log10(mag)
    return {"omega_rad_s": omega, "magnitude_db": db, "output_names": tuple(model.output_names),
            "input_names": tuple(model.input_names)}
