"""Helpers of the hostile-I/O and interrupt tests (no tests here).

Every test runs the real ``agcctl`` command line in a subprocess and checks what a user
sees: the exit code, exactly one line on stderr (no traceback), and the folders.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

AGCCTL = Path(sys.executable).with_name("agcctl")
"""The console script of this environment (``python -m agcctl`` where there is none)."""

PR_CAPBSET_DROP = 24
CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH = 1, 2


def command(*args: str) -> list[str]:
    """The argv of ``agcctl ARGS``."""
    if AGCCTL.is_file():
        return [str(AGCCTL), *args]
    return [sys.executable, "-m", "agcctl", *args]


def _drop_dac() -> None:
    """preexec_fn: give up root's permission override (root ignores chmod otherwise)."""
    if os.geteuid() != 0:  # permissions bite anyway
        return
    libc = ctypes.CDLL(None, use_errno=True)
    for cap in (CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH):
        if libc.prctl(PR_CAPBSET_DROP, cap, 0, 0, 0) != 0:
            raise OSError(ctypes.get_errno(), "prctl(PR_CAPBSET_DROP)")


@functools.cache
def permissions_enforced() -> bool:
    """Whether a child of this process can be denied access by file permissions."""
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        locked = Path(folder, "locked")
        locked.mkdir(mode=0o555)
        try:
            r = subprocess.run(["sh", "-c", f"touch '{locked}/x'"], preexec_fn=_drop_dac,
                               capture_output=True, timeout=30)
        except (OSError, subprocess.SubprocessError):
            return False
        finally:
            locked.chmod(0o755)
    return r.returncode != 0


def default_sigint() -> None:
    """preexec_fn: Ctrl-C as a terminal delivers it, even where this run ignores SIGINT.

    A test suite started in the background of a shell without job control (``pytest &``
    in a script) inherits SIGINT ignored, and so would every command it starts: the
    commands would never see the SIGINT the tests send them.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def needs_permissions() -> None:
    """Skip (one line) where file permissions cannot be made to bite."""
    if not permissions_enforced():
        pytest.skip("file permissions do not apply here: running as root and the "
                    "CAP_DAC_OVERRIDE capability cannot be dropped")


def run(args: list[str], cwd: Path, *, drop_dac: bool = False, env: dict | None = None,
        umask: int | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``agcctl ARGS`` in ``cwd`` and wait for it."""
    def preexec() -> None:
        default_sigint()
        if umask is not None:
            os.umask(umask)
        if drop_dac:
            _drop_dac()

    full_env = {k: v for k, v in os.environ.items() if k != "AGCCTL_OUTPUT_FAULT"}
    full_env.update(env or {})
    return subprocess.run(command(*args), cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, env=full_env, preexec_fn=preexec)


def assert_one_line(result: subprocess.CompletedProcess, code: int = 2,
                    contains: str | None = None) -> str:
    """Exit ``code``, exactly one line on stderr (``agcctl: error: ...``), no traceback."""
    lines = result.stderr.splitlines()
    assert result.returncode == code, (result.returncode, result.stderr[-3000:])
    assert len(lines) == 1, result.stderr[-3000:]
    assert lines[0].startswith("agcctl: error: "), lines
    assert "Traceback" not in result.stderr
    if contains is not None:
        assert contains in lines[0], lines[0]
    return lines[0]


def snapshot(folder: Path) -> dict[str, tuple]:
    """Everything under ``folder``: names, kinds, modes, sizes, contents, file mtimes."""
    state = {}
    for path in sorted(folder.rglob("*")) if folder.is_dir() else []:
        st = path.lstat()
        rel = path.relative_to(folder).as_posix()
        if path.is_symlink():
            state[rel] = ("link", os.readlink(path))
        elif path.is_dir():
            state[rel] = ("dir", st.st_mode)
        else:
            state[rel] = ("file", st.st_mode, st.st_size, st.st_mtime_ns, digest(path))
    return state


def digest(path: Path) -> str:
    """SHA-256 of a file."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def hidden(folder: Path) -> list[str]:
    """Hidden entries anywhere under ``folder`` (temporary files, staging, journals)."""
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob(".*"))


def ace_csv(path: Path, n: int = 3000, seed: int = 0) -> Path:
    """A canonical ACE file (timestamp, ace_mw) of ``n`` 2-s ticks."""
    t = pd.date_range("2026-03-01", periods=n, freq=pd.Timedelta(seconds=2))
    rng = np.random.default_rng(seed)
    w = 100.0 * np.sin(np.arange(n) / 200.0) + 20.0 * rng.standard_normal(n)
    pd.DataFrame({"timestamp": t.strftime("%Y-%m-%d %H:%M:%S"), "ace_mw": w}).to_csv(
        path, index=False)
    return path


def regd_csv(path: Path, n: int = 400, phase: float = 0.0) -> Path:
    """A canonical RegD file (timestamp, regd) for ``agcctl data import``."""
    t = pd.date_range("2026-03-01", periods=n, freq=pd.Timedelta(seconds=2))
    regd = [0.8 * math.sin(i / 30.0 + phase) for i in range(n)]
    pd.DataFrame({"timestamp": t.strftime("%Y-%m-%d %H:%M:%S"), "regd": regd}).to_csv(
        path, index=False)
    return path


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far (Linux)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Timed:
    """A running ``agcctl`` whose stderr lines are time-stamped as they arrive."""

    def __init__(self, args: list[str], cwd: Path, env: dict | None = None) -> None:
        self.started = time.monotonic()
        self.proc = subprocess.Popen(command(*args), cwd=cwd, stdout=subprocess.DEVNULL,
                                     preexec_fn=default_sigint,
                                     stderr=subprocess.PIPE, text=True,
                                     env={**os.environ, **(env or {})})
        self.lines: list[tuple[float, str]] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stderr:
            self.lines.append((time.monotonic(), line.rstrip("\n")))

    def signal(self, sig: int = signal.SIGINT) -> float:
        """Send ``sig``; return when it was sent."""
        sent = time.monotonic()
        self.proc.send_signal(sig)
        return sent

    def wait(self, timeout: float = 120) -> tuple[int, float]:
        """Exit code and the time the process ended."""
        code = self.proc.wait(timeout=timeout)
        ended = time.monotonic()
        self._reader.join(timeout=10)
        return code, ended

    @property
    def stderr(self) -> list[str]:
        """The stderr lines so far."""
        return [line for _, line in self.lines]
