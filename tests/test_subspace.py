"""Multi-trial subspace identification on known systems with integrators."""

import numpy as np
import pytest
from synthetic import ShipLikeSystem, simulate_trials

from lim.core.base.errors import BadInput
from lim.core.ident import subspace

# One input drives speed and yaw: states [du, dx, r, dpsi, dy]. With one input only one
# Jordan block per eigenvalue is reachable, so the minimal order is 4: eigenvalues
# exp(-1/40), exp(-1/12) and a double integrator at 1.
SYSTEM = ShipLikeSystem()
A, B, C = SYSTEM.discrete(1.0)
TRUE_EIG = np.sort(np.array([np.exp(-1 / 40), np.exp(-1 / 12), 1.0, 1.0]))


def markov(a, b, c, k=40):
    return np.array([c @ np.linalg.matrix_power(a, i) @ b for i in range(k)])


def trials(n_trials=10, n_samples=400, noise=0.0, seed=1):
    return simulate_trials(A, B, C, n_trials, n_samples, period_samples=10, std=1.0, seed=seed,
                           noise_std=noise)


@pytest.mark.parametrize("method", subspace.METHODS)
def test_noise_free_recovers_eigenvalues_and_markov_parameters(method):
    us, ys = trials()
    r = subspace.identify(us, ys, method=method)
    assert r.order == 4, r.order_reason
    eig = np.sort(np.linalg.eigvals(r.A).real)
    np.testing.assert_allclose(eig, TRUE_EIG, atol=1e-6)
    true = markov(A, B, C)
    np.testing.assert_allclose(markov(r.A, r.B, r.C), true, atol=1e-8 * np.abs(true).max())
    assert np.all(r.D == 0)


def test_noisy_ten_trials_automatic_order_and_tolerance():
    us, ys = trials(noise=0.01)
    r = subspace.identify(us, ys)
    assert r.order == 4, r.order_reason
    assert "gap rule" in r.order_reason
    eig = np.sort(np.linalg.eigvals(r.A).real)
    np.testing.assert_allclose(eig, TRUE_EIG, atol=2e-3)
    # integrators are kept: nothing pulls them inside the unit circle
    assert np.sum(np.abs(np.linalg.eigvals(r.A) - 1) < 2e-3) == 2
    true = markov(A, B, C)
    np.testing.assert_allclose(markov(r.A, r.B, r.C), true, atol=0.02 * np.abs(true).max())
    assert r.singular_values.shape == (r.horizon * 3,)
    assert np.all(np.diff(r.singular_values) <= 0)


def test_manual_order_override():
    us, ys = trials(noise=0.01)
    r = subspace.identify(us, ys, order=6)
    assert r.order == 6 and r.A.shape == (6, 6) and r.C.shape == (3, 6)
    assert r.order_reason.startswith("manual")


def test_floor_rule_counts_modes_above_white_noise():
    sv = np.array([400.0, 100.0, 20.0, 3.0, 0.011, 0.010, 0.010, 0.009, 0.009, 0.008])
    n, reason = subspace.select_order(sv, 9, rule="floor", snr=20)
    assert n == 4 and "floor rule" in reason
    n, reason = subspace.select_order(sv, 9, rule="gap")
    assert n == 4 and "2.44 decades" in reason


def test_each_trial_gets_its_own_initial_state():
    rng = np.random.default_rng(7)
    us, ys = [], []
    for _ in range(5):  # trials that do not start at rest: boundaries must never be mixed
        u = np.repeat(rng.normal(size=40), 10)[:, None]
        x = rng.normal(size=5) * [0.1, 2.0, 0.1, 1.0, 3.0]
        y = []
        for k in range(400):
            y.append(C @ x)
            x = A @ x + B @ u[k]
        us.append(u)
        ys.append(np.array(y))
    r = subspace.identify(us, ys)
    for i, (u, y) in enumerate(zip(us, ys, strict=True)):
        yhat = subspace.simulate(r.A, r.B, r.C, r.D, u, r.x0[i])
        np.testing.assert_allclose(yhat, y, atol=1e-6 * np.abs(y).max())


