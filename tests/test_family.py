"""A family of LIMs over operating points (gain scheduling) from one batch config."""

import json

from lim.core.cli.main import main
from lim.core.plant import load_plant, plant_ref

FAMILY = """
[campaign]
seeds = 5
operating_points = [{ n = 6.5 }, { n = 7.5 }]
[validation]
seeds = 3
refine_seeds = 0
"""


def test_each_point_gets_its_campaign_and_a_model_that_carries_it(tmp_path, capsys):
    cfg = tmp_path / "family.toml"
    cfg.write_text(FAMILY)
    db = tmp_path / "f.db"
    assert main(["batch", "--config", str(cfg), "--db", str(db), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [r["operating_point"] for r in doc["family"]] == [{"n": 6.5}, {"n": 7.5}]
    speeds = []
    for run, n in zip(doc["family"], (6.5, 7.5), strict=True):
        model = json.loads((tmp_path / f"lim-model-n{n:g}.json").read_text())
        expected = load_plant(plant_ref(None, operating_point={"n": n}))
        assert model["operating_point"]["n"] == n
        assert model["operating_point"]["u_mps"] == expected.operating_point.speed_mps
        assert run["models"]["mimo"]["checks"]["poles"]["unstable"] == 0
        speeds.append(model["operating_point"]["u_mps"])
    assert speeds[0] < 1.1 < speeds[1]


def test_a_point_the_plant_refuses_stops_the_family_before_anything_is_stored(tmp_path,
                                                                               capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(FAMILY.replace("{ n = 7.5 }", "{ n = 9 }"))
    db = tmp_path / "f.db"
    assert main(["batch", "--config", str(cfg), "--db", str(db)]) == 2
    err = capsys.readouterr().err
    assert "campaign.operating_points: {'n': 9.0}" in err
    assert "excludes the operating point 9" in err
    assert len(err.strip().splitlines()) == 1 and not db.exists()
    cfg.write_text(FAMILY.replace("{ n = 6.5 }", "{ q = 1 }"))
    assert main(["batch", "--config", str(cfg), "--db", str(db)]) == 2
    assert "no input 'q'" in capsys.readouterr().err and not db.exists()
