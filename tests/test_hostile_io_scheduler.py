"""Class 3: a bad ``--scheduler`` is one line, checked before connecting, and exits at once.

Members: addresses that are no address (refused before any connection: no wait), and a
well-formed address where nothing listens (refused after the connect timeout). In both the
line must be the only thing on stderr (no ``Client.__del__`` traceback) and the process
must end right after it (no 6-s hang while a half-made client closes at exit).
"""

from __future__ import annotations

import socket
from pathlib import Path

import pytest
from test_hostile_io_support import Timed, ace_csv

from agcctl.errors import AgcctlError
from agcctl.parallel import check_scheduler_address

EXIT_AFTER_LINE_S = 4.0
"""How much later than an ordinary error's exit (measured side by side on this machine, by
:func:`ordinary_exit_s`) the process may end after its line: the hang it guards against
lasts 6 s, and a loaded machine's interpreter shutdown alone can take as long."""

NOT_ADDRESSES = ("notaurl", "tcp://", "tcp://host", "http://10.0.0.5:8786",
                 "tcp://10.0.0.5:99999", ":8786", "tcp://10.0.0.5:port", "tcp://a b:1")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


COMMANDS = (
    ("train", ("train", "--data", "{ace}", "--stride", "50", "--out", "t.npz")),
    ("table", ("table", "--profile", "quick", "--sizes", "size-200mw-15min", "--no-tune",
               "--no-cache", "--out", "tb")),
    ("tune", ("tune", "--data", "{ace}", "--out", "t.toml")),
)


@pytest.fixture(scope="module")
def ordinary_exit_s(tmp_path_factory) -> float:
    """How long after its one error line an ordinary error (a missing data file) exits."""
    cwd = tmp_path_factory.mktemp("ordinary")
    proc = Timed(["train", "--data", str(cwd / "missing.csv"), "--out", "t.npz"], cwd)
    code, ended = proc.wait(timeout=120)
    assert code == 2 and len(proc.lines) == 1, proc.stderr
    return ended - proc.lines[0][0]


def _run(tmp_path: Path, args: tuple, address: str) -> tuple[int, str, float]:
    ace = ace_csv(tmp_path / "ace.csv")
    proc = Timed([a.format(ace=ace) for a in args] + ["--scheduler", address], tmp_path)
    code, ended = proc.wait(timeout=120)
    assert len(proc.lines) == 1, proc.stderr
    when, line = proc.lines[0]
    return code, line, ended - when


CASES = [(COMMANDS[0], a) for a in NOT_ADDRESSES] + [(COMMANDS[1], NOT_ADDRESSES[0])]
"""Every non-address with ``train``, one with ``table`` (the same check, a slower start)."""


@pytest.mark.parametrize("command, address", CASES,
                         ids=[f"{c[0]}-{a}" for c, a in CASES])
def test_not_an_address_is_refused_before_connecting(tmp_path: Path, command: tuple,
                                                     address: str,
                                                     ordinary_exit_s: float) -> None:
    name, args = command
    code, line, lag = _run(tmp_path, args, address)
    assert code == 2
    assert line.startswith("agcctl: error: --scheduler") and "not a scheduler address" in line
    assert lag < ordinary_exit_s + EXIT_AFTER_LINE_S, (
        f"exited {lag:.1f} s after its error line (an ordinary error: {ordinary_exit_s:.1f} s)")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ace.csv"]


@pytest.mark.parametrize("name, args", COMMANDS, ids=[c[0] for c in COMMANDS])
def test_nothing_listening_is_one_line_and_exits_at_once(tmp_path: Path, name: str,
                                                         args: tuple,
                                                         ordinary_exit_s: float) -> None:
    address = f"tcp://127.0.0.1:{free_port()}"
    code, line, lag = _run(tmp_path, args, address)
    assert code == 2
    assert line.startswith(f"agcctl: error: --scheduler {address}: no Dask scheduler there")
    assert lag < ordinary_exit_s + EXIT_AFTER_LINE_S, (
        f"exited {lag:.1f} s after its error line (an ordinary error: {ordinary_exit_s:.1f} s)")


@pytest.mark.parametrize("address", NOT_ADDRESSES)
def test_check_scheduler_address_refuses(address: str) -> None:
    with pytest.raises(AgcctlError, match="not a scheduler address"):
        check_scheduler_address(address)


@pytest.mark.parametrize("address", ["tcp://10.0.0.5:8786", "10.0.0.5:8786",
                                     "tls://sched.example.org:8786", "tcp://[::1]:8786",
                                     "ws://localhost:8787"])
def test_check_scheduler_address_accepts(address: str) -> None:
    check_scheduler_address(address)