def test_gram_and_qr_factorisations_agree():
    us, ys = trials(noise=0.01, n_trials=4)
    g = subspace.identify(us, ys, factorisation="gram")
    q = subspace.identify(us, ys, factorisation="qr")
    np.testing.assert_allclose(g.singular_values, q.singular_values, rtol=1e-7)
    np.testing.assert_allclose(markov(g.A, g.B, g.C), markov(q.A, q.B, q.C), atol=1e-9)


def test_same_data_same_model_bit_for_bit():
    us, ys = trials(noise=0.01, n_trials=3)
    a = subspace.identify(us, ys)
    b = subspace.identify(us, ys)
    assert np.array_equal(a.A, b.A) and np.array_equal(a.B, b.B) and np.array_equal(a.C, b.C)


def test_refinement_never_raises_the_simulation_error():
    us, ys = trials(noise=0.02, n_trials=3, n_samples=200)
    r = subspace.identify(us, ys, horizon=5)
    rr = subspace.refine_model(r, us, ys, max_nfev=40)
    assert rr.refined and rr.cost <= r.cost


def test_feedthrough_estimates_d():
    us, ys = trials(n_trials=3)
    d_true = np.array([[0.5], [0.0], [-0.2]])
    ys = [y + u @ d_true.T for u, y in zip(us, ys, strict=True)]
    r = subspace.identify(us, ys, order=4, feedthrough=True)
    np.testing.assert_allclose(r.D, d_true, atol=1e-8)


def test_fit_percent_is_matlab_compare():
    y = np.column_stack([np.sin(np.linspace(0, 6, 50)), np.linspace(0, 1, 50)])
    np.testing.assert_allclose(subspace.fit_percent(y, y), [100, 100])
    np.testing.assert_allclose(subspace.fit_percent(y, np.tile(y.mean(0), (50, 1))), [0, 0],
                               atol=1e-12)
    assert np.isnan(subspace.fit_percent(np.ones((5, 1)), np.ones((5, 1)))[0])


def test_order_above_maximum_names_the_limit():
    us, ys = trials(n_trials=2)
    with pytest.raises(BadInput, match="above the maximum 12 for horizon 5"):
        subspace.identify(us, ys, order=13, horizon=5)


def test_too_little_data_names_the_columns_needed():
    us, ys = trials(n_trials=1, n_samples=60)
    with pytest.raises(BadInput, match=r"41 Hankel columns .* at least 80"):
        subspace.identify(us, ys, horizon=10)


def test_nan_names_trial_and_sample():
    us, ys = trials(n_trials=3)
    ys[2][17, 1] = np.nan
    with pytest.raises(BadInput, match="trial 2: output column 1 sample 17"):
        subspace.identify(us, ys)


@pytest.mark.parametrize("case", ["lengths", "widths", "counts", "horizon"])
def test_shapes_that_do_not_match(case):
    us, ys = trials(n_trials=3)
    kwargs = {}
    if case == "lengths":
        ys[1] = ys[1][:-1]
    elif case == "widths":
        ys[1] = ys[1][:, :2]
    elif case == "counts":
        ys = ys[:2]
    else:
        kwargs = {"horizon": 1}
    with pytest.raises(BadInput):
        subspace.identify(us, ys, **kwargs)


def test_identify_with_refinement_runs_the_prediction_error_step():
    us, ys = trials(noise=0.02, n_trials=2, n_samples=150)
    plain = subspace.identify(us, ys, horizon=4, order=4)
    refined = subspace.identify(us, ys, horizon=4, order=4, refine=True, max_nfev=30)
    assert refined.refined and not plain.refined and refined.cost <= plain.cost


def test_r_factor_of_trials_all_too_short_for_the_horizon_is_bad_input():
    short = [np.zeros((5, 1))] * 3  # a Hankel column needs 2 horizon = 20 samples
    for factorisation in ("gram", "qr"):
        with pytest.raises(BadInput, match="too little data") as exc:
            subspace.data_r_factor(short, short, 10, factorisation)
        assert (exc.value.param, exc.value.value) == ("horizon", 10)
