"""Settings ``lim-core`` refuses before the database is touched: a scheduler address no
scheduler answers on, a command band beyond the actuator limits, a Dask cluster without a
live worker (after the stated timeout)."""

from __future__ import annotations

import time

import pytest

from lim.core.base.errors import LimError
from lim.core.cli.main import main

SWEEP = ["sweep", "--channel", "n", "--std", "0.6", "--period", "20", "--seeds", "2",
         "--duration", "20"]


def run(capsys, *argv) -> tuple[int, list[str]]:
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("address", ["inproc://x", "inproc://", "inproc://1.2.3.4/99/1",
                                     "tcp://localhost", "tcp://:8786"])
def test_a_bad_scheduler_address_is_refused_before_the_database_exists(capsys, tmp_path,
                                                                        address):
    db = tmp_path / "s.db"
    code, err = run(capsys, *SWEEP, "--db", str(db), "--scheduler", address)
    assert code == 2 and len(err) == 1 and err[0].startswith("lim-core sweep: error: "
                                                             "--scheduler: "), err
    assert "unpack" not in err[0]
    assert list(tmp_path.iterdir()) == []


def test_a_command_band_beyond_the_actuator_limits_is_exit_2(capsys, tmp_path):
    scenario = tmp_path / "wide.toml"
    scenario.write_text('[scenario]\nname = "wide"\nduration_s = 100.0\ntransient_s = 10.0\n'
                        "[reference]\ndy = [[0.0, 0.0], [10.0, 1.0]]\n"
                        "[mpc.command_bounds]\ndelta = [-50.0, 50.0]\n")
    code, err = run(capsys, "mpc", "--models", "ideal", "--scenario", str(scenario),
                    "--db", str(tmp_path / "m.db"))
    assert code == 2 and len(err) == 1, err
    assert "mpc.command_bounds.delta" in err[0] and "[-50, 50] leaves the actuator limits " \
        "[-35, 35]" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["wide.toml"]


def test_the_design_band_beyond_the_actuator_limits_is_exit_2(capsys, tmp_path):
    code, err = run(capsys, *SWEEP, "--band", "delta=-50:50", "--db", str(tmp_path / "b.db"))
    assert code == 2 and err[0].startswith("lim-core sweep: error: --band: "), err
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def no_workers():
    """A Dask scheduler in this process with no worker."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=0, processes=False,
                                  dashboard_address=None) as cluster:
        yield cluster.scheduler_address


def test_a_sweep_without_live_workers_fails_after_the_timeout_naming_it(capsys, tmp_path,
                                                                        no_workers):
    db = tmp_path / "d.db"
    code, err = run(capsys, *SWEEP, "--db", str(db), "--scheduler", no_workers,
                    "--worker-timeout", "0.5")
    assert code == 1 and len(err) == 1, err
    assert f"scheduler {no_workers}: no live Dask worker within 0.5 s" in err[0]
    assert list(tmp_path.iterdir()) == []  # refused before the database was created


def test_run_sweep_waits_for_a_worker_before_sending_or_storing(tmp_path, no_workers):
    from lim.core.base.trial import TrialSpec
    from lim.core.study.sweep import run_sweep
    from lim.data import Store

    specs = [TrialSpec.single("n", std=0.6, period_s=20.0, seed=k, duration_s=20.0)
             for k in range(2)]
    with Store.open(tmp_path / "r.db") as store:
        with pytest.raises(LimError, match=r"no live Dask worker within 0\.5 s"):
            run_sweep(specs, store, scheduler=no_workers, worker_timeout_s=0.5)
        assert store.trials.list() == []


def test_a_sweep_whose_workers_all_die_mid_sweep_fails_after_the_timeout(tmp_path):
    from lim.core.base.trial import TrialSpec
    from lim.core.study.sweep import run_sweep
    from lim.data import Store

    distributed = pytest.importorskip("distributed")
    specs = [TrialSpec.single("n", std=0.6, period_s=20.0, seed=k, duration_s=20.0)
             for k in range(12)]
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, \
            Store.open(tmp_path / "r.db") as store:
        killed = []

        def kill_after_the_first_batch(done, total):
            if done and not killed:
                killed.append(done)
                cluster.scale(0)  # every worker gone, the scheduler still there

        t0 = time.monotonic()
        with pytest.raises(LimError) as exc:
            run_sweep(specs, store, scheduler=cluster.scheduler_address, batch_size=2,
                      worker_timeout_s=1.0, progress=kill_after_the_first_batch)
        stored = len(store.trials.list())
    assert time.monotonic() - t0 < 30
    assert 2 <= stored < 12
    assert str(exc.value) == (f"scheduler {cluster.scheduler_address}: no live Dask worker "
                              f"for 1 s mid-sweep; {stored} trials stored (a rerun completes "
                              "the sweep)")
