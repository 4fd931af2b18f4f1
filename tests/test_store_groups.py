"""Decisions at scale (issue 10, Add 4): groups recorded in one transaction and undone as one,
and the TrialFilter that lists, counts, searches and selects trials in SQL."""

from __future__ import annotations

import sqlite3

import pytest
from test_store import PLANT, PLANT_HASH, make_trial

from lim.core.base.errors import BadInput
from lim.data import Store, TrialFilter, UnknownId
from lim.data.trial_filter import parse_id_ranges


@pytest.fixture
def store(tmp_path):
    """12 trials: 1-6 of channel n (2, 4, 6 failed max_abs_dx), 7-12 of delta (all pass)."""
    with Store.open(tmp_path / "lim.db") as s:
        pairs = [make_trial(k, "n", fail="max_abs_dx" if k % 2 == 0 else None)
                 for k in range(1, 7)] + [make_trial(k, "delta") for k in range(7, 13)]
        s.trials.add([p[0] for p in pairs], [p[1] for p in pairs], PLANT, PLANT_HASH)
        yield s


# ------------------------------------------------------------------ the filter

def test_the_cli_form_parses_every_key_and_reads_back():
    f = TrialFilter.parse("channel=n, passed=no,decision=pending,campaign=3,source=measured,"
                          "ids=1-50;60;51-55,search=too small, changed=yes")
    assert f == TrialFilter(channel="n", passed=False, decision="pending", campaign_id=3,
                            source="measured", ids=((1, 55), (60, 60)), search="too small",
                            changed=True)
    assert TrialFilter.parse(f.describe()) == f
    assert TrialFilter().describe() == "all trials" and TrialFilter().is_empty()


def test_a_comma_that_does_not_start_a_key_belongs_to_the_value():
    assert TrialFilter.parse("search=a,b,channel=n") == TrialFilter(search="a,b", channel="n")
    assert TrialFilter.parse("ids=1-3,7,passed=yes").ids == ((1, 3), (7, 7))


@pytest.mark.parametrize("text, needle", [
    ("colour=red", "unknown key 'colour'"), ("passed=maybe", "passed='maybe'"),
    ("decision=later", "decision='later'"), ("channel=n;x", "channel='n;x'"),
    ("source=lake", "source='lake'"), ("campaign=x", "campaign='x'"),
    ("ids=5-3", "range '5-3' goes down"), ("ids=0", "no such id"), ("ids=a", "'a'"),
    ("channel=", "channel= needs a value"), ("passed", "expected KEY=VALUE"),
    ("", "empty filter"), ("channel=n,channel=delta", "given twice"),
    ("changed=2", "changed='2'"),
])
def test_a_bad_filter_is_one_line_naming_the_key_or_value(text, needle):
    with pytest.raises(BadInput) as exc:
        TrialFilter.parse(text)
    assert (exc.value.param, exc.value.value) == ("filter", text)  # lim-core: --filter
    assert needle in exc.value.message and "\n" not in str(exc.value)


def test_id_ranges_of_the_cli():
    assert parse_id_ranges(["1-50", "60", "70-72", "49-52"]) == ((1, 52), (60, 60), (70, 72))
    for bad, needle in ((["5-3"], "goes down"), (["0"], "no such id"), (["x"], "'x'"),
                        ([], "no ids")):
        with pytest.raises(BadInput, match=needle):
            parse_id_ranges(bad)


def test_keyword_filters_still_work_and_combine_with_a_filter(store):
    assert store.trials.count(channel="n") == 6
    assert store.trials.count(channel="n", passed=False) == 3
    f = TrialFilter(ids=((2, 8),))
    assert [r["id"] for r in store.trials.list(where=f)] == [2, 3, 4, 5, 6, 7, 8]
    assert [r["id"] for r in store.trials.list(channel="n", where=f)] == [2, 3, 4, 5, 6]
    assert store.trials.count(passed=True, where=f) == 4  # 3, 5, 7, 8
    assert store.trials.ids(TrialFilter(channel="delta", ids=((10, 99),))) == [10, 11, 12]
    assert store.trials.next_pending(after_id=3, where=TrialFilter(passed=False)) == 4
    with pytest.raises(BadInput, match="decision"):
        store.trials.list(decision="later")


def test_search_finds_comments_of_the_history_and_failed_criterion_names_in_sql(store):
    store.decisions.decide(7, "reject", "ann", comment="Wobbly 100% at the END")
    store.decisions.comment(8, "bob", "check with_the rudder log")
    store.decisions.decide(9, "approve", "ann")
    assert store.trials.ids(TrialFilter(search="wobbly")) == [7]  # case-insensitive
    assert store.trials.ids(TrialFilter(search="100%")) == [7]    # % is literal
    assert store.trials.ids(TrialFilter(search="with_the")) == [8]
    assert store.trials.ids(TrialFilter(search="wit_")) == []     # _ is literal too
    assert store.trials.ids(TrialFilter(search="abs_dx")) == [2, 4, 6]
    assert store.trials.count(where=TrialFilter(search="max_abs", channel="n",
                                                decision="pending")) == 3


# ------------------------------------------------------------------ groups

