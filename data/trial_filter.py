"""Which trials: a filter shared by listing, counting, bulk decisions and re-screening.

:class:`TrialFilter` is a frozen value; :meth:`TrialFilter.to_sql` turns it into a
``WHERE`` clause on ``trials`` (search included: an SQL ``LIKE`` over comments and failed
criterion names, never a Python-side pass). :meth:`TrialFilter.parse` reads the CLI form
``--filter "channel=n,passed=no,decision=pending"``.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

from lim.core.base.errors import BadInput
from lim.core.base.names import check_name

DECISIONS = ("approve", "reject", "pending")
SOURCES = ("simulated", "measured")
REVIEWS = ("pending", "awaiting", "agreed", "disputed", "resolved")
"""Four-eyes review statuses (:data:`lim.core.screening.agreement.STATUSES`)."""
KEYS = ("channel", "passed", "decision", "campaign", "source", "ids", "search", "changed",
        "review")
"""Keys of the CLI form, in the order :meth:`TrialFilter.describe` shows them."""

MAX_ID = 2**63 - 1
MAX_RANGES = 5000

_YES = {"yes": True, "true": True, "1": True, "no": False, "false": False, "0": False}
_KEY_START = re.compile(r"^\s*([A-Za-z_]+)\s*=")


@dataclass(frozen=True)
class TrialFilter:
    """A selection of stored trials; every field ``None`` means "any".

    Attributes
    ----------
    channel : str, optional
        The trials' channel (an input's name, or the combined channel).
    passed : bool, optional
        The current automatic verdict (the latest screening's).
    decision : str, optional
        ``"approve"``, ``"reject"`` or ``"pending"`` (no standing decision).
    campaign_id : int, optional
    source : str, optional
        ``"simulated"`` or ``"measured"``.
    ids : tuple of (int, int), optional
        Inclusive id ranges, e.g. ``((1, 50), (60, 60))``.
    search : str, optional
        Case-insensitive text found in any comment of the trial's decision history or in
        the name of one of its failed criteria.
    changed : bool, optional
        ``True``: the trial's verdict changed in the latest screening; ``False``: it did
        not (or the trial was not in it).
    review : str, optional
        A four-eyes review status (:data:`REVIEWS`); only trials of four-eyes campaigns
        have one (``review=disputed``: the disagreement queue).
    """

    channel: str | None = None
    passed: bool | None = None
    decision: str | None = None
    campaign_id: int | None = None
    source: str | None = None
    ids: tuple[tuple[int, int], ...] | None = None
    search: str | None = None
    changed: bool | None = None
    review: str | None = None

    def __post_init__(self) -> None:
        if self.channel is not None:
            check_name("channel", self.channel)
        if self.decision is not None and self.decision not in DECISIONS:
            raise BadInput(f"expected one of {', '.join(DECISIONS)}, got {self.decision!r}",
                           param="decision", value=self.decision)
        if self.review is not None and self.review not in REVIEWS:
            raise BadInput(f"expected one of {', '.join(REVIEWS)}, got {self.review!r}",
                           param="review", value=self.review)
        if self.source is not None and self.source not in SOURCES:
            raise BadInput(f"expected one of {', '.join(SOURCES)}, got {self.source!r}",
                           param="source", value=self.source)
        if self.ids is not None:
            ranges = tuple((int(a), int(b)) for a, b in self.ids)
            for a, b in ranges:
                if not 1 <= a <= b <= MAX_ID:
                    raise BadInput(f"bad range {a}-{b} (ids start at 1, ranges go up)",
                                   param="ids", value=(a, b))
            object.__setattr__(self, "ids", merge_ranges(ranges))
        if self.search is not None and not self.search.strip():
            raise BadInput("must not be empty", param="search", value=self.search)

    # ------------------------------------------------------------------ building

    @classmethod
    def parse(cls, text: str) -> TrialFilter:
        """Read ``KEY=VALUE,KEY=VALUE`` (keys: :data:`KEYS`).

        A comma not followed by ``KEY=`` belongs to the value, so ``search=a,b`` searches
        ``a,b`` and ``ids=1-50,60`` is two ranges. ``passed`` and ``changed`` take yes/no.

        Raises
        ------
        BadInput
            ``param`` ``filter`` (the expression), the message naming the bad key or value.
        """
        if text is None or not text.strip():
            raise _bad_filter("empty filter; give KEY=VALUE pairs, e.g. "
                              "channel=n,passed=no,decision=pending", text)
        pairs: list[str] = []
        for piece in text.split(","):
            if _KEY_START.match(piece) or not pairs:
                pairs.append(piece)
            else:
                pairs[-1] += "," + piece
        values: dict = {}
        for pair in pairs:
            key, sep, value = pair.partition("=")
            key, value = key.strip().lower(), value.strip()
            if not sep or not key:
                raise _bad_filter(f"expected KEY=VALUE, got {pair.strip()!r} (keys: "
                                  f"{', '.join(KEYS)})", text)
            if key not in KEYS:
                raise _bad_filter(f"unknown key {key!r} (keys: {', '.join(KEYS)})", text)
            name = "campaign_id" if key == "campaign" else key
            if name in values:
                raise _bad_filter(f"key {key!r} given twice", text)
            if not value:
                raise _bad_filter(f"{key}= needs a value", text)
            values[name] = _value(text, key, value)
        try:
            return cls(**values)
        except BadInput as exc:  # a field's error: the key within the expression
            raise _bad_filter(f"{exc.param}: {exc.message}", text) from None

    def replace(self, **changes) -> TrialFilter:
        """A copy with ``changes`` (fields set to ``None`` become "any")."""
        return replace(self, **changes)

    def merged(self, **keywords) -> TrialFilter:
        """A copy with every keyword that is not ``None`` set (the old keyword API)."""
        given = {k: v for k, v in keywords.items() if v is not None}
        return replace(self, **given) if given else self

    def is_empty(self) -> bool:
        return all(getattr(self, f.name) is None for f in fields(self))

    def describe(self) -> str:
        """The filter in the CLI form (``"all trials"`` when empty), for group records."""
        parts = []
        for key in KEYS:
            v = getattr(self, "campaign_id" if key == "campaign" else key)
            if v is None:
                continue
            if isinstance(v, bool):
                v = "yes" if v else "no"
            elif key == "ids":
                v = ";".join(f"{a}" if a == b else f"{a}-{b}" for a, b in v)
            parts.append(f"{key}={v}")
        return ",".join(parts) if parts else "all trials"

    def in_words(self) -> str:
        """The filter for people (``"all trials"`` when empty): ``channel n, passed the
        screening, pending`` — the TUI's wording; :meth:`describe` is the CLI's."""
        parts = []
        if self.channel is not None:
            parts.append(f"channel {self.channel}")
        if self.passed is not None:
            parts.append("passed the screening" if self.passed else "failed the screening")
        if self.decision is not None:
            parts.append({"approve": "approved", "reject": "rejected"}.get(self.decision,
                                                                          self.decision))
        if self.campaign_id is not None:
            parts.append(f"campaign {self.campaign_id}")
        if self.source is not None:
            parts.append(self.source)
        if self.ids is not None:
            parts.append("ids " + ", ".join(f"{a}" if a == b else f"{a}-{b}"
                                               for a, b in self.ids))
        if self.search is not None:
            parts.append(f"matching {self.search!r}")
        if self.changed is not None:
            parts.append("verdict changed" if self.changed else "verdict unchanged")
        if self.review is not None:
            parts.append(f"four eyes {self.review}")
        return ", ".join(parts) if parts else "all trials"

    # ------------------------------------------------------------------ SQL

    def to_sql(self, table: str = "trials") -> tuple[str, list]:
        """``(" WHERE ...", params)`` selecting the filter's rows of ``trials``."""
        t = table
        clauses: list[str] = []
        params: list = []
        if self.channel is not None:
            clauses.append(f"{t}.channel = ?")
            params.append(self.channel)
        if self.passed is not None:
            clauses.append(f"{t}.passed = ?")
            params.append(int(self.passed))
        if self.decision is not None:
            if self.decision == "pending":
                clauses.append(f"{t}.decision IS NULL")
            else:
                clauses.append(f"{t}.decision = ?")
                params.append(self.decision)
        if self.campaign_id is not None:
            clauses.append(f"{t}.campaign_id = ?")
            params.append(int(self.campaign_id))
        if self.source is not None:
            clauses.append(f"{t}.source = ?")
            params.append(self.source)
        if self.ids is not None:
            if len(self.ids) > MAX_RANGES:
                raise BadInput(f"{len(self.ids)} separate ranges, at most {MAX_RANGES}",
                               param="ids")
            parts = []
            for a, b in self.ids:
                if a == b:
                    parts.append(f"{t}.id = ?")
                    params.append(a)
                else:
                    parts.append(f"{t}.id BETWEEN ? AND ?")
                    params += [a, b]
            clauses.append("(" + " OR ".join(parts) + ")")
        if self.search is not None:
            pattern = "%" + _like_escaped(self.search.strip()) + "%"
            clauses.append(f"({t}.failed_criteria LIKE ? ESCAPE '\\' OR {t}.screening_failure "
                           f"LIKE ? ESCAPE '\\' OR EXISTS (SELECT 1 FROM decisions d WHERE "
                           f"d.trial_id = {t}.id AND d.comment LIKE ? ESCAPE '\\'))")
            params += [pattern, pattern, pattern]
        if self.review is not None:
            clauses.append(f"{t}.review = ?")
            params.append(self.review)
        if self.changed is not None:
            latest = ("(SELECT max(id) FROM screenings WHERE completed_at IS NOT NULL)")
            hit = f"({t}.changed = 1 AND {t}.screening_id = {latest})"
            clauses.append(hit if self.changed else f"NOT {hit}")
        return (" WHERE " + " AND ".join(clauses) if clauses else " WHERE 1"), params


# --------------------------------------------------------------------- helpers

def merge_ranges(ranges: Sequence[tuple[int, int]]) -> tuple[tuple[int, int], ...]:
    """Sorted, overlapping and adjacent inclusive ranges joined."""
    out: list[list[int]] = []
    for a, b in sorted(ranges):
        if out and a <= out[-1][1] + 1:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return tuple((a, b) for a, b in out)


def parse_id_ranges(tokens: Sequence[str]) -> tuple[tuple[int, int], ...]:
    """Ids and inclusive ranges: ``["1-50", "60", "70-72"]`` (commas also separate).

    Raises
    ------
    BadInput
        ``param`` ``tokens``, the message naming the token: not a number, below 1, a range
        going down (``5-3``), or nothing given.
    """
    ranges: list[tuple[int, int]] = []
    for token in tokens:
        for item in (s.strip() for s in str(token).split(",")):
            if not item:
                continue
            lo, sep, hi = item.partition("-")
            try:
                a = int(lo)
                b = int(hi) if sep else a
            except ValueError:
                raise BadInput(f"not an id or a range: {item!r}", param="tokens",
                               value=item) from None
            if a < 1 or b > MAX_ID or a > MAX_ID:
                raise BadInput(f"no such id: {item!r} (ids are 1 .. 2**63 - 1)",
                               param="tokens", value=item)
            if b < a:
                raise BadInput(f"range {item!r} goes down; write {b}-{a}", param="tokens",
                               value=item)
            ranges.append((a, b))
    if not ranges:
        raise BadInput("no ids given", param="tokens")
    return merge_ranges(ranges)


def _bad_filter(message: str, text: str | None) -> BadInput:
    """A fault of the filter expression ``text`` (``param`` ``filter``)."""
    return BadInput(message, param="filter", value=text)


def _value(text: str, key: str, value: str):
    if key in ("passed", "changed"):
        try:
            return _YES[value.lower()]
        except KeyError:
            raise _bad_filter(f"{key}={value!r}: expected yes or no", text) from None
    if key == "decision":
        if value not in DECISIONS:
            raise _bad_filter(f"decision={value!r}: expected one of {', '.join(DECISIONS)}",
                              text)
        return value
    if key == "review":
        if value not in REVIEWS:
            raise _bad_filter(f"review={value!r}: expected one of {', '.join(REVIEWS)}", text)
        return value
    if key == "source":
        if value not in SOURCES:
            raise _bad_filter(f"source={value!r}: expected one of {', '.join(SOURCES)}", text)
        return value
    if key == "campaign":
        try:
            v = int(value)
        except ValueError:
            raise _bad_filter(f"campaign={value!r}: expected a campaign id", text) from None
        if not 1 <= v <= MAX_ID:
            raise _bad_filter(f"campaign={value!r}: expected a campaign id", text)
        return v
    if key == "ids":
        try:
            return parse_id_ranges(re.split(r"[;\s]+", value))
        except BadInput as exc:
            raise _bad_filter(f"ids: {exc.message}", text) from None
    if key == "channel":
        try:
            check_name("channel", value)
        except BadInput as exc:
            raise _bad_filter(f"channel={value!r}: {exc.message}", text) from None
        return value
    return value  # search


def _like_escaped(text: str) -> str:
    return text.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
