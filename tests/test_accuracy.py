"""The batch defaults give an MPC-grade LIM of the default plant (issue: accuracy targets):
SIMO fit >= 95 % on every excited output of the held-out approved trials, MIMO fit >= 85 % on
each output of the combined trials where both inputs vary."""

from dataclasses import replace

from lim.core.batch import run_batch
from lim.core.batch_config import load_batch_config
from lim.data import Store


def test_default_batch_meets_the_accuracy_targets(tmp_path):
    config = replace(load_batch_config(None), model_path=str(tmp_path / "lim-model.json"))
    with Store.open(tmp_path / "lim.db") as store:
        result = run_batch(store, config)
    for channel in ("n", "delta"):
        fit = result.models[channel]["fit"]
        excited = {k: v for k, v in fit.items() if v is not None}
        assert excited, f"channel {channel} fitted no output"
        assert all(v >= 95.0 for v in excited.values()), (channel, fit)
    assert result.models["n"]["fit"]["dy"] is None and result.models["n"]["fit"]["dpsi"] is None
    combined = result.validation.combined
    assert combined is not None and len(result.validation.combined_ids) >= 5
    assert all(v is not None and v >= 85.0 for v in combined.values()), combined
