"""Two reviewers in two real processes decide the same 40 trials of a four-eyes campaign on one
database at once: every decision of both is stored once in its own slot, the statuses and the
agreement follow, and a third reviewer's ``lim-core decide --role resolution`` empties the
queue."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

from test_store_processes import LIM_CORE, PRELUDE, integrity

from lim.data import Store
from lim.data.check import check_database

N = 40

#: A reviewer in a loop, each trial's verdict from its id, in an order of its own: ann
#: rejects every 4th trial, bob every 8th (as second), so they disagree on 5 trials.
REVIEWER = PRELUDE + textwrap.dedent("""
db, name, role = sys.argv[1], sys.argv[2], sys.argv[4] or None
every, step = int(sys.argv[3]), int(sys.argv[5])
store = Store.open(db)
made = []
for k in range(40):
    tid = 1 + (k * step) % 40
    verdict = "reject" if tid % every == 0 else "approve"
    made.append(store.decisions.decide(tid, verdict, name, role=role).id)
store.close()
print(json.dumps(made))
""")


def _seed(path) -> None:
    import test_store

    with Store.open(path) as store:
        cid = store.campaigns.create("four eyes", {}, test_store.PLANT, test_store.PLANT_HASH)
        pairs = [test_store.make_trial(s, "n", fail="max_abs_dx" if s % 10 == 0 else None)
                 for s in range(1, N + 1)]
        store.trials.add([p[0] for p in pairs], [p[1] for p in pairs], test_store.PLANT,
                         test_store.PLANT_HASH, campaign_id=cid)


def test_two_reviewers_in_two_processes_on_one_database(tmp_path):
    db = tmp_path / "four.db"
    _seed(db)
    setup = subprocess.run([*LIM_CORE, "agreement", "--require", "2", "--db", str(db)],
                           capture_output=True, text=True, timeout=120)
    assert setup.returncode == 0, setup.stderr
    procs = [subprocess.Popen([sys.executable, "-c", REVIEWER, str(db), name, every, role,
                               step], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True)
             for name, every, role, step in (("ann", "4", "", "1"), ("bob", "8", "second",
                                                                     "7"))]
    made = []
    for p in procs:
        out, err = p.communicate(timeout=180)
        assert p.returncode == 0, err
        made.append(json.loads(out))
    with Store.open(db) as store:
        states = {t: store.decisions.review(t) for t in range(1, N + 1)}
        assert {t: (s.first.reviewer, s.second.reviewer) for t, s in states.items()} == {
            t: ("ann", "bob") for t in range(1, N + 1)}  # each in its slot, whoever came first
        disputed = sorted(t for t, s in states.items() if s.status == "disputed")
        assert disputed == [4, 12, 20, 28, 36]
        assert store.trials.approved("n") == [t for t in range(1, N + 1) if t % 4]
        events = {e.id for t in range(1, N + 1) for e in store.decisions.history(t)}
        assert events == set(made[0]) | set(made[1]) and len(events) == 2 * N
    proc = subprocess.run([*LIM_CORE, "agreement", "--db", str(db), "--json"],
                          capture_output=True, text=True, timeout=120)
    doc = json.loads(proc.stdout)
    assert doc["queue"] == disputed and doc["pairs"] == N
    # ann rejects 10, bob 5 of them: p_o = 35/40, p_e = 0.75 * 0.875 + 0.25 * 0.125
    assert abs(doc["overall"]["kappa"] - 0.6) < 1e-12
    for t in disputed[:3]:
        r = subprocess.run([*LIM_CORE, "decide", str(t), "reject", "--reviewer", "cy",
                            "--role", "resolution", "--db", str(db)], capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 0 and "resolved on reject" in " ".join(r.stdout.split()), r.stderr
    with Store.open(db) as store:
        assert [store.decisions.review(t).status for t in disputed[:4]] == [
            "resolved", "resolved", "resolved", "disputed"]
    assert integrity(db) == "ok" and check_database(str(db)).ok
