"""Four-eyes review: two independent reviewers per trial, their agreement (Cohen's kappa worked
by hand on ten trials), the disagreement queue settled by a third reviewer or jointly, and
identification from agreed or resolved trials only."""

from __future__ import annotations

import json
import sqlite3

import pytest
from test_migration import _schema_2
from test_store import PLANT, PLANT_HASH, make_trial

from lim.core.base.errors import BadInput
from lim.core.cli.main import main
from lim.core.pipeline.workflow import channel_trials
from lim.core.screening.agreement import PASSED_CELL, agreement, cohen_kappa
from lim.data import Store

#: Ten trials: 1-6 channel n (2, 4, 6 fail max_abs_dx), 7-10 channel delta (pass), and the
#: verdicts of the two reviewers.
ANN = "a r a r a a a a r a"
BOB = "a r a a a r a r r a"


def _verdicts(text: str) -> list[str]:
    return ["approve" if v == "a" else "reject" for v in text.split()]


def _seed(path, four_eyes: bool = True) -> Store:
    store = Store.open(path)
    cid = store.campaigns.create("review", {}, PLANT, PLANT_HASH)
    pairs = [make_trial(k, "n", fail="max_abs_dx" if k % 2 == 0 else None) for k in range(1, 7)]
    pairs += [make_trial(k, "delta") for k in range(7, 11)]
    store.trials.add([p[0] for p in pairs], [p[1] for p in pairs], PLANT, PLANT_HASH,
                     campaign_id=cid)
    if four_eyes:
        store.decisions.require_reviewers(2, cid)
    return store


@pytest.fixture
def reviewed(tmp_path):
    """The ten trials decided by ann (first) and bob (as second)."""
    store = _seed(tmp_path / "four.db")
    for tid, (a, b) in enumerate(zip(_verdicts(ANN), _verdicts(BOB), strict=True), start=1):
        store.decisions.decide(tid, a, "ann")
        store.decisions.decide(tid, b, "bob", role="second")
    yield store
    store.close()


def test_kappa_per_channel_and_criterion_as_worked_by_hand(reviewed):
    a = agreement(reviewed.decisions.reviewed_trials())
    # overall: both approve 1 3 5 7 10, ann only 6 8, bob only 4, both reject 2 9;
    # p_o = 7/10, p_e = 0.7 * 0.6 + 0.3 * 0.4 = 0.54, kappa = 0.16 / 0.46
    assert a["overall"]["table"] == [[5, 2], [1, 2]]
    assert a["overall"]["observed"] == pytest.approx(0.7)
    assert a["overall"]["expected"] == pytest.approx(0.54)
    assert a["overall"]["kappa"] == pytest.approx(0.16 / 0.46)
    # n (1-6): p_o = 4/6, p_e = 20/36 -> 1/4; delta (7-10): p_o = 3/4, p_e = 1/2 -> 1/2
    assert a["by_channel"]["n"]["kappa"] == pytest.approx(0.25)
    assert a["by_channel"]["delta"]["kappa"] == pytest.approx(0.5)
    # max_abs_dx (2 4 6): one agreement in three, p_e = 5/9 -> -1/2; passed: 10/17
    assert a["by_criterion"]["max_abs_dx"]["kappa"] == pytest.approx(-0.5)
    assert a["by_criterion"][PASSED_CELL]["kappa"] == pytest.approx(10 / 17)
    assert a["against_screening"] == {
        "ann": {"approve_passed": 6, "approve_failed": 1, "reject_passed": 1,
                "reject_failed": 2},
        "bob": {"approve_passed": 5, "approve_failed": 1, "reject_passed": 2,
                "reject_failed": 2}}
    assert [(c["channel"], c["criterion"], c["disagreements"], c["pairs"])
            for c in a["disagree_most"]] == [("n", "max_abs_dx", 2, 3),
                                             ("delta", PASSED_CELL, 1, 4)]
    assert a["queue"] == [4, 6, 8] and a["status"]["agreed"] == 7


def test_kappa_is_undefined_when_both_gave_one_verdict_throughout():
    assert cohen_kappa([("approve", "approve")] * 3)["kappa"] is None
    assert cohen_kappa([])["pairs"] == 0


def test_the_store_keeps_both_decisions_and_refuses_a_third_plain_one(reviewed):
    review = reviewed.decisions.review(4)
    assert (review.status, review.first.reviewer, review.second.reviewer) == (
        "disputed", "ann", "bob")
    with pytest.raises(BadInput, match="already decided by two reviewers") as exc:
        reviewed.decisions.decide(1, "reject", "cy")  # agreed: nothing to resolve
    assert exc.value.param == "role"
    with pytest.raises(BadInput, match="first decision"):
        reviewed.decisions.decide(4, "approve", "ann", role="second")
    with pytest.raises(BadInput, match="one of its two reviewers"):
        reviewed.decisions.decide(4, "approve", "bob", role="resolution")
    with pytest.raises(BadInput, match="not disputed"):
        reviewed.decisions.decide(1, "reject", "cy", role="resolution")
    e = reviewed.decisions.decide(4, "reject", "cy")  # a third on a disputed trial
    j = reviewed.decisions.decide(6, "approve", "ann+bob", role="joint")
    assert (e.role, j.role) == ("resolution", "joint")
    states = {t: reviewed.decisions.review(t) for t in (4, 6, 8)}
    assert [(s.status, s.verdict) for s in states.values()] == [
        ("resolved", "reject"), ("resolved", "approve"), ("disputed", None)]
    roles = [x.role for x in reviewed.decisions.history(4)]
    assert roles == ["first", "second", "resolution"]  # every decision kept, with its role


