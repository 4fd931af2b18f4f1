"""Export a :class:`~lim.core.ident.model.LimModel` for MPC: JSON, MATLAB ``.mat`` and ``.npz``.

Every format holds the discrete form (``A``, ``B``, ``C``, ``D``, ``Ts`` [s]) and its
discretisation (:data:`DISCRETISATION`), the continuous form (``Ac``, ``Bc``; ``C`` and ``D``
are unchanged) when it exists, the operating point, state (:func:`state_names`), input and
output names and units, the input map (how the model's inputs follow from the plant's:
what an MPC must evaluate or invert, :mod:`lim.core.ident.input_map`), the exact integrator states,
which outputs the model fits, how it was identified, its model checks, and the provenance
(campaign, trial ids and keys, plant name and hash, options, software version and commit),
and the file's header ``exported`` (:func:`exported_header`: format version, creation time,
the exporting lim's version and commit). Files are written atomically: a temporary file in
the target folder, then ``os.replace``, so a failure never leaves a half-written model.

- JSON: :func:`model_to_dict` / :func:`model_from_dict`; floats are written with ``repr``, so a
  re-import gives the matrices back bit for bit (:func:`load_json`).
- ``.mat`` (``scipy.io.savemat``): ``A B C D Ts`` as MATLAB's ``ss(A,B,C,D,Ts)`` takes them,
  ``Ac Bc``, cell arrays ``StateName InputName OutputName InputUnit OutputUnit``, the header's
  fields (``Format``, ``FormatVersion``, ``CreatedAt``, ...), struct ``OperatingPoint``, the
  provenance as a JSON string ``Provenance`` and the whole document as ``Model``
  (:func:`load_mat`). In MATLAB: ``m = load('lim-model.mat'); sys = ss(m.A, m.B, m.C, m.D,
  m.Ts, 'StateName', m.StateName, 'InputName', m.InputName, 'OutputName', m.OutputName)``.
- ``.npz``: the same arrays and a ``meta`` JSON string (:func:`load_npz`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io

from lim.core.base import version
from lim.core.base.errors import BadInput, LimError, Source
from lim.core.base.input_file import MODEL_LIMIT_BYTES, read_bounded_text
from lim.core.base.output_file import check_output, write_atomic
from lim.core.ident.identification import LEGACY_HOLDOUT_RULE
from lim.core.ident.input_map import InputMap
from lim.core.ident.model import LimModel

FORMAT = "lim-model"
FORMAT_VERSION = 3
"""2: input map, integrator states, excited outputs, channel, identification and checks;
3: state names, the discretisation method, and in a file the ``exported`` header (creation
time, the exporting lim's version and commit); the ``.mat`` carries the format, its version
and the whole document (``Model``)."""
FORMATS = ("json", "mat", "npz")

DISCRETISATION = "zoh"
"""How the discrete model relates to continuous time: inputs held constant over each sample
(zero-order hold), as the trials' inputs are and as an MPC applies its moves; the continuous
form ``Ac, Bc`` is the exact inverse of that discretisation."""


def state_names(model: LimModel) -> list[str]:
    """A name per state: ``CHANNEL.int_OUTPUT`` for an exact integrator (the output it feeds
    most), ``CHANNEL.xK`` for the K-th other state of the channel's block (a merged model's
    blocks in merge order; states beyond them, e.g. a coupled copy, ``xK`` alone).

    Examples
    --------
    >>> import numpy as np
    >>> from lim.core import LimModel
    >>> m = LimModel(A=np.eye(2), B=np.ones((2, 1)), C=np.eye(2), D=np.zeros((2, 1)),
    ...              ts_s=1.0, output_names=("dy", "dpsi"), channel="delta",
    ...              integrator_states=(0,))
    >>> state_names(m)
    ['delta.int_dy', 'delta.x0']
    """
    owners = _state_channels(model)
    ints = set(model.integrator_states)
    names: list[str] = []
    counts: dict[str | None, int] = {}
    for k in range(model.order):
        owner = owners[k]
        prefix = f"{owner}." if owner else ""
        column = np.abs(model.C[:, k])
        if k in ints and column.any():
            names.append(f"{prefix}int_{model.output_names[int(column.argmax())]}")
        else:
            counts[owner] = counts.get(owner, -1) + 1
            names.append(f"{prefix}x{counts[owner]}")
    return [n if names.count(n) == 1 else f"{n}_{k}" for k, n in enumerate(names)]


def _state_channels(model: LimModel) -> list[str | None]:
    if model.channel is not None:
        return [model.channel] * model.order
    owners: list[str | None] = []
    channels = model.provenance.get("channels")
    if isinstance(channels, dict) and model.provenance.get("reduce_tol") is None:
        for ch, info in channels.items():
            order = info.get("order") if isinstance(info, dict) else None
            if not isinstance(order, int):
                return [None] * model.order
            owners += [str(ch)] * order
    if len(owners) > model.order:
        return [None] * model.order
    return owners + [None] * (model.order - len(owners))


def exported_header() -> dict:
    """What a file says about its writing: the format and its version, the creation time
    (UTC, ISO 8601) and the exporting lim's version and commit (the model's own are in its
    provenance). The one part of a file that differs between two exports of one model."""
    return {"format": FORMAT, "format_version": FORMAT_VERSION,
            "created_at": datetime.now(UTC).isoformat(timespec="seconds"),
            "software_version": version.__version__, "software_commit": version.commit()}


def _continuous(model: LimModel) -> tuple[dict | None, str | None]:
    try:
        ac, bc = model.continuous()
    except LimError as exc:
        return None, str(exc)
    return {"A": ac.tolist(), "B": bc.tolist(), "C": model.C.tolist(),
            "D": model.D.tolist()}, None


def model_to_dict(model: LimModel) -> dict:
    """JSON-serialisable form of a model (discrete and continuous forms, names, provenance)."""
    for name in ("A", "B", "C", "D"):
        if not np.all(np.isfinite(getattr(model, name))):
            raise LimError(f"model matrix {name} has NaN or inf: refusing to export it")
    cont, why = _continuous(model)
    return {
        "format": FORMAT, "format_version": FORMAT_VERSION,
        "ts_s": float(model.ts_s), "order": model.order,
        "A": model.A.tolist(), "B": model.B.tolist(), "C": model.C.tolist(),
        "D": model.D.tolist(),
        "continuous": cont, "continuous_error": why,
        "discretisation": DISCRETISATION, "state_names": state_names(model),
        "input_names": list(model.input_names), "input_units": list(model.input_units),
        "output_names": list(model.output_names), "output_units": list(model.output_units),
        "operating_point": model.operating_point, "provenance": model.provenance,
        "input_map": None if model.input_map is None else model.input_map.to_dict(),
        "integrator_states": list(model.integrator_states), "excited": list(model.excited),
        "channel": model.channel, "identification": model.identification,
        "checks": model.checks,
        # the along-track loss of a turn, added to the linear part's output (a merged model)
        **({"turn_geometry": model.turn_geometry} if model.turn_geometry else {}),
    }


def model_from_dict(d: dict) -> LimModel:
    """Inverse of :func:`model_to_dict`.

    Raises
    ------
    BadInput
        Not a lim model, a newer format version, or a missing key.
    """
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise BadInput("not a lim model (missing \"format\": \"lim-model\")")
    if d.get("format_version", 0) > FORMAT_VERSION:
        raise BadInput(f"lim model format version {d['format_version']} is newer than this "
                       f"lim reads ({FORMAT_VERSION}); upgrade lim")
    try:
        n = int(d["order"])
        return LimModel(
            A=np.array(d["A"], dtype=float).reshape(n, n),
            B=np.array(d["B"], dtype=float).reshape(n, len(d["input_names"])),
            C=np.array(d["C"], dtype=float).reshape(len(d["output_names"]), n),
            D=np.array(d["D"], dtype=float).reshape(len(d["output_names"]),
                                                    len(d["input_names"])),
            ts_s=float(d["ts_s"]), input_names=tuple(d["input_names"]),
            input_units=tuple(d["input_units"]), output_names=tuple(d["output_names"]),
            output_units=tuple(d["output_units"]), operating_point=dict(d["operating_point"]),
            # a file without the commit was written before lim kept it: unknown, not ours
            provenance=_channels_with_rule({"software_commit": None, **d["provenance"]}),
            input_map=None if not d.get("input_map") else InputMap.from_dict(d["input_map"]),
            integrator_states=tuple(d.get("integrator_states") or ()),
            excited=tuple(d.get("excited") or ()), channel=d.get("channel"),
            identification=with_holdout_rule(d.get("identification")),
            checks=dict(d.get("checks") or {}),
            turn_geometry=d.get("turn_geometry") or None)
    except KeyError as exc:
        raise BadInput(f"lim model is missing the key {exc.args[0]!r}") from None


def with_holdout_rule(identification: dict | None) -> dict:
    """A channel's identification record with the hold-out rule it was split by: one
    recorded without it was split by store id
    (:data:`~lim.core.ident.identification.LEGACY_HOLDOUT_RULE`), so its provenance says so
    and is never read as the content-key rule's."""
    out = dict(identification or {})
    if ("holdout_ids" in out or "estimation_ids" in out) and "holdout_rule" not in out:
        out["holdout_rule"] = LEGACY_HOLDOUT_RULE
    return out


