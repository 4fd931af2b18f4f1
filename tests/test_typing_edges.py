"""Edge cases the type checker found: each once crashed with AttributeError or KeyError."""

import numpy as np
import pytest

from lim.core.base.errors import BadInput
from lim.core.ident.coupled import scheduled_term
from lim.core.ident.model import LimModel
from lim.core.ident.structured import Kinematics, identify_channel


def test_the_automatic_order_with_no_candidate_order_is_bad_input():
    us = [np.zeros((40, 1))] * 4
    ys = [np.zeros((40, 1))] * 4
    with pytest.raises(BadInput, match="no candidate order") as exc:
        identify_channel(us, ys, Kinematics(np.eye(1), ("y",)), orders=())
    assert (exc.value.param, exc.value.value) == ("orders", ())


def test_a_scheduled_term_of_a_model_without_an_input_map_is_bad_input():
    model = LimModel(A=np.array([[0.9]]), B=np.array([[1.0]]), C=np.array([[1.0]]),
                     D=np.zeros((1, 1)), ts_s=1.0, input_names=("dn",), output_names=("y",))
    assert model.input_map is None
    with pytest.raises(BadInput, match="input map") as exc:
        scheduled_term(model, "n", "delta", 1.0)
    assert exc.value.param == "model"
