"""Check sets: which trials a model's figures were computed on, named the same everywhere,
and two models scored on one set (the comparison's fair figures). No Textual here.

A model's checks come per trial set (``store.views.model_summaries``' ``checks``): a channel
model's own checks on its held-out trials, then its validations, each labelled
``holdout n``, ``estimation delta`` or ``combined (...)``. Figures on different sets do not
compare (a merge fits 98.6 % on its channels' held-out trials and 79.5 % on combined ones):
:func:`common_set` picks one set for two models, :func:`score_both` computes it for a model
that lacks it (:func:`lim.core.pipeline.workflow.validate_on`, stored as a validation).
"""

from __future__ import annotations

from lim.core.base.usertext import clean

OWN_CHECKS = "identification ("
"""How the label of the checks stored with a channel model begins (``store.views``)."""


def set_name(label: str | None) -> str:
    """A set's label as the board and the comparison show it: ``held-out n``,
    ``estimation delta``, ``combined``; merged sets joined by ``+``."""
    if not label:
        return "no checks"
    held, parts = [], []
    for part in clean(label).split(" + "):
        word, _, rest = part.partition(" ")
        if word == "holdout":  # several channels' held-out trials read as one set
            held.append(rest)
        elif word == "combined":
            parts.append("combined")
        else:
            parts.append(part)
    return " + ".join(([f"held-out {', '.join(held)}"] if held else []) + parts)


def headline_set(summary: dict) -> tuple[str, int | None] | None:
    """The label and size of the set a board row's figures are on (``None``: unchecked);
    a channel model's own checks read as its held-out (or estimation) trials."""
    head = summary.get("headline")
    if not head:
        return None
    label = head["label"]
    if label.startswith(OWN_CHECKS):
        on = label[len(OWN_CHECKS):].split(" ")[0]
        label = f"{on} {summary.get('channel') or ''}".strip()
    return label, head.get("trials")


def headline_name(summary: dict) -> str:
    """The board's check-set cell: the name of the set its figures are on, and its size
    (``held-out n · 12``)."""
    found = headline_set(summary)
    if found is None:
        return "-"
    return set_name(found[0]) + (f" · {found[1]}" if found[1] else "")


def describe(label: str, n_trials: int | None) -> str:
    """A set named in full: ``held-out n, 12 trials``."""
    count = f", {n_trials} trial{'s' if n_trials != 1 else ''}" if n_trials else ""
    return set_name(label) + count


def _channel_of(label: str) -> str | None:
    word, _, rest = label.partition(" ")
    return rest or None if word in ("holdout", "estimation") else None


def sets_of(store, summary: dict) -> list[dict]:
    """A model's check sets, each ``label``, ``channel`` (None: combined), ``ids`` (the
    trial ids, sorted) and ``part`` (its figures, as in a summary's ``checks``)."""
    out = []
    for part in summary.get("checks") or []:
        label, ids = part["label"], part.get("trial_ids")
        if part["source"] == "model":
            if summary.get("kind") != "simo":
                continue
            label, ids = _own_set(store, summary)
        if ids:
            out.append({"label": label, "channel": _channel_of(label),
                        "ids": sorted(ids), "part": part})
    return out


def _stored(store, summary: dict):
    # lazy: the stored model's reader (identification, SciPy), in the worker thread
    from lim.core.pipeline.workflow import model_from_store

    return model_from_store(store, summary["id"])[1]


def _own_set(store, summary: dict) -> tuple[str, list[int]]:
    """A channel model's own checks as a set: its held-out trials (or its estimation ones,
    where it held none out), read from the stored model."""
    ident = _stored(store, summary).identification or {}
    held = ident.get("holdout_ids") or []
    on = "holdout" if held else "estimation"
    return f"{on} {summary.get('channel')}", list(held or ident.get("estimation_ids") or [])


def trained_on(store, summary: dict) -> set[int]:
    """The trials a model was fitted on: a channel model's estimation trials, a merge's
    channel models' and the combined trials a coupled merge was refined on. A set holding
    any of them is no fair check of that model."""
    model = _stored(store, summary)
    prov = model.provenance or {}
    idents = [model.identification or {}] + [
        (info or {}).get("identification") or {}
        for info in (prov.get("channels") or {}).values()]
    return ({i for ident in idents for i in ident.get("estimation_ids") or []}
            | set(prov.get("coupled_trial_ids") or []))


def fair_sets(store, summaries: tuple[dict, dict]) -> list[dict]:
    """The sets two models can be compared on (:func:`union`), less those holding trials
    either was fitted on."""
    a, b = summaries
    fitted = trained_on(store, a) | trained_on(store, b)
    return [s for s in union(sets_of(store, a), sets_of(store, b))
            if not fitted.intersection(s["ids"])]


def _key(s: dict) -> tuple:
    return s["label"], tuple(s["ids"])


def union(sets_a: list[dict], sets_b: list[dict]) -> list[dict]:
    """Every set of either model, once: those both have first (combined first), then the
    first model's, then the second's."""
    keys_b = {_key(s) for s in sets_b}
    both = [s for s in sets_a if _key(s) in keys_b]
    both.sort(key=lambda s: not s["label"].startswith("combined"))
    seen, out = set(), []
    for s in both + sets_a + sets_b:
        if _key(s) not in seen:
            seen.add(_key(s))
            out.append({k: s[k] for k in ("label", "channel", "ids")})
    return out


def part_on(sets: list[dict], chosen: dict) -> dict | None:
    """The figures a model has on the set ``chosen`` (the latest), ``None`` when none."""
    found = [s["part"] for s in sets if _key(s) == _key(chosen)]
    return found[-1] if found else None


def score_both(store, summaries: tuple[dict, dict], chosen: dict) -> tuple[dict, dict]:
    """Both models' figures on the set ``chosen``: stored ones, else checked now and stored
    as a validation with the set's label. Returns their parts, as in a summary's
    ``checks``."""
    # lazy: identification and the checks (SciPy, about 1 s), in the worker thread
    from lim.core.pipeline.workflow import validate_on

    missing = [s["id"] for s in summaries if part_on(sets_of(store, s), chosen) is None]
    for model_id in missing:
        validate_on(store, model_id, chosen["ids"], chosen["label"], chosen["channel"])
    fresh = {s["id"]: s for s in store.views.model_summaries()} if missing else {}
    parts = []
    for s in summaries:
        s = fresh.get(s["id"], s)
        part = part_on(sets_of(store, s), chosen)
        assert part is not None, "a validation just stored is read back"
        parts.append(part)
    return parts[0], parts[1]