def _channels_with_rule(provenance: dict) -> dict:
    """A merged model's provenance, each channel's record with its hold-out rule."""
    channels = provenance.get("channels")
    if not isinstance(channels, dict):
        return provenance
    return {**provenance, "channels": {
        ch: ({**c, "identification": with_holdout_rule(c.get("identification"))}
             if isinstance(c, dict) and isinstance(c.get("identification"), dict) else c)
        for ch, c in channels.items()}}


# ---------------------------------------------------------------- writing

def _arrays(model: LimModel) -> dict[str, np.ndarray]:
    out = {"A": model.A, "B": model.B, "C": model.C, "D": model.D,
           "Ts": np.array(float(model.ts_s))}
    try:
        out["Ac"], out["Bc"] = model.continuous()
    except LimError:
        pass
    return out


def file_document(model: LimModel) -> dict:
    """What every file holds: :func:`model_to_dict` and the ``exported`` header
    (:func:`exported_header`)."""
    return {**model_to_dict(model), "exported": exported_header()}


def export_json(model: LimModel, path: str | os.PathLike) -> Path:
    """Write the model as JSON (exact float round trip)."""
    text = json.dumps(file_document(model), indent=1, allow_nan=False)
    return write_atomic(path, lambda f: f.write(text.encode()))


