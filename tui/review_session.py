"""The trials under review: the filtered, sorted set the trials table shows, and the review's
walk through it, paged in from the store, with the decoded trials read ahead.

The app owns one :class:`ReviewSession` (the app owns the state, the screens are views of
it): the trials screen sets its filters and order and shows its pages; the review screen
walks its list (``n``/``p``, ``j``, ``g``, ``/``) and reads decoded trials from its cache,
which a worker fills with the neighbours of the trial shown. Plain Python over the store: no
Textual (tests/test_tui_session.py drives it without a terminal).

The table holds only the pages fetched so far (:data:`PAGE` rows each, filtered and sorted in
SQL; a sweep cell, std and period, is selected here from its channel's rows). The review must
walk the same set to its end, not the rows loaded so far: :class:`ReviewList` is that set,
its length from ``store.trials.count`` and its ids paged in with ``store.trials.list``
(``limit``/``offset``) as navigation reaches them. A review walks a snapshot of the set as it
was when the review opened: a decision that moves a trial out of a "pending" filter must not
shift the trials after it (an offset page read after it would skip one). So a filter on the
decision, which the review itself changes, is paged in whole at once (ids only, a few ms for
10,000 trials); other filters are paged lazily.

Positions are kept by trial id (the list maps ids to positions), so a list read again (live
updates from other processes) or walked in another order (``j`` following the table's sort)
needs no change to the callers.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass

from lim.core.base.usertext import clean
from lim.data.trial_filter import MAX_ID, TrialFilter, merge_ranges

PAGE = 200
"""Rows (or ids) read per query: a page of 200 takes a few ms on 10,000 trials."""

CACHE_SIZE = 8
"""Decoded trials kept (the one shown, its neighbours read ahead, the last few seen)."""

FILTERS = ("channel", "verdict", "decision", "std", "period_s")
"""The trials table's filters: channel, verdict (passed, failed or changed: the latest
re-screening flipped it), decision (pending, approve, reject) and a sweep cell (std, period)."""

SORT_KEYS = ("id", "channel", "std", "period_s", "seed", "passed", "failed_criteria",
             "decision", "reviewer", "decided_at")
"""Columns the store sorts by (lim.data.trials.ORDER_COLUMNS shown in the table)."""

PENDING_CHUNK = 500
"""Ids of the list checked for a standing decision per query (``j``)."""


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

    def store_args(self) -> dict:
        args: dict = {"channel": self.channel, "passed": self.passed, "decision": self.decision}
        if self.changed:
            args["where"] = TrialFilter(changed=True)
        return args

    @property
    def cell(self) -> bool:
        return self.std is not None or self.period_s is not None

    def in_cell(self, row: dict) -> bool:
        """Whether a trial row of the store lies in the query's sweep cell."""
        return ((self.std is None or _same(row["std"], self.std))
                and (self.period_s is None or _same(row["period_s"], self.period_s)))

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
        rows = self._rows(None, 0)
        if self.query.cell:
            rows = [r for r in rows if self.query.in_cell(r)]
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


# -- search and pending ------------------------------------------------------------------------

def search_trials(store, text: str) -> list[int]:
    """Ids of the trials whose comments or failed criteria contain ``text``, ascending.

    Case-insensitive for ASCII letters (SQLite's ``LIKE``); ``%`` and ``_`` match
    themselves. Every comment of the history counts (decide, undo and comment events), and
    the failed criteria's names (e.g. ``max_abs_``) and a screening failure's text: the
    store's search (:class:`lim.data.TrialFilter`), one SQL query.
    """
    text = text.strip()
    if not text:
        return []
    return store.trials.ids(TrialFilter(search=text))


def pending_in_order(store, rows: ReviewList, start: int, skip: int | None = None,
                     reviewer: str | None = None) -> tuple[int | None, bool]:
    """The first trial of ``rows`` without a decision (of ``reviewer``'s to make:
    :func:`pending_among`) from position ``start`` to the end, then from the start
    (``skip`` never counts). Returns ``(id, wrapped)``."""
    n = len(rows)
    for lo, hi, wrapped in ((start, n, False), (0, min(start, n), True)):
        for offset in range(lo, hi, PENDING_CHUNK):
            ids = [rows.id_at(k) for k in range(offset, min(offset + PENDING_CHUNK, hi))]
            pending = pending_among(store, [i for i in ids if i is not None], reviewer)
            for i in ids:
                if i in pending and i != skip:
                    return i, wrapped
    return None, False


