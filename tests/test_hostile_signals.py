"""Class 2: Ctrl-C and SIGTERM keep the promise (130 / 143, one line) in every phase.

Members: Ctrl-C inside an OSQP solve (OSQP catches SIGINT itself while it runs and returns
its ``interrupted`` status, which must not pass for one failed solve); SIGTERM while the
command line is still importing; SIGTERM during a replay (143 and the usual prefix, not
130); the emulator stopped by SIGINT or SIGTERM (130 / 143, not 0).
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import cvxpy as cp
import numpy as np
import pytest
from runtime_support import ace_signal
from test_hostile_io_support import Timed, command, default_sigint

from agcctl.mpc.qp import CompiledQp, OsqpSettings


def _slow_qp() -> CompiledQp:
    """A small QP that OSQP cannot solve to its tolerance: it runs to a huge iteration limit."""
    rng = np.random.default_rng(0)
    n = 60
    m = rng.standard_normal((n, n))
    b = cp.Parameter(n, value=np.ones(n))
    x = cp.Variable(n)
    problem = cp.Problem(cp.Minimize(cp.sum_squares(m @ x) + cp.sum(x)),
                         [x <= b, x >= -b, cp.sum(x) == b[0]])
    return CompiledQp(problem, OsqpSettings(eps_abs=1e-15, eps_rel=1e-15, max_iter=10**9,
                                            check_termination=0, check_dualgap=False))


def test_ctrl_c_inside_an_osqp_solve_raises_keyboard_interrupt():
    qp = _slow_qp()
    seen = []
    previous = signal.signal(signal.SIGINT, lambda *_: seen.append(1))  # outside OSQP: counted
    done = threading.Event()

    def ctrl_c() -> None:  # until the solve ends: one of them lands inside OSQP
        while not done.wait(0.05):
            os.kill(os.getpid(), signal.SIGINT)

    sender = threading.Thread(target=ctrl_c, daemon=True)
    sender.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            qp.solve()
    finally:
        done.set()
        sender.join()
        signal.signal(signal.SIGINT, previous)


def _loading(pid: int, library: str) -> bool:
    """Whether the process has a shared library of ``library`` mapped (it is importing)."""
    try:
        return library in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


@pytest.mark.parametrize("library", ["numpy", "llvmlite"])
def test_sigterm_while_starting_is_one_line_and_143(tmp_path: Path, library: str):
    proc = Timed(["simulate", "--out", "o"], tmp_path)
    deadline = time.monotonic() + 120
    while not _loading(proc.proc.pid, library):  # the imports are under way
        assert proc.proc.poll() is None and time.monotonic() < deadline, proc.stderr
        time.sleep(0.005)
    proc.signal(signal.SIGTERM)
    code, _ = proc.wait()
    assert code == 143, (code, proc.stderr)
    assert len(proc.stderr) == 1 and proc.stderr[0].startswith(
        "agcctl: error: interrupted (SIGTERM)"), proc.stderr
    assert not (tmp_path / "o").exists()


def _started(args: list[str], cwd: Path, ready: str) -> subprocess.Popen:
    """``agcctl ARGS`` once it has printed a stdout line holding ``ready``."""
    proc = subprocess.Popen(command(*args), cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    for line in proc.stdout:
        if ready in line:
            return proc
    proc.wait()
    pytest.fail(f"never printed {ready!r}: {proc.stderr.read()}")


def _ended(proc: subprocess.Popen, sig: int) -> tuple[int, list[str]]:
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err.strip().splitlines()


def test_sigterm_during_a_replay_is_143_with_the_usual_prefix(tmp_path: Path):
    np.save(tmp_path / "ace.npy", ace_signal(2000, seed=3))
    proc = _started(["replay", "--speed", "1", "--data", "ace.npy", "--interface", "virtual",
                     "--local-emulator", "--no-progress", "--channel", "sig-replay",
                     "--out", "run"], tmp_path, "ticks 0")
    time.sleep(1.0)
    code, err = _ended(proc, signal.SIGTERM)
    assert code == 143, (code, err)
    assert len(err) == 1 and err[0].startswith("agcctl: error: interrupted (SIGTERM)"), err
    assert "--resume" in err[0]
    assert (tmp_path / "run" / "ticks.csv").is_file()


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_the_emulator_stopped_by_a_signal_exits_130_or_143(tmp_path: Path, sig: int,
                                                          code: int):
    proc = _started(["emulator", "--interface", "virtual", "--channel", f"sig-emu-{sig}",
                     "--stats", "emu.json"], tmp_path, "emulator: ready")
    got, err = _ended(proc, sig)
    assert got == code, (got, err)
    assert len(err) == 1 and err[0].startswith(
        f"agcctl: error: interrupted ({signal.Signals(sig).name})"), err
    assert (tmp_path / "emu.json").is_file()  # what it serves up to the signal is reported
