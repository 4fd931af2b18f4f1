"""A plant author's path: the conformance battery (``check_plant``, ``lim-core plant --check``)
passes on the built-in plants and on the docs' example plant, and fails with what to change
on each fault a plant author made (docs/plants.md); plants installed as packages are found by
name; the closed loop unwraps a wrapped heading."""

from __future__ import annotations

import base64
import hashlib
import json
import math
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from plant_from_docs import Skiff

from lim.core.base.errors import BadInput
from lim.core.cli.main import main
from lim.core.control.closed_loop import unwrapped_heading_deg
from lim.core.plant import OperatingPoint, check_plant, installed_plants, load_plant

SKIFF = "plant_from_docs:Skiff"
DOCS = Path(__file__).resolve().parents[1] / "docs" / "plants.md"


def failed(plant, drift_s: float = 120.0) -> dict[str, str]:
    """Check name -> detail and fix of each failure."""
    report = check_plant(plant, raise_on_failure=False, drift_s=drift_s)
    return {r.check: f"{r.detail}; {r.fix}" for r in report.failures}


def test_the_docs_example_plant_passes_and_is_the_page_s_code():
    assert check_plant(Skiff()).passed
    page = DOCS.read_text("utf-8")
    code = (Path(__file__).parent / "plant_from_docs.py").read_text("utf-8")
    body = code[code.index("import math"):]
    assert body.strip() in page, "docs/plants.md shows tests/plant_from_docs.py as it is"


@pytest.mark.parametrize("name", ["robot", "lng_carrier"])
def test_the_built_in_plants_pass(name):
    report = check_plant(load_plant(name))
    assert report.passed, report.summary()


class InRadians(Skiff):
    outputs = (*Skiff.outputs[:2], Skiff.outputs[2].__class__("heading", "rad"))


class HalfTurnWrap(Skiff):
    def pose(self, state):
        return state[..., 0], state[..., 1], np.mod(state[..., 2], math.pi)


class Unsteady(Skiff):
    """The speed declared (and started from) 2 % above the steady one."""

    def __init__(self):
        super().__init__()
        self.operating_point = OperatingPoint(dict(self.operating_point.inputs),
                                              1.02 * self.operating_point.speed_mps)


class SpeedOff(Unsteady):
    """Started at the steady speed, but its declared ``u0`` 2 % above it."""

    def initial_state(self):
        s = super().initial_state()
        s[3] = self.steady_speed(self.operating_point.inputs["throttle"])
        return s


class Unstable(Skiff):
    yaw_time_constant_s = -4.0


class NoBand(Skiff):
    input_lower = np.array([0.0, -math.inf])
    input_upper = np.array([100.0, math.inf])
    input_bands = {"throttle": (40.0, 60.0)}


class BandReader(Skiff):
    def steady_speeds(self):
        lo, hi = self.input_bands["throttle"]
        return {f"{lo:g}": self.steady_speed(lo), f"{hi:g}": self.steady_speed(hi)}


@pytest.mark.parametrize("plant, check, says", [
    (InRadians(), "heading_unit", "declare Variable('heading', 'deg'"),
    (HalfTurnWrap(), "heading_continuity", "not by whole turns"),
    (Unsteady(), "steady", "state 'u' changes at -0.0101 per s"),
    (SpeedOff(), "steady", "set OperatingPoint(speed_mps=2)"),
    (Unstable(), "stable", "mostly in state 'r'"),
    (NoBand(), "bands", "declare input_bands['rudder']"),
    (BandReader(), "bands", "raised KeyError: 'throttle'"),
], ids=["radians", "half-turn-wrap", "unsteady", "speed-off", "unstable", "no-band",
        "band-off-crash"])
def test_each_fault_fails_its_check_saying_what_to_change(plant, check, says):
    found = failed(plant)
    assert check in found, found
    assert says in found[check]


def test_a_speed_2_percent_off_fails_as_drift_too():
    found = failed(SpeedOff(), drift_s=600.0)
    assert "drift" in found and "along drifts to" in found["drift"]


def test_check_plant_raises_naming_every_failure_for_a_plant_s_own_tests():
    with pytest.raises(BadInput) as exc:
        check_plant(InRadians(), drift_s=60.0)
    assert exc.value.param == "plant" and "heading_unit" in exc.value.message


