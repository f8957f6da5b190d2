"""Class 2: Ctrl-C (SIGINT) or SIGTERM anywhere ends within 2 s, one line, previous outputs intact.

Members: while the command line is still importing; while ``train`` or ``table`` runs its
queued chunks on the thread pool (the queue is cancelled); while ``simulate`` writes its
series, between its files and in the middle of moving them into place
(``AGCCTL_OUTPUT_FAULT`` makes the process signal itself at exactly that point, see
:mod:`agcctl.atomic`); and SIGTERM in each of those places.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest
from test_hostile_io_support import (
    Timed,
    ace_csv,
    assert_one_line,
    cpu_seconds,
    digest,
    hidden,
    run,
)

PROMPT_S = 2.0
"""How soon after the signal the process must have ended."""


def _ended_promptly(proc: Timed, sent: float, code: int) -> None:
    rc, ended = proc.wait()
    assert rc == code, (rc, proc.stderr)
    assert ended - sent < PROMPT_S, f"ended {ended - sent:.2f} s after the signal"
    assert len(proc.stderr) == 1 and proc.stderr[0].startswith("agcctl: error: interrupted"), \
        proc.stderr


BUSY = (
    ("train", ("train", "--workers", "2", "--out", "out/t.npz"), "out/t.npz"),
    ("table", ("table", "--profile", "quick", "--no-cache", "--workers", "2", "--out", "out"),
     "out/table.csv"),
)
"""Commands whose work runs as queued chunks on the thread pool, and a file they write."""


@pytest.mark.parametrize("name, args, output", BUSY, ids=[b[0] for b in BUSY])
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_while_chunks_run(tmp_path: Path, name: str, args: tuple, output: str,
                                      sig: int, code: int) -> None:
    out = tmp_path / output
    out.parent.mkdir()
    out.write_bytes(b"the previous output\n")
    proc = Timed(list(args), tmp_path)
    # minutes of work on the thread pool (train: ~1.3 million windows of the default data);
    # signal once the process has done a few seconds of it (CPU time, whatever the load)
    deadline = time.monotonic() + 240
    while proc.proc.poll() is None and cpu_seconds(proc.proc.pid) < 10:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    assert proc.proc.poll() is None, proc.stderr
    sent = proc.signal(sig)
    _ended_promptly(proc, sent, code)
    assert out.read_bytes() == b"the previous output\n"
    assert sorted(p.name for p in out.parent.iterdir()) == [out.name]


@pytest.mark.parametrize("delay", [0.25, 0.6, 1.2])
def test_interrupt_while_starting(tmp_path: Path, delay: float) -> None:
    proc = Timed(["simulate", "--out", "o"], tmp_path)
    time.sleep(delay)
    sent = proc.signal(signal.SIGINT)
    _ended_promptly(proc, sent, 130)
    assert not (tmp_path / "o").exists()


POINTS = (
    ("temp=series.parquet", "the series is being written"),
    ("staged", "both files are written, not yet moved into place"),
    ("journal", "the commit has begun"),
    ("renamed", "one file is in place, the other not yet"),
)


@pytest.fixture(scope="module")
def sets(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The old (pjm) and the new (lqr) output set of one simulate, by file digest."""
    base = tmp_path_factory.mktemp("sets")
    data = ace_csv(base / "ace.csv")
    found = {}
    for name in ("pjm", "lqr"):
        r = run(["simulate", "--controller", name, "--data", str(data), "--out", name], base)
        assert r.returncode == 0, r.stderr
        found[name] = {f: digest(base / name / f) for f in ("series.parquet", "metrics.json")}
    return {"data": data, **found}


@pytest.mark.parametrize("point", [p for p, _ in POINTS])
@pytest.mark.parametrize("sig, code", [("INT", 130), ("TERM", 143)])
def test_simulate_interrupted_leaves_old_or_new_set(tmp_path: Path, sets: dict, point: str,
                                                    sig: str, code: int) -> None:
    out = tmp_path / "out"
    r = run(["simulate", "--controller", "pjm", "--data", str(sets["data"]), "--out", "out"],
            tmp_path)
    assert r.returncode == 0
    started = time.monotonic()
    r = run(["simulate", "--controller", "lqr", "--data", str(sets["data"]), "--out", "out"],
            tmp_path, env={"AGCCTL_OUTPUT_FAULT": f"{point}:{sig}"})
    assert time.monotonic() - started < 120
    line = assert_one_line(r, code)
    assert "interrupted" in line
    state = {f: digest(out / f) for f in ("series.parquet", "metrics.json")}
    expected = "lqr" if point in ("journal", "renamed") else "pjm"  # a begun commit ends
    assert state == sets[expected], f"a mix of old and new after {point}"
    assert hidden(out) == []


def _busy_children(pid: int, cpu_s: float) -> list[int]:
    """Child processes of ``pid`` that have used more than ``cpu_s`` of CPU (Linux)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:  # ended meanwhile
            continue
        if int(fields[1]) == pid and cpu_seconds(int(stat.parent.name)) > cpu_s:
            found.append(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_while_the_mpc_column_runs_in_worker_processes(tmp_path: Path, sig: int,
                                                                   code: int) -> None:
    proc = Timed(["table", "--profile", "quick", "--sizes", "size-200mw-15min,size-300mw-15min",
                  "--no-tune", "--no-designed", "--no-cache", "--with-mpc", "--mpc-days", "1",
                  "--workers", "2", "--out", "out"], tmp_path)
    # the two sizes' MPC replays (minutes each) run in two worker processes of their own
    deadline = time.monotonic() + 400
    while proc.proc.poll() is None and len(workers := _busy_children(proc.proc.pid, 3)) < 2:
        assert time.monotonic() < deadline
        time.sleep(0.2)
    assert proc.proc.poll() is None, proc.stderr
    sent = proc.signal(sig)
    _ended_promptly(proc, sent, code)
    assert not any(_alive(pid) for pid in workers), "a worker process outlived the command"
    assert not (tmp_path / "out").exists()