def pending_among(store, ids: list[int], reviewer: str | None = None) -> set[int]:
    """Those of ``ids`` without a standing decision (read now, not from the snapshot); with
    ``reviewer``, also the four-eyes trials no reviewer decided (the batch's approval is no
    reviewer's) and those awaiting a second decision that ``reviewer`` has not made (the one
    standing decision is another reviewer's)."""
    found: set[int] = set()
    ids = [int(i) for i in ids]
    for start in range(0, len(ids), PENDING_CHUNK):
        ranges = merge_ranges([(i, i) for i in ids[start:start + PENDING_CHUNK]])
        found.update(store.trials.ids(TrialFilter(ids=ranges, decision="pending")))
        if reviewer is not None:  # four eyes: no reviewer yet (the batch's approval is none)
            found.update(store.trials.ids(TrialFilter(ids=ranges, review="pending")))
            awaiting = store.trials.list(where=TrialFilter(ids=ranges, review="awaiting"))
            found.update(r["id"] for r in awaiting if r.get("reviewer") != reviewer)
    return found


# -- decoded trials ------------------------------------------------------------------------------

class TrialCache:
    """Decoded trials (signals and verdict), the last :data:`CACHE_SIZE` asked for.

    Read from the UI thread and from the read-ahead worker: the lock guards the table only,
    never a decode, so the screen never waits for the worker's trial.
    """

    def __init__(self, store, size: int = CACHE_SIZE) -> None:
        self.store = store
        self.size = size
        self._trials: OrderedDict[int, object] = OrderedDict()
        self._lock = threading.Lock()

    def __contains__(self, trial_id: int) -> bool:
        with self._lock:
            return trial_id in self._trials

    def get(self, trial_id: int):
        """The decoded trial ``trial_id`` (from the cache, else read from the store).

        Raises
        ------
        LimError
            No such trial, or its record cannot be decoded.
        """
        with self._lock:
            trial = self._trials.get(trial_id)
            if trial is not None:
                self._trials.move_to_end(trial_id)
                return trial
        trial = self.store.trials.get(trial_id)
        with self._lock:
            self._trials[trial_id] = trial
            while len(self._trials) > self.size:
                self._trials.popitem(last=False)
        return trial


# -- the session ---------------------------------------------------------------------------------