def test_lim_core_plant_check_passes_and_fails_with_exit_2(capsys, monkeypatch):
    assert main(["plant", "--plant", SKIFF, "--check", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["passed"] and {r["check"] for r in doc["results"]} >= {"drift", "bands"}
    monkeypatch.setattr(Skiff, "yaw_time_constant_s", -4.0)
    assert main(["plant", "--plant", SKIFF, "--check", "--json"]) == 2
    out, err = capsys.readouterr()
    bad = next(r for r in json.loads(out)["results"] if not r["passed"])
    assert bad["check"] == "stable" and "mostly in state 'r'" in bad["detail"] and bad["fix"]
    err = err.strip().splitlines()  # the first failure, the others by name
    assert len(err) == 1 and "conformance checks (stable, " in err[0] and "'r'" in err[0]


def test_a_heading_declared_in_radians_is_refused_wherever_the_plant_is_loaded(capsys,
                                                                               monkeypatch):
    monkeypatch.setattr(Skiff, "outputs", InRadians.outputs)
    assert main(["simulate", "--plant", SKIFF, "--channel", "rudder", "--std", "2",
                 "--period", "5", "--seed", "1", "--no-store"]) == 2
    err = capsys.readouterr().err
    assert "declared in 'rad', but lim computes it in degrees" in err and "'deg'" in err


def test_band_off_is_accepted_by_the_robot(capsys):
    assert main(["plant", "--plant", "robot", "--band", "v_cmd=off", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["steady_speed"]


def test_plant_list_shows_the_installed_plants(capsys):
    assert main(["plant", "--list", "--json"]) == 0
    names = {p["name"] for p in json.loads(capsys.readouterr().out)["plants"]}
    assert {"robot", "lng_carrier"} <= names <= set(installed_plants())


def test_lim_core_plant_shows_the_derived_channels(capsys):
    assert main(["plant", "--plant", SKIFF, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["derived_channels"] == ["throttle", "rudder"]
    assert doc["channels"]["rudder"]["observed"] == "heading"
    assert doc["channels"]["throttle"]["not_excited"] == ["across", "heading"]
    assert main(["plant", "--plant", "robot", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["derived_channels"] == []


def test_the_declared_step_is_every_command_s_default(capsys):
    assert main(["simulate", "--plant", SKIFF, "--channel", "rudder", "--std", "2",
                 "--period", "5", "--seed", "1", "--duration", "20", "--no-store",
                 "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["dt_s"] == 0.5


def test_a_wrapped_heading_is_unwrapped_in_the_closed_loop():
    psi = np.mod(np.radians([0.0, -1.0, -2.0, 358.0 - 360.0 * 2]), 2 * math.pi)
    assert unwrapped_heading_deg(psi, 0.0).round(6).tolist() == [0.0, -1.0, -2.0, -2.0]


def test_an_unimportable_module_is_an_error_naming_the_import_failure(tmp_path, monkeypatch):
    (tmp_path / "broken_plant.py").write_text("import no_such_dependency_xyz\n")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(BadInput) as exc:
        load_plant("broken_plant:Plant")
    assert "No module named 'no_such_dependency_xyz'" in str(exc.value)


def test_module_factory_is_found_in_the_current_directory(tmp_path, monkeypatch):
    (tmp_path / "here_plant.py").write_text("from plant_from_docs import Skiff as Here\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    assert load_plant("here_plant:Here").name == "skiff"


def _plant_wheel(root: Path) -> Path:
    """A plant package's wheel, as ``pip wheel`` of a pyproject with
    ``[project.entry-points."lim.plants"] my_skiff = "my_skiff:Skiff"`` makes it (written
    here: the test environment has no build backend that works offline)."""
    code = (Path(__file__).parent / "plant_from_docs.py").read_text("utf-8")
    info = "my_skiff_plant-0.1.dist-info"
    files = {"my_skiff/__init__.py": code,
             f"{info}/METADATA": "Metadata-Version: 2.1\nName: my-skiff-plant\nVersion: 0.1\n",
             f"{info}/WHEEL": "Wheel-Version: 1.0\nGenerator: lim-tests\n"
                              "Root-Is-Purelib: true\nTag: py3-none-any\n",
             f"{info}/entry_points.txt": "[lim.plants]\nmy_skiff = my_skiff:Skiff\n"}
    wheel = root / "my_skiff_plant-0.1-py3-none-any.whl"
    record = [f"{name},sha256={_digest(text)},{len(text.encode())}"
              for name, text in files.items()] + [f"{info}/RECORD,,"]
    with zipfile.ZipFile(wheel, "w") as z:
        for name, text in files.items():
            z.writestr(name, text)
        z.writestr(f"{info}/RECORD", "\n".join(record) + "\n")
    return wheel


def _digest(text: str) -> str:
    raw = hashlib.sha256(text.encode()).digest()
    return base64.urlsafe_b64encode(raw).rstrip(b"=").decode()


def _plant_package(root: Path) -> Path:
    """The plant package installed by pip (into a folder of its own, put on the path)."""
    pytest.importorskip("pip")
    site = root / "site"
    done = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index",
                           "--target", str(site), str(_plant_wheel(root))],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (site / "my_skiff_plant-0.1.dist-info" / "entry_points.txt").is_file()
    return site


def test_an_installed_plant_package_is_found_by_name_from_another_directory(tmp_path):
    site = _plant_package(tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = dict(os.environ, PYTHONPATH=str(site))
    script = textwrap.dedent("""
        import sys
        from lim.core.cli.main import main
        sys.exit(main(sys.argv[1:]))
    """)
    listed = subprocess.run([sys.executable, "-c", script, "plant", "--list", "--json"],
                            cwd=elsewhere, env=env, capture_output=True, text=True,
                            timeout=120)
    assert listed.returncode == 0, listed.stderr
    assert "my_skiff" in {p["name"] for p in json.loads(listed.stdout)["plants"]}
    shown = subprocess.run([sys.executable, "-c", script, "plant", "--plant", "my_skiff",
                            "--json"], cwd=elsewhere, env=env, capture_output=True,
                           text=True, timeout=120)
    assert shown.returncode == 0, shown.stderr
    assert json.loads(shown.stdout)["name"] == "skiff"


def test_a_stored_plant_that_cannot_be_imported_now_is_an_error_naming_why(tmp_path,
                                                                          monkeypatch):
    from lim.core.plant.stored import plant_of
    from lim.data import Store

    (tmp_path / "gone_plant.py").write_text("from plant_from_docs import Skiff as Gone\n")
    monkeypatch.chdir(tmp_path)
    db = str(tmp_path / "t.db")
    assert main(["simulate", "--plant", "gone_plant:Gone", "--channel", "rudder", "--std",
                 "2", "--period", "5", "--seed", "1", "--duration", "20", "--db", db,
                 "--json"]) == 0
    (tmp_path / "gone_plant.py").unlink()
    monkeypatch.delitem(sys.modules, "gone_plant")
    with Store.open(db) as store:
        (row,) = store.plants.list()
        with pytest.raises(BadInput, match="cannot import module 'gone_plant'"):
            plant_of(store, row["hash"])


def test_a_plant_without_channel_defaults_goes_through_batch_and_the_mpc(tmp_path,
                                                                         monkeypatch, capsys):
    """The skiff declares no channel defaults, criteria, MPC tuning or scenarios: batch runs
    on the derived channels, and the MPC (the database's plant, the generic tuning, the
    default scenarios) holds and steps it stably."""
    monkeypatch.chdir(tmp_path)
    assert main(["batch", "--plant", SKIFF, "--json"]) == 0
    out, err = capsys.readouterr()
    # no criteria limit, so no switch bound: the design cannot run, the derived grid stays
    derived = load_plant(SKIFF).derived_channels
    grids = json.loads(out)["grids"]
    for channel in ("throttle", "rudder"):
        assert grids[channel]["source"] == "derived"
        assert grids[channel]["periods_s"] == list(derived[channel].periods_s)
        assert (f"lim-core batch: note: channel {channel}: the design cannot propose a grid"
                in err)
    assert main(["mpc", "--json"]) == 0  # no --plant: the database's
    doc = json.loads(capsys.readouterr().out)
    assert doc["plant"] == "skiff"
    runs = {r["scenario"]: r for r in doc["runs"]}
    assert set(runs) == {"hold", "steps"}
    assert all(r["stable"] and not r["failed"] for r in runs.values()), runs


def test_the_robot_runs_stable_with_the_generic_tuning(tmp_path, monkeypatch):
    """The robot's declared MPC tuning left out: the generic fallbacks hold its scenario."""
    import dataclasses

    from lim.core import run_scenario
    from lim.core.control.closed_loop import load_scenario
    from lim.core.control.mpc import MpcSettings

    monkeypatch.chdir(tmp_path)
    assert main(["batch", "--plant", "robot"]) == 0
    robot = load_plant("robot")
    generic = MpcSettings.for_plant(dataclasses.replace(robot.info(), mpc={}))
    model = json.loads((tmp_path / "lim-model.json").read_text())
    result = run_scenario(robot, model, load_scenario("station_keeping", robot), generic)
    assert result.stable and not result.failed, result.reason


def test_the_generic_tuning_waits_for_a_slow_plant_and_leaves_a_declared_one_alone():
    """Without declared tuning the horizon covers twice the model's slowest settling: the
    ship's linearised model settles in about 90 s (surge), so about 180 s, not the fixed
    60 s that let a 175-m ship diverge; scales follow the criteria's limits. A plant that
    declares its tuning keeps it."""
    import dataclasses

    from lim.core.control.closed_loop import slowest_settling_s, tuned_for_model
    from lim.core.control.mpc import MpcModel

    ship = load_plant(None)
    model = MpcModel.from_dict(ship.reference_model())
    settle = slowest_settling_s(model)
    assert 60.0 < settle < 150.0
    untuned = dataclasses.replace(ship.info(), mpc={})
    generic = tuned_for_model(untuned, model)
    assert generic.horizon_s == pytest.approx(2 * settle, abs=model.ts_s)
    assert generic.output_scale["dx"] == pytest.approx(0.1 * 7.0)  # dx limit 7 m in channel n
    assert generic.divergence_limits["dx"] == pytest.approx(70.0)
    declared = tuned_for_model(ship.info(), model)
    assert declared.horizon_s == 60.0 and declared.output_scale["dx"] == 0.5


def test_dynamics_says_when_the_plant_does_not_settle_and_needs_no_criteria(monkeypatch):
    from lim.core.study.dynamics import analyse_dynamics

    steady = analyse_dynamics(load_plant(SKIFF), "rudder", dt_s=0.5)
    assert steady.notes == ["no limit of heading in the criteria: the longest change period "
                            "is not bounded (give the limit to bound it)"]
    assert all(b.max_period_s is None for b in steady.period_bounds)
    monkeypatch.setattr(Skiff, "yaw_time_constant_s", -40.0)
    unstable = analyse_dynamics(load_plant(SKIFF), "rudder", dt_s=0.5, duration_s=60.0)
    assert any("may be unstable" in n for n in unstable.notes), unstable.notes


GUARDS = {"throttle": {"along": {"max_abs": 5.0}}, "rudder": {"heading": {"max_abs": 10.0}}}
"""Criteria limits for the skiff: 5 m along the track, 10 deg of heading."""


def test_a_derived_channel_with_criteria_limits_gets_the_design_s_grid_in_batch(
        tmp_path, monkeypatch, capsys):
    """The skiff given criteria but still no channel defaults: batch runs the design's grid
    proposal first (its stds and default periods) and sweeps exactly that grid."""
    from lim.core.study.design import propose_grid

    monkeypatch.setattr(Skiff, "default_criteria", lambda self: GUARDS)
    monkeypatch.chdir(tmp_path)
    Path("b.toml").write_text("[campaign]\nseeds = 1\n")
    assert main(["batch", "--plant", SKIFF, "--config", "b.toml", "--json"]) == 0
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert "note:" not in err
    plant = load_plant(SKIFF)
    for channel in ("throttle", "rudder"):
        proposal = propose_grid(plant, channel, dt_s=plant.dt_s)
        cells = {(c["std"], c["period_s"]) for c in doc["cells"] if c["channel"] == channel}
        assert cells == {(s, p) for s in proposal.stds for p in proposal.default_periods_s}
        assert doc["grids"][channel]["source"] == "design"
        assert doc["grids"][channel]["periods_s"] != list(
            plant.derived_channels[channel].periods_s)


def test_a_config_file_s_grid_wins_over_the_design(tmp_path, monkeypatch):
    """A channel whose grid the config file gives keeps it (``declared``); the other
    derived channel gets the design's; a declared channel is never redesigned."""
    from lim.core.pipeline.batch_config import load_batch_config
    from lim.core.pipeline.grid_source import design_first

    monkeypatch.setattr(Skiff, "default_criteria", lambda self: GUARDS)
    path = tmp_path / "b.toml"
    path.write_text("[channel.rudder]\nstds = [2.0]\n")
    plant = load_plant(SKIFF)
    config, sources = design_first(plant, load_batch_config(path, plant.info()))
    assert {c: s.source for c, s in sources.items()} == {"throttle": "design",
                                                         "rudder": "declared"}
    assert config.channels["rudder"].stds == (2.0,)
    assert config.channels["rudder"].periods_s == plant.derived_channels["rudder"].periods_s
    assert config.settings()["grid_sources"] == {"throttle": "design"}
    robot = load_plant("robot")
    kept, robot_sources = design_first(robot, load_batch_config(None, robot.info()))
    assert kept.channels == load_batch_config(None, robot.info()).channels
    assert {s.source for s in robot_sources.values()} == {"declared"}
