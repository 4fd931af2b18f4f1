"""``lim-core plan``: approved simulated trials as a test plan for the lake (issue 12.6)."""

import csv
import json

import numpy as np
import pytest

from lim.core.cli.main import main
from lim.core.study.plan import read_plan
from lim.data import Store


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """A small sweep of channel n (some trials approved, one rejected, the rest pending)."""
    folder = tmp_path_factory.mktemp("plan")
    db = str(folder / "p.db")
    assert main(["sweep", "--db", db, "--channel", "n", "--std", "0.6", "--period", "10,20",
                 "--seeds", "3", "--duration", "120", "--json"]) == 0
    assert main(["sweep", "--db", db, "--channel", "delta", "--std", "2", "--period", "5",
                 "--seeds", "2", "--duration", "60", "--json"]) == 0
    with Store.open(db) as store:
        ids = [r["id"] for r in store.trials.list(channel="n")]
        for i in ids[:3]:
            store.decisions.decide(i, "approve", "tester")
        store.decisions.decide(ids[3], "reject", "tester")
        approved = ids[:3]
    return folder, db, approved


def test_a_csv_plan_holds_the_absolute_set_points_and_the_expected_envelopes(
        campaign, tmp_path, capsys):
    _, db, approved = campaign
    out = tmp_path / "plan.csv"
    code, stdout, err = run(capsys, "plan", "--db", db, "--channel", "n", "-o", str(out),
                            "--json")
    assert code == 0, err
    doc = json.loads(stdout)
    assert doc["trial_ids"] == approved and doc["format"] == "csv"
    text = out.read_text()
    comments = [ln for ln in text.splitlines() if ln.startswith("#")]
    assert any("envelope:" in c and "0.25 x the trial's largest absolute" in c
               for c in comments)
    assert any("operating point: n = 7" in c for c in comments)
    rows = list(csv.DictReader(ln for ln in text.splitlines() if not ln.startswith("#")))
    header = list(rows[0])
    assert header == ["trial", "t", "n", "delta", "channel", "dx", "dx_low", "dx_high", "dy",
                      "dy_low", "dy_high", "dpsi", "dpsi_low", "dpsi_high"]
    assert sorted({r["trial"] for r in rows}) == sorted(f"plan-{i}" for i in approved)
    with Store.open(db) as store:
        for tid in approved:
            res = store.trials.get(tid).result
            mine = [r for r in rows if r["trial"] == f"plan-{tid}"]
            assert len(mine) == res.t_s.size
            n = np.array([float(r["n"]) for r in mine])
            np.testing.assert_allclose(n, 7.0 + res.du[:, 0], atol=1e-8)
            assert {r["delta"] for r in mine} == {"0"}  # held at the operating point
            assert np.ptp(n) > 0.1 and 6.0 <= n.min() and n.max() <= 8.0  # the ship's band
            dx = np.array([float(r["dx"]) for r in mine])
            np.testing.assert_allclose(dx, res.dy[:, 0], atol=1e-8)
            margin = 0.25 * np.max(np.abs(res.dy[:, 0]))
            np.testing.assert_allclose([float(r["dx_high"]) for r in mine], dx + margin,
                                       atol=1e-8)
            np.testing.assert_allclose([float(r["dx_low"]) for r in mine], dx - margin,
                                       atol=1e-8)


