"""The 'ideal LIM': the nonlinear plant linearised at its operating point.

A reference for the MPC, independent of identification: the finite-difference Jacobian of
``plant.derivatives`` with respect to the body states ``[u, v, r, n_act, delta_act]`` and the
commands ``[n, delta]`` (central differences), completed by the known kinematics of the
deviations from the reference track, ``dx' = u - u0``, ``dy' = v + u0 dpsi``,
``dpsi' = r``, and discretised by zero-order hold at ``ts_s``. It is returned in the exported
JSON form (:func:`lim.core.ident.export.model_to_dict`) with its input map, so the MPC consumes it
exactly as it consumes an identified model.

With the thrust map (default) the model's first input is ``v = (n|n| - n0^2) / (2 n0)`` and
its actuator state is read as the mapped rate; at the operating point ``dv/dn = 1``, so the
matrices are the same as for the plain ``dn`` model and only the map differs.
"""

from __future__ import annotations

import math

import numpy as np

from lim.core.base.errors import BadInput
from lim.core.ident.export import model_to_dict
from lim.core.ident.input_map import InputMap, MapTerm
from lim.core.ident.model import LimModel, discrete_form
from lim.core.plant import Plant

BODY_STATES = ("u", "v", "r", "n_act", "delta_act")
"""States of the default plant the Jacobian is taken over (names in ``plant.states``)."""

LIM_STATES = ("du", "v", "r", "dn_act", "delta_act", "dx", "dy", "dpsi")
"""States of the linearised LIM: [m/s, m/s, rad/s, -, rad, m, m, rad]."""


def linearise(plant: Plant, rel_step: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ``(Ac, Bc)`` of the LIM states :data:`LIM_STATES` and inputs
    ``[dn (-), ddelta (deg)]``.

    Parameters
    ----------
    plant : Plant
        A ship with the states ``x, y, psi`` and :data:`BODY_STATES` and the inputs ``n`` and
        ``delta`` [deg] (the default plant).
    rel_step : float
        Relative finite-difference step (absolute ``rel_step * max(1, |value|)``).

    Returns
    -------
    Ac : ndarray, shape (8, 8)
    Bc : ndarray, shape (8, 2)
    """
    names = [v.name for v in plant.states]
    missing = [s for s in ("x", "y", "psi", *BODY_STATES) if s not in names]
    if missing or tuple(plant.input_names) != ("n", "delta"):
        raise BadInput(f"{plant.name!r} lacks the states or inputs of a ship (missing states "
                       f"{missing}, inputs {plant.input_names})", param="plant",
                       value=plant.name)
    if not (math.isfinite(rel_step) and rel_step > 0):
        raise BadInput(f"must be > 0, got {rel_step!r}", param="rel_step", value=rel_step)
    s0 = np.asarray(plant.initial_state(), dtype=float)
    c0 = plant.operating_inputs()
    body = [names.index(s) for s in BODY_STATES]
    u0 = plant.operating_point.speed_mps

    def f(s, c):
        return plant.derivatives(s[None], c[None])[0][body]

    Ac = np.zeros((8, 8))
    Bc = np.zeros((8, 2))
    for j, idx in enumerate(body):
        h = rel_step * max(1.0, abs(s0[idx]))
        sp, sm = s0.copy(), s0.copy()
        sp[idx] += h
        sm[idx] -= h
        Ac[:5, j] = (f(sp, c0) - f(sm, c0)) / (2 * h)
    for j in range(2):
        h = rel_step * max(1.0, abs(c0[j]))
        cp, cm = c0.copy(), c0.copy()
        cp[j] += h
        cm[j] -= h
        Bc[:5, j] = (f(s0, cp) - f(s0, cm)) / (2 * h)
    # kinematics of the deviations (psi = 0 on the reference track)
    Ac[5, 0] = 1.0          # dx' = u - u0
    Ac[6, 1] = 1.0          # dy' = v + u0 dpsi
    Ac[6, 7] = u0
    Ac[7, 2] = 1.0          # dpsi' = r
    return Ac, Bc


def reference_lim(plant: Plant, ts_s: float = 1.0, input_map: str = "thrust") -> dict:
    """The linearised plant as an exported LIM (JSON form) with its input map.

    Parameters
    ----------
    plant : Plant
        See :func:`linearise`.
    ts_s : float
        Sample time [s] of the zero-order-hold discretisation.
    input_map : {"thrust", "identity"}
        Map of the ``n`` channel (``"identity"`` = the plain ``dn`` model).

    Returns
    -------
    dict
        :func:`lim.core.ident.export.model_to_dict` of the model (its ``input_map`` included).
    """
    if not (math.isfinite(ts_s) and ts_s > 0):
        raise BadInput(f"must be a finite number > 0, got {ts_s!r}", param="ts_s", value=ts_s)
    if input_map not in ("thrust", "identity"):
        raise BadInput(f"must be thrust or identity, got {input_map!r}", param="input_map",
                       value=input_map)
    Ac, Bc = linearise(plant)
    A, B = discrete_form(Ac, Bc, ts_s)
    C = np.zeros((3, 8))
    C[0, 5] = C[1, 6] = 1.0
    C[2, 7] = 180.0 / math.pi
    n0 = float(plant.operating_point.inputs["n"])
    op = {"n": n0, "delta_deg": float(plant.operating_point.inputs["delta"]),
          "u_mps": float(plant.operating_point.speed_mps)}
    info = plant.info()
    units = {i.name: i.unit for i in info.inputs}
    imap = InputMap((MapTerm("vn" if input_map == "thrust" else "dn", input_map
                             if input_map == "thrust" else "deviation", "n", n0,
                             unit=units["n"]),
                     MapTerm("ddelta", "deviation", "delta", op["delta_deg"],
                             unit=units["delta"])), ("n", "delta"))
    model = LimModel(A=A, B=B, C=C, D=np.zeros((3, 2)), ts_s=float(ts_s), operating_point=op,
                     input_map=imap, output_names=info.output_names,
                     output_units=info.output_units,
                     provenance={"source": "linearised plant (finite differences, ZOH)",
                                 "plant_name": plant.name,
                                 "plant_hash": plant.parameter_hash(),
                                 "states": list(LIM_STATES)})
    d = model_to_dict(model)
    return d