def export_mat(model: LimModel, path: str | os.PathLike) -> Path:
    """Write a MATLAB ``.mat`` (v5) file with what ``ss(A, B, C, D, Ts)`` needs, and more:
    the names (``StateName`` too), units, ``Discretisation``, ``Format`` and
    ``FormatVersion``, ``CreatedAt``, the exporting lim's ``SoftwareVersion`` and
    ``SoftwareCommit``, the provenance (trials and decisions), identification and checks as
    JSON strings, and the whole document as ``Model`` (what :func:`load_mat` reads)."""
    d = file_document(model)
    head = d["exported"]

    def cell(values):
        return np.array(list(values), dtype=object).reshape(-1, 1)

    content: dict[str, object] = dict(_arrays(model))
    content.update(InputName=cell(model.input_names), OutputName=cell(model.output_names),
                   InputUnit=cell(model.input_units), OutputUnit=cell(model.output_units),
                   StateName=cell(d["state_names"]), Discretisation=DISCRETISATION,
                   Format=FORMAT, FormatVersion=float(FORMAT_VERSION),
                   CreatedAt=head["created_at"], SoftwareVersion=head["software_version"],
                   SoftwareCommit=head["software_commit"],
                   OperatingPoint={k: float(v) for k, v in model.operating_point.items()},
                   Provenance=json.dumps(d["provenance"]),
                   Identification=json.dumps(d["identification"]),
                   InputMap=json.dumps(d["input_map"]),
                   IntegratorStates=np.array(model.integrator_states, dtype=float),
                   Checks=json.dumps(d["checks"]),
                   ContinuousError=d["continuous_error"] or "",
                   Model=json.dumps(d, allow_nan=False))
    return write_atomic(path, lambda f: scipy.io.savemat(f, content, oned_as="column"))