def test_a_json_plan_carries_the_declaration_and_reads_back(campaign, tmp_path, capsys):
    _, db, approved = campaign
    out = tmp_path / "plan.json"
    assert run(capsys, "plan", "--db", db, "--channel", "n", "-o", str(out))[0] == 0
    doc = json.loads(out.read_text())
    assert doc["format"] == "lim-test-plan" and doc["channel"] == "n"
    assert [i["name"] for i in doc["inputs"]] == ["n", "delta"]
    assert [o["name"] for o in doc["outputs"]] == ["dx", "dy", "dpsi"]
    assert doc["operating_point"]["n"] == 7.0 and doc["envelope"]["fraction"] == 0.25
    assert "largest absolute expected deviation" in doc["envelope"]["definition"]
    assert [t["trial_id"] for t in doc["trials"]] == approved
    first = doc["trials"][0]
    assert first["std"] == 0.6 and first["period_s"] in (10.0, 20.0)
    with Store.open(db) as store:
        res = store.trials.get(approved[0]).result
    np.testing.assert_allclose(first["setpoints"]["n"], 7.0 + res.du[:, 0], atol=1e-8)
    env = first["envelope"]["dy"]
    np.testing.assert_allclose(np.subtract(env["high"], env["low"]), 2 * env["margin"],
                               atol=1e-8)
    back = read_plan(out)
    assert back["trials"][0]["setpoints"]["n"] == first["setpoints"]["n"]
    from_csv = tmp_path / "plan.csv"
    assert run(capsys, "plan", "--db", db, "--channel", "n", "-o", str(from_csv))[0] == 0
    csv_doc = read_plan(from_csv)
    np.testing.assert_allclose(csv_doc["trials"][0]["setpoints"]["n"],
                               first["setpoints"]["n"], atol=1e-8)


def test_a_coarser_step_keeps_every_change_or_is_refused(campaign, tmp_path, capsys):
    _, db, approved = campaign
    out = tmp_path / "p1.csv"
    assert run(capsys, "plan", "--db", db, "--channel", "n", "--dt", "1", "-o", str(out))[0] == 0
    rows = [r for r in csv.DictReader(ln for ln in out.read_text().splitlines()
                                      if not ln.startswith("#"))]
    mine = [r for r in rows if r["trial"] == f"plan-{approved[0]}"]
    assert [float(r["t"]) for r in mine] == list(np.arange(0.0, 121.0))
    code, _, err = run(capsys, "plan", "--db", db, "--channel", "n", "--dt", "3",
                       "-o", str(tmp_path / "p3.csv"))
    assert code == 2 and "--dt: trial" in err and "between samples" in err
    assert not (tmp_path / "p3.csv").exists()


def test_only_approved_simulated_trials_and_no_overwrite(campaign, tmp_path, capsys):
    _, db, _ = campaign
    out = tmp_path / "d.csv"
    code, _, err = run(capsys, "plan", "--db", db, "--channel", "delta", "-o", str(out))
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "no approved simulated trials" in err and not out.exists()
    out = tmp_path / "n.json"
    assert run(capsys, "plan", "--db", db, "--channel", "n", "-o", str(out))[0] == 0
    before = out.read_bytes()
    code, _, err = run(capsys, "plan", "--db", db, "--channel", "n", "-o", str(out),
                       "--envelope", "0.5")
    assert code == 2 and "exists; use --force" in err and out.read_bytes() == before
    assert run(capsys, "plan", "--db", db, "--channel", "n", "-o", str(out), "--envelope",
               "0.5", "--force")[0] == 0
    assert json.loads(out.read_text())["envelope"]["fraction"] == 0.5
    code, _, err = run(capsys, "plan", "--db", db, "--channel", "n", "-o",
                       str(tmp_path / "x.json"), "--format", "csv")
    assert code == 2 and "names a .json file but the format is csv" in err
    assert not (tmp_path / "x.json").exists()


def test_names_come_from_the_plant_declaration(tmp_path, capsys):
    db = str(tmp_path / "robot.db")
    assert main(["sweep", "--db", db, "--plant", "robot", "--channel", "w_cmd", "--std",
                 "0.1", "--period", "2", "--seeds", "2", "--duration", "30", "--json"]) == 0
    with Store.open(db) as store:
        ids = [r["id"] for r in store.trials.list()]
        store.decisions.decide(ids[0], "approve", "tester")
    capsys.readouterr()
    out = tmp_path / "robot.json"
    assert run(capsys, "plan", "--db", db, "--channel", "w_cmd", "-o", str(out))[0] == 0
    doc = json.loads(out.read_text())
    assert [i["name"] for i in doc["inputs"]] == ["v_cmd", "w_cmd"]
    assert [o["name"] for o in doc["outputs"]] == ["ds", "de", "dth"]
    assert set(doc["trials"][0]["setpoints"]["v_cmd"]) == {0.5}  # its operating point