def test_identification_takes_agreed_and_resolved_trials_unless_told_otherwise(reviewed):
    # n: agreed approve 1 3 5; 4 (bob approved last) and 6 (ann approved, bob rejected)
    assert reviewed.trials.approved("n") == [1, 3, 5]
    assert reviewed.trials.approved("n", any_decision=True) == [1, 3, 4, 5]
    reviewed.decisions.decide(6, "approve", "cy", role="resolution")
    assert reviewed.trials.approved("n") == [1, 3, 5, 6]


def test_a_second_reviewer_may_decide_first_and_a_bulk_decision_takes_roles(tmp_path):
    with _seed(tmp_path / "b.db") as store:
        store.decisions.decide_group([1, 2, 3], "approve", "bob", role="second")
        store.decisions.decide(1, "approve", "ann")  # the first slot was still empty
        store.decisions.decide_group([2, 3], "reject", "ann")
        assert [store.decisions.review(t).status for t in (1, 2, 3, 4)] == [
            "agreed", "disputed", "disputed", "pending"]
        assert store.trials.approved("n") == [1]


def test_the_batch_approval_is_no_reviewer_and_an_undo_takes_back_ones_own_slot(tmp_path):
    with _seed(tmp_path / "c.db") as store:
        assert store.decisions.approve_pending([1, 2], "auto") == [1, 2]
        assert store.decisions.review(1).status == "pending"
        assert store.trials.approved("n") == [] and store.trials.approved("n", True) == [1, 2]
        with pytest.raises(BadInput, match="approved by two reviewers") as exc:
            channel_trials(store, "n")
        assert exc.value.hint.param == "any_decision"
        store.decisions.decide(1, "approve", "ann")
        store.decisions.decide(1, "reject", "bob")
        store.decisions.undo(1, "ann", own=True)  # bob's decision came later: ann's own
        review = store.decisions.review(1)
        assert (review.status, review.first, review.second.reviewer) == ("awaiting", None,
                                                                         "bob")


def test_a_batch_approval_made_before_two_reviewers_were_required_is_no_reviewer(tmp_path):
    """The batch approves passing trials, then the campaign is switched to four eyes: its
    approvals (reviewer auto, no role) do not fill a slot."""
    with _seed(tmp_path / "b.db", four_eyes=False) as store:
        assert store.decisions.approve_pending([1, 3], "auto") == [1, 3]
        store.decisions.require_reviewers(2)
        assert store.decisions.review(1).status == "pending"
        store.decisions.decide(1, "approve", "ann")
        review = store.decisions.review(1)
        assert (review.status, review.first.reviewer) == ("awaiting", "ann")
        assert store.trials.approved("n") == []  # ann alone is one reviewer of two


def test_one_reviewer_campaigns_refuse_a_role_and_keep_the_old_rule(tmp_path):
    with _seed(tmp_path / "d.db", four_eyes=False) as store:
        store.decisions.decide(1, "approve", "ann")
        assert store.decisions.review(1) is None and store.trials.approved("n") == [1]
        with pytest.raises(BadInput, match="requires one reviewer"):
            store.decisions.decide(1, "approve", "bob", role="second")
        assert len(store.decisions.history(1)) == 1


def test_a_schema_6_database_migrates_keeping_every_decision(tmp_path):
    path = tmp_path / "v6.db"
    _schema_2(path, 6)
    with sqlite3.connect(path) as conn:
        conn.execute("INSERT INTO campaigns (id, name, settings, created_at) VALUES "
                     "(1, 'old', '{}', '2026-01-01T00:00:00.000Z')")
        conn.execute("UPDATE trials SET campaign_id = 1")
        conn.execute("INSERT INTO decisions (trial_id, event, verdict, reviewer, at) VALUES "
                     "(1, 'decide', 'approve', 'bob', '2026-01-03T00:00:00.000Z')")
        before = conn.execute("SELECT * FROM decisions ORDER BY id").fetchall()
    with Store.open(path) as store:
        assert store.schema_version == 7
        assert [(e.reviewer, e.verdict, e.role) for e in store.decisions.history(1)] == [
            ("ann", "reject", None), ("bob", "approve", None)]
        assert store.decisions.review(1) is None and store.trials.approved("n") == []
        store.decisions.require_reviewers(2)  # the old decisions: bob's stands as first
        assert store.decisions.review(1).first.reviewer == "bob"
    with sqlite3.connect(path) as conn:
        after = conn.execute("SELECT * FROM decisions ORDER BY id").fetchall()
        assert [row[:-1] for row in after] == before and {r[-1] for r in after} == {None}
        with pytest.raises(sqlite3.IntegrityError, match="append-only"):
            conn.execute("UPDATE decisions SET role = 'second'")


