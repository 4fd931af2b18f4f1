"""``lim-core decide`` on many trials (ids, ranges, --filter, --dry-run, --group G undo) and
``lim-core trials`` with comments, --history, --search and --filter."""

from __future__ import annotations

import json

import pytest
from test_store import PLANT, PLANT_HASH, make_trial

from lim.core.cli.main import main
from lim.data import Store


@pytest.fixture
def db(tmp_path):
    """20 trials: 1-10 channel n (even ids fail max_abs_dx), 11-20 channel delta (pass)."""
    path = tmp_path / "g.db"
    with Store.open(path) as s:
        pairs = [make_trial(k, "n", fail="max_abs_dx" if k % 2 == 0 else None)
                 for k in range(1, 11)] + [make_trial(k, "delta") for k in range(11, 21)]
        s.trials.add([p[0] for p in pairs], [p[1] for p in pairs], PLANT, PLANT_HASH)
    return str(path)


def run(capsys, *argv):
    code = main(list(argv))
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def run_json(capsys, *argv):
    code, out, err = run(capsys, *argv, "--json")
    assert code == 0, err
    return json.loads(out)


def test_ids_and_ranges_make_one_group_with_the_count_against_the_screening(db, capsys):
    code, out, err = run(capsys, "decide", "1-4", "6", "9-10", "approve", "--reviewer", "ann",
                         "--comment", "bulk ok", "--db", db)
    assert code == 0, err
    assert out.split() == ("group 1: approved 7 trials (4 against the screening) of ids 1-4, "
                           "6, 9-10; undo with: lim-core decide --group 1 undo").split()
    with Store.open(db) as s:
        rows = {r["id"]: r["decision"] for r in s.trials.list()}
        assert [k for k, v in rows.items() if v == "approve"] == [1, 2, 3, 4, 6, 9, 10]
        assert {e.group_id for t in (1, 6, 10) for e in s.decisions.history(t)} == {1}


def test_dry_run_prints_the_counts_and_stores_nothing(db, capsys):
    doc = run_json(capsys, "decide", "--filter", "channel=n,passed=no", "approve", "--dry-run",
                   "--db", db)
    assert (doc["count"], doc["against_screening"], doc["dry_run"]) == (5, 5, True)
    code, out, _ = run(capsys, "decide", "--filter", "channel=n", "reject", "--dry-run",
                       "--db", db)
    assert code == 0 and "would have rejected 10 trials (5 against the screening)" in out \
        and "nothing stored" in out
    with Store.open(db) as s:
        assert s.decisions.groups() == [] and s.trials.count(decision="pending") == 20


def test_a_filter_decision_and_its_undo_with_skipped_superseded_trials(db, capsys):
    doc = run_json(capsys, "decide", "--filter", "channel=delta", "reject", "--reviewer",
                   "ann", "--db", db)
    g = doc["group"]
    assert (g["count"], g["against_screening"], g["description"]) == (10, 10, "channel=delta")
    assert run(capsys, "decide", "15", "approve", "--reviewer", "bob", "--db", db)[0] == 0
    undo = run_json(capsys, "decide", "--group", str(g["id"]), "undo", "--reviewer", "ann",
                    "--db", db)
    assert (undo["undone"], undo["skipped"], undo["skipped_trials"]) == (9, 1, [15])
    assert undo["group"]["verdict"] == "undo" and undo["undoes"] == g["id"]
    with Store.open(db) as s:
        decided = {r["id"]: r["decision"] for r in s.trials.list(channel="delta")}
    assert decided == {t: ("approve" if t == 15 else None) for t in range(11, 21)}
    run(capsys, "decide", "12", "approve", "--reviewer", "ann", "--db", db)
    second = run_json(capsys, "decide", "11-13", "approve", "--reviewer", "ann", "--db", db)
    code, out, _ = run(capsys, "decide", "--group", str(second["group"]["id"]), "undo",
                       "--reviewer", "ann", "--db", db)
    assert code == 0 and "took back 3 decisions of group 3" in out


def test_ids_combined_with_a_filter_decide_their_intersection(db, capsys):
    doc = run_json(capsys, "decide", "1-12", "approve", "--filter", "passed=yes",
                   "--reviewer", "ann", "--db", db)
    assert doc["count"] == 7 and doc["description"] == "passed=yes,ids=1-12"
    with Store.open(db) as s:
        decided = [r[0] for r in s.db.execute("SELECT trial_id FROM decisions ORDER BY id")]
    assert decided == [1, 3, 5, 7, 9, 11, 12]