def export_npz(model: LimModel, path: str | os.PathLike) -> Path:
    """Write an ``.npz`` with the arrays and a ``meta`` JSON string (:func:`load_npz`)."""
    meta = json.dumps(file_document(model), allow_nan=False)
    arrays: dict[str, Any] = _arrays(model)  # Any: savez reads **kwds as allow_pickle too
    return write_atomic(path, lambda f: np.savez(f, meta=np.array(meta), **arrays))


def export(model: LimModel, path: str | os.PathLike, fmt: str | None = None,
           overwrite: bool = False, protected: Iterable[str | os.PathLike] = ()) -> Path:
    """Write in ``fmt`` (``json``, ``mat``, ``npz``; default from the file's suffix).

    ``protected`` are the databases the caller works on (never written over, nor their
    ``-wal``/``-shm``: :func:`lim.core.base.output_file.check_output`).

    Raises
    ------
    BadInput
        ``path`` is a directory, exists (without ``overwrite``), is a database or its
        companion, or its suffix names another format than ``fmt``; the format is unknown.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import numpy as np
    >>> from lim.core import LimModel, export
    >>> from lim.core.ident.export import load_json
    >>> m = LimModel(A=np.eye(1), B=np.ones((1, 1)), C=np.ones((1, 1)), D=np.zeros((1, 1)),
    ...              ts_s=1.0, input_names=("du",), output_names=("y",))
    >>> path = export(m, pathlib.Path(tempfile.mkdtemp()) / "lim-model.json")
    >>> back = load_json(path)
    >>> bool(np.array_equal(back.A, m.A)), back.ts_s
    (True, 1.0)
    """
    target = Path(path)
    if target.is_dir() or not target.name:
        raise BadInput(f"{str(path)!r} is a directory, give a file name", param="path",
                       value=str(path))
    suffix = target.suffix.lstrip(".").lower()
    given, fmt = fmt, fmt or suffix
    writers = {"json": export_json, "mat": export_mat, "npz": export_npz}
    if fmt not in writers:
        raise BadInput(f"unknown format {fmt!r} (expected one of {', '.join(FORMATS)})",
                       param="fmt" if given else "path", value=fmt)
    if suffix in writers and suffix != fmt:
        raise BadInput(f"{target.name!r} names a .{suffix} file but the format is {fmt}; "
                       f"name it .{fmt}", param="path", value=str(path))
    check_output(path, overwrite=overwrite, protected=protected)
    return writers[fmt](model, path)


# ---------------------------------------------------------------- reading

def load_json(path: str | os.PathLike) -> LimModel:
    """Read a model written by :func:`export_json`."""
    return _from_file(_read_json(path, "model"), path)


def _read_json(path: str | os.PathLike, what: str):
    """The JSON document of a model or family file (bounded read); a missing file or bad
    JSON is a :class:`BadInput` naming the file (and the line and column)."""
    try:
        return json.loads(read_bounded_text(path, MODEL_LIMIT_BYTES))
    except FileNotFoundError:
        raise BadInput(f"the {what} file does not exist", source=Source(str(path))) from None
    except json.JSONDecodeError as exc:
        raise BadInput(f"not valid JSON ({exc.msg})",
                       source=Source(str(path), exc.lineno, exc.colno)) from None


def _from_file(d, path) -> LimModel:
    """:func:`model_from_dict` of a file's document, its errors naming the file."""
    try:
        return model_from_dict(d)
    except BadInput as exc:
        raise exc.replace(source=Source(str(path))) from None