def test_a_group_records_one_decision_per_trial_in_one_group(store):
    preview = store.decisions.group_preview(TrialFilter(channel="n"), "approve")
    assert (preview.count, preview.against_screening) == (6, 3)
    assert store.decisions.groups() == []  # a preview stores nothing
    group = store.decisions.decide_group(TrialFilter(channel="n"), "approve", "ann", comment="bulk")
    assert (group.count, group.against_screening, group.verdict) == (6, 3, "approve")
    assert group.description == "channel=n"
    for tid in range(1, 7):
        (event,) = store.decisions.history(tid)
        assert (event.verdict, event.reviewer, event.comment, event.group_id) == (
            "approve", "ann", "bulk", group.id)
    assert store.trials.count(decision="approve") == 6
    assert store.decisions.groups() == [group]
    rejected = store.decisions.decide_group([7, 8, 12], "reject", "bob")
    assert (rejected.count, rejected.against_screening) == (3, 3)
    assert rejected.description == "ids 7-8, 12"
    assert store.decisions.group(rejected.id) == rejected


def test_a_bad_selection_stores_nothing(store):
    for selection, error, needle in (
            ([1, 2, 99, 100, 101], UnknownId, "trials 99-101"), ([], BadInput, "no trials"),
            (TrialFilter(channel="n", passed=True, decision="reject"), BadInput, "no trial "
             "matches 'channel=n,passed=yes,decision=reject'")):
        with pytest.raises(error, match=needle):
            store.decisions.decide_group(selection, "approve", "ann")
    with pytest.raises(BadInput) as exc:
        store.decisions.decide_group([1], "maybe", "ann")
    assert (exc.value.param, exc.value.value) == ("verdict", "maybe")
    with pytest.raises(BadInput) as exc:
        store.decisions.decide_group([1], "approve", " ")
    assert exc.value.param == "reviewer"
    assert store.decisions.groups() == [] and store.trials.count(decision="pending") == 12
    rows = store.db.execute("SELECT count(*) FROM decisions").fetchone()[0]
    assert rows == 0


def test_undo_takes_back_what_still_stands_and_skips_what_was_superseded(store):
    store.decisions.decide(3, "reject", "bob")  # before the group: comes back after the undo
    group = store.decisions.decide_group(range(1, 7), "approve", "ann")
    store.decisions.decide(5, "reject", "bob")  # supersedes the group's decision on 5
    store.decisions.undo(6, "ann", own=True)    # already taken back by hand
    result = store.decisions.undo_group(group.id, "ann", comment="wrong filter")
    assert (result.undone, result.skipped, result.skipped_trials) == (4, 2, [5, 6])
    assert result.group.verdict == "undo" and result.group.undoes == group.id
    decisions = {r["id"]: (r["decision"], r["reviewer"]) for r in store.trials.list()}
    assert decisions[1] == decisions[2] == decisions[4] == (None, None)
    assert decisions[3] == ("reject", "bob") and decisions[5] == ("reject", "bob")
    assert decisions[6] == (None, None)
    undo_events = [e for e in store.decisions.history(1) if e.event == "undo"]
    assert [(e.group_id, e.comment) for e in undo_events] == [(result.group.id,
                                                              "wrong filter")]
    assert store.decisions.group(group.id).undone_by == result.group.id
    with pytest.raises(BadInput, match="already undone"):
        store.decisions.undo_group(group.id, "ann")
    with pytest.raises(BadInput, match="is itself the undo"):
        store.decisions.undo_group(result.group.id, "ann")


def test_undo_of_a_group_refuses_another_reviewer_a_missing_group_and_nothing_left(store):
    group = store.decisions.decide_group([1, 2], "reject", "ann")
    with pytest.raises(BadInput, match="is ann's .* not bob's"):
        store.decisions.undo_group(group.id, "bob")
    with pytest.raises(UnknownId, match="group 99"):
        store.decisions.undo_group(99, "ann")
    store.decisions.decide(1, "approve", "bob")
    store.decisions.decide(2, "approve", "bob")
    with pytest.raises(BadInput, match="nothing to take back, all 2"):
        store.decisions.undo_group(group.id, "ann")
    assert len(store.decisions.groups()) == 1  # nothing stored by the refusals


def test_last_group_is_the_reviewers_newest_not_undone(store):
    assert store.decisions.last_group("ann") is None
    first = store.decisions.decide_group([1, 2], "approve", "ann")
    second = store.decisions.decide_group([3], "reject", "ann")
    store.decisions.decide_group([4], "reject", "bob")
    assert store.decisions.last_group("ann") == second
    store.decisions.undo_group(second.id, "ann")
    assert store.decisions.last_group("ann").id == first.id


def test_standing_comments(store):
    store.decisions.decide(1, "approve", "ann", comment="first look")
    store.decisions.decide(1, "reject", "bob", comment="too small")
    store.decisions.decide(2, "approve", "ann", comment="ok")
    store.decisions.undo(2, "ann", own=True, comment="undo note")
    store.decisions.comment(3, "ann", "ask the lake crew")
    store.decisions.decide(3, "approve", "ann")
    assert store.decisions.standing_comments([1, 2, 3, 4]) == {1: "too small", 2: None,
                                                               3: "ask the lake crew", 4: None}


def test_a_group_of_thousands_is_one_transaction(tmp_path):
    import test_store

    with Store.open(tmp_path / "big.db") as s:
        pairs = [test_store.make_trial(k, duration_s=2.0) for k in range(2500)]
        s.trials.add([p[0] for p in pairs], [p[1] for p in pairs], PLANT, PLANT_HASH)
        group = s.decisions.decide_group(TrialFilter(channel="n"), "reject", "ann")
        assert group.count == 2500
        assert s.trials.count(decision="reject") == 2500
        result = s.decisions.undo_group(group.id, "ann")
        assert result.undone == 2500 and s.trials.count(decision="pending") == 2500
    with sqlite3.connect(tmp_path / "big.db") as conn:
        assert conn.execute("SELECT count(*) FROM decisions").fetchone()[0] == 5000
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    from lim.data.check import check_database

    assert check_database(str(tmp_path / "big.db")).ok
