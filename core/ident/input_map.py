"""What a LIM is linear in: its inputs as functions of the plant's inputs.

A LIM's inputs need not be the plant's raw input deviations. Thrust goes with ``n |n|``, so a
model linear in ``dn`` cannot represent the mean thrust surplus of a random set point; an
azipod's angle lags and is rate-limited, so the angle the ship feels is the one the actuator
reached, not the one commanded. An :class:`InputMap` lists the model's inputs, each a term of
one plant input (as commanded, ``du``, or as the actuators achieved it, ``ua``):

============  ===============================================  ==============================
kind          model input                                      use
============  ===============================================  ==============================
deviation     ``u - u0``                                       the paper's plain input
thrust        ``(u|u| - u0^2) / (2 u0)``                       thrust surplus in units of u
square        ``(u - u0)^2 / (2 u0)``                          with ``deviation``: the "pair"
scaled        ``(b|b| - b0^2) / b0^2 * (u - u0)``              ``u`` scheduled by the thrust
                                                               ratio of input ``b``
============  ===============================================  ==============================

Channel presets (a plant's :attr:`~lim.core.plant.info.ChannelInfo.input_map`):
``"identity"`` (one ``deviation``), ``"thrust"``, ``"pair"`` (``deviation`` + ``square``: the
linear and the quadratic part, each with its own gains), ``"servo"`` (the command, with the
actuator's lag identified and prepended as a state of the model,
:mod:`lim.core.ident.actuator`: the ship part is estimated from the achieved input, so the
channel's map is ``actuated`` during estimation and ``deviation`` of the command after) and
``"actuated"`` (``deviation`` of the achieved input: the variant fed the angle the actuator
reached, labelled so in :meth:`InputMap.to_dict` as ``"inputs": "achieved"``). Evaluated on
the trial's samples at the simulation step, before decimation (:meth:`InputMap.model_inputs`).

An MPC decides the plant's command deviations ``du`` and evaluates the map along its
predicted inputs, or linearises it around the previous solution (:meth:`InputMap.jacobian`).
It refuses a map with an ``actuated`` term (:attr:`InputMap.uses_actuated`): fed its
commands, such a model leads the plant by the actuator's lag.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from lim.core.base.errors import BadInput

KINDS = ("deviation", "thrust", "square", "scaled")
SOURCES = ("command", "actuated")
PRESETS = ("identity", "thrust", "pair", "servo", "actuated")
ACHIEVED = "achieved"
"""The label of a map with an ``actuated`` term (:meth:`InputMap.to_dict`)."""
COMMANDS = "commands"


@dataclass(frozen=True)
class MapTerm:
    """One model input.

    Attributes
    ----------
    name : str
        The model input's name (``dn``, ``dn2``, ``vn``, ...).
    kind : str
        One of :data:`KINDS`.
    input : str
        The plant input it is a function of.
    u0 : float
        That input's value at the operating point.
    source : str
        ``"command"`` (``du``) or ``"actuated"`` (``ua``, the command when not recorded).
    by : str or None
        For ``scaled``: the input whose thrust ratio scales this one.
    b0 : float
        For ``scaled``: ``by``'s operating value.
    unit : str
    """

    name: str
    kind: str
    input: str
    u0: float
    source: str = "command"
    by: str | None = None
    b0: float = 0.0
    unit: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise BadInput(f"unknown kind {self.kind!r} (expected one of {', '.join(KINDS)})",
                           param="input_map", value=self.kind)
        if self.source not in SOURCES:
            raise BadInput(f"unknown source {self.source!r} (expected one of "
                           f"{', '.join(SOURCES)})", param="input_map", value=self.source)
        if not np.isfinite(self.u0):
            raise BadInput(f"{self.name}: operating value must be finite", param="input_map")
        if self.kind in ("thrust", "square") and self.u0 == 0:
            raise BadInput(f"{self.name}: a {self.kind} map needs a nonzero "
                           f"operating value of {self.input}", param="input_map")
        if self.kind == "scaled" and (self.by is None or self.b0 == 0):
            raise BadInput(f"{self.name}: a scaled term needs 'by' with a nonzero "
                           "operating value", param="input_map")

    @property
    def formula(self) -> str:
        i, u0 = self.input, self.u0
        return {"deviation": f"{i} - {u0:g}",
                "thrust": f"({i}|{i}| - {u0:g}^2) / (2 * {u0:g})",
                "square": f"({i} - {u0:g})^2 / (2 * {u0:g})",
                "scaled": f"({self.by}|{self.by}| - {self.b0:g}^2) / {self.b0:g}^2 * "
                          f"({i} - {u0:g})"}[self.kind] + (
            " (as actuated)" if self.source == "actuated" else "")


@dataclass(frozen=True)
class InputMap:
    """The model's inputs as functions of the plant's inputs (module docstring).

    Attributes
    ----------
    terms : tuple of MapTerm
    plant_inputs : tuple of str
        The plant's input names, in the order of a trial's ``du`` columns.
    """

    terms: tuple[MapTerm, ...]
    plant_inputs: tuple[str, ...]

    def __post_init__(self) -> None:
        names = [t.name for t in self.terms]
        if not names or len(set(names)) != len(names):
            raise BadInput(f"model inputs must be named and unique, got {names}",
                           param="input_map")
        for t in self.terms:
            for inp in (t.input, t.by):
                if inp is not None and inp not in self.plant_inputs:
                    raise BadInput(f"{t.name}: no plant input {inp!r} (inputs: "
                                   f"{', '.join(self.plant_inputs)})", param="input_map",
                                   value=inp)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.terms)

    @property
    def units(self) -> tuple[str, ...]:
        return tuple(t.unit for t in self.terms)

    @property
    def width(self) -> int:
        return len(self.terms)

    @property
    def uses_actuated(self) -> bool:
        return any(t.source == "actuated" for t in self.terms)

    @property
    def is_identity(self) -> bool:
        """Every term the plain deviation of a commanded input."""
        return all(t.kind == "deviation" and t.source == "command" for t in self.terms)

    # -- evaluation ---------------------------------------------------------------------

    def model_inputs(self, du: np.ndarray, ua: np.ndarray | None = None) -> np.ndarray:
        """The model inputs of one trial.

        Parameters
        ----------
        du : ndarray, shape (K, n_plant_inputs)
            Command deviations (plant input order and units).
        ua : ndarray, shape (K, n_plant_inputs), optional
            Achieved input deviations; the commands stand in for them when ``None``.

        Returns
        -------
        ndarray, shape (K, width)
        """
        du = np.asarray(du, dtype=float)
        du = du[:, None] if du.ndim == 1 else du
        if du.shape[1] != len(self.plant_inputs):
            raise BadInput(f"{du.shape[1]} input columns, the map takes "
                           f"{len(self.plant_inputs)} ({', '.join(self.plant_inputs)})",
                           param="du")
        act = du if ua is None else np.asarray(ua, dtype=float)
        cols = []
        for t in self.terms:
            k = self.plant_inputs.index(t.input)
            d = (act if t.source == "actuated" else du)[:, k]
            cols.append(_term(t, d, du[:, self.plant_inputs.index(t.by)] if t.by else None))
        return np.column_stack(cols)

    def jacobian(self, du: np.ndarray) -> np.ndarray:
        """``d(model inputs) / d(command deviations)`` at ``du`` (n_plant_inputs,), for an
        MPC linearising the map around a point (the actuated source read as the command).

        Returns
        -------
        ndarray, shape (width, n_plant_inputs)
        """
        du = np.asarray(du, dtype=float).reshape(-1)
        J = np.zeros((self.width, len(self.plant_inputs)))
        for r, t in enumerate(self.terms):
            k = self.plant_inputs.index(t.input)
            d = du[k]
            if t.kind == "deviation":
                J[r, k] = 1.0
            elif t.kind == "thrust":
                J[r, k] = abs(t.u0 + d) / t.u0
            elif t.kind == "square":
                J[r, k] = d / t.u0
            else:
                kb = self.plant_inputs.index(t.by)
                b = t.b0 + du[kb]
                J[r, k] = (b * abs(b) - t.b0**2) / t.b0**2
                J[r, kb] += 2.0 * abs(b) / t.b0**2 * d
        return J

    # -- JSON ---------------------------------------------------------------------------

    @property
    def inputs_are(self) -> str:
        """``"achieved"`` when a term reads the actuators' positions, else ``"commands"``."""
        return ACHIEVED if self.uses_actuated else COMMANDS

    def to_dict(self) -> dict:
        return {"plant_inputs": list(self.plant_inputs), "inputs": self.inputs_are,
                "terms": [{**asdict(t), "formula": t.formula} for t in self.terms]}

    @classmethod
    def from_dict(cls, d: dict) -> InputMap:
        try:
            terms = tuple(MapTerm(**{k: v for k, v in t.items() if k != "formula"})
                          for t in d["terms"])
            return cls(terms, tuple(d["plant_inputs"]))
        except (KeyError, TypeError) as exc:
            raise BadInput(f"malformed ({exc})", param="input_map") from None

    @classmethod
    def identity(cls, plant_inputs, operating, units=None) -> InputMap:
        """Every plant input's plain deviation (``d`` + name)."""
        units = units or [""] * len(plant_inputs)
        return cls(tuple(MapTerm("d" + n, "deviation", n, float(u0), unit=u)
                         for n, u0, u in zip(plant_inputs, operating, units, strict=True)),
                   tuple(plant_inputs))


