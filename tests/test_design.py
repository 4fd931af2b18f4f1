"""Design from dynamics (lim.core.study.design, lim-core design, the sweep's period warnings).

Seed blocks: the ranking was looked at (while choosing the score and the default seeds) on
first_seed 0 and 1000; the ranking tests here run on first_seed 5000, which was not. The
design environment (the ship's gusts) was chosen on block 0 and looked at on 1000 and 5000;
its test runs on block 9000. The acceptance from 200 screened seeds a cell with models from a
cell's first 5 accepted trials was chosen on block 0 (the README's 1000, 2000, 3000, 5000,
7000 were measured once it was kept; 10 trials were chosen after the fits' spread on 1000
and 2000, and 4000, 6000, 8000 measured after that); its test runs on block 11000.

The statistical tests (marked ``accuracy``) had their seeds and thresholds set from their
spread over blocks 0-19000 (each docstring gives it); ``LIM_TEST_BLOCK`` moves them all to
another block (tests/blocks.py).
"""

from __future__ import annotations

import json

import pytest
from blocks import block

from lim.core.base.errors import BadInput
from lim.core.cli.main import main
from lim.core.plant import load_plant
from lim.core.plants import robot_design
from lim.core.plants.lng_table1 import TABLE1_PERIOD_S, TABLE1_STD
from lim.core.study.design import (
    MODEL_TRIALS,
    DesignCell,
    design_channel,
    nice_floor,
    period_warnings,
    propose_grid,
    series_between,
    switch_bounds,
    wilson_interval,
)

TEST_BLOCK = 5000


@pytest.fixture(scope="module")
def ship():
    return load_plant(None)


def test_series_and_wilson():
    assert series_between(8.1, 64.3) == [10.0, 15.0, 20.0, 30.0, 50.0]
    assert series_between(1.0, 16.5, (1, 2, 5)) == [1.0, 2.0, 5.0, 10.0]
    assert series_between(31.0, 32.0) == []
    assert nice_floor(5.3) == 5.0 and nice_floor(0.57) == 0.5
    lo, hi = wilson_interval(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-3) and hi == pytest.approx(0.7634, abs=1e-3)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(0, 0) == (0.0, 1.0)


def test_the_latest_switch_bound_is_the_papers_68_s(ship):
    """Channel n at std 1: n = 6 held, then 8; the paper switches after 68 s. The bound is
    shorter than the first time a held step leaves the limit (the plant keeps moving after
    the switch), dx is what bounds it, and a smaller std may be held longer."""
    b06, b1 = switch_bounds(ship, "n", [0.6, 1.0])
    assert 60.0 <= b1.bound_s <= 70.0
    assert b1.bound_s < b1.held_s and b1.output == "dx" and b1.limit == 7.0
    assert b06.bound_s > b1.bound_s
    (d5,) = switch_bounds(ship, "delta", [5.0])
    assert d5.output in ("dy", "dpsi") and d5.bound_s < d5.held_s


def test_the_ships_proposed_grid(ship):
    g = propose_grid(ship, "n")
    assert g.reference_rule == "band" and g.reference_std == 1.0
    assert g.stds == (0.3, 0.6, 0.8, 1.0)
    assert 7.0 <= g.delay_s <= 10.0
    assert min(g.periods_s) >= g.delay_s
    assert g.default_periods_s == TABLE1_PERIOD_S["n"]  # Table 1 from the dynamics alone
    for c in g.cells:
        b = g.bound(c.std)
        assert c.admissible == (g.delay_s <= c.period_s <= b.bound_s
                                and c.period_s <= g.duration_s / 4)
    d = propose_grid(ship, "delta")
    assert d.reference_rule == "rate" and d.reference_std == 5.0
    assert min(d.stds) == min(TABLE1_STD["delta"]) and max(d.stds) == max(TABLE1_STD["delta"])
    assert set(TABLE1_PERIOD_S["delta"]) <= set(d.periods_s) and d.delay_s <= 1.0


