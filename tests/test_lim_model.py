"""The merge of channel models into the LIM, reduction and continuous form."""

import numpy as np
import pytest
import scipy.linalg as sla
from synthetic import ShipLikeSystem, held_gaussian_input
from test_identification import DT, PLANT, SURGE, YAW, channel_trials

from lim.core.base.errors import BadInput, LimError
from lim.core.ident.checks import check_model
from lim.core.ident.data import ChannelTrial
from lim.core.ident.identification import identify_channel_model
from lim.core.ident.model import (
    LimModel,
    continuous_form,
    discrete_form,
    merge,
    minimal_realisation,
)


@pytest.fixture(scope="module")
def channels():
    mn = identify_channel_model(channel_trials(SURGE, period_s=15), PLANT, "n", dt_s=DT,
                                input_map="pair")
    md = identify_channel_model(channel_trials(YAW, column=1, period_s=5), PLANT, "delta",
                                dt_s=DT, input_map="identity", not_excited=("dx",))
    return mn, md


def test_merge_is_block_diagonal_with_stacked_c_and_keeps_maps_and_integrators(channels):
    mn, md = channels
    lim = merge([mn, md], operating_point={"n": 7.0, "delta": 0.0, "u_mps": 1.1})
    n1, n2 = mn.order, md.order
    assert lim.A.shape == (n1 + n2, n1 + n2) and lim.B.shape == (n1 + n2, 3)
    np.testing.assert_array_equal(lim.A, sla.block_diag(mn.A, md.A))
    np.testing.assert_array_equal(lim.B, sla.block_diag(mn.B, md.B))
    np.testing.assert_array_equal(lim.C, np.hstack([mn.C, md.C]))
    assert lim.input_names == ("dn", "dn2", "ddelta") and lim.channel is None
    assert lim.integrator_states == (0, n1, n1 + 1)
    assert np.all(lim.A[np.ix_(lim.integrator_states, lim.integrator_states)].diagonal() == 1)
    assert lim.excited == (True, True, True)
    assert lim.input_map.names == ("dn", "dn2", "ddelta")
    assert set(lim.provenance["channels"]) == {"n", "delta"}
    assert lim.provenance["software"].startswith("lim ")
    assert lim.to_ss().dt == mn.ts_s


def test_merge_refuses_mixed_sample_times_and_repeated_channels(channels):
    mn, md = channels
    other = LimModel(**{**vars(md), "ts_s": 2.0})
    with pytest.raises(BadInput, match="sample times"):
        merge([mn, other])
    with pytest.raises(BadInput, match="one model per channel"):
        merge([mn, mn])


def test_the_merged_model_predicts_trials_where_both_inputs_vary(channels):
    lim = merge(list(channels))
    an, bn, cn = SURGE.discrete(DT)
    ad, bd, cd = YAW.discrete(DT)
    a, b, c = sla.block_diag(an, ad), sla.block_diag(bn, bd), np.hstack([cn, cd])
    rng = np.random.default_rng(5)
    u = np.hstack([held_gaussian_input(2001, 150, 0.8, rng),
                   held_gaussian_input(2001, 20, 2, rng)])
    x, y = np.zeros(a.shape[0]), []
    for k in range(2001):
        y.append(c @ x)
        x = a @ x + b @ u[k]
    checks = check_model(lim, [ChannelTrial("both-1", u, np.array(y))], DT)
    assert all(v > 98.0 for v in checks["from_rest"]["pooled"].values()), checks["from_rest"]
    assert checks["poles"]["unstable"] == 0 and checks["poles"]["integrators"] == 3


def test_continuous_form_of_a_zoh_system_is_its_continuous_model():
    ac, bc, _ = ShipLikeSystem().continuous()
    a, b = discrete_form(ac, bc, 1.0)
    ac2, bc2 = continuous_form(a, b, 1.0)  # three integrators: eigenvalue 1 of A
    np.testing.assert_allclose(ac2, ac, atol=1e-10)
    np.testing.assert_allclose(bc2, bc, atol=1e-10)


