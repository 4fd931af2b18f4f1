"""Absurd numbers are refused naming the admissible range, before anything is stored: a std
wider than the actuator's range, a period beyond any trial, a list with a value left out,
plant parameters that are not a ship."""

from __future__ import annotations

from dataclasses import fields

import pytest

from lim.core.base.errors import BadInput
from lim.core.cli.main import main
from lim.core.plant import load_plant
from lim.core.plants.lng_carrier import ADMISSIBLE, LngCarrierParameters

SIM = ["simulate", "--channel", "n", "--seed", "1", "--no-store"]


def _error(capsys, argv) -> str:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own errors end the parse
        code = exc.code
    assert code == 2, argv
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err


@pytest.mark.parametrize("argv, says", [
    (SIM + ["--std", "1e308", "--period", "10"], "--std: 1e+308 is wider than the actuator "
                                                  "range of n: give a std in [0, 10]"),
    (SIM + ["--std", "1", "--period", "1e308"], "--period: 1e+308 s is not a period of a "
                                                 "trial: give one in [0.1, 1e+06] s"),
    (SIM + ["--std", "1", "--period", "10", "--set", "wind_speed_mps=-5"],
     "--set: wind_speed_mps must be in [0, 50] m/s, got -5.0"),
    (SIM + ["--std", "1", "--period", "10", "--set", "wind_speed_mps=1e308"],
     "--set: wind_speed_mps must be in [0, 50] m/s"),
    (SIM + ["--std", "1", "--period", "10", "--set", "u_max_mps=-1"],
     "--set: u_max_mps must be in (0, 100] m/s"),
    (SIM + ["--std", "1", "--period", "10", "--set", "u_min_mps=4"],
     "--set: u_min_mps must be below u_max_mps"),
])
def test_absurd_numbers_name_their_range(capsys, argv, says):
    assert says in _error(capsys, argv)


def test_a_sweep_refuses_before_its_database_exists(tmp_path, capsys):
    db = tmp_path / "s.db"
    base = ["sweep", "--db", str(db), "--channel", "delta", "--period", "2", "--seeds", "1"]
    assert "--std: an empty value in the list '1,,2'" in _error(capsys, base + ["--std", "1,,2"])
    assert "wider than the actuator range of delta: give a std in [0, 70] deg" in _error(
        capsys, base + ["--std", "2,100"])
    assert not db.exists()


def test_a_batch_config_std_beyond_the_range_names_its_key(tmp_path, capsys):
    (tmp_path / "c.toml").write_text("[channel.delta]\nstds = [2, 100]\n")
    err = _error(capsys, ["batch", "--db", str(tmp_path / "b.db"), "-o",
                          str(tmp_path / "m.json"), "--config", str(tmp_path / "c.toml")])
    assert "channel.delta.stds: 100 deg is wider" in err
    assert not (tmp_path / "b.db").exists()


def test_every_ship_parameter_has_a_range_that_holds_its_default():
    params = LngCarrierParameters()
    assert {f.name for f in fields(params)} == set(ADMISSIBLE)
    ship = load_plant(None)
    for f in fields(params):
        value = getattr(params, f.name)
        if value is not None:
            ship.with_parameters(**{f.name: value})  # the default is admissible
    low, high, open_low = ADMISSIBLE["length_m"]
    with pytest.raises(BadInput) as err:
        ship.with_parameters(length_m=low)
    assert open_low and err.value.param == "parameters" and "(0, 1000] m" in err.value.message
    ship.with_parameters(delta_rate_deg_s=1000.0)  # unusual but a ship: the servo ablation
