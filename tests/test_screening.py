"""Screening: criteria as data (TOML defaults and overrides), verdicts per criterion."""

import math

import numpy as np
import pytest

from lim.core.base.errors import BadInput
from lim.core.base.trial import TrialResult, TrialSpec
from lim.core.screening.screen import load_criteria, screen, screen_batch, screen_results

T = np.arange(6001) * 0.1


def dev_of(dx=None, dy=None, dpsi=None):
    d = np.zeros((T.size, 3))
    for i, s in enumerate((dx, dy, dpsi)):
        if s is not None:
            d[:, i] = s
    return d


def test_defaults_are_the_papers_limits():
    cfg = load_criteria()
    n, delta = cfg.channel("n"), cfg.channel("delta")
    assert (n.outputs[0].min_abs, n.outputs[0].max_abs) == (0.5, 7.0)
    assert n.outputs[1].max_abs == 0.1 and n.outputs[2].max_abs == 0.1
    assert math.isinf(n.circulation_deg)
    assert delta.circulation_deg == 90.0
    assert delta.outputs[0].max_abs == 1.5 and not delta.outputs[0].oscillates
    assert (delta.outputs[1].min_abs, delta.outputs[1].max_abs) == (0.5, 9.0)
    assert (delta.outputs[2].min_abs, delta.outputs[2].max_abs) == (0.5, 7.0)


def test_channel_n_oscillating_dx_passes_and_a_drift_fails_naming_criteria():
    good = dev_of(dx=3 * np.sin(2 * np.pi * T / 100))
    drift = dev_of(dx=T / 100)  # 6 m at the end, within 0.5..7 but monotonic
    too_big = dev_of(dx=9 * np.sin(2 * np.pi * T / 100))
    b = screen_batch(np.stack([good, drift, too_big]), "n", load_criteria())
    assert b.passed.tolist() == [True, False, False]
    v = b.verdict(1)
    assert set(v.failed_names) == {"dx_zero_crossings", "dx_sign_balance", "dx_monotonic_share"}
    by = {c.name: c for c in b.verdict(2).criteria}
    assert by["max_abs_dx"].value == pytest.approx(9.0)
    assert by["max_abs_dx"].limit == "0.5..7" and by["max_abs_dx"].unit == "m"
    assert not by["max_abs_dx"].passed


def test_quiet_dy_and_dpsi_pass_in_channel_n_but_not_a_sway_drift():
    v = screen_batch(dev_of(dx=3 * np.sin(2 * np.pi * T / 100), dy=0.05 * T / 600)[None],
                     "n", load_criteria()).verdict(0)
    assert v.passed
    by = {c.name: c for c in v.criteria}
    assert by["dy_monotonic_share"].limit == "<= 0.6 or max|dy| <= 0.1"
    v = screen_batch(dev_of(dx=3 * np.sin(2 * np.pi * T / 100), dy=0.3 * T / 600)[None],
                     "n", load_criteria()).verdict(0)
    assert "max_abs_dy" in v.failed_names and "dy_monotonic_share" in v.failed_names


def test_channel_delta_circulation_and_monotonic_heading():
    turn = 2 * np.sin(2 * np.pi * T / 50)
    ok = dev_of(dx=-0.5 * T / 600, dy=3 * np.sin(2 * np.pi * T / 80), dpsi=turn)
    circling = dev_of(dx=-1.0 * T / 600, dy=5 * np.sin(T / 50), dpsi=-0.2 * T)  # -120 deg
    b = screen_batch(np.stack([ok, circling]), "delta", load_criteria())
    assert b.passed.tolist() == [True, False]
    assert "circulation" in b.verdict(1).failed_names
    assert b.verdict(1).criteria[0].value == pytest.approx(120.0)


def test_user_toml_merges_onto_defaults(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[n]\ndx = { max_abs = 12.0 }\n[oscillation]\nmin_crossings = 3\n")
    cfg = load_criteria(f)
    assert cfg.channel("n").outputs[0].max_abs == 12.0
    assert cfg.channel("n").outputs[0].min_abs == 0.5  # kept from the defaults
    assert cfg.channel("n").outputs[0].oscillation.min_crossings == 3
    assert str(f) in cfg.source
    b = screen_batch(dev_of(dx=9 * np.sin(2 * np.pi * T / 100))[None], "n", cfg)
    assert b.passed[0]


@pytest.mark.parametrize("text, key", [
    ("[n]\ndx = { maxabs = 1 }\n", "n.dx.maxabs"),
    ("[n.dx]\nmax_abs = -1\n", "n.dx.max_abs"),
    ("[n.dx]\nmax_abs = nan\n", "n.dx.max_abs"),
    ("[oscillation]\nmax_sign_balance = 2\n", "oscillation.max_sign_balance"),
    ("[n.dx]\noscillates = 1\n", "n.dx.oscillates"),
    ("[bogus]\n", "bogus"),
    ("[n.dx]\nmin_abs = 8\n", "n.dx"),
    ("not toml = = \n", None),  # not valid TOML: the file as a whole
])
def test_bad_criteria_files_name_file_and_key(tmp_path, text, key):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(BadInput) as exc:
        load_criteria(f)
    assert (exc.value.source.file, exc.value.param) == (str(f), key)


def test_failed_trials_get_a_failure_verdict():
    spec = TrialSpec.single("n", 1.0, 10.0, 0, 600.0)
    r = TrialResult(T, np.zeros((T.size, 2)), dev_of(), spec=spec, status="failed",
                    reason="state became NaN at t = 3 s")
    v = screen(r)
    assert not v.passed and v.failure == "state became NaN at t = 3 s" and v.criteria == ()
    d = dev_of(dx=np.sin(T))
    d[10, 0] = np.nan
    assert screen_batch(d[None], "n", load_criteria()).verdict(0).failure == \
        "non-finite deviations"


def test_screen_results_matches_screen_per_trial():
    specs = [TrialSpec.single("n", 1.0, 10.0, 0, 600.0), TrialSpec.single("delta", 2, 1, 0, 600)]
    rs = [TrialResult(T, np.zeros((T.size, 2)), dev_of(dx=3 * np.sin(T / 10)), spec=specs[0]),
          TrialResult(T, np.zeros((T.size, 2)), dev_of(dpsi=np.sin(T / 9)), spec=specs[1])]
    assert screen_results(rs) == [screen(r) for r in rs]


def test_a_prefilter_lets_the_criteria_see_through_measurement_noise(tmp_path):
    rng = np.random.default_rng(3)
    clean = dev_of(dx=3 * np.sin(2 * np.pi * T / 100))
    noisy = clean + rng.normal(0.0, [0.03, 0.03, 0.05], clean.shape)
    result = TrialResult(t_s=T, du=np.zeros((T.size, 2)), dy=noisy, pose0=(0, 0, 0),
                         spec=TrialSpec.single("n", 1.0, 10.0, 0, 600.0))
    raw = screen(result)
    assert not raw.passed and {"max_abs_dy", "max_abs_dpsi"} <= set(raw.failed_names)
    cfg = tmp_path / "noisy.toml"
    cfg.write_text("prefilter_s = 2.0\n")
    smoothed = screen(result, load_criteria(cfg))
    assert smoothed.passed, smoothed.failed_names
    assert load_criteria(cfg).prefilter_s == 2.0 and load_criteria().prefilter_s == 0.0
    cfg.write_text("prefilter_s = -1\n")
    with pytest.raises(BadInput, match="prefilter_s"):
        load_criteria(cfg)
