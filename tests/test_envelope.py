"""The operating envelope: a family of LIMs over operating points, its file, the MPC scheduled
between its members by the measured speed, and the off-point flag."""

import json

import numpy as np
import pytest

from lim.core.base.errors import BadInput
from lim.core.cli.main import main
from lim.core.control.closed_loop import load_scenario, run_scenario
from lim.core.control.mpc import MpcSettings
from lim.core.control.schedule import ModelSchedule, ScheduledMpc, model_schedule
from lim.core.ident.export import (
    LimFamily,
    family_from_dict,
    family_to_dict,
    load_family,
    model_from_dict,
)
from lim.core.plant import load_plant


def _member(n: float) -> dict:
    """The ship linearised at n (the plant's reference model there), as exported."""
    return load_plant(None).with_operating_point(n=n).reference_model()


@pytest.fixture(scope="module")
def family_doc() -> dict:
    return family_to_dict(LimFamily.of([model_from_dict(_member(n)) for n in (7.5, 6.5)]))


def test_a_family_is_sorted_by_speed_and_round_trips(family_doc, tmp_path):
    family = family_from_dict(family_doc)
    assert [m.operating_point["n"] for m in family.members] == [6.5, 7.5]
    assert family.points[0] < family.points[1] and family.variable == "u_mps"
    path = tmp_path / "lim-family.json"
    path.write_text(json.dumps(family_doc))
    back = load_family(path)
    assert np.array_equal(back.members[1].A, family.members[1].A)
    assert back.points == family.points


@pytest.mark.parametrize("change, field", [
    (lambda d: d.pop("schedule"), "schedule"),
    (lambda d: d["schedule"].update(variable="rpm"), "schedule.variable"),
    (lambda d: d["schedule"].update(points=[1.0]), "schedule.points"),
    (lambda d: d["schedule"].update(points=[1.2, 1.0]), "schedule.points"),
    (lambda d: d["schedule"].update(points=[1.0, 1.1]), "schedule.points"),
    (lambda d: d["members"][1].pop("A"), "members[1]"),
    (lambda d: d.update(members=[]), "members"),
])
def test_a_malformed_family_is_refused_naming_the_field(family_doc, tmp_path, change, field):
    doc = json.loads(json.dumps(family_doc))
    change(doc)
    with pytest.raises(BadInput) as err:
        family_from_dict(doc)
    assert err.value.param == field
    path = tmp_path / "bad-family.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(BadInput) as err:
        load_family(path)
    assert str(path) in str(err.value) and field in str(err.value)


def test_nearest_switches_past_the_midpoint_and_blend_weighs_by_speed(family_doc):
    sched = model_schedule(family_doc)
    lo, hi = sched.points
    plant = load_plant(None)
    mpc = ScheduledMpc(sched, MpcSettings.for_plant(plant.info()), start_speed_mps=lo)
    assert mpc.active == 0
    y, ref = np.zeros(3), np.zeros(3)
    mid = 0.5 * (lo + hi)
    for speed in (mid, mid + 0.02 * (hi - lo)):  # within the hysteresis: no switch
        mpc.speed_mps = speed
        mpc.step(y, ref)
        assert mpc.active == 0
    mpc.speed_mps = hi
    mpc.step(y, ref)
    assert mpc.active == 1 and mpc.switches == 1
    rec = mpc.record(1.0)
    assert rec["used_s"] == [2.0, 1.0]
    assert rec["max_gap_mps"] == pytest.approx(mid + 0.02 * (hi - lo) - lo)
    assert sched.weights(lo + 0.25 * (hi - lo)) == (0, 1, pytest.approx(0.75))
    assert sched.weights(hi + 1.0) == (1, 1, 1.0)


def test_the_single_lim_is_flagged_off_its_point_and_the_family_is_not(family_doc):
    plant = load_plant(None)
    short = {"scenario": {"duration_s": 120.0, "transient_s": 60.0}, "operating_point":
             {"n": 7.5}}
    sc = load_scenario("replenishment", plant, short)
    home = model_schedule(_member(7.0))
    single = run_scenario(plant, home, sc)
    assert single.schedule["off_point"] and single.schedule["off_point_s"] > 100
    fam = run_scenario(plant, model_schedule(family_doc), sc)
    assert not fam.schedule["off_point"] and fam.schedule["used_s"] == [0.0, 120.0]
    assert fam.stable and not fam.failed and fam.hard_violations == 0


def test_a_bad_operating_points_flag_exits_2_naming_it(tmp_path, capsys):
    db = tmp_path / "f.db"
    with pytest.raises(SystemExit) as exc:  # argparse's own error ends the parse
        main(["batch", "--operating-points", "n=6,x", "--db", str(db)])
    assert exc.value.code == 2
    assert "--operating-points: not a number: 'x'" in capsys.readouterr().err
    assert main(["batch", "--operating-points", "n=7,9", "--db", str(db)]) == 2
    err = capsys.readouterr().err
    assert "--operating-points" in err and "excludes the operating point 9" in err
    assert len(err.strip().splitlines()) == 1 and not db.exists()
    assert main(["batch", "--plant", "robot", "--operating-points", "--db", str(db)]) == 2
    err = capsys.readouterr().err
    assert "--operating-points: plant 'diff_drive_robot' declares no operating points" in err
    assert not db.exists()


def test_the_ships_declared_grid_is_inside_its_band():
    info = load_plant(None).info()
    assert info.operating_points == ({"n": 6.5}, {"n": 7.0}, {"n": 7.5})
    lo, hi = info.input("n").band
    assert all(lo < p["n"] < hi for p in info.operating_points)


def test_mpc_runs_a_family_file_and_warns_of_the_off_point_single(family_doc, tmp_path,
                                                                  capsys):
    fam = tmp_path / "lim-family.json"
    fam.write_text(json.dumps(family_doc))
    one = tmp_path / "lim-model.json"
    one.write_text(json.dumps(_member(7.0)))
    assert main(["mpc", "--models", f"{one},{fam}", "--scenario", "replenishment",
                 "--duration", "60", "--json"]) == 0
    out = capsys.readouterr()
    runs = json.loads(out.out)["runs"]
    assert [r["schedule"]["members"] for r in runs] == [1, 2]
    warned = [line for line in out.err.splitlines() if "off its operating point" in line]
    assert len(warned) == 1 and str(one) in warned[0]


def test_a_schedule_refuses_an_unknown_way(family_doc):
    with pytest.raises(BadInput) as err:
        ModelSchedule(model_schedule(family_doc).members, (1.0, 1.1), how="spline")
    assert err.value.param == "schedule"


def test_the_board_marks_a_model_of_another_point_bold_when_off_it():
    from lim.tui.widgets.model_figures import off_point_mark

    plant = {"n": 7.0, "delta": 0.0}
    far = off_point_mark({"operating_point": {"n": 6.5, "delta": 0.0, "u_mps": 1.0213}},
                         plant, 1.0998, 0.05)
    near = off_point_mark({"operating_point": {"n": 7.2, "delta": 0.0, "u_mps": 1.1312}},
                          plant, 1.0998, 0.05)
    own = off_point_mark({"operating_point": {"n": 7.0, "delta": 0.0, "u_mps": 1.0998}},
                         plant, 1.0998, 0.05)
    assert (far.plain, str(far.style)) == (" @n 6.5", "bold yellow")
    assert (near.plain, str(near.style)) == (" @n 7.2", "yellow")
    assert own.plain == "" and off_point_mark({}, plant, 1.0998, 0.05).plain == ""
