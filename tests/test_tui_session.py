"""The review session without a terminal: the trials table's set (filters, order, pages, the
selection bulk actions act on) and the review's walk through it (n/p, g, j, a decision, a
search), and the cache of decoded trials the read-ahead fills from another thread."""

from __future__ import annotations

import threading

import pytest
from tui_testdata import make_db

from lim.core.base.errors import LimError
from lim.data import Store
from lim.tui.review_session import PAGE, ReviewSession, TrialCache


@pytest.fixture
def store(tmp_path):
    """Trials 1-6 of channel n: 1, 3, 5 pass, 2, 4, 6 fail; 5 and 6 in the cell std 0.6,
    period 10 s."""
    make_db(tmp_path / "s.db")
    with Store.open(tmp_path / "s.db") as s:
        yield s


@pytest.fixture
def big(tmp_path):
    """230 trials: more than a page."""
    make_db(tmp_path / "big.db", n_trials=230, duration_s=20.0)
    with Store.open(tmp_path / "big.db") as s:
        yield s


def table(session: ReviewSession) -> list[int]:
    """Every id the table shows, page by page, as the trials screen reads them."""
    session.restart()
    ids = []
    while not session.exhausted:
        ids += [r["id"] for r in session.next_page()]
    return ids


def test_the_table_shows_the_filtered_sorted_set_page_by_page(big):
    session = ReviewSession(big)
    session.restart()
    assert session.total == 230 and session.loaded == 0
    first = session.next_page()
    assert [r["id"] for r in first[:3]] == [1, 2, 3] and len(first) == PAGE
    assert session.loaded == PAGE and not session.exhausted
    assert len(session.next_page()) == 30 and session.exhausted
    session.set_filters(verdict="failed")
    session.descending = True
    assert table(session)[:3] == [230, 228, 226] and session.total == 115


def test_filters_a_sweep_cell_and_the_sort_keys(store):
    session = ReviewSession(store)
    session.set_filters(channel="n", std=0.6, period_s=10.0)
    assert table(session) == [5, 6] and session.cell_words() == "std 0.6, period 10 s"
    assert session.set_filter("verdict", "failed") and table(session) == [6]
    assert not session.set_filter("verdict", "failed")  # unchanged
    session.set_filters()
    assert table(session) == [1, 2, 3, 4, 5, 6] and session.cell_words() == ""
    assert session.sort_by("seed") and (session.order_by, session.descending) == ("seed", False)
    assert session.sort_by("seed") and session.descending  # the same column again: reversed
    assert not session.sort_by("no such column")
    session.cycle_sort()
    assert session.order_by == "passed"
    with pytest.raises(TypeError):
        session.set_filters(colour="red")


def test_the_selection_is_the_set_the_table_shows(store):
    """What B (decide all) and C (re-screen) act on: the filter in SQL, a sweep cell by id."""
    session = ReviewSession(store)
    session.set_filters(verdict="failed")
    where, words = session.selection()
    assert store.trials.ids(where) == [2, 4, 6] and "failed" in words
    session.set_filters(std=0.6, period_s=10.0)
    where, words = session.selection()
    assert store.trials.ids(where) == [5, 6] and words.endswith("cell std 0.6, period 10 s")
    session.set_filters(std=0.7)  # no trial in the cell: nothing selected
    assert store.trials.ids(session.selection()[0]) == []
    session.set_filters()
    assert session.selection()[1] == "all trials"


def test_a_review_walks_the_whole_set_past_the_pages_loaded(big):
    session = ReviewSession(big)
    session.set_filters(verdict="failed")
    session.descending = True
    session.restart()
    session.next_page()  # the table holds 115 rows: a review walks all of them
    session.open(6)
    assert len(session) == 115 and session.position == 112
    assert session.step(1) == 4 and session.step(-1) == 8
    session.show(2)
    assert session.position == 114 and session.step(1) is None  # the last one
    session.show(230)
    assert session.step(-1) is None  # the first one
    assert session.neighbours() == [228]


def test_g_leaves_the_list_and_n_p_come_back_where_it_was_left(store):
    session = ReviewSession(store)
    session.open(2, [1, 2, 3])
    assert session.leave_for(5) is False  # not in the list
    session.show(5)
    assert session.position is None and session.neighbours() == []
    assert session.step(1) == 3 and session.step(-1) == 2
    with pytest.raises(LimError):
        session.leave_for(999)  # no such trial: the walk stays
    assert session.trial_id == 5


def test_j_finds_the_next_pending_trial_in_the_list_then_anywhere(store):
    session = ReviewSession(store)
    session.open(1, [1, 2, 3])
    store.decisions.decide(2, "approve", "anna")
    session.show(1)
    assert session.next_pending() == (3, True)
    store.decisions.decide(3, "reject", "anna")
    assert session.next_pending() == (4, False)  # beyond the list: appended to it
    assert session.list.all_ids() == [1, 2, 3, 4]
    for tid in (1, 4, 5, 6):
        store.decisions.decide(tid, "approve", "anna")
    assert session.next_pending() == (None, False)


def test_after_a_decision_the_next_trial_of_the_list_then_the_next_pending(store):
    session = ReviewSession(store)
    session.open(5, [4, 5])
    session.show(4)
    assert session.after_decision(4) == (5, True)
    session.show(5)
    store.decisions.decide(5, "approve", "anna")
    # the end of the list: its first pending trial (the list wraps), then beyond it
    assert session.after_decision(5) == (4, False) and session.wrapped
    store.decisions.decide(4, "approve", "anna")
    assert session.after_decision(5) == (6, False) and not session.wrapped


def test_a_search_replaces_the_list_until_it_is_ended(store):
    store.decisions.comment(5, "bob", "slow DRIFT to port")
    session = ReviewSession(store)
    session.open(1, [1, 2, 3])
    assert session.search("nothing like this") == [] and session.list.all_ids() == [1, 2, 3]
    assert session.search("drift") == [5] and session.list.title == "search “drift”"
    session.show(5)
    assert session.position == 0
    assert session.end_search() and session.list.all_ids() == [1, 2, 3]
    assert session.position is None and not session.end_search()


def test_the_walk_is_a_snapshot_a_decision_does_not_shift(store):
    session = ReviewSession(store)
    session.set_filters(decision="pending")
    session.open(1)
    store.decisions.decide(2, "approve", "anna")  # leaves the pending set
    session.show(1)
    assert session.step(1) == 2 and session.step(5) == 6
    assert session.list.all_ids() == [1, 2, 3, 4, 5, 6]


def test_the_trial_cache_keeps_the_last_trials_asked_for_from_any_thread(store):
    cache = TrialCache(store, size=3)
    reads = []
    original = store.trials.get

    def counted(trial_id):
        reads.append(trial_id)
        return original(trial_id)

    store.trials.get = counted
    assert cache.get(1).id == 1 and cache.get(1).id == 1 and reads == [1]
    threads = [threading.Thread(target=cache.get, args=(k,)) for k in (2, 3, 4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert 1 not in cache and all(k in cache for k in (2, 3, 4))  # the oldest went
    assert sorted(reads) == [1, 2, 3, 4]  # each decoded once
    for k in (3, 4, 2, 5):  # 2 asked for again: 3 is now the oldest
        cache.get(k)
    assert 2 in cache and 3 not in cache
    with pytest.raises(LimError):
        cache.get(999)