def test_continuous_form_exp_gives_back_the_identified_model(channels):
    lim = merge(list(channels))
    ac, bc = lim.continuous()
    a, b = discrete_form(ac, bc, lim.ts_s)
    np.testing.assert_allclose(a, lim.A, atol=1e-10)
    np.testing.assert_allclose(b, lim.B, atol=1e-10)


def test_no_continuous_form_for_a_negative_real_eigenvalue():
    with pytest.raises(LimError, match=r"eigenvalue -0.3 on the negative real axis"):
        continuous_form(np.diag([0.9, -0.3]), np.ones((2, 1)), 1.0)


def test_duplicated_integrator_is_removed_by_the_reduction():
    # two channels, each a pure integrator into dx: one integrator suffices
    a = np.eye(2)
    b = np.diag([0.2, -0.5])
    c = np.array([[1.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    ar, br, cr = minimal_realisation(a, b, c, 1e-9)
    assert ar.shape == (1, 1)
    for k in range(5):
        np.testing.assert_allclose(cr @ np.linalg.matrix_power(ar, k) @ br,
                                   c @ np.linalg.matrix_power(a, k) @ b, atol=1e-12)


def test_reduction_removes_redundant_states_and_keeps_the_input_output_map(channels):
    full = merge(list(channels))
    reduced = merge(list(channels), reduce_tol=1e-9)
    # the pair map's two input copies share one pole and feed one output: one state of the
    # pair is unobservable, the reduction removes it
    assert reduced.order == full.order - 1
    assert reduced.provenance["reduce_tol"] == 1e-9 and reduced.integrator_states == ()
    for k in range(30):
        np.testing.assert_allclose(
            reduced.C @ np.linalg.matrix_power(reduced.A, k) @ reduced.B,
            full.C @ np.linalg.matrix_power(full.A, k) @ full.B, atol=1e-9)


def test_lim_model_checks_shapes():
    with pytest.raises(BadInput, match="input names"):
        LimModel(A=np.eye(2), B=np.ones((2, 1)), C=np.ones((3, 2)), D=np.zeros((3, 1)),
                 ts_s=1.0, input_names=("dn", "ddelta"))
    unnamed = LimModel(A=np.eye(2), B=np.ones((2, 1)), C=np.ones((3, 2)),
                       D=np.zeros((3, 1)), ts_s=1.0)
    assert unnamed.input_names == ("u0",) and unnamed.output_names == ("y0", "y1", "y2")
    m = LimModel(A=np.eye(2), B=np.ones((2, 2)), C=np.ones((3, 2)), D=np.zeros((3, 2)),
                 ts_s=1.0)
    with pytest.raises(BadInput, match=r"expected shape \(K, 2\)"):
        m.simulate(np.zeros((5, 3)))


def test_a_merged_model_adds_the_turns_along_track_loss_and_keeps_it_in_its_file():
    """dx loses u0 (1 - cos dpsi) per second of a turn: added to the linear part's output
    after its simulation, written to and read from the model file."""
    from lim.core.ident.export import model_from_dict, model_to_dict

    # dx and dpsi integrators: dx driven by u, dpsi by w
    lin = LimModel(A=np.eye(2), B=np.eye(2), C=np.eye(2), D=np.zeros((2, 2)), ts_s=1.0,
                   input_names=("du", "dw"), output_names=("dx", "dpsi"))
    geo = {"heading": "dpsi", "along": "dx", "speed_mps": 2.0, "heading_unit": "deg"}
    turn = LimModel(**{**lin.__dict__, "turn_geometry": geo})
    v = np.zeros((4, 2))
    v[0, 1] = 60.0  # the heading steps to 60 deg after the first sample and stays there
    plain, bent = lin.simulate(v), turn.simulate(v)
    assert np.array_equal(plain[:, 1], bent[:, 1])  # the heading is the linear part's
    # 0 until the heading has turned, then 2 m/s x 1 s x (1 - cos 60 deg) = 1 m a sample
    assert np.allclose(plain[:, 0] - bent[:, 0], [0.0, 0.0, 1.0, 2.0])
    back = model_from_dict(model_to_dict(turn))
    assert back.turn_geometry == geo and np.allclose(back.simulate(v), bent)
    assert "turn_geometry" not in model_to_dict(lin) and model_from_dict(
        model_to_dict(lin)).turn_geometry is None