def test_given_periods_below_the_delay_are_rejected_with_the_reason(ship):
    g = propose_grid(ship, "n", stds=[1.0], periods_s=[2.0, 10.0, 100.0])
    by = {c.period_s: c for c in g.cells}
    assert not by[2.0].admissible and "below the delay" in by[2.0].reason
    assert by[10.0].admissible
    assert not by[100.0].admissible and "above the bound" in by[100.0].reason


def test_the_robots_default_periods_come_from_the_shared_rule():
    robot = load_plant("robot")
    for ch in ("v_cmd", "w_cmd"):
        g = propose_grid(robot, ch, stds=robot_design.STDS[ch],
                         series=robot_design.PERIOD_SERIES)
        assert g.default_periods_s == robot_design.PERIODS_S[ch]
        assert robot.info().channel(ch).periods_s == g.default_periods_s


@pytest.mark.accuracy
def test_delta_ranks_the_table1_periods_first(ship):
    """Test block: the short periods (Table 1: 1-5 s) above the long ones (20, 50 s), and
    the period below the delay rejected without a trial.

    A strict separation (every 1-5-s cell above every 20-s one) was asserted first and
    failed on this block: with 12 seeds the 1-s cell of std 1.5 accepted 1 trial and ranked
    10th of 15, below the 20-s cell of std 1.5 (2 accepted); the README's 100-seed table
    gives them 18 % and about 10 %. What holds is asserted: the top cells and the mean.

    With 12 seeds that still failed on 4 of blocks 0-19000 (the mean short acceptance 2.4
    and 2.7 times the long one; the best model's fit 81-88 %). Measured on those 20 blocks
    at 60 seeds: the 5th short cell's score above the best long one's by 0.29 (spread across
    blocks 0.063: 4.5 spreads); mean short minus 2.5 x mean long 0.26 (spread 0.069: 3.8;
    3 x, asserted before, was 2.9 spreads); the best model's fit 94.4 % (spread 3.6, lowest
    86.0: above 80, 4.0 spreads; it comes from the cell's first 10 accepted trials in the
    gusts, which more seeds do not change)."""
    r = design_channel(ship, "delta", seeds=60, first_seed=block(5000),
                       stds=[1.5, 3.0, 5.0], periods_s=[0.5, 1.0, 2.0, 5.0, 20.0, 50.0])
    short = [c for c in r.ranked if c.period_s <= 5.0]
    long_ = [c for c in r.ranked if c.period_s >= 20.0]
    assert all(c.period_s <= 5.0 for c in r.top(5))
    mean = lambda cells: sum(c.acceptance for c in cells) / len(cells)  # noqa: E731
    assert mean(short) > 2.5 * mean(long_), (mean(short), mean(long_))
    below = [c for c in r.cells if c.period_s == 0.5]
    assert below and all(c.rank is None and c.trials == 0 and "below the delay" in c.reason
                         for c in below)
    best = r.ranked[0]
    assert best.model is not None and best.fit_pct > 80.0 and best.score > 0
    assert best.model["unstable_poles"] == 0


def test_n_admits_a_long_period_only_within_its_stds_bound(ship):
    """Channel n's grid of stds 0.6 and 0.8 at 5-90 s: 5 s is below the delay at both, 90 s
    within std 0.6's latest-switch bound (96.6 s) but above std 0.8's, rejected with the
    reason. (This test also ranked that grid on 12 seeds a cell and failed on 4 of blocks
    0-19000; the ranking against long admissible periods is the next test's, on 530.)"""
    g = propose_grid(ship, "n", stds=[0.6, 0.8], periods_s=[5.0, 10.0, 20.0, 30.0, 90.0])
    by = {(c.std, c.period_s): c for c in g.cells}
    for std in (0.6, 0.8):
        assert not by[(std, 5.0)].admissible and "below the delay" in by[(std, 5.0)].reason
        assert all(by[(std, p)].admissible for p in (10.0, 20.0, 30.0))
    assert by[(0.6, 90.0)].admissible
    assert not by[(0.8, 90.0)].admissible and "above the bound" in by[(0.8, 90.0)].reason


