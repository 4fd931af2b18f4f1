"""A model against data: simulation, k-step prediction, residual correlations, frequency."""

import dataclasses

import numpy as np
import pytest
from test_identification import DT, PLANT, SURGE, channel_trials

from lim.core.base.errors import BadInput
from lim.core.ident.analysis import (
    frequency_magnitude,
    residual_analysis,
    residual_correlation,
    trial_prediction,
)
from lim.core.ident.identification import identify_channel_model
from lim.core.ident.model import LimModel


@pytest.fixture(scope="module")
def surge():
    trials = channel_trials(SURGE, n_trials=12, period_s=15)
    return identify_channel_model(trials, PLANT, "n", dt_s=DT, input_map="identity"), trials


def test_a_good_model_follows_a_held_out_trial_from_rest_and_ahead(surge):
    model, trials = surge
    held = next(t for t in trials if t.trial_id in model.identification["holdout_ids"])
    p = trial_prediction(model, held, DT, horizon_s=30.0, window_s=60.0)
    assert p["measured"].shape == p["simulated"].shape == p["predicted"].shape
    assert np.all(np.isnan(p["predicted"][:90])) and np.all(np.isfinite(p["predicted"][91:]))
    assert p["fit_simulated"][0] > 99 and p["fit_predicted"][0] > 99 and not p["x0_estimated"]
    assert np.allclose(p["residual"], p["measured"] - p["simulated"])
    with pytest.raises(BadInput, match="horizon_s"):
        trial_prediction(model, held, DT, horizon_s=2.5)
    with pytest.raises(BadInput, match="do not fit"):
        trial_prediction(model, held, DT, horizon_s=1000.0)


def test_white_residuals_stay_in_the_band_and_a_missed_dynamic_does_not():
    rng = np.random.default_rng(5)
    u = rng.standard_normal((2000, 1))
    white = rng.standard_normal((2000, 1))
    r = residual_correlation(white, u, max_lag=20)
    assert r["band"] == pytest.approx(2.576 / np.sqrt(2000), rel=1e-3)
    assert r["auto"][0, 0] == pytest.approx(1.0)
    assert r["auto_outside"][0] <= 0.1 and r["cross_outside"][0, 0] <= 0.1
    missed = np.convolve(u[:, 0], 0.8 ** np.arange(10))[:2000, None] + 0.1 * white
    r = residual_correlation(missed, u, max_lag=20)
    L = 20
    assert r["cross"][0, 0, L + 1] > r["band"] and abs(r["cross"][0, 0, L - 5]) < r["band"]
    assert r["auto_outside"][0] > 0.2   # a coloured residual: a dynamic the model misses
    with pytest.raises(BadInput, match="max_lag"):
        residual_correlation(white, u, max_lag=5000)


def test_resid_of_the_k_step_residual_covers_the_predicted_samples_only(surge):
    model, trials = surge
    held = next(t for t in trials if t.trial_id in model.identification["holdout_ids"])
    p = trial_prediction(model, held, DT, horizon_s=10.0, window_s=60.0)
    rest = residual_analysis(p, "simulated")
    assert rest["samples"] == 301 and rest["start_s"] == 0.0 and rest["horizon_s"] == 10.0
    np.testing.assert_array_equal(rest["auto"], residual_correlation(p["residual"], p["inputs"],
                                                                     max_lag=25)["auto"])
    ahead = residual_analysis(p, "predicted")
    assert ahead["residuals"] == "predicted"
    assert ahead["samples"] == 301 - 70 and ahead["start_s"] == 70.0  # after window + horizon
    assert ahead["band"] == pytest.approx(2.5758 / np.sqrt(231), rel=1e-4)
    tail = residual_correlation(p["residual_predicted"][70:], p["inputs"][70:], max_lag=25)
    np.testing.assert_array_equal(ahead["cross"], tail["cross"])
    with pytest.raises(BadInput, match="residuals: expected one of simulated, predicted"):
        residual_analysis(p, "k-step")


def test_a_drifting_disturbance_colours_the_residual_from_rest_not_the_k_step_one(surge):
    """A random walk on dx the model cannot know: from rest, the residual is the walk
    (correlated at every lag); 10 s ahead, the observer takes it in, and what is left is
    correlated over about the horizon only."""
    model, trials = surge
    held = next(t for t in trials if t.trial_id in model.identification["holdout_ids"])
    dy = held.dy.copy()
    dy[:, 0] += np.cumsum(np.random.default_rng(3).normal(0.0, 0.01, len(dy)))
    p = trial_prediction(model, dataclasses.replace(held, dy=dy), DT, horizon_s=10.0)
    rest, ahead = residual_analysis(p, "simulated"), residual_analysis(p, "predicted")
    assert rest["auto_outside"][0] == 1.0 and rest["auto"][0, 25] > 0.5
    assert ahead["auto"][0, 1] > ahead["band"]  # the horizon's own correlation
    assert abs(ahead["auto"][0, 20]) < ahead["band"] and ahead["auto_outside"][0] < 0.9


def test_an_integrator_falls_at_20_db_per_decade():
    m = LimModel(A=np.array([[1.0]]), B=np.array([[1.0]]), C=np.array([[1.0]]),
                 D=np.zeros((1, 1)), ts_s=1.0)
    f = frequency_magnitude(m, n_points=50, low_rad_s=1e-3)
    assert f["magnitude_db"].shape == (1, 1, 50) and f["omega_rad_s"][-1] == pytest.approx(np.pi)
    slope = np.diff(f["magnitude_db"][0, 0, :2]) / np.diff(np.log10(f["omega_rad_s"][:2]))
    assert slope[0] == pytest.approx(-20.0, abs=0.1)
