"""``lim-core plant`` and ``lim-core simulate``: documents, files and bad input (exit 2)."""

import json
import textwrap

import numpy as np
import pytest

from lim.core.cli.main import main

USER_PLANT = textwrap.dedent('''
    import numpy as np
    from lim.core.plant import OperatingPoint, Plant, Variable

    class Cart(Plant):
        """Speed lag on n, yaw rate from delta; diverges (u' = u^2 n) when unstable."""
        name = "cart"
        inputs = (Variable("n", "-"), Variable("delta", "deg"))
        states = (Variable("x", "m"), Variable("y", "m"), Variable("psi", "rad"),
                  Variable("u", "m/s"))
        outputs = (Variable("dx", "m"), Variable("dy", "m"), Variable("dpsi", "deg"))

        def channel_defaults(self):
            from lim.core.plant.info import ChannelInfo
            return {c: ChannelInfo(c, (1.0,), (2.0,), 20.0, 1.0, "dx", "dx")
                    for c in ("n", "delta")}

        def __init__(self, unstable=False):
            self.unstable = unstable
            self.operating_point = OperatingPoint({"n": 1.0, "delta": 0.0}, 1.0)
            self.input_lower = np.array([0.0, -30.0])
            self.input_upper = np.array([10.0, 30.0])

        def parameters(self):
            return {"unstable": self.unstable}

        def initial_state(self):
            return np.array([0.0, 0.0, 0.0, 1.0])

        def derivatives(self, s, c):
            u = s[:, 3]
            du = u * u * c[:, 0] if self.unstable else (c[:, 0] - u) / 5.0
            return np.stack([u * np.cos(s[:, 2]), u * np.sin(s[:, 2]),
                             0.1 * np.radians(c[:, 1]), du], axis=1)

        def pose(self, s):
            return s[..., 0], s[..., 1], s[..., 2]

    def stable():
        return Cart()

    def unstable():
        return Cart(unstable=True)
''')


def run(argv, capsys):
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def user_module(tmp_path, monkeypatch, request):
    name = f"user_plant_{request.node.name.replace('[', '_').replace(']', '').replace('-', '_')}"
    (tmp_path / f"{name}.py").write_text(USER_PLANT)
    monkeypatch.syspath_prepend(str(tmp_path))
    return name


def test_plant_json_describes_the_default_plant(capsys):
    code, out, _ = run(["plant", "--json"], capsys)
    assert code == 0
    doc = json.loads(out)
    assert doc["name"] == "lng_carrier_1to24"
    assert doc["operating_point"]["n"] == 7.0 and doc["operating_point"]["delta_deg"] == 0.0
    assert doc["operating_point"]["u"] == pytest.approx(1.10, abs=0.02)
    assert set(doc["steady_speed"]) == {"6", "7", "8"}
    assert doc["steady_speed"]["6"] < doc["steady_speed"]["7"] < doc["steady_speed"]["8"]
    assert doc["limits"]["delta"] == {"lower": -35.0, "upper": 35.0, "unit": "deg",
                                      "band": None, "rate_per_s": 15.0}
    assert [o["name"] for o in doc["outputs"]] == ["dx", "dy", "dpsi"]
    assert doc["channels"]["n"]["stds"] == [0.6, 0.8, 1.0]
    assert doc["parameters"]["pod_diameter_m"] == pytest.approx(0.284, abs=0.01)
    assert doc["parameter_sources"]["draught_m"]["source"] == "estimate"


def test_plant_human_output_is_a_table(capsys):
    code, out, _ = run(["plant"], capsys)
    assert code == 0 and "steady speed" in out and "pod_diameter_m" in out


def test_simulate_prints_the_trial_summary_and_writes_npz(capsys, tmp_path):
    path = tmp_path / "trial.npz"
    code, out, _ = run(["simulate", "--channel", "delta", "--std", "2", "--period", "2",
                        "--seed", "4", "--duration", "50", "--json", "--out", str(path)],
                       capsys)
    assert code == 0
    doc = json.loads(out)
    assert doc["status"] == "ok" and doc["clipped"] is False and doc["duration_s"] == 50.0
    assert set(doc["max_abs"]) == set(doc["final"]) == {"dx", "dy", "dpsi"}
    with np.load(path) as z:
        assert z["dy"].shape == (501, 3) and z["du"].shape == (501, 2)
        assert np.max(np.abs(z["dy"]), axis=0)[2] == pytest.approx(doc["max_abs"]["dpsi"])
        assert z["dy"][-1, 1] == pytest.approx(doc["final"]["dy"])
        assert json.loads(str(z["spec"]))["seed"] == 4