@pytest.mark.accuracy
def test_many_seeds_rank_table1_periods_above_long_admissible_ones(ship):
    """Channel n at std 0.6 (block 11000): 70 and 90 s are within the std's latest-switch
    bound (96.6 s) and their models check about as well, but their trials hold fewer values
    and drift towards dx's limit: accepted about 10 and 7 % against about 24 % at 10 and
    15 s (530 seeds, blocks 0-19000). With 20 seeds a cell those overlap (5/20: 11-47 %);
    with 200 (before) the Wilson intervals of 10 and 70 s parted on 16 of those 20 blocks
    only (their gap 3.2 +- 2.5 points across blocks). With 530 seeds, on those blocks: the
    intervals of 70 and 90 s below those of 10 and 15 s by 6.9 points (spread 2.1: 3.2
    spreads), their scores below by 0.089 (spread 0.025: 3.6), and the ranking follows.
    Each model comes from the same number of accepted trials, the first in seed order.

    The common check set (20 seeds of each of the 4 swept cells) held 4-19 accepted trials
    on those blocks (mean 13, spread 3.8): the 8 or more asserted before failed on 2 of 20;
    asserted: not empty (3.4 spreads)."""
    first = block(11000)
    r = design_channel(ship, "n", seeds=530, first_seed=first, stds=[0.6],
                       periods_s=[5.0, 10.0, 15.0, 70.0, 90.0])
    cells = {c.period_s: c for c in r.cells}
    assert cells[5.0].rank is None and cells[5.0].trials == 0  # below the delay
    assert {c.period_s for c in r.ranked[-2:]} == {70.0, 90.0}
    assert max(cells[p].wilson[1] for p in (70.0, 90.0)) < \
        min(cells[p].wilson[0] for p in (10.0, 15.0)), {p: c.wilson for p, c in cells.items()}
    assert all(c.trials == 530 and len(c.model_seeds) == MODEL_TRIALS and c.model is not None
               and c.score > 0 for c in r.ranked)
    assert r.check_trials > 0
    assert all(s == sorted(s) and s[0] >= first for s in (c.model_seeds for c in r.ranked))
    assert r.to_dict()["model_trials"] == MODEL_TRIALS


@pytest.mark.accuracy
def test_a_small_std_ranks_below_the_papers_because_its_models_drown_in_the_gusts(ship):
    """Channel n, std 0.3 against the paper's 1 (block 9000, not looked at while the design
    environment was chosen). Calm, the models of both fit the check set alike (nothing but
    the plant's small nonlinearity limits them), so only the acceptance, which is alike,
    could rank them; identified from the same trials as measured in the ship's gusts, the
    small std's model is far worse (its response is small beside the disturbance) and the
    paper's std ranks first.

    60 seeds a cell, so that every cell has (nearly) its 10 model trials: with 12 it had 1-5,
    some cells no model, and the test failed on 6 of blocks 0-19000. Measured on those 20
    blocks at 60 seeds (the means are over a std's two cells): calm, mean fit of std 1 minus
    std 0.3 -0.2 points (spread 0.5 across blocks; asserted: within 3, 5.8 spreads); in the
    gusts 97 points (spread 21; asserted: more than 20, 3.7 spreads), every std-1 cell above
    every std-0.3 cell (the smallest gap 43 points, mean 82, spread 23: 3.5 spreads), and std
    1's best score above std 0.3's by 0.17 (spread 0.045: 3.8 spreads). The max-min of all
    four calm fits within 3 points, asserted before, was 1.6 +- 0.7 there (2.2 spreads): not
    asserted."""
    kw = dict(seeds=60, first_seed=block(9000), stds=[0.3, 1.0], periods_s=[10.0, 20.0])
    gusts = design_channel(ship, "n", **kw)
    calm = design_channel(ship, "n", environment="calm", **kw)
    assert gusts.environment == "gusts" and calm.environment == "calm"
    assert gusts.to_dict()["environment"] == "gusts"
    fits = lambda r, std: [c.fit_pct for c in r.ranked if c.std == std and c.model]  # noqa: E731
    mean = lambda xs: sum(xs) / len(xs)  # noqa: E731
    assert len(fits(calm, 0.3)) == len(fits(calm, 1.0)) == 2
    assert abs(mean(fits(calm, 1.0)) - mean(fits(calm, 0.3))) < 3, (fits(calm, 0.3),
                                                                    fits(calm, 1.0))
    assert len(fits(gusts, 0.3)) == len(fits(gusts, 1.0)) == 2
    assert max(fits(gusts, 0.3)) < min(fits(gusts, 1.0)), (fits(gusts, 0.3), fits(gusts, 1.0))
    assert mean(fits(gusts, 1.0)) - mean(fits(gusts, 0.3)) > 20
    assert gusts.ranked[0].std == 1.0
    # the same trials were accepted and stored either way: acceptance stays calm
    assert [(c.std, c.period_s, c.accepted) for c in sorted(gusts.ranked, key=_key)] == \
        [(c.std, c.period_s, c.accepted) for c in sorted(calm.ranked, key=_key)]


