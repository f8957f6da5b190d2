"""Class 3: no wait on a worker or a cluster is unbounded; a lost worker ends the command.

Members: ``--scheduler`` at a server that accepts the connection and never answers (the
Dask client's own timeout does not bound the handshake); a Dask worker lost mid-run;
local worker processes that die: the main module, imported again in each worker, starts
workers itself (no ``if __name__ == "__main__":``), or the work's module cannot be
imported in the worker (an import error in a plug-in). Each ends in one error naming the
address or the cause, never in a hang.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
from test_hostile_io_support import ace_csv, command

from agcctl.errors import AgcctlError
from agcctl.parallel import DaskExecutor, LocalExecutor

ROOT = Path(__file__).resolve().parents[1]
HANG_S = 90.0
"""Far longer than any deadline of the code: a call still running then hangs."""


@pytest.fixture
def silent_server() -> Iterator[str]:
    """The address of a server that accepts every connection and never sends a byte."""
    server = socket.create_server(("127.0.0.1", 0))
    held: list[socket.socket] = []
    stop = threading.Event()

    def accept() -> None:
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(server.accept()[0])
            except TimeoutError:
                continue
            except OSError:
                return

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    stop.set()
    thread.join()
    for conn in held:
        conn.close()
    server.close()


def _in_thread(fn) -> BaseException | None:
    """Run ``fn`` in a thread; what it raised; fail if it is still running after HANG_S."""
    raised: list[BaseException] = []

    def run() -> None:
        try:
            fn()
        except BaseException as exc:  # noqa: BLE001 - reported to the test
            raised.append(exc)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(HANG_S)
    assert not thread.is_alive(), f"still waiting after {HANG_S:g} s"
    return raised[0] if raised else None


def test_a_server_that_never_answers_is_refused_naming_it(silent_server):
    raised = _in_thread(lambda: DaskExecutor(silent_server, timeout_s=1.0))
    assert isinstance(raised, AgcctlError), raised
    assert silent_server in str(raised) and "did not answer" in str(raised)


def test_the_command_at_a_server_that_never_answers_is_one_line(tmp_path, silent_server):
    ace = ace_csv(tmp_path / "ace.csv")
    result = subprocess.run(command("train", "--data", str(ace), "--stride", "50", "--out",
                                    "t.npz", "--scheduler", silent_server),
                            cwd=tmp_path, capture_output=True, text=True, timeout=HANG_S * 2)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1, result.stderr
    assert lines[0].startswith(f"agcctl: error: --scheduler {silent_server}"), lines
    assert not (tmp_path / "t.npz").exists()


def test_a_dask_worker_lost_mid_run_ends_the_map_naming_the_address():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", silence_logs=50) as cluster:
        executor = DaskExecutor(cluster.scheduler_address, timeout_s=30.0)
        try:  # the chunk kills its worker; the nanny starts another, the chunk waits
            raised = _in_thread(lambda: executor.map(os._exit, [], [(1,)], [1], "x", False))
        finally:
            executor.close()
    assert isinstance(raised, AgcctlError), raised
    assert cluster.scheduler_address in str(raised)


UNGUARDED = """\
import sys
from agcctl.errors import run_command
from agcctl.parallel import LocalExecutor


def work(args):
    LocalExecutor(2).map(pow, [], [(2, 3), (3, 2)], [1, 1], "x", False, processes=True)
    return 0


sys.exit(run_command(work, None))
"""


def test_a_main_module_without_its_guard_is_one_line_naming_it(tmp_path):
    script = tmp_path / "unguarded.py"
    script.write_text(UNGUARDED)
    result = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                            text=True, timeout=HANG_S * 2,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1, result.stderr
    assert str(script) in lines[0] and "if __name__" in lines[0], lines


PLUGIN = """\
import multiprocessing

if multiprocessing.parent_process() is not None:
    raise ImportError("the plug-in's dependency is not installed in the worker")


def triple(x):
    return 3 * x
"""


def test_a_plug_in_that_cannot_be_imported_in_a_worker_names_the_cause(tmp_path, monkeypatch):
    (tmp_path / "agcctl_test_plugin.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    import agcctl_test_plugin

    raised = _in_thread(lambda: LocalExecutor(2).map(agcctl_test_plugin.triple, [],
                                                     [(1,), (2,)], [1, 1], "x", False,
                                                     processes=True))
    assert isinstance(raised, AgcctlError), raised
    assert "cannot load its work" in str(raised) and "not installed in the worker" in str(raised)
    assert len(str(raised).splitlines()) == 1
