"""Shared test set-up: no test writes ./lim.db in the directory pytest runs from."""

import pytest


@pytest.fixture(autouse=True)
def _isolated_default_db(tmp_path, monkeypatch):
    monkeypatch.setenv("LIM_DB", str(tmp_path / "default-lim.db"))



# --- seed blocks of the statistical tests (tests/blocks.py) ---------------------------------

def pytest_configure(config):
    import blocks

    try:
        blocks.rotation()
    except ValueError as exc:  # a bad LIM_TEST_BLOCK stops the run before any test
        raise pytest.UsageError(str(exc)) from None


def pytest_report_header(config):
    import blocks

    k = blocks.rotation()
    if k is not None:
        return [f"{blocks.ENV}={k}: statistical tests rotated to seed block {k} "
                f"(several blocks: {k}, {k + blocks.STRIDE}, ...)"]
    return []