class ReviewSession:
    """The trials table's filtered, sorted set and the review's walk through it.

    The table: :attr:`filters`, :attr:`order_by` / :attr:`descending`; :meth:`restart`
    counts the set again, :meth:`next_page` reads its next rows. The walk (:meth:`open`): the
    :class:`ReviewList` walked (:attr:`list`: the set, or a search's matches), the trial shown
    (:attr:`trial_id`, its :attr:`position` in the list, ``None`` when it is not in it) and
    :attr:`trials`, the decoded trials' cache.
    """

    def __init__(self, store, reviewer: str | None = None) -> None:
        self.store = store
        self.reviewer = reviewer
        """The analyst: in a four-eyes campaign a trial another reviewer decided once is
        still pending for them (``j``)."""
        self.filters: dict = dict.fromkeys(FILTERS)
        self.order_by = "id"
        self.descending = False
        self.total = 0
        """Trials in the table's set (all pages)."""
        self.loaded = 0
        """Rows of the set read into the table so far."""
        self.exhausted = False
        """Whether the last page was read."""
        self._cell_rows: list[dict] | None = None
        self.list: ReviewList | None = None
        """The list ``n``/``p`` walk: the set the review opened on, or a search's matches."""
        self.base_list: ReviewList | None = None
        """The set the review opened on (a search replaces :attr:`list`)."""
        self.trial_id: int | None = None
        """The trial shown."""
        self.position: int | None = None
        """Position of the trial shown in :attr:`list` (``None``: not in it, see ``g``)."""
        self.left_at = 0
        """Position the analyst left the list at (``g`` to a trial not in it)."""
        self.trials = TrialCache(store)
        self.wrapped = False
        """Whether the last :meth:`next_pending` wrapped to the start of the list."""

    # -- the table's set -------------------------------------------------------------------

    def query_args(self) -> dict:
        """Filters the store applies in SQL: channel, passed, decision (and changed)."""
        f = self.filters
        passed = {"passed": True, "failed": False}.get(f["verdict"])
        args: dict = {"channel": f["channel"], "passed": passed, "decision": f["decision"]}
        if f["verdict"] == "changed":
            args["where"] = TrialFilter(changed=True)
        return args

    @property
    def cell_filter(self) -> bool:
        """Whether a sweep cell (std, period) is selected (filtered here, not in SQL)."""
        return self.filters["std"] is not None or self.filters["period_s"] is not None

    def order(self) -> str:
        """The store's ``order_by`` (``-`` prefixed for descending)."""
        return ("-" if self.descending else "") + self.order_by

    def query(self) -> TrialQuery:
        """The table's filtered, sorted set (all of it, not the rows loaded)."""
        f = self.filters
        args = self.query_args()
        return TrialQuery(args["channel"], args["passed"], args["decision"], f["std"],
                          f["period_s"], self.order(), changed="where" in args)

    def set_filters(self, **filters) -> None:
        """Set some filters, the others cleared (names: :data:`FILTERS`)."""
        unknown = set(filters) - set(FILTERS)
        if unknown:
            raise TypeError(f"unknown trial filter(s): {', '.join(sorted(unknown))}")
        self.filters = {k: filters.get(k) for k in FILTERS}

    def set_filter(self, name: str, value) -> bool:
        """Set one filter; whether it changed."""
        if self.filters[name] == value:
            return False
        self.filters[name] = value
        return True

    def cycle_sort(self) -> None:
        """The next sort column (:data:`SORT_KEYS`)."""
        i = SORT_KEYS.index(self.order_by) if self.order_by in SORT_KEYS else -1
        self.order_by = SORT_KEYS[(i + 1) % len(SORT_KEYS)]

    def sort_by(self, key: str) -> bool:
        """Sort by ``key``, ascending; by the same key again, reversed. Whether ``key`` is a
        sort column."""
        if key not in SORT_KEYS:
            return False
        if key == self.order_by:
            self.descending = not self.descending
        else:
            self.order_by, self.descending = key, False
        return True

    def cell_words(self) -> str:
        """The sweep cell selected, e.g. ``std 0.6, period 10 s`` (``""``: none)."""
        f = self.filters
        parts = [f"std {f['std']:g}" if f["std"] is not None else "",
                 f"period {f['period_s']:g} s" if f["period_s"] is not None else ""]
        return ", ".join(p for p in parts if p)

    # -- the table's pages -----------------------------------------------------------------

    def restart(self) -> None:
        """Count the set again (a few ms); :meth:`next_page` starts from its first row."""
        # a sweep cell is selected from its channel's rows (10,000 rows: tens of ms, only
        # on demand)
        self._cell_rows = self._all_cell_rows() if self.cell_filter else None
        self.total = (len(self._cell_rows) if self._cell_rows is not None
                      else self.store.trials.count(**self.query_args()))
        self.loaded = 0
        self.exhausted = False

    def _all_cell_rows(self) -> list[dict]:
        query = self.query()
        rows = self.store.trials.list(**self.query_args(), order_by=self.order())
        return [r for r in rows if query.in_cell(r)]

    def next_page(self) -> list[dict]:
        """The next :data:`PAGE` rows of the set (store rows, as the table shows them)."""
        if self._cell_rows is not None:
            rows = self._cell_rows[self.loaded:self.loaded + PAGE]
        else:
            rows = self.store.trials.list(**self.query_args(), order_by=self.order(),
                                          limit=PAGE, offset=self.loaded)
        self.loaded += len(rows)
        self.exhausted = len(rows) < PAGE
        return rows

    def selection(self) -> tuple[TrialFilter, str]:
        """The table's set as a store :class:`TrialFilter` and in words (bulk decisions and
        re-screening act on it).

        A sweep cell (std, period) is filtered here, not in SQL: its trials are given by id.
        """
        args = self.query_args()
        where = TrialFilter(channel=args["channel"], passed=args["passed"],
                            decision=args["decision"], changed=True if "where" in args else None)
        text = where.in_words()
        if self.cell_filter:
            rows = self._cell_rows if self._cell_rows is not None else self._all_cell_rows()
            ids = [r["id"] for r in rows]
            text = ("" if where.is_empty() else text + ", ") + f"cell {self.cell_words()}"
            # no trial in the cell: an id that is never stored (callers check the count first)
            where = where.replace(ids=merge_ranges([(i, i) for i in ids]) if ids
                                  else ((MAX_ID, MAX_ID),))
        return where, ("all trials" if text == "all trials" else text)

    # -- the review's walk -----------------------------------------------------------------

    def open(self, trial_id: int, ids: list[int] | None = None) -> None:
        """Start a review at ``trial_id``: walking ``ids``, else the table's whole set (a
        snapshot, see the module)."""
        self.list = (ReviewList(ids=list(ids)) if ids is not None
                     else ReviewList(self.store, self.query()))
        self.base_list = self.list
        self.left_at = 0
        self.trial_id = trial_id
        self.position = self.list.index(trial_id)

    def walk(self, ids: list[int]) -> None:
        """Walk ``ids`` from now on (the trial shown stays)."""
        self.list = self.base_list = ReviewList(ids=list(ids))
        self.position = self.list.index(self.trial_id)

    def __len__(self) -> int:
        return len(self.list) if self.list is not None else 0

    def show(self, trial_id: int):
        """Make ``trial_id`` the trial shown; returns it decoded (cache first).

        Raises
        ------
        LimError
            No such trial, or its record cannot be decoded (nothing changes then).
        """
        trial = self.trials.get(trial_id)
        self.trial_id = trial_id
        self.position = self.list.index(trial_id) if self.list is not None else None
        return trial

    def step(self, delta: int) -> int | None:
        """The trial ``delta`` places from the one shown (``n``, ``p``); off the list (after
        ``g``), from where the walk left it. ``None`` past either end."""
        if self.position is None:
            i = self.left_at + 1 if delta > 0 else self.left_at
        else:
            i = self.position + delta
        return self.list.id_at(i)

    def leave_for(self, trial_id: int) -> bool:
        """``g``: the walk leaves the list for ``trial_id`` (``n``/``p`` come back where it
        was left); whether ``trial_id`` is in the list.

        Raises
        ------
        LimError
            No such trial (the walk stays where it is).
        """
        self.trials.get(trial_id)
        if self.position is not None:
            self.left_at = self.position
        return self.list.index(trial_id) is not None

    def neighbours(self) -> list[int]:
        """The trials after and before the one shown (read ahead while it is in view)."""
        if self.position is None:
            return []
        out = [self.list.id_at(self.position + 1), self.list.id_at(self.position - 1)]
        return [i for i in out if i is not None]

    def next_pending(self) -> tuple[int | None, bool]:
        """The next trial without a decision, in the list's order (as the table is filtered
        and sorted): after the one shown, then from the list's start (:attr:`wrapped` says
        so), else anywhere (its channel first). Returns ``(id, in_list)``; a trial found
        outside the list is appended to it (``n``/``p`` walk on from there)."""
        here = self.position if self.position is not None else self.left_at
        found, self.wrapped = pending_in_order(self.store, self.list, here + 1,
                                               skip=self.trial_id, reviewer=self.reviewer)
        if found is not None:
            return found, True
        channel = self.trials.get(self.trial_id).channel
        for kwargs in ({"after_id": self.trial_id, "channel": channel}, {"channel": channel},
                       {"after_id": self.trial_id}, {}):
            next_id = self.store.trials.next_pending(**kwargs)
            if next_id is not None and next_id != self.trial_id:
                in_list = self.list.index(next_id) is not None
                if not in_list:
                    self.list.add(next_id)
                return next_id, in_list
        return None, False

    def first_pending_in_table(self, from_id: int | None) -> tuple[int | None, bool]:
        """``j`` on the trials table: the first trial without a decision at or after
        ``from_id`` (the cursor's) in the table's filtered, sorted set, wrapping to its
        start. Returns ``(id, wrapped)``; ``(None, False)`` when the set has none."""
        rows = ReviewList(self.store, self.query())
        start = rows.index(from_id) if from_id is not None else None
        return pending_in_order(self.store, rows, start or 0, reviewer=self.reviewer)

    def after_decision(self, decided_id: int) -> tuple[int | None, bool]:
        """What follows a decision on ``decided_id``: the next trial of the list, else the
        next pending one. Returns ``(id, from_list)``; ``id`` is ``None`` when the list ended
        and no trial is pending."""
        i = self.list.index(decided_id)
        nxt = self.list.id_at(i + 1) if i is not None else None
        if nxt is not None:
            return nxt, True
        return self.next_pending()[0], False

    def search(self, text: str) -> list[int]:
        """Walk the trials whose comments or failed criteria contain ``text``; the matches
        (none: the list stays as it was)."""
        ids = search_trials(self.store, text)
        if ids:
            self.list = ReviewList(ids=ids, title=f"search “{clean(text)}”")
        return ids

    def end_search(self) -> bool:
        """Back to the set the review opened on; whether a search was walked."""
        if self.list is self.base_list:
            return False
        self.list = self.base_list
        self.position = self.list.index(self.trial_id)
        return True
