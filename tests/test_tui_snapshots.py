"""Snapshots of the main screens at 100x30 on a deterministic database.

Regenerate after an intended change with ``pytest tests/test_tui_snapshots.py
--snapshot-update`` and review the SVGs in the report.
"""

from __future__ import annotations

import pytest
from tui_testdata import make_db

from lim.tui.app import LimApp

SIZE = (100, 30)


@pytest.fixture
def app(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the header shows the path: keep it the same every run
    make_db("snap.db")
    return LimApp("snap.db", reviewer="anna")


def test_home(snap_compare, app):
    assert snap_compare(app, terminal_size=SIZE)


def test_review(snap_compare, app):
    assert snap_compare(app, press=["enter"], terminal_size=SIZE)


def test_review_confirmation(snap_compare, app):
    # trial 2 failed screening: approving it asks first
    assert snap_compare(app, press=["enter", "n", "a"], terminal_size=SIZE)


def test_help(snap_compare, app):
    assert snap_compare(app, press=["question_mark"], terminal_size=SIZE)


def test_home_at_80x24(snap_compare, app):
    assert snap_compare(app, terminal_size=(80, 24))


def test_error_screen(snap_compare, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with open("bad.db", "wb") as f:
        f.write(b"this is not a database" * 10)
    assert snap_compare(LimApp("bad.db", reviewer="anna"), terminal_size=SIZE)
