"""Identified models (``store.models``): the ``models`` table, the checks of each model on
trial sets (``validations``) and the append-only record of every model file written for use
(``exports``)."""

from __future__ import annotations

import builtins
import os
from collections.abc import Sequence

from lim.core.base import version
from lim.core.base.errors import BadInput
from lim.core.base.names import check_name
from lim.data.errors import DamagedRecord, UnknownId
from lim.data.records import from_json, to_json, utc_now
from lim.data.sql import Connected, all_rows, inserted_id, one

MODEL_KINDS = ("simo", "mimo")
EXPORT_FORMATS = ("json", "mat", "npz")


class Models:
    """Store and read models, their validations and exports (``store.models``)."""

    def __init__(self, store: Connected):
        self._store = store

    # ----------------------------------------------------------------- models

    def save(self, kind: str, channel: str | None, order: int, ts_s: float,
             payload: dict, options: dict | None = None,
             provenance: dict | None = None, fit: dict | None = None) -> int:
        """Store an identified model; returns its id.

        ``payload`` holds the matrices (numpy arrays become lists), ``provenance`` the
        trial ids, plant hash, campaign, etc. (the software version and commit are added,
        unless given: the lim that made the model).
        """
        _check_kind(kind)
        if channel is not None:
            check_name("channel", channel)
        if int(order) != order or order < 0:
            raise BadInput(f"expected a whole number >= 0, got {order!r}", param="order",
                           value=order)
        if not ts_s > 0:
            raise BadInput(f"expected > 0, got {ts_s!r}", param="ts_s", value=ts_s)
        stamp = version.commit()  # before the write: git may run, once per process
        prov = {"software_version": version.__version__, "software_commit": stamp,
                **(provenance or {})}
        with self._store._write() as c:
            return inserted_id(c.execute(
                "INSERT INTO models (kind, channel, model_order, ts_s, payload, options, "
                "provenance, fit, software_version, software_commit, created_at) VALUES "
                "(?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (kind, channel, int(order), float(ts_s), to_json(payload), to_json(options),
                 to_json(prov), to_json(fit), version.__version__, stamp,
                 utc_now())))

    def get(self, model_id: int) -> dict:
        """Keys: id, kind, channel, order, ts_s, payload, options, provenance, fit,
        software_version, created_at, software_commit (JSON columns decoded; the commit
        ``None``: unknown)."""
        with self._store._read() as c:
            row = one(c, "SELECT * FROM models WHERE id = ?", (model_id,))
        if row is None:
            raise UnknownId(f"no such model {model_id!r} in {self._store.path}",
                            param="model_id", value=model_id)
        return _model(row, self._store.path)

    def latest(self, kind: str, channel: str | None = None) -> dict | None:
        """The newest model of ``kind`` (and ``channel`` when given), or ``None``."""
        sql, params = "SELECT * FROM models WHERE kind = ?", [kind]
        if channel is not None:
            sql += " AND channel = ?"
            params.append(channel)
        with self._store._read() as c:
            row = one(c, sql + " ORDER BY id DESC LIMIT 1", params)
        return None if row is None else _model(row, self._store.path)

    def list(self, kind: str | None = None) -> builtins.list[dict]:
        """Every model (of ``kind`` when given), oldest first, as :meth:`get` returns it."""
        sql, params = "SELECT * FROM models", []
        if kind is not None:
            sql, params = sql + " WHERE kind = ?", [kind]
        with self._store._read() as c:
            return [_model(r, self._store.path) for r in all_rows(c, sql + " ORDER BY id",
                                                                  params)]

    # ----------------------------------------------------------------- validations

    def save_validation(self, model_id: int, fit: dict, trial_ids: Sequence[int],
                        label: str | None = None) -> int:
        """Store a model's checks (a JSON document: fits per output, poles, steps) on
        ``trial_ids``; returns its id."""
        with self._store._write() as c:
            self._require_model(c, model_id)
            return inserted_id(c.execute(
                "INSERT INTO validations (model_id, label, fit, trial_ids, created_at) "
                "VALUES (?, ?, ?, ?, ?)", (model_id, label, to_json(fit),
                                           to_json([int(i) for i in trial_ids]),
                                           utc_now())))

    def validations(self, model_id: int) -> builtins.list[dict]:
        """Validations of a model, oldest first (fit and trial_ids decoded)."""
        with self._store._read() as c:
            rows = all_rows(c, "SELECT * FROM validations WHERE model_id = ? ORDER BY id",
                            (model_id,))
        for r in rows:
            r["fit"], r["trial_ids"] = from_json(r["fit"]), from_json(r["trial_ids"])
        return rows

    # ----------------------------------------------------------------- exports

    def record_export(self, model_id: int, path: str | os.PathLike, fmt: str, who: str,
                      via: str) -> int:
        """Record that model ``model_id`` was written to ``path`` (kept absolute) in ``fmt``
        by ``who`` through ``via`` (the program); returns the record's id. Append-only."""
        if fmt not in EXPORT_FORMATS:
            raise BadInput(f"expected one of {', '.join(EXPORT_FORMATS)}, got {fmt!r}",
                           param="fmt", value=fmt)
        if not isinstance(who, str) or not who.strip():
            raise BadInput(f"must be a non-empty name, got {who!r}", param="who", value=who)
        if not isinstance(via, str) or not via.strip():
            raise BadInput(f"expected the program's name, got {via!r}", param="via",
                           value=via)
        stamp = version.commit()  # before the write: git may run, once per process
        with self._store._write() as c:
            self._require_model(c, model_id)
            return inserted_id(c.execute(
                "INSERT INTO exports (model_id, path, format, who, via, at, software_version, "
                "software_commit) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                (int(model_id), os.path.abspath(os.fspath(path)), fmt, who.strip(), via,
                 utc_now(), version.__version__, stamp)))

    def exports(self, model_id: int | None = None) -> builtins.list[dict]:
        """The export records (of ``model_id`` when given), oldest first. Keys: id,
        model_id, path, format, who, via, at, software_version, software_commit."""
        sql, params = "SELECT * FROM exports", []
        if model_id is not None:
            sql, params = sql + " WHERE model_id = ?", [model_id]
        with self._store._read() as c:
            return all_rows(c, sql + " ORDER BY id", params)

    def last_exports(self) -> dict[int, dict]:
        """Model id -> its most recent export record, for the models exported at least
        once."""
        with self._store._read() as c:
            rows = all_rows(c, "SELECT e.* FROM exports e JOIN (SELECT model_id, max(id) AS id "
                               "FROM exports GROUP BY model_id) m ON e.id = m.id ORDER BY e.id")
        return {r["model_id"]: r for r in rows}

    def latest_export(self, kind: str | None = None) -> dict | None:
        """The most recent export record (of a model of ``kind`` when given), or ``None``."""
        sql, params = "SELECT e.* FROM exports e JOIN models m ON m.id = e.model_id", []
        if kind is not None:
            _check_kind(kind)
            sql, params = sql + " WHERE m.kind = ?", [kind]
        with self._store._read() as c:
            return one(c, sql + " ORDER BY e.id DESC LIMIT 1", params)

    def _require_model(self, c, model_id) -> None:
        if not c.execute("SELECT 1 FROM models WHERE id = ?", (model_id,)).fetchone():
            raise UnknownId(f"no such model {model_id!r} in {self._store.path}",
                            param="model_id", value=model_id)


def _check_kind(kind: str) -> None:
    if kind not in MODEL_KINDS:
        raise BadInput(f"expected simo or mimo, got {kind!r}", param="kind", value=kind)


def _model(row: dict, path: str = "") -> dict:
    out = dict(row)
    out["order"] = out.pop("model_order")
    for k in ("payload", "options", "provenance", "fit"):
        try:
            out[k] = from_json(out[k])
        except (ValueError, TypeError) as exc:
            raise DamagedRecord(f"{path}: model {out['id']}: its stored {k} cannot be decoded "
                                f"({exc})") from None
    return out