def test_simulate_defaults_to_400_s_on_channel_n_and_reports_clipping(capsys):
    code, out, _ = run(["simulate", "--channel", "n", "--std", "3", "--period", "10",
                        "--seed", "0", "--json"], capsys)
    doc = json.loads(out)
    assert code == 0 and doc["duration_s"] == 400.0
    assert doc["clipped"] is True and 0 < doc["clipped_fraction"] < 1
    assert doc["max_abs"]["dy"] == 0.0 and doc["max_abs"]["dpsi"] == 0.0


BASE = ["simulate", "--channel", "n", "--std", "1", "--period", "10", "--seed", "1"]


@pytest.mark.parametrize("change, option, value", [
    (["--channel", "sideways"], "--channel", "sideways"),
    (["--std", "-0.5"], "--std", "-0.5"),
    (["--period", "0.05"], "--period", "0.05"),
    (["--duration", "100.05"], "--duration", "100.05"),
    (["--plant", "no_such_module_xyz:make"], "--plant", "no_such_module_xyz"),
    (["--plant", "json:dumps"], "--plant", "json:dumps"),
    (["--signal", "chirp"], "--signal", "chirp"),
])
def test_bad_input_exits_2_with_one_line(capsys, change, option, value):
    argv = list(BASE)
    for i in range(0, len(change), 2):
        if change[i] in argv:
            argv[argv.index(change[i]) + 1] = change[i + 1]
        else:
            argv += change[i:i + 2]
    code, out, err = run(argv, capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and option in lines[0] and value in lines[0]
    assert "Traceback" not in err and out == ""


def test_broken_plant_module_exits_2(capsys, tmp_path, monkeypatch):
    (tmp_path / "broken_plant_mod.py").write_text("def make(:\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    code, _, err = run(BASE + ["--plant", "broken_plant_mod:make"], capsys)
    assert code == 2 and "--plant" in err and "broken_plant_mod" in err
    assert len(err.strip().splitlines()) == 1


def test_user_plant_from_a_module(capsys, user_module):
    code, out, _ = run(["plant", "--json", "--plant", f"{user_module}:stable"], capsys)
    doc = json.loads(out)
    assert code == 0 and doc["name"] == "cart" and doc["steady_speed"] == {}
    code, out, _ = run(["simulate", "--channel", "delta", "--std", "5", "--period", "1",
                        "--seed", "2", "--duration", "20", "--json",
                        "--plant", f"{user_module}:stable"], capsys)
    doc = json.loads(out)
    assert code == 0 and doc["status"] == "ok" and doc["max_abs"]["dpsi"] > 0


def test_diverging_user_plant_marks_the_trial_failed(capsys, user_module):
    code, out, _ = run(["simulate", "--channel", "n", "--std", "0.5", "--period", "1",
                        "--seed", "2", "--duration", "20", "--json",
                        "--plant", f"{user_module}:unstable"], capsys)
    doc = json.loads(out)
    assert code == 0 and doc["status"] == "failed"
    assert "at t = " in doc["reason"]


def test_simulate_screens_and_stores_the_trial_once(capsys, tmp_path):
    db = str(tmp_path / "sim.db")
    argv = ["simulate", "--channel", "delta", "--std", "2", "--period", "2", "--seed", "3",
            "--db", db, "--json"]
    code, out, _ = run(argv, capsys)
    doc = json.loads(out)
    assert code == 0 and doc["stored"] is True and isinstance(doc["trial_id"], int)
    names = [c["name"] for c in doc["criteria"]]
    assert {"circulation", "max_abs_dx", "max_abs_dy", "max_abs_dpsi"} <= set(names)
    assert doc["passed"] == all(c["passed"] for c in doc["criteria"])
    again = json.loads(run(argv, capsys)[1])
    assert again["trial_id"] == doc["trial_id"] and again["stored"] is False
    code, out, _ = run(["trials", "--db", db, "--json"], capsys)
    rows = json.loads(out)["trials"]
    assert [r["id"] for r in rows] == [doc["trial_id"]] and rows[0]["passed"] == doc["passed"]


def test_simulate_checks_out_before_storing(capsys, tmp_path):
    db = tmp_path / "never.db"
    code, _, err = run(["simulate", "--channel", "n", "--std", "1", "--period", "10", "--seed",
                        "1", "--duration", "20", "--db", str(db), "--out",
                        str(tmp_path / "missing" / "a.npz")], capsys)
    assert code == 2 and "--out" in err and not db.exists()
    code, _, _ = run(["simulate", "--channel", "n", "--std", "1", "--period", "10", "--seed",
                      "1", "--duration", "20", "--db", str(db), "--out",
                      str(tmp_path / "trial.data")], capsys)
    assert code == 0 and (tmp_path / "trial.data").exists()  # the exact name given


def test_simulate_seed_beyond_sqlite_integers_is_bad_input(capsys):
    code, _, err = run(BASE + ["--seed", str(2**63), "--no-store"], capsys)
    assert code == 2 and "--seed" in err
