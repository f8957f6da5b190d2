"""Training on a Dask cluster gives the local result bit for bit; a dead scheduler fails fast."""

import dataclasses
import socket
import time

import distributed
import numpy as np
import pytest
from conftest import synthetic_w

from agcctl.config import load_config
from agcctl.errors import AgcctlError
from agcctl.parallel import DaskExecutor, LocalExecutor, check_scheduler_address, make_executor
from agcctl.training.train import train


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_dask_cluster_gives_the_local_result_bit_for_bit():
    cfg = load_config("size-300mw-15min")
    w = synthetic_w(9_000, seed=8)
    local = train(cfg, w, stride=5, executor=LocalExecutor(2))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        executor = DaskExecutor(cluster.scheduler_address)
        try:
            assert executor.workers == 2
            remote = train(cfg, w, stride=5, executor=executor)
        finally:
            executor.close()
    np.testing.assert_array_equal(remote.gains, local.gains)
    np.testing.assert_array_equal(remote.costs, local.costs)
    np.testing.assert_array_equal(remote.f_soc, local.f_soc)


def test_unreachable_scheduler_is_a_clear_error_within_10_s():
    address = f"tcp://127.0.0.1:{free_port()}"
    started = time.perf_counter()
    with pytest.raises(AgcctlError, match="no Dask scheduler there") as info:
        make_executor(address)
    assert time.perf_counter() - started < 10
    assert address in str(info.value) and "\n" not in str(info.value)


def test_bad_worker_count_is_refused():
    with pytest.raises(AgcctlError, match="--workers"):
        LocalExecutor(0)


def test_a_table_with_its_mpc_column_on_a_cluster_is_the_local_table_bit_for_bit(tmp_path):
    import pandas as pd

    from agcctl.perftable.mpc_column import MpcColumn
    from agcctl.perftable.profiles import PROFILES
    from agcctl.perftable.run import run_table

    n = 64_800  # one training day, half a test day
    path = tmp_path / "ace.csv"
    t = pd.date_range("2026-03-01", periods=n, freq=pd.Timedelta(seconds=2))
    pd.DataFrame({"timestamp": t.strftime("%Y-%m-%d %H:%M:%S"),
                  "ace_mw": synthetic_w(n, seed=12)}).to_csv(path, index=False)
    profile = PROFILES["quick"]
    data = profile.split(path, 1.0)

    def pieced(cfg):  # pieces of 30 ticks, each later one after a warm-up of 10
        return dataclasses.replace(cfg, mpc=dataclasses.replace(
            cfg.mpc, piece_days=30 * 2 / 86400, warmup_ticks=10))

    configs = [pieced(load_config("size-200mw-15min")), pieced(load_config("size-300mw-15min"))]
    columns = {"mpc": MpcColumn(days=0.002)}  # 86 ticks: pieces of 30, 30 and 26 ticks
    runs = {"one thread": run_table(configs, data, profile, executor=LocalExecutor(1),
                                    tune=False, extra_columns=columns),
            "two processes": run_table(configs, data, profile, executor=LocalExecutor(2),
                                       tune=False, extra_columns=columns)}
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        executor = DaskExecutor(cluster.scheduler_address)
        try:
            runs["cluster"] = run_table(configs, data, profile, executor=executor, tune=False,
                                        extra_columns=columns)
        finally:
            executor.close()
    reference = runs.pop("one thread")
    assert [s.metrics["mpc"]["ticks"] for s in reference.sizes] == [86.0, 86.0]
    assert all(s.metrics["mpc"]["pieces"] == 3 and s.metrics["mpc"]["warmup_ticks"] == 10
               and s.metrics["mpc"]["error_pieces"] == 2 for s in reference.sizes)
    for name, run in runs.items():
        assert [s.cfg.name for s in run.sizes] == [c.name for c in configs], name
        for mine, theirs in zip(run.sizes, reference.sizes, strict=True):
            assert mine.metrics == theirs.metrics, (name, mine.cfg.name)
            np.testing.assert_array_equal(mine.table.f_soc, theirs.table.f_soc)


def test_process_chunks_come_back_in_order_and_an_error_in_one_is_raised_here():
    executor = LocalExecutor(2)
    chunks = [(3,), (4,), (5,)]
    assert executor.map(pow, (2,), chunks, [1, 1, 1], "pow", False, processes=True) == [8, 16, 32]
    bad = [("tcp://127.0.0.1:8786",), ("no address",)]
    with pytest.raises(AgcctlError, match="'no address': not a scheduler address"):
        executor.map(check_scheduler_address, (), bad, [1, 1], "check", False, processes=True)