def _cli(capsys, *argv):
    code = main(list(argv))
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_the_cli_decides_as_second_and_reports_the_agreement(tmp_path, capsys):
    db = str(tmp_path / "cli.db")
    _seed(tmp_path / "cli.db", four_eyes=False).close()
    code, out, err = _cli(capsys, "agreement", "--require", "2", "--db", db)
    assert code == 0, err
    assert "10 trials in four-eyes review: 10 pending" in out.replace("\n", " ")
    for tid, a in enumerate(_verdicts(ANN), start=1):
        assert _cli(capsys, "decide", str(tid), a, "--reviewer", "ann", "--db", db)[0] == 0
    code, out, err = _cli(capsys, "identify", "--channel", "n", "--db", db)
    assert code == 2 and "approved by two reviewers" in err and "use --any-decision" in err
    for tid, b in enumerate(_verdicts(BOB), start=1):
        code, out, err = _cli(capsys, "decide", str(tid), b, "--reviewer", "bob",
                              "--as-second", "--db", db)
        assert code == 0, err
    assert "four eyes: your decision is the second; agreed on approve" in " ".join(out.split())
    code, out, err = _cli(capsys, "decide", "4", "approve", "--reviewer", "ann", "--as-second",
                          "--db", db)
    assert code == 2 and "you made its first decision" in err and len(err.splitlines()) == 1
    code, out, _ = _cli(capsys, "agreement", "--db", db, "--json")
    doc = json.loads(out)
    assert doc["overall"]["kappa"] == pytest.approx(0.16 / 0.46) and doc["queue"] == [4, 6, 8]
    code, out, _ = _cli(capsys, "agreement", "--db", db)
    assert "Cohen's kappa overall: 0.35 (70 % of 10 agree)" in out
    assert "disagreement queue: 3 disputed trials (4, 6, 8)" in out
    code, out, err = _cli(capsys, "decide", "8", "reject", "--reviewer", "ann",
                          "--role", "resolution", "--db", db)
    assert code == 2 and "use --role joint together" in err


def test_the_agreement_examples_run_as_written():
    import doctest

    import lim.core.screening.agreement as module

    assert doctest.testmod(module).failed == 0


def test_the_report_has_the_agreement_table_only_with_second_decisions(reviewed, tmp_path):
    from lim.core.report import build_report, gather_report

    html = (tmp_path / "r.html")
    build_report(gather_report(reviewed, mpc=False), html)
    section = html.read_text().split('id="four-eyes"')[1].split("</section>")[0]
    assert "<td class=l>all trials</td><td>10</td><td>0.348</td><td>70.0 %</td>" in section
    assert "<td class=l>max_abs_dx</td><td>3</td><td>-0.500</td>" in section
    assert "Disagreement queue: 3 disputed trials (4, 6, 8)" in section
    with _seed(tmp_path / "one.db") as store:
        store.decisions.decide(1, "approve", "ann")
        assert gather_report(store, mpc=False)["four_eyes"] is None


def test_the_filter_finds_the_disagreement_queue(reviewed):
    from lim.data.trial_filter import TrialFilter

    queue = TrialFilter.parse("review=disputed")
    assert reviewed.trials.ids(queue) == [4, 6, 8] and queue.describe() == "review=disputed"
    assert reviewed.trials.ids(TrialFilter.parse("review=agreed,channel=delta")) == [7, 9, 10]
    group = reviewed.decisions.decide_group(queue, "reject", "cy")  # a third: resolutions
    assert group.count == 3 and reviewed.trials.ids(queue) == []
    assert {e.role for t in (4, 6, 8) for e in reviewed.decisions.history(t)[-1:]} == {
        "resolution"}
    with pytest.raises(BadInput, match="review='split'"):
        TrialFilter.parse("review=split")


def test_an_undo_by_event_takes_back_the_first_reviewers_decision_under_the_second(reviewed):
    first = reviewed.decisions.history(2)[0]
    undo = reviewed.decisions.undo(2, "ann", event_id=first.id)  # bob's came later
    assert undo.cancels == first.id and reviewed.decisions.review(2).status == "awaiting"
    assert reviewed.decisions.current(2).reviewer == "bob"


def test_check_finds_a_review_cache_that_differs_from_the_history(reviewed):
    from lim.data.check import check_database

    assert check_database(reviewed.path).ok
    with sqlite3.connect(reviewed.path) as conn:
        conn.execute("UPDATE trials SET review = 'agreed', review_verdict = 'approve' "
                     "WHERE id = 4")
    report = check_database(reviewed.path)
    assert report.decision_mismatch == [4] and not report.ok
