"""Text from users is data: never markup, never terminal escapes (reviewers, comments)."""

from __future__ import annotations

import asyncio
import json

import pytest
from tui_testdata import make_db

from lim.core.base.usertext import clean
from lim.core.cli.main import main
from lim.data import Store

OSC52 = "\x1b]52;c;aGVsbG8=\x07"
HOSTILE = ["[/]", "[link=https://example.com]x[/link]", f"eve{OSC52}", "\x1b[2J\x1b[Hmallory",
           "bi\u202edi", "tab\there"]


def test_clean_removes_escape_sequences_and_controls_but_keeps_text():
    assert clean(f"a{OSC52}b") == "ab"
    assert clean("\x1b[31mred\x1b[0m") == "red"
    assert clean("x\x00y\x07z\x7f") == "xyz"
    assert clean("bi\u202edi") == "bidi"
    assert clean("two\nlines\tand tab") == "two lines and tab"
    assert clean("Łódź [/] ✔") == "Łódź [/] ✔"
    assert clean(None) == ""


@pytest.fixture
def db(tmp_path):
    path = tmp_path / "u.db"
    make_db(path, n_trials=len(HOSTILE))
    return path


def test_hostile_reviewer_names_and_comments_are_shown_literally_by_the_cli(db, capsys,
                                                                         monkeypatch):
    monkeypatch.setenv("COLUMNS", "240")  # the table has a comment column: no ellipsis
    for tid, name in enumerate(HOSTILE, start=1):
        code = main(["decide", str(tid), "approve", "--reviewer", name, "--comment", name,
                     "--db", str(db)])
        out, err = capsys.readouterr()
        assert code == 0, err  # the decision is stored and the command says so
        assert "\x1b" not in out and "\x07" not in out
    assert main(["trials", "--db", str(db)]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert "\x1b" not in out and "[/]" in out and "[link=" in out
    assert main(["trials", "--db", str(db), "--json"]) == 0
    stored = [t["reviewer"] for t in json.loads(capsys.readouterr().out)["trials"]]
    assert stored == HOSTILE  # data is kept exactly as given


def test_hostile_reviewer_names_do_not_break_lim_tui(db):
    with Store.open(db) as store:
        for tid, name in enumerate(HOSTILE, start=1):
            store.decisions.decide(tid, "reject", name, comment=name)
    asyncio.run(_tui(db))


async def _tui(db):
    from lim.tui.app import LimApp
    from lim.tui.screens.review_screen import ReviewScreen

    app = LimApp(db, reviewer="[/]\x1b]52;c;eA==\x07")
    async with app.run_test(size=(120, 30)) as pilot:
        await pilot.pause()
        await pilot.press("enter")
        await pilot.pause()
        assert isinstance(app.screen, ReviewScreen)
        for _ in HOSTILE[1:]:
            await pilot.press("n")
            await pilot.pause()
        info = str(app.screen.query_one("#trial-info").render())
        assert "tab here" in info and "\x1b" not in info
        await pilot.press("a")  # deciding as a hostile-named reviewer works too
        await pilot.pause()
        await pilot.press("y")  # this trial failed screening: confirm approving it
        await pilot.pause()
        await pilot.press("enter")  # then why (no reason given)
        await pilot.pause()
    with Store.open(db) as store:
        assert store.decisions.current(len(HOSTILE)).reviewer == "[/]\x1b]52;c;eA==\x07"
