"""Stored models for the lim-tui model and MPC tests: the built-in plant linearised (its
reference model, stable: three integrators and poles inside the unit circle) and a copy with
one pole moved outside the unit circle (unstable). Deterministic: no identification runs."""

from __future__ import annotations

import numpy as np
from tui_testdata import make_db

from lim.core.ident.export import model_from_dict, model_to_dict
from lim.core.plant import load_plant
from lim.data import Store

UNSTABLE_POLE = 1.02
"""Where the unstable copy's largest stable pole is moved to."""


def reference_model():
    """The built-in plant linearised at its operating point (a MIMO LimModel)."""
    return model_from_dict(load_plant(None).reference_model())


def unstable_copy(model):
    """``model`` with its largest real non-integrator pole moved to :data:`UNSTABLE_POLE`
    (Brauer: ``A + v q^T`` moves the eigenvalue of right eigenvector ``v`` by ``q^T v``, the
    other eigenvalues stay)."""
    lam, vecs = np.linalg.eig(model.A)
    real = [k for k in range(lam.size) if abs(lam[k].imag) < 1e-12 and abs(lam[k] - 1) > 1e-6]
    k = max(real, key=lambda i: lam[i].real)
    v = vecs[:, k].real
    q = (UNSTABLE_POLE - lam[k].real) * v / (v @ v)
    d = model_to_dict(model)
    d["A"] = (model.A + np.outer(v, q)).tolist()
    d["provenance"] = {**d["provenance"], "source": "unstable test copy"}
    return model_from_dict(d)


def save_mimo(store, model) -> int:
    return store.models.save("mimo", None, model.order, model.ts_s, model_to_dict(model),
                             provenance=model.provenance)


def model_db(path, unstable: bool = False) -> int:
    """A small trials database (:func:`tui_testdata.make_db`) with the reference model stored
    as a MIMO model (and, with ``unstable``, the unstable copy after it); returns the id of
    the last model stored."""
    make_db(path)
    model = reference_model()
    with Store.open(path) as store:
        model_id = save_mimo(store, model)
        if unstable:
            model_id = save_mimo(store, unstable_copy(model))
    return model_id
