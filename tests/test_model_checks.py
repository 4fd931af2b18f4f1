"""Model checks as the MPC uses a model: from rest, k steps ahead, poles, held steps."""

import numpy as np
import pytest
from test_identification import DT, PLANT, SURGE, channel_trials

from lim.core.base.errors import BadInput
from lim.core.ident.checks import check_horizons, check_model, headline, pole_report
from lim.core.ident.identification import identify_channel_model
from lim.core.ident.model import LimModel


@pytest.fixture(scope="module")
def surge():
    trials = channel_trials(SURGE, n_trials=12, period_s=15)
    return identify_channel_model(trials, PLANT, "n", dt_s=DT, input_map="identity"), trials


def test_a_good_model_scores_on_every_check_and_the_compare_fit_is_labelled(surge):
    model, trials = surge
    held = [t for t in trials if t.trial_id in model.identification["holdout_ids"]]
    c = check_model(model, held, DT)
    assert c["from_rest"]["pooled"]["dx"] > 99.5 and c["from_rest"]["pooled"]["dy"] is None
    assert set(c["kstep"]) == {"10", "30", "60"} and c["kstep"]["60"]["worst"]["dx"] > 99
    assert "initial state estimated" in c["compare_x0_estimated"]["label"]
    assert c["poles"]["integrators"] == 1 and c["poles"]["unstable"] == 0
    assert c["poles"]["structural"] and c["warnings"] == [
        "held steps not run: the plant cannot be loaded (measured trials, or a plant whose "
        "reference is unknown)"]
    assert headline(c)["kstep_horizon_s"] == 60.0


def test_a_growing_mode_is_flagged_and_a_free_initial_state_hides_it(surge):
    model, trials = surge
    bad = LimModel(**{**vars(model), "A": model.A.copy(), "integrator_states": ()})
    bad.A[1, 1] = 1.004  # a slow growing mode, as the old batch models had
    c = check_model(bad, trials[:3], DT)
    assert c["poles"]["unstable"] == 1
    assert any("unstable pole" in w for w in c["warnings"])
    assert c["from_rest"]["pooled"]["dx"] < c["compare_x0_estimated"]["pooled"]["dx"]


def test_pole_report_classes_and_the_jordan_pair():
    a = np.array([[1.0, 0.02, 0.0], [0.0, 1.0, 0.3], [0.0, 0.0, 0.9]])
    r = pole_report(a, [0, 1])
    assert r["structural"] and r["integrators"] == 2 and r["classes"][2] == "stable"
    assert r["max_non_integrator"] == pytest.approx(0.9)
    r = pole_report(np.diag([1.01, 0.5]))
    assert r["classes"] == ["unstable", "stable"] and r["spectral_radius"] == pytest.approx(1.01)


def test_horizons_must_fit_the_trials():
    assert check_horizons([10, 30], 1.0, 300.0) == (10.0, 30.0)
    for bad, msg in (([0], "positive multiple"), ([2.5], "positive multiple"),
                     ([250], "exceeds the shortest trial"), ([], "at least one")):
        with pytest.raises(BadInput, match=msg) as exc:
            check_horizons(bad, 1.0, 300.0)
        assert exc.value.param == "horizons_s"


