"""Plants found by name (built in, or installed under the entry-point group ``lim.plants``) or
``module:factory``, rebuilt from a reference with settings, and checked before use."""

from __future__ import annotations

import importlib
import json
import os
import sys
from importlib import metadata

import numpy as np

from lim.core.base.errors import BadInput
from lim.core.plant.derived import with_derived_channels
from lim.core.plant.interface import OperatingPoint, Plant

BUILT_IN = {
    "lng_carrier": "lim.core.plants.lng_carrier:LngCarrier",
    "robot": "lim.core.plants.robot:DiffDriveRobot",
}
"""Name -> ``module:factory`` of each built-in plant."""

DEFAULT = "lng_carrier"
"""The plant used when none is named (and for ``--plant default``)."""


ENTRY_POINT_GROUP = "lim.plants"
"""The entry-point group an installed plant package declares its plants in (name ->
``module:factory``, ``[project.entry-points."lim.plants"]`` in its ``pyproject.toml``)."""


def built_in_plants() -> dict[str, str]:
    """Name -> ``module:factory`` of the built-in plants (:mod:`lim.core.plants`)."""
    return dict(BUILT_IN)


def installed_plants() -> dict[str, str]:
    """Name -> ``module:factory`` of every plant found by name: the built-in ones, then those
    installed packages declare in the entry-point group :data:`ENTRY_POINT_GROUP` (a
    built-in name is never replaced).

    Examples
    --------
    >>> sorted(set(built_in_plants()) & set(installed_plants()))
    ['lng_carrier', 'robot']
    """
    found = dict(BUILT_IN)
    for ep in sorted(metadata.entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        found.setdefault(ep.name, ep.value.replace(" ", ""))
    return found


def load_plant(ref: str | None) -> Plant:
    """Instantiate a plant from a built-in name, ``"module:factory"``, or the default plant
    for ``None`` (or ``"default"``).

    Names are those of :func:`installed_plants` (built in, or declared by an installed
    package under the entry-point group ``lim.plants``); they are checked like any plant. A
    ``module:factory`` whose module is not importable is looked for in the current directory
    too. The plant's declaration is checked (:func:`check_declaration`) before it is
    returned. Whatever user code does while it is imported, built or checked (raise,
    ``sys.exit``, ``KeyboardInterrupt``) is bad input naming the plant.

    Raises
    ------
    BadInput
        An unknown name, a malformed reference, the module cannot be imported, the factory
        is missing, fails, does not return a :class:`Plant`, or the plant is inconsistent.

    Examples
    --------
    >>> from lim.core import load_plant
    >>> ship = load_plant("lng_carrier")
    >>> ship.name, ship.input_names, ship.info().output_names
    ('lng_carrier_1to24', ('n', 'delta'), ('dx', 'dy', 'dpsi'))
    >>> round(ship.operating_point.speed_mps, 2)
    1.1
    """
    if isinstance(ref, str) and ref.startswith("{"):
        return _load_with_settings(ref)
    if ref is None or ref == "default":
        ref = DEFAULT
    if isinstance(ref, str) and ref in BUILT_IN:
        return _load_reference(BUILT_IN[ref], ref)
    if isinstance(ref, str) and ":" in ref:
        return _load_reference(ref, ref)
    named = installed_plants()
    if isinstance(ref, str) and ref in named:
        return _load_reference(named[ref], ref)
    others = [n for n in named if n not in BUILT_IN]
    installed = f", an installed one ({', '.join(others)})" if others else ""
    raise BadInput(f"expected a built-in plant ({', '.join(BUILT_IN)}){installed} or "
                   f"module:factory, got {ref!r}", param="plant", value=ref)


def _import_plant_module(mod_name: str):
    """The plant's module; one not importable from the path is looked for in the current
    directory (where a user runs lim beside their plant's file), which then stays on the
    path so that worker processes and later imports find the same module."""
    try:
        return importlib.import_module(mod_name)
    except ModuleNotFoundError as exc:
        here = os.getcwd()
        missing_top = exc.name == mod_name.partition(".")[0]
        if not missing_top or here in sys.path or "" in sys.path:
            raise
        sys.path.append(here)
        return importlib.import_module(mod_name)


def _load_reference(ref: str, label: str) -> Plant:
    """The plant of ``module:factory``, checked; errors name ``label`` (what the user gave)."""
    mod_name, _, attr = ref.partition(":")
    try:
        module = _import_plant_module(mod_name)
    except BaseException as exc:  # noqa: BLE001 - any failure of user code is bad input
        raise _bad_plant(label, f"cannot import module {mod_name!r}: {type(exc).__name__}: "
                                f"{exc}") from None
    factory = getattr(module, attr, None)
    if factory is None or not callable(factory):
        raise _bad_plant(label, f"module {mod_name!r} has no factory {attr!r}")
    try:
        plant = factory()
    except BaseException as exc:  # noqa: BLE001
        raise _bad_plant(label, f"the factory {what_it_did(exc)}") from None
    if not isinstance(plant, Plant):
        raise _bad_plant(label, f"returned {type(plant).__name__}, not a lim Plant")
    return _derived(check_declaration(plant, label), label)


def _derived(plant: Plant, label: str) -> Plant:
    """``plant`` with the channel defaults it does not declare derived; its code failing
    while stepped is bad input naming it."""
    try:
        return with_derived_channels(plant)
    except BadInput as exc:
        raise _bad_plant(label, f"deriving its channel defaults: {exc}") from None
    except BaseException as exc:  # noqa: BLE001 - user code misbehaving while stepped
        raise _bad_plant(label, f"{what_it_did(exc)} while its channels were derived") \
            from None


def plant_ref(base: str | None, parameters: dict | None = None, bands: dict | None = None,
              operating_point: dict | None = None) -> str | None:
    """A plant reference with settings: ``base`` (``module:factory`` or ``None``) when there
    are none, else a JSON document :func:`load_plant` rebuilds the plant from (in worker
    processes too, and from the store, for the held steps of the model checks)."""
    settings = {k: v for k, v in (("parameters", parameters), ("bands", bands),
                                  ("operating_point", operating_point)) if v}
    if not settings:
        return base
    return json.dumps({"plant": base, **settings}, sort_keys=True)


def ref_with(ref: str | None, operating_point: dict | None = None) -> str | None:
    """``ref`` (plain or with settings) with its operating point updated by
    ``operating_point``."""
    if isinstance(ref, str) and ref.startswith("{"):
        try:
            doc = json.loads(ref)
        except json.JSONDecodeError as exc:
            raise BadInput(f"a reference with settings must be JSON ({exc.msg})",
                           param="plant", value=ref) from None
    else:
        doc = {"plant": ref}
    point = {**(doc.get("operating_point") or {}), **(operating_point or {})}
    return plant_ref(doc.get("plant"), doc.get("parameters"), doc.get("bands"), point)


def _load_with_settings(ref: str) -> Plant:
    try:
        doc = json.loads(ref)
    except json.JSONDecodeError as exc:
        raise BadInput(f"a reference with settings must be JSON ({exc.msg})", param="plant",
                       value=ref) from None
    unknown = sorted(set(doc) - {"plant", "parameters", "bands", "operating_point"})
    if not isinstance(doc, dict) or unknown:
        raise BadInput(f"unknown settings {unknown}", param="plant", value=ref)
    plant = load_plant(doc.get("plant"))
    plant = plant.with_parameters(**(doc.get("parameters") or {}))
    bands = {k: (None if v is None else tuple(v)) for k, v in (doc.get("bands") or {}).items()}
    plant = plant.with_bands(dict.fromkeys(bands))  # the given bands replace these ...
    plant = plant.with_operating_point(**(doc.get("operating_point") or {}))
    plant = plant.with_bands(bands)  # ... checked against the new operating point
    label = doc.get("plant") or "default"
    return _derived(check_declaration(plant, label), label)


HEADING_UNITS = ("deg", "degree", "degrees", "\N{DEGREE SIGN}")
"""The units a heading deviation may be declared in: lim computes it in degrees."""


def heading_unit_problem(plant: Plant) -> str | None:
    """What is wrong with the unit of the plant's heading deviation, or ``None``."""
    out = plant.outputs[2] if len(plant.outputs) == 3 else None
    if out is None or out.unit.strip().lower() in HEADING_UNITS:
        return None
    return (f"the heading deviation {out.name!r} is declared in {out.unit!r}, but lim "
            "computes it in degrees from pose()'s psi in radians (every figure, model and "
            f"limit would mix the two): declare Variable({out.name!r}, 'deg', ...)")


def check_declaration(plant: Plant, label: str | None = None,
                      heading_unit: bool = True) -> Plant:
    """Refuse a plant that declares itself inconsistently or whose dynamics misbehave.

    Checked: input and state names (unique), actuator limits (shape, lower <= upper), the
    operating point (every input, within the limits, a finite speed), parameters (JSON), the
    initial state, and one evaluation of ``derivatives`` and ``pose`` at the operating point
    (shapes, finite values), and (``heading_unit``) the heading deviation declared in
    degrees, the unit lim computes it in. Cheap: every load runs it; the whole conformance battery
    (dynamics, units, bands, determinism) is :func:`lim.core.plant.check_plant`.

    Returns
    -------
    Plant
        ``plant`` itself.

    Raises
    ------
    BadInput
        ``param`` ``plant``, the message starting with ``label`` (else the plant's name).
    """
    label = label or repr(getattr(plant, "name", "?"))
    try:
        _check_declaration(plant)
        problem = heading_unit_problem(plant) if heading_unit else None
        if problem:
            raise _PlantProblem(problem)
    except _PlantProblem as exc:
        raise _bad_plant(label, str(exc)) from None
    except BaseException as exc:  # noqa: BLE001 - user code misbehaving while checked
        raise _bad_plant(label, f"{what_it_did(exc)} while checked") from None
    return plant


def what_it_did(exc: BaseException) -> str:
    """A user plant's failure in a few words: ``called sys.exit(7)``, ``raised E: text``."""
    if isinstance(exc, SystemExit):
        return f"called sys.exit({exc.code!r})"
    return f"raised {type(exc).__name__}: {exc}"


def plant_failure(exc: BaseException, ref: str | None) -> BadInput | None:
    """``exc`` as bad input naming the plant of ``ref`` when the user plant's own code raised
    it (or called ``sys.exit``): a frame of the plant's module is on its traceback. None for
    anything else: lim's errors, a built-in plant, Ctrl-C, a bug elsewhere.

    Examples
    --------
    >>> plant_failure(SystemExit(7), None) is None
    True
    """
    label = _user_reference(ref)
    if isinstance(exc, BadInput) and exc.param == "plant" and exc.__cause__ is not None:
        return plant_failure(exc.__cause__, ref)  # the plant's error, as simulated
    if label is None or isinstance(exc, BadInput | KeyboardInterrupt):
        return None
    module = sys.modules.get(label.partition(":")[0])
    path = getattr(module, "__file__", None)
    tb = exc.__traceback__
    while path is not None and tb is not None:
        if tb.tb_frame.f_code.co_filename == path:
            return _bad_plant(label, what_it_did(exc))
        tb = tb.tb_next
    return None


def _user_reference(ref: str | None) -> str | None:
    """The ``module:factory`` the user gave in ``ref`` (plain or with settings), None for a
    built-in plant."""
    if isinstance(ref, str) and ref.startswith("{"):
        try:
            ref = json.loads(ref).get("plant")
        except (json.JSONDecodeError, AttributeError):
            return None
    if isinstance(ref, str) and ":" not in ref and ref not in BUILT_IN:
        ref = installed_plants().get(ref, ref)  # a plant installed by name
    if not isinstance(ref, str) or ":" not in ref or ref in BUILT_IN.values():
        return None
    return ref


def _bad_plant(label: str, problem: str) -> BadInput:
    """The plant the user named (``label``, what they gave) is wrong."""
    return BadInput(f"{label}: {problem}", param="plant", value=label)


class _PlantProblem(Exception):
    pass


def _check_declaration(plant: Plant) -> None:
    names = [v.name for v in plant.inputs]
    states = [v.name for v in plant.states]
    if not names or len(set(names)) != len(names):
        raise _PlantProblem(f"inputs must be named and unique, got {names}")
    if not states or len(set(states)) != len(states):
        raise _PlantProblem(f"states must be named and unique, got {states}")
    m = len(names)
    lower = np.asarray(plant.input_lower, dtype=float)
    upper = np.asarray(plant.input_upper, dtype=float)
    if lower.shape != (m,) or upper.shape != (m,):
        raise _PlantProblem(f"input_lower and input_upper need shape ({m},), got "
                            f"{lower.shape} and {upper.shape}")
    for i, name in enumerate(names):
        if np.isnan(lower[i]) or np.isnan(upper[i]) or lower[i] > upper[i]:
            raise _PlantProblem(f"input {name!r}: lower limit {lower[i]:g} is above the "
                                f"upper limit {upper[i]:g}")
    op = plant.operating_point
    if not isinstance(op, OperatingPoint) or set(op.inputs) != set(names):
        raise _PlantProblem(f"operating_point must be an OperatingPoint with the inputs "
                            f"{names}, got {op!r}")
    for i, name in enumerate(names):
        v = float(op.inputs[name])
        if not (np.isfinite(v) and lower[i] <= v <= upper[i]):
            raise _PlantProblem(f"operating point {name} = {v!r} is outside the actuator "
                                f"limits {lower[i]:g}..{upper[i]:g}")
    if not np.isfinite(float(op.speed_mps)):
        raise _PlantProblem(f"operating speed must be finite, got {op.speed_mps!r}")
    try:
        json.dumps(plant.parameters(), allow_nan=True)
    except (TypeError, ValueError) as exc:
        raise _PlantProblem(f"parameters() must be JSON-serialisable: {exc}") from None
    s0 = np.asarray(plant.initial_state(), dtype=float)
    if s0.shape != (len(states),) or not np.all(np.isfinite(s0)):
        raise _PlantProblem(f"initial_state() must be {len(states)} finite numbers, got "
                            f"shape {s0.shape}")
    d = np.asarray(plant.derivatives(s0[None], plant.operating_inputs()[None]), dtype=float)
    if d.shape != (1, len(states)):
        raise _PlantProblem(f"derivatives() of 1 state must have shape (1, {len(states)}), "
                            f"got {d.shape}")
    if not np.all(np.isfinite(d)):
        raise _PlantProblem("derivatives() is not finite at the operating point")
    pose = plant.pose(s0[None])
    if len(pose) != 3 or any(np.shape(a) != (1,) for a in pose):
        raise _PlantProblem("pose() of 1 state must return x, y, psi of shape (1,)")
    try:
        plant.info()  # names, outputs, bands, channel defaults and criteria consistent
    except BadInput as exc:  # the plant's own declaration, or a part of it naming its field
        raise _PlantProblem(exc.message if exc.param == "plant" else str(exc)) from None