def _key(c):
    return (c.std, c.period_s)


def test_design_is_deterministic_reports_progress_and_stores_only_into_a_sink(ship):
    calls = []

    class Trials:
        prepare_batch = staticmethod(lambda results, verdicts, name, phash: list(
            zip(results, verdicts, strict=True)))

        def __init__(self):
            self.rows, self.keys = [], set()

        def existing_keys(self, keys):
            return self.keys & set(keys)

        def add_prepared(self, prepared, campaign_id=None):
            start = len(self.rows)
            self.rows.extend(prepared)
            self.keys |= {r.spec.key(ship.parameter_hash()) for r, _ in prepared}
            return type("Added", (), {"ids": list(range(start + 1, len(self.rows) + 1))})()

    class Plants:
        def register(self, info, ref=None):
            self.plant = (info.name, ref)

    class Sink:  # a store's trials and plants (lim.core.base.ports.SweepStore)
        def __init__(self):
            self.trials, self.plants = Trials(), Plants()

    options = dict(seeds=3, first_seed=TEST_BLOCK, stds=[2.0], periods_s=[2.0, 5.0])
    a = design_channel(ship, "delta", progress=lambda *p: calls.append(p), **options)
    sink = Sink()
    b = design_channel(ship, "delta", sink=sink, campaign_id=7, **options)
    again = design_channel(ship, "delta", sink=sink, **options)

    def same(r):
        d = r.to_dict()
        d.pop("elapsed_s"), d.pop("stored_ids")
        return json.dumps(d, sort_keys=True)

    assert same(a) == same(b) == same(again)
    assert len(b.stored_ids) == 6 and len(sink.trials.rows) == 6 and again.stored_ids == []
    assert a.stored_ids == []
    done = [c[0] for c in calls]
    assert done == sorted(done) and done[-1] == calls[-1][1]


def test_bad_options(ship):
    with pytest.raises(BadInput, match="seeds"):
        design_channel(ship, "n", seeds=0)
    with pytest.raises(BadInput, match="model_trials"):
        design_channel(ship, "n", model_trials=1)
    with pytest.raises(BadInput, match="channel"):
        propose_grid(ship, "rudder")
    with pytest.raises(BadInput, match="periods_s"):
        propose_grid(ship, "n", periods_s=[])


def test_period_warnings(ship):
    ws = period_warnings(ship, "n", [0.6, 1.0], [2.0, 10.0, 70.0])
    kinds = {w.period_s: w for w in ws}
    assert set(kinds) == {2.0, 70.0}
    assert kinds[2.0].kind == "below_delay" and "below the delay" in kinds[2.0].message
    above = kinds[70.0]
    assert above.kind == "above_bound" and above.stds == (1.0,) and above.output == "dx"
    assert "channel n" in above.message and "at std 1" in above.message