def _term(t: MapTerm, d: np.ndarray, dby: np.ndarray | None) -> np.ndarray:
    if t.kind == "deviation":
        return d
    if t.kind == "thrust":
        u = t.u0 + d
        return (u * np.abs(u) - t.u0**2) / (2.0 * t.u0)
    if t.kind == "square":
        return d * d / (2.0 * t.u0)
    assert dby is not None  # a scaled term has its ``by`` input (MapTerm checks it)
    b = t.b0 + dby
    return (b * np.abs(b) - t.b0**2) / t.b0**2 * d


def channel_map(preset: str, input_name: str, u0: float, plant_inputs, unit: str = ""
                ) -> InputMap:
    """The map of a channel's own input by a preset (module docstring; ``servo`` gives the
    ``actuated`` map its ship part is estimated with).

    Raises
    ------
    BadInput
        An unknown preset (the message names ``input_map``).
    """
    preset = "identity" if preset == "none" else preset  # the paper's plain LIM
    if preset not in PRESETS:
        raise BadInput(f"unknown map {preset!r} (expected one of {', '.join(PRESETS)}; 'none' "
                       "is 'identity')", param="input_map", value=preset)
    d = "d" + input_name
    terms: tuple[MapTerm, ...]
    if preset == "identity":
        terms = (MapTerm(d, "deviation", input_name, u0, unit=unit),)
    elif preset in ("actuated", "servo"):  # servo: estimated on the achieved input
        terms = (MapTerm(d, "deviation", input_name, u0, "actuated", unit=unit),)
    elif preset == "thrust":
        terms = (MapTerm("v" + input_name, "thrust", input_name, u0, unit=unit),)
    else:
        terms = (MapTerm(d, "deviation", input_name, u0, unit=unit),
                 MapTerm(d + "2", "square", input_name, u0, unit=unit))
    return InputMap(terms, tuple(plant_inputs))


def concat(maps) -> InputMap:
    """One map with every term of ``maps`` (the merge of channel models), in order."""
    maps = list(maps)
    return InputMap(tuple(t for m in maps for t in m.terms), maps[0].plant_inputs)
