"""A short soak (bench/soak.py): processes and the TUI on one database lose nothing.

Four processes (a sweep, a script deciding in a tight loop, an analyst-paced decider, a
lister that identifies) and lim-tui through the pilot, for a few seconds. The 60-s run and
its timings are the benchmark's (``python bench/soak.py --json``); here only the counts.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from soak import run_soak  # noqa: E402


def test_soak_loses_nothing_duplicates_nothing_and_stays_whole(tmp_path):
    doc = run_soak(tmp_path, seconds=6.0)
    assert doc["errors"] == []
    assert doc["integrity"] == "ok"
    assert all(n > 0 for n in doc["decisions_made"].values()), doc["decisions_made"]
    assert doc["decisions_stored"] == doc["decisions_made"]
    assert not any(doc["lost"].values()) and not any(doc["unacknowledged_stored"].values())
    assert not any(doc["duplicate_events"].values()) and doc["duplicate_trials"] == 0
    assert doc["sweeper_trials"] > 0 and doc["lister"]["lists"] > 0
    assert doc["wal_and_shm_always_present"] and doc["wal_checks"] > 5
