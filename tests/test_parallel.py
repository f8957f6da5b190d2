"""Training on a Dask cluster gives the local result bit for bit; a dead scheduler fails fast."""

import socket
import time

import distributed
import numpy as np
import pytest
from conftest import synthetic_w

from agcctl.config import load_config
from agcctl.errors import AgcctlError
from agcctl.parallel import DaskExecutor, LocalExecutor, make_executor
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
