"""Shared test set-up: no test writes ./lim.db in the directory pytest runs from."""

import pytest


@pytest.fixture(autouse=True)
def _isolated_default_db(tmp_path, monkeypatch):
    monkeypatch.setenv("LIM_DB", str(tmp_path / "default-lim.db"))
