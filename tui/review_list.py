"""The list of trials a review walks: the whole filtered set, paged in from the store.

The trials screen shows a filtered, sorted set page by page (200 rows); the review must walk
the same set to its end, not the rows loaded so far. :class:`ReviewList` is that set: its
length comes from ``store.trials.count`` and its ids are paged in with ``store.trials.list``
(``limit``/``offset``, :class:`lim.data.trials.Trials`) as navigation reaches them.

The list is a snapshot of the set as it was when the review opened: a decision that moves a
trial out of a "pending" filter must not shift the trials after it (an offset page read after
it would skip one). So a filter on the decision, which the review itself changes, is paged in
whole at once (ids only, a few ms for 10,000 trials); other filters are paged lazily.

:func:`search_trials` is the review's search over comments and failed criteria. It is a
small SQL query of its own until the store offers one (swap it then, same signature).
"""

from __future__ import annotations

from dataclasses import dataclass

PAGE = 200
"""Ids paged in per query (the trials screen's page)."""


@dataclass(frozen=True)
class TrialQuery:
    """A filtered, sorted set of trials, as the trials screen shows it.

    ``channel``, ``passed`` and ``decision`` are ``store.trials.list``'s
    filters; ``std`` and ``period_s`` select one sweep cell (compared to 1e-9 relative);
    ``order_by`` is a store column, ``-`` prefixed for descending.
    """

    channel: str | None = None
    passed: bool | None = None
    decision: str | None = None
    std: float | None = None
    period_s: float | None = None
    order_by: str = "id"
    changed: bool = False
    """Only trials whose verdict the latest re-screening flipped."""

    @classmethod
    def of_home(cls, home) -> TrialQuery:
        """The query of the trials screen ``home`` (its filters and sort order)."""
        args = home.query_args()
        return cls(args["channel"], args["passed"], args["decision"], home.filters.get("std"),
                   home.filters.get("period_s"),
                   ("-" if home.descending else "") + home.order_by,
                   changed="where" in args)

    def store_args(self) -> dict:
        args = {"channel": self.channel, "passed": self.passed, "decision": self.decision}
        if self.changed:
            from lim.data.trial_filter import TrialFilter

            args["where"] = TrialFilter(changed=True)
        return args

    @property
    def cell(self) -> bool:
        return self.std is not None or self.period_s is not None

    def describe(self) -> str:
        """The filter in words, e.g. ``channel n · failed · pending``."""
        words = []
        if self.channel:
            words.append(f"channel {self.channel}")
        if self.passed is not None:
            words.append("passed" if self.passed else "failed")
        if self.changed:
            words.append("verdict changed")
        if self.decision:
            words.append({"approve": "approved", "reject": "rejected"}.get(self.decision,
                                                                         self.decision))
        if self.std is not None:
            words.append(f"std {self.std:g}")
        if self.period_s is not None:
            words.append(f"period {self.period_s:g} s")
        return " · ".join(words) or "all trials"


class ReviewList:
    """Trial ids in review order: a fixed list, or a :class:`TrialQuery` paged from a store.

    ``len()`` is the size of the whole set; :meth:`id_at` pages in as needed;
    :meth:`index` is the position of an id (``None`` when the id is not in the set).
    """

    def __init__(self, store=None, query: TrialQuery | None = None,
                 ids: list[int] | None = None, title: str = "") -> None:
        self.store = store
        self.query = query
        self.title = title or (query.describe() if query is not None else "")
        self._ids: list[int] = [] if ids is None else [int(i) for i in ids]
        self._position: dict[int, int] = {tid: k for k, tid in enumerate(self._ids)}
        if query is None:
            self._total = len(self._ids)
        elif query.cell or query.decision is not None:
            self._total = -1
            self._page_all()
        else:
            self._total = store.trials.count(**query.store_args())

    # -- paging ------------------------------------------------------------------------------

    def _rows(self, limit: int | None, offset: int) -> list[dict]:
        q = self.query
        return self.store.trials.list(**q.store_args(), order_by=q.order_by, limit=limit,
                                      offset=offset)

    def _page_all(self) -> None:
        q = self.query
        rows = self._rows(None, 0)
        if q.cell:
            rows = [r for r in rows if (q.std is None or _same(r["std"], q.std))
                    and (q.period_s is None or _same(r["period_s"], q.period_s))]
        self._extend([r["id"] for r in rows])
        self._total = len(self._ids)

    def _extend(self, ids: list[int]) -> None:
        for tid in ids:
            if tid not in self._position:
                self._position[tid] = len(self._ids)
                self._ids.append(tid)

    def _page_in(self, upto: int) -> None:
        """Page in until position ``upto`` is loaded (or the set ends)."""
        while len(self._ids) <= upto and len(self._ids) < self._total:
            page = [r["id"] for r in self._rows(PAGE, len(self._ids))]
            if not page:  # trials deleted meanwhile: the set is shorter than counted
                self._total = len(self._ids)
                break
            self._extend(page)

    # -- access -------------------------------------------------------------------------------

    def __len__(self) -> int:
        return self._total

    @property
    def loaded(self) -> int:
        """Ids paged in so far."""
        return len(self._ids)

    def id_at(self, k: int) -> int | None:
        """The id at position ``k`` (0-based), or ``None`` past either end."""
        if k < 0 or k >= self._total:
            return None
        self._page_in(k)
        return self._ids[k] if k < len(self._ids) else None

    def index(self, trial_id: int) -> int | None:
        """Position of ``trial_id`` in the set, paging in until it is found."""
        while trial_id not in self._position and len(self._ids) < self._total:
            self._page_in(len(self._ids))
        return self._position.get(trial_id)

    def all_ids(self) -> list[int]:
        """Every id of the set, in order (pages in the rest)."""
        self._page_in(self._total - 1)
        return list(self._ids)

    def add(self, trial_id: int) -> int:
        """Append an id the set does not hold (e.g. the next pending trial elsewhere)."""
        if trial_id not in self._position:
            self._page_in(self._total - 1)
            self._extend([trial_id])
            self._total = len(self._ids)
        return self._position[trial_id]


def _same(a: float | None, b: float) -> bool:
    return a is not None and abs(a - b) <= 1e-9 * max(1.0, abs(b))


# -- search ----------------------------------------------------------------------------------

def search_trials(store, text: str) -> list[int]:
    """Ids of the trials whose comments or failed criteria contain ``text``, ascending.

    Case-insensitive for ASCII letters (SQLite's ``LIKE``); ``%`` and ``_`` match
    themselves. Every comment of the history counts (decide, undo and comment events), and
    the failed criteria's names (e.g. ``max_abs_``) and a screening failure's text: the
    store's search (:class:`lim.data.TrialFilter`), one SQL query.
    """
    from lim.data.trial_filter import TrialFilter

    text = text.strip()
    if not text:
        return []
    return store.trials.ids(TrialFilter(search=text))


def pending_among(store, ids: list[int]) -> set[int]:
    """Those of ``ids`` without a standing decision (read now, not from the snapshot)."""
    from lim.data.trial_filter import TrialFilter, merge_ranges

    found: set[int] = set()
    ids = [int(i) for i in ids]
    for start in range(0, len(ids), 500):
        ranges = merge_ranges([(i, i) for i in ids[start:start + 500]])
        found.update(store.trials.ids(TrialFilter(ids=ranges, decision="pending")))
    return found