def load_mat(path: str | os.PathLike) -> LimModel:
    """Read a model written by :func:`export_mat` (its ``Model`` document: bit for bit)."""
    try:
        content = scipy.io.loadmat(path)
    except FileNotFoundError:
        raise BadInput("the model file does not exist", source=Source(str(path))) from None
    except (ValueError, OSError) as exc:  # scipy's word for a file that is no .mat
        raise BadInput(f"not a MATLAB .mat file ({exc})", source=Source(str(path))) from None
    if "Model" not in content:
        raise BadInput("a .mat without the lim model document (written by lim before "
                       "format version 3, or not by lim)", source=Source(str(path)))
    return _from_file(json.loads(str(content["Model"].item())), path)


def load_npz(path: str | os.PathLike) -> LimModel:
    """Read a model written by :func:`export_npz`."""
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
    except FileNotFoundError:
        raise BadInput("the model file does not exist", source=Source(str(path))) from None
    return _from_file(meta, path)


# ---------------------------------------------------------------- a family of LIMs

FAMILY_FORMAT = "lim-family"
FAMILY_FORMAT_VERSION = 1
SCHEDULE_VARIABLES = ("u_mps",)
"""What a family is scheduled by: the steady speed of each member's operating point [m/s]
(every LIM's ``operating_point`` carries it; the MPC measures it in the loop)."""


@dataclass(frozen=True)
class LimFamily:
    """LIMs identified at several operating points and the variable that schedules them.

    Attributes
    ----------
    members : tuple of LimModel
        One per point, in increasing order of the scheduling variable.
    variable : str
        The scheduling variable, a key of every member's ``operating_point`` (``u_mps``).
    points : tuple of float
        Its value at each member's operating point (strictly increasing).
    """
    members: tuple[LimModel, ...]
    variable: str = "u_mps"
    points: tuple[float, ...] = ()

    @classmethod
    def of(cls, members: Iterable[LimModel], variable: str = "u_mps") -> LimFamily:
        """The family of ``members`` sorted by ``variable`` (read from their operating
        points).

        Raises
        ------
        BadInput
            A member without the variable in its operating point, two members at one point,
            or no member.
        """
        docs = [model_to_dict(m) for m in members]
        points = [d["operating_point"].get(variable) for d in docs]
        if any(not isinstance(p, (int, float)) for p in points):
            raise BadInput(f"every member's operating point must give {variable!r}",
                           param="members", value=points)
        order = sorted(range(len(points)), key=lambda k: points[k])
        return family_from_dict({"format": FAMILY_FORMAT,
                                 "format_version": FAMILY_FORMAT_VERSION,
                                 "members": [docs[k] for k in order],
                                 "schedule": {"variable": variable,
                                              "points": [points[k] for k in order]}})


def family_to_dict(family: LimFamily) -> dict:
    """JSON-serialisable form: ``schedule`` (``variable``, ``points``, each member's
    ``operating_points``) and ``members`` (each :func:`model_to_dict`)."""
    return {"format": FAMILY_FORMAT, "format_version": FAMILY_FORMAT_VERSION,
            "schedule": {"variable": family.variable, "points": list(family.points),
                         "operating_points": [dict(m.operating_point)
                                              for m in family.members]},
            "members": [model_to_dict(m) for m in family.members]}


def is_family(d) -> bool:
    """Whether a decoded JSON document is a family file (else a single model's)."""
    return isinstance(d, dict) and d.get("format") == FAMILY_FORMAT


