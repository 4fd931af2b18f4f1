"""store.views.model_summaries: every model's headline checks without decoding its matrices."""

from __future__ import annotations

import json

import pytest
from tui_model_testdata import make_model_db

from lim.data import Store


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    path = tmp_path_factory.mktemp("summaries") / "models.db"
    info = make_model_db(path)
    return path, info


def test_summaries_carry_the_stored_checks(db):
    path, info = db
    with Store.open(path, create=False) as store:
        summaries = store.views.model_summaries()
        rows = {r["id"]: r for r in store.models.list()}
        by_id = {s["id"]: s for s in summaries}
        assert [s["id"] for s in summaries] == sorted(rows)
        m = info["models"]
        n = by_id[m["n"]]
        stored = rows[m["n"]]["payload"]["checks"]
        assert (n["kind"], n["channel"], n["order"], n["ts_s"]) == ("simo", "n", 2, 1.0)
        assert n["created_at"] == rows[m["n"]]["created_at"]
        assert n["trials"] == 6
        assert n["headline"]["from_rest"] == stored["from_rest"]
        assert n["headline"]["kstep"] == stored["kstep"]
        assert n["headline"]["worst_step_error_pct"] == 3.0
        assert n["stable"] is True and n["integrators"] == 1
        assert n["max_non_integrator"] == pytest.approx(stored["poles"]["max_non_integrator"])
        bad = by_id[m["n_unstable"]]
        assert bad["stable"] is False and bad["unstable"] == 1
        assert bad["spectral_radius"] == pytest.approx(1.02)


def test_a_merge_is_summarised_from_its_validations(db):
    path, info = db
    with Store.open(path, create=False) as store:
        mimo = {s["id"]: s for s in store.views.model_summaries()}[info["models"]["mimo"]]
        labels = {v["label"]: v["fit"] for v in store.models.validations(info["models"]["mimo"])}
    assert mimo["kind"] == "mimo" and mimo["channel"] is None
    assert mimo["simo_model_ids"] == {"n": info["models"]["n"],
                                      "delta": info["models"]["delta"]}
    assert mimo["trials"] == 12  # both channel models' trials
    assert sorted(c["label"] for c in mimo["checks"]) == sorted(labels)
    # no combined trials: each output's fit from the held-out set that fits it
    head = mimo["headline"]["from_rest"]["pooled"]
    assert head["dx"] == labels["holdout n"]["from_rest"]["pooled"]["dx"]
    assert head["dpsi"] == labels["holdout delta"]["from_rest"]["pooled"]["dpsi"]
    assert mimo["stable"] is True
    # validated on no combined trial: the board marks it
    from lim.tui.screens.model_board_screen import combined_cell

    assert mimo["combined_trials"] == 0 and str(combined_cell(mimo)) == "0 !"
    channel = {s["id"]: s for s in store_summaries(path)}[info["models"]["n"]]
    assert channel["combined_trials"] is None and str(combined_cell(channel)) == ""


def store_summaries(path):
    with Store.open(path, create=False) as store:
        return store.views.model_summaries()


def test_the_board_shows_the_worst_trial_beside_the_pooled_fit():
    from lim.tui.screens.model_board_screen import worst_cell, worst_of

    head = {"from_rest": {"pooled": {"dx": 96.0, "dy": 81.0},
                          "worst": {"dx": 90.0, "dy": -62.0},
                          "worst_trial": {"dx": 4, "dy": 17}}}
    assert str(worst_cell(head)) == "-62.0 #17"
    assert worst_of(head) == " · worst trial #17 -62.0 %"
    old = {"from_rest": {"pooled": {"dx": 96.0}, "worst": {"dx": 90.0}}}  # before the ids
    assert str(worst_cell(old)) == "90.0" and str(worst_cell(None)) == "-"


def test_a_model_without_checks_is_listed_as_not_checked(tmp_path):
    payload = {"format": "lim-model", "A": [[0.5]], "checks": {}}
    with Store.open(tmp_path / "bare.db") as store:
        mid = store.models.save("mimo", None, 1, 1.0, payload)
        (s,) = store.views.model_summaries()
    assert s["id"] == mid and s["headline"] is None and s["checks"] == []
    assert s["stable"] is None and s["trials"] is None
    assert json.dumps(s)  # plain data (a board or --json can show it as is)