def test_sweep_warns_in_one_line_and_strict_refuses(tmp_path, capsys):
    db = tmp_path / "s.db"
    argv = ["sweep", "--db", str(db), "--channel", "delta", "--std", "2", "--period", "0.5,2",
            "--seeds", "1", "--json"]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "warning: channel delta: period 0.5 s is below the delay" in \
        lines[0]
    assert json.loads(out)["warnings"][0]["kind"] == "below_delay"
    strict = tmp_path / "strict.db"
    assert main([*argv[:2], str(strict), *argv[3:], "--strict"]) == 2
    assert "refused by --strict" in capsys.readouterr().err and not strict.exists()
    assert main(["sweep", "--db", str(db), "--channel", "delta", "--std", "2", "--period",
                 "2", "--seeds", "1", "--strict", "--json"]) == 0
    out, err = capsys.readouterr()
    assert err == "" and json.loads(out)["warnings"] == []


def test_cli_design_dry_run_and_db(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = ["design", "--channel", "delta", "--seeds", "2", "--std", "2", "--period",
            "0.5,2,5"]
    assert main([*argv, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["stored"] is False and doc["grid"]["delay_s"] <= 1.0
    cells = {c["period_s"]: c for c in doc["cells"]}
    assert cells[0.5]["rank"] is None and "below the delay" in cells[0.5]["reason"]
    assert {cells[2.0]["rank"], cells[5.0]["rank"]} == {1, 2}
    assert list(tmp_path.iterdir()) == []  # nothing written, not even ./lim.db
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "delay 1 s" in text and "rejected, below the delay" in text and "nothing stored" \
        in text
    db = tmp_path / "d.db"
    assert main([*argv, "--db", str(db), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["stored"] is True and len(doc["stored_ids"]) == 4
    assert main(["trials", "--db", str(db), "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)["trials"]) == 4


def test_a_design_cell_reports_its_acceptance():
    c = DesignCell(1.0, 10.0, trials=10, accepted=3)
    assert c.acceptance == 0.3 and c.to_dict()["acceptance"] == 0.3


def test_batch_warns_about_its_grid_and_strict_refuses(tmp_path, capsys):
    """The batch's grid gets the sweep's check: a period below the delay is one warning line
    naming the channel, the std, the period and the admissible range; the batch still runs.
    With --strict it is refused before the database exists."""
    cfg = tmp_path / "c.toml"
    cfg.write_text("[campaign]\nseeds = 4\n[validation]\nseeds = 2\nrefine_seeds = 0\n"
                   "[channel.n]\nstds = [0.8, 1.0]\nperiods_s = [5, 10, 15, 20]\n"
                   "[channel.delta]\nstds = [2.0]\nperiods_s = [1, 2, 5]\n")
    db = tmp_path / "b.db"
    argv = ["batch", "--config", str(cfg), "--db", str(db), "-o", str(tmp_path / "m.json"),
            "--json"]
    assert main([*argv, "--strict"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "channel.n.periods_s" in err[0] and "refused by --strict" in err[0]
    assert not db.exists()
    assert main(argv) == 0
    out, err = capsys.readouterr()
    lines = [x for x in err.splitlines() if "warning" in x]
    assert len(lines) == 1, err
    assert lines[0].startswith("lim-core batch: warning: channel n: period 5 s is below the "
                               "delay")
    assert "at std 0.8, 1" in lines[0] and "-64.3 s at std 1" in lines[0]
    (w,) = json.loads(out)["warnings"]
    assert w["kind"] == "below_delay" and w["period_s"] == 5.0
    assert [a["std"] for a in w["admissible"]] == [0.8, 1.0]


def test_the_default_batch_grid_is_admissible(ship):
    """The ship's default grids (Table 1) are within the admissible ranges: no warning."""
    from lim.core.cli.cmd_batch import grid_warnings
    from lim.core.pipeline.batch_config import load_batch_config

    assert grid_warnings(ship, load_batch_config(None, ship.info()), strict=True) == []