def family_from_dict(d: dict) -> LimFamily:
    """Inverse of :func:`family_to_dict`.

    Raises
    ------
    BadInput
        ``param`` the field at fault: not a family, a newer version, no members, an unknown
        scheduling variable, points that are not numbers, not as many as the members, not
        strictly increasing, or not the members' own operating points; a member that is not
        a lim model (``members[k]``), or members of other inputs, outputs or sample times.

    Examples
    --------
    >>> import numpy as np
    >>> from lim.core import LimModel
    >>> def at(u):
    ...     return LimModel(A=np.eye(1), B=np.ones((1, 1)), C=np.ones((1, 1)),
    ...                     D=np.zeros((1, 1)), ts_s=1.0, input_names=("du",),
    ...                     output_names=("y",), operating_point={"u_mps": u})
    >>> family = LimFamily.of([at(1.2), at(1.0)])
    >>> family.points
    (1.0, 1.2)
    >>> family_from_dict({**family_to_dict(family), "members": []})
    Traceback (most recent call last):
    ...
    lim.core.base.errors.BadInput: members: a family needs at least one member
    """
    if not is_family(d):
        raise BadInput(f"not a lim family (missing \"format\": \"{FAMILY_FORMAT}\")",
                       param="format")
    if d.get("format_version", 0) > FAMILY_FORMAT_VERSION:
        raise BadInput(f"lim family format version {d['format_version']} is newer than this "
                       f"lim reads ({FAMILY_FORMAT_VERSION}); upgrade lim",
                       param="format_version")
    members = d.get("members")
    if not isinstance(members, list) or not members:
        raise BadInput("a family needs at least one member", param="members")
    schedule = d.get("schedule")
    if not isinstance(schedule, dict):
        raise BadInput("missing: a table of variable and points", param="schedule")
    variable = schedule.get("variable")
    if variable not in SCHEDULE_VARIABLES:
        raise BadInput(f"unknown scheduling variable {variable!r} (known: "
                       f"{', '.join(SCHEDULE_VARIABLES)})", param="schedule.variable",
                       value=variable)
    points = _schedule_points(schedule.get("points"), len(members))
    models = []
    for k, doc in enumerate(members):
        try:
            models.append(model_from_dict(doc))
        except BadInput as exc:
            raise exc.replace(param=f"members[{k}]") from None
    _check_members(models, variable, points)
    return LimFamily(tuple(models), variable, points)


def _schedule_points(points, n_members: int) -> tuple[float, ...]:
    if not isinstance(points, list) or not all(
            isinstance(p, (int, float)) and not isinstance(p, bool) and np.isfinite(p)
            for p in points):
        raise BadInput("must be a list of finite numbers", param="schedule.points",
                       value=points)
    if len(points) != n_members:
        raise BadInput(f"{len(points)} points for {n_members} members",
                       param="schedule.points", value=points)
    if any(b <= a for a, b in zip(points, points[1:], strict=False)):
        raise BadInput("must be strictly increasing", param="schedule.points", value=points)
    return tuple(float(p) for p in points)


def _check_members(models: list[LimModel], variable: str, points: tuple[float, ...]) -> None:
    first = models[0]
    for k, (m, p) in enumerate(zip(models, points, strict=True)):
        own = m.operating_point.get(variable)
        if not isinstance(own, (int, float)) or abs(float(own) - p) > 1e-9 * max(1.0, abs(p)):
            raise BadInput(f"member {k} is at {variable} = {own!r}, the schedule says {p!r}",
                           param="schedule.points", value=list(points))
        if (m.input_names, m.output_names, m.ts_s) != (first.input_names, first.output_names,
                                                        first.ts_s):
            raise BadInput(f"member {k} has inputs {list(m.input_names)}, outputs "
                           f"{list(m.output_names)} at {m.ts_s} s; member 0 "
                           f"{list(first.input_names)}, {list(first.output_names)} at "
                           f"{first.ts_s} s", param=f"members[{k}]")


def export_family(family: LimFamily, path: str | os.PathLike, overwrite: bool = False,
                  protected: Iterable[str | os.PathLike] = ()) -> Path:
    """Write a family as one JSON file (``lim-family.json``; the ``exported`` header beside
    ``schedule`` and ``members``), atomically.

    Raises
    ------
    BadInput
        As :func:`export`: a directory, an existing file without ``overwrite``, a database.
    """
    check_output(path, overwrite=overwrite, protected=protected)
    text = json.dumps({**family_to_dict(family), "exported": exported_header()}, indent=1,
                      allow_nan=False)
    return write_atomic(path, lambda f: f.write(text.encode()))


def load_family(path: str | os.PathLike) -> LimFamily:
    """Read a family written by :func:`export_family` (errors name the file and the field)."""
    d = _read_json(path, "family")
    try:
        return family_from_dict(d)
    except BadInput as exc:
        raise exc.replace(source=Source(str(path))) from None