def test_single_id_output_is_unchanged(db, capsys):
    code, out, _ = run(capsys, "decide", "3", "approve", "--reviewer", "ann", "--db", db)
    assert (code, out.strip()) == (0, "trial 3: approve (by ann)")
    doc = run_json(capsys, "decide", "3", "undo", "--reviewer", "ann", "--db", db)
    assert doc["decision"] is None and doc["undone"]["verdict"] == "approve"


def test_trials_json_has_the_standing_comment_and_the_screening(db, capsys):
    run(capsys, "decide", "2", "reject", "--reviewer", "ann", "--comment", "dy [bold]too[/] "
        "small", "--db", db)
    run(capsys, "decide", "1-3", "approve", "--reviewer", "bob", "--db", db)
    run(capsys, "decide", "4", "approve", "--reviewer", "bob", "--comment", "fine", "--db", db)
    doc = run_json(capsys, "trials", "--db", db)
    comments = {t["id"]: t["comment"] for t in doc["trials"]}
    assert comments[2] is None and comments[4] == "fine"  # 2's comment no longer stands
    assert doc["screening"] is None
    assert {"screening_id", "changed", "comment"} <= set(doc["trials"][0])


def test_trials_history_says_who_when_what_comment_and_group(db, capsys):
    run(capsys, "decide", "5", "reject", "--reviewer", "ann", "--comment", "[red]odd[/]",
        "--db", db)
    run(capsys, "decide", "4-6", "approve", "--reviewer", "bob", "--db", db)
    doc = run_json(capsys, "trials", "5", "--history", "--db", db)
    assert [(h["reviewer"], h["event"], h["verdict"], h["comment"], h["group_id"])
            for h in doc["history"]] == [("ann", "decide", "reject", "[red]odd[/]", None),
                                         ("bob", "decide", "approve", None, 1)]
    assert doc["decision"] == "approve" and doc["decided_by"] == "bob"
    code, out, _ = run(capsys, "trials", "5", "--history", "--db", db)
    assert code == 0 and "[red]odd[/]" in out and "trial 5: approve by bob" in out
    assert doc["history"][0]["at"] in out


def test_stored_text_is_shown_as_written_never_as_emoji_or_markup(db, capsys):
    run(capsys, "decide", "5", "reject", "--reviewer", "[$error]", "--comment",
        ":thumbs_up: [bold]ok[/bold]", "--db", db)
    code, out, _ = run(capsys, "trials", "5", "--history", "--db", db)
    assert code == 0 and ":thumbs_up:" in out and "\N{THUMBS UP SIGN}" not in out
    assert "[$error]" in out and "[bold]ok[/bold]" in out


def test_a_comment_or_name_too_long_is_refused_before_it_is_stored(db, capsys):
    code, _, err = run(capsys, "decide", "5", "reject", "--reviewer", "ann", "--comment",
                       "x" * 100_000, "--db", db)
    assert code == 2 and "--comment: is 100,000 characters, at most 10,000" in err
    code, _, err = run(capsys, "decide", "5", "reject", "--reviewer", "a" * 101, "--db", db)
    assert code == 2 and "--reviewer: is 101 characters, at most 100" in err
    code, _, err = run(capsys, "decide", "1-3", "approve", "--reviewer", "ann", "--comment",
                       "y" * 10_001, "--db", db)
    assert code == 2 and "--comment" in err
    assert run_json(capsys, "trials", "5", "--history", "--db", db)["history"] == []
    assert run_json(capsys, "trials", "1", "--history", "--db", db)["history"] == []


def test_trials_search_and_filter(db, capsys):
    run(capsys, "decide", "13", "reject", "--reviewer", "ann", "--comment", "Rudder stuck",
        "--db", db)
    ids = [t["id"] for t in run_json(capsys, "trials", "--search", "rudder", "--db",
                                     db)["trials"]]
    assert ids == [13]
    ids = [t["id"] for t in run_json(capsys, "trials", "--search", "abs_dx", "--channel", "n",
                                     "--db", db)["trials"]]
    assert ids == [2, 4, 6, 8, 10]
    ids = [t["id"] for t in run_json(capsys, "trials", "--filter",
                                     "channel=delta,decision=pending,ids=12-15",
                                     "--db", db)["trials"]]
    assert ids == [12, 14, 15]
    assert [t["id"] for t in run_json(capsys, "trials", "7", "--db", db)["trials"]] == [7]
