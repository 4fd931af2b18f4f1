"""Input maps: what a LIM is linear in (thrust, the pair, achieved inputs, scheduling)."""

import numpy as np
import pytest

from lim.core.base.errors import BadInput
from lim.core.ident.input_map import InputMap, MapTerm, channel_map, concat

INPUTS = ("n", "delta")


def test_thrust_and_pair_are_the_thrust_surplus_and_its_parts():
    du = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 0.0]])
    thrust = channel_map("thrust", "n", 7.0, INPUTS).model_inputs(du)
    np.testing.assert_allclose(thrust[:, 0], [(64 - 49) / 14, (36 - 49) / 14, 0.0])
    pair = channel_map("pair", "n", 7.0, INPUTS).model_inputs(du)
    np.testing.assert_allclose(pair, [[1.0, 1 / 14], [-1.0, 1 / 14], [0.0, 0.0]])
    np.testing.assert_allclose(pair.sum(axis=1), thrust[:, 0])  # v = dn + dn^2 / (2 n0)


def test_actuated_reads_the_achieved_input_or_falls_back_to_the_command():
    m = channel_map("actuated", "delta", 0.0, INPUTS)
    du = np.array([[0.0, 5.0], [0.0, 5.0]])
    ua = np.array([[0.0, 0.0], [0.0, 1.5]])
    np.testing.assert_array_equal(m.model_inputs(du, ua)[:, 0], [0.0, 1.5])
    np.testing.assert_array_equal(m.model_inputs(du)[:, 0], [5.0, 5.0])
    assert m.uses_actuated and not m.is_identity


def test_jacobian_matches_finite_differences():
    terms = (*channel_map("pair", "n", 7.0, INPUTS).terms,
             MapTerm("vn", "thrust", "n", 7.0),
             MapTerm("sd", "scaled", "delta", 0.0, by="n", b0=7.0))
    imap = InputMap(terms, INPUTS)
    x = np.array([0.7, 3.0])
    J = imap.jacobian(x)
    eps = 1e-6
    for k in range(2):
        dx = np.zeros(2)
        dx[k] = eps
        fd = (imap.model_inputs((x + dx)[None]) - imap.model_inputs((x - dx)[None]))[0] / (
            2 * eps)
        np.testing.assert_allclose(J[:, k], fd, rtol=1e-6, atol=1e-9)


def test_maps_survive_json_and_concatenate_for_the_merge():
    a = channel_map("pair", "n", 7.0, INPUTS, unit="-")
    b = channel_map("actuated", "delta", 0.0, INPUTS, unit="deg")
    both = concat([a, b])
    assert both.names == ("dn", "dn2", "ddelta") and both.width == 3
    assert InputMap.from_dict(both.to_dict()) == both
    assert "as actuated" in both.to_dict()["terms"][2]["formula"]


def test_bad_maps_are_named():
    with pytest.raises(BadInput, match="input_map: unknown map 'log'"):
        channel_map("log", "n", 7.0, INPUTS)
    with pytest.raises(BadInput, match="needs a nonzero operating value"):
        channel_map("thrust", "delta", 0.0, INPUTS)
    with pytest.raises(BadInput, match="no plant input 'rpm'"):
        InputMap((MapTerm("x", "deviation", "rpm", 0.0),), INPUTS)
    with pytest.raises(BadInput, match="2 input columns"):
        channel_map("identity", "n", 7.0, ("n", "delta", "rudder")).model_inputs(
            np.zeros((3, 2)))