def test_held_steps_against_the_plant_are_reported_per_channel_and_output():
    from lim.core.base.trial import TrialSpec
    from lim.core.plant import load_plant
    from lim.core.sim.simulate import simulate_trials

    plant = load_plant(None)
    specs = [TrialSpec.single("n", 0.8, 15.0, k, 400.0) for k in range(10)]
    results = simulate_trials(plant, specs)
    from lim.core.ident.data import ChannelTrial

    trials = [ChannelTrial(k, r.du, r.dy, r.ua) for k, r in enumerate(results)]
    model = identify_channel_model(trials, plant.info(), "n", dt_s=0.1)
    c = check_model(model, trials[:2], 0.1, plant=plant)
    steps = c["steps"]["n"]
    assert steps["amplitude"] == 1.0 and set(steps["max_abs_error_pct"]) == {"dx"}
    assert set(steps["max_abs_error_pct"]["dx"]) == {"100", "200", "400"}
    assert all(r["plant"] != 0 for r in steps["rows"]) and len(steps["rows"]) == 6
    assert steps["max_abs_error_pct"]["dx"]["400"] < 10.0
    # a channel declares its own comparison times (the robot's are within the step's bound);
    # an explicit step_times_s overrides every channel's
    from dataclasses import replace

    from lim.core.plants.lng_carrier import LngCarrier

    class ShortSteps(LngCarrier):
        def channel_defaults(self):
            return {c: replace(i, step_times_s=(30.0, 60.0))
                    for c, i in super().channel_defaults().items()}

    short = check_model(model, trials[:2], 0.1, plant=ShortSteps())["steps"]["n"]
    assert set(short["max_abs_error_pct"]["dx"]) == {"30", "60"}
    given = check_model(model, trials[:2], 0.1, plant=ShortSteps(), step_times_s=(50.0,))
    assert set(given["steps"]["n"]["max_abs_error_pct"]["dx"]) == {"50"}


def test_a_channel_declaration_keeps_its_held_step_times_through_json():
    import json

    from lim.core.plant import load_plant
    from lim.core.plant.info import DEFAULT_STEP_TIMES_S, PlantInfo

    for name in ("lng_carrier", "robot"):
        info = load_plant(name).info()
        back = PlantInfo.from_dict(json.loads(json.dumps(info.to_dict())))
        assert back == info
    ship = load_plant(None).info()
    assert all(c.step_times_s == DEFAULT_STEP_TIMES_S for c in ship.channels.values())
    doc = ship.to_dict()
    doc["channels"]["n"].pop("step_times_s")  # stored by an older lim: the default
    assert PlantInfo.from_dict(doc).channels["n"].step_times_s == DEFAULT_STEP_TIMES_S
    doc["channels"]["n"]["step_times_s"] = [0.0]
    with pytest.raises(BadInput, match="step_times_s"):
        PlantInfo.from_dict(doc)


def test_combined_held_steps_move_every_input_at_once_against_the_plant():
    """The plant's linearisation stepped in both inputs: 8 steps (two sizes, four sign
    combinations), per output at 200 and 400 s; what no single step shows, the pods' yaw
    moment growing with the thrust (dy 20 % off at 400 s) and the turn's geometry in dx."""
    from lim.core.ident.checks import combined_held_steps, combined_step_set
    from lim.core.ident.export import model_from_dict
    from lim.core.plant import load_plant
    from lim.core.plants.lng_reference_lim import reference_lim

    plant = load_plant(None)
    steps = combined_step_set(plant.info())
    assert len(steps) == 8 and {"n": 0.5, "delta": -5.0} in steps
    assert {"n": -0.25, "delta": 2.5} in steps
    model = model_from_dict(reference_lim(plant))
    res = combined_held_steps(model, plant, steps)
    assert len(res["rows"]) == 8 * 3 * 2
    worst = res["max_abs_error_pct"]
    assert set(worst) == {"dx", "dy", "dpsi"} and set(worst["dy"]) == {"200", "400"}
    assert 10.0 < worst["dy"]["400"] < 40.0 and worst["dpsi"]["400"] < 15.0
    assert worst["dx"]["400"] > 50.0  # u0 (1 - cos dpsi): no LIM term carries it
    # errors are in % of the output's largest plant deviation over the steps of one size
    big = [r for r in res["rows"] if r["output"] == "dx" and r["time_s"] == 400.0
           and abs(r["step"]["n"]) == 0.5]
    scale = max(abs(r["plant"]) for r in big)
    assert all(abs(r["error_pct"] - 100 * (r["model"] - r["plant"]) / scale) < 1e-9
               for r in big)
