"""Crash, concurrency and damage cases of ``agcctl replay``, each on the real command line.

Every case runs the command in a subprocess (section 6 partly in this process): python-can's
``virtual`` bus, the emulator in a thread (``--local-emulator``), lock-step, 300 ticks.
Kills are SIGKILLs at deterministic points: the replay's test hook
(``AGCCTL_REPLAY_KILL_AT`` / ``AGCCTL_REPLAY_PAUSE_AT``, see docs/runtime.md) kills or
stops the process exactly there. A refusal must exit 2 with exactly one line on stderr, no
traceback, and leave the output folder as it was; a run that goes on must leave no
temporary files, and say only what is true.

The classes (one section each):

1. a killed local-emulator replay resumes bit for bit (the emulator continues from the
   BES state in the log), and a SoC the BES cannot have reached is a logged fault;
2. an output folder is owned by one run (flock): a second one is refused with the owner's
   PID, and a SIGKILLed owner never blocks the next run;
3. only a torn last line of ``ticks.csv`` is dropped; damaged lines, non-finite values and
   a damaged ``run.json`` are refused, naming the file and the line or field;
4. a run killed anywhere in its start-up leaves a folder that a fresh run and ``--resume``
   both take up;
5. a kill after the last tick leaves no temporary file behind the next run, and that run's
   messages are true;
6. the same over a real SocketCAN vcan0 in the QEMU guest (marker ``vcan``;
   ``tests/test_vcan_in_guest.py`` picks up this file): one folder goes through a start-up
   kill, two resumes at once, a kill mid-run, a cut middle line (in a copy) and a kill
   after the last tick. Interpreter starts are slow there, so the kills get three
   processes and the refusals and the last resume run in the test's own process.
   The damaged-file cases other than the cut line are not repeated there: they are
   refused before the bus is opened, which the cut line checks (nothing is sent).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import select
import shutil
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from runtime_support import ace_signal, generous_config, offline_replay, read_log, series

from agcctl.config import load_config
from runtime.commands import main as runtime_main
from runtime.messages import BesMessages
from runtime.outdir import LOCK_FILE
from runtime.ticklog import read_events

ROOT = Path(__file__).resolve().parents[1]
TICKS = 300
KILLED_AT = 150
KILL, PAUSE = "AGCCTL_REPLAY_KILL_AT", "AGCCTL_REPLAY_PAUSE_AT"
CAN_FRAME = struct.Struct("=IB3x8s")  # struct can_frame (linux/can.h)
REPLAY = [sys.executable, "-m", "runtime", "replay"]     # the same parser as agcctl replay
AGCCTL = [str(Path(sys.executable).with_name("agcctl")), "replay"]
CONFIG = generous_config(60.0)
CLOCK_COLUMNS = ("wall_time", "late_ms", "rtt_ms")
M = BesMessages()

VCAN = pytest.param(("socketcan", "vcan0"), id="vcan0", marks=pytest.mark.vcan)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    folder = tmp_path_factory.mktemp("faults")
    config = folder / "faults.toml"
    config.write_text(CONFIG)
    w = ace_signal(TICKS, seed=21)
    np.save(folder / "ace.npy", w)
    return folder, config, w


def argv(setup, out, *extra, bus=("virtual", "faults"), command=REPLAY):
    folder, config, _ = setup
    return [*command, "--config", str(config), "--data", str(folder / "ace.npy"),
            "--controller", "pjm", "--lockstep", "--interface", bus[0], "--channel", bus[1],
            "--local-emulator", "--no-progress", "--out", str(out), *extra]


def replay(setup, out, *extra, kill=None, bus=("virtual", "faults"), command=REPLAY,
           timeout=300):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop(KILL, None)
    env.pop(PAUSE, None)
    if kill is not None:
        env[KILL] = kill
    return subprocess.run(argv(setup, out, *extra, bus=bus, command=command), cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=timeout)


def killed(setup, out, point, *extra, bus=("virtual", "faults")):
    proc = replay(setup, out, *extra, kill=point, bus=bus)
    assert proc.returncode == -signal.SIGKILL, (point, proc.returncode, proc.stderr)
    return proc


def ok(proc):
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stderr == "", proc.stderr
    for line in proc.stdout.splitlines():  # every file it says it wrote is there
        if line.startswith("wrote "):
            for name in re.split(r", | and ", line.removeprefix("wrote ")):
                assert Path(name).is_file(), f"{line!r}: {name} is not there"
    return proc


def refused(proc, *fragments):
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file of the folder (a stale lock file of a killed run aside)."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.name != LOCK_FILE}


def clean(folder: Path) -> None:
    left = [p.name for p in folder.iterdir() if p.name.endswith(".tmp") or p.name == LOCK_FILE]
    assert not left, f"stray files in {folder}: {left}"


def ticks(rows):
    """Every column but the clocks and the session (which the BES chose at random)."""
    return [{k: v for k, v in r.items() if k not in (*CLOCK_COLUMNS, "session")} for r in rows]


@pytest.fixture(scope="module")
def reference(setup):
    """The uninterrupted replay's rows; it equals the offline simulation."""
    folder, config, w = setup
    out = folder / "reference"
    ok(replay(setup, out, command=AGCCTL))
    rows = read_log(out / "ticks.csv")
    assert np.array_equal(series(rows), offline_replay(load_config(config), "pjm", w, M).data)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["faults"] == 0 and summary["ticks"] == TICKS
    clean(out)
    return rows


@pytest.fixture(scope="module")
def killed_folder(setup):
    """A replay SIGKILLed right after logging tick KILLED_AT (copy it before use)."""
    out = setup[0] / "killed"
    killed(setup, out, f"tick:{KILLED_AT}")
    assert len(read_log(out / "ticks.csv")) == KILLED_AT + 1
    return out


@pytest.fixture
def damaged(killed_folder, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(killed_folder, out)
    return out


def same_as_uninterrupted(out, reference):
    rows = read_log(out / "ticks.csv")
    assert [int(r["tick"]) for r in rows] == list(range(TICKS))
    assert ticks(rows) == ticks(reference)  # bit for bit: every column but the clocks
    run = json.loads((out / "run.json").read_text())
    assert {r["session"] for r in rows} == {str(run["session"])}  # one BES session throughout
    assert [e for e in read_events(out / "events.jsonl") if e["event"] != "log_repaired"] == []
    clean(out)


# ------------------------------------------------------------ 1. local emulator resume
@pytest.mark.parametrize("point", ["tick:0", f"tick:{KILLED_AT}", f"tick:{TICKS - 2}"])
def test_killed_local_emulator_replay_resumes_bit_for_bit(setup, reference, tmp_path, point):
    out = tmp_path / "run"
    killed(setup, out, point)
    done = int(point.removeprefix("tick:")) + 1
    text = ok(replay(setup, out, "--resume")).stdout
    assert f"ticks {done}–{TICKS - 1}" in text and "BES faults 0 (SoC jumps 0" in text
    same_as_uninterrupted(out, reference)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["first_tick"] == done and summary["faults"] == 0
    assert summary["emulator"]["accepted"] == TICKS - done



def edit_line(path: Path, number: int, **fields) -> None:
    """Set fields of line ``number`` (1 = the header) of the tick log."""
    lines = path.read_text().splitlines(keepends=True)
    columns = lines[0].rstrip("\n").split(",")
    values = lines[number - 1].rstrip("\n").split(",")
    for name, value in fields.items():
        values[columns.index(name)] = value
    lines[number - 1] = ",".join(values) + "\n"
    path.write_text("".join(lines))


def test_a_soc_the_bes_cannot_reach_in_a_tick_is_a_logged_fault(setup, damaged):
    # the battery behind the local emulator "restarts" at 45 MWh: its state in the log's
    # last line is not where the previous status left it
    before = read_log(damaged / "ticks.csv")[-1]
    edit_line(damaged / "ticks.csv", KILLED_AT + 2, bes_soc="45.0")
    text = ok(replay(setup, damaged, "--resume")).stdout
    assert ("BES faults 1 (SoC jumps 1, unexplained SoC 0, freshness resyncs 0, recovered 1"
            in text)
    events = read_events(damaged / "events.jsonl")
    jump, back = KILLED_AT + 1, KILLED_AT + 2
    assert [(e["event"], e.get("reason"), e["tick"]) for e in events] == [
        ("fault", "SoC jump", jump), ("recovered", None, back)]
    assert events[0]["soc_from"] == float(before["next_soc"])
    assert events[0]["soc_to"] == pytest.approx(45.0, abs=0.2)
    assert 0 < events[0]["limit_mwh"] < 0.2  # one tick at 200 MW, plus a SoC step
    rows = read_log(damaged / "ticks.csv")
    assert rows[jump]["status"] == "jump" and rows[jump]["mode"] == "regulate"
    assert rows[back]["mode"] == "standby" and rows[back]["status"] == "ok"
    assert {r["status"] for r in rows[back:]} == {"ok"}
    summary = json.loads((damaged / "summary.json").read_text())
    assert (summary["faults"], summary["soc_jumps"], summary["recoveries"]) == (1, 1, 1)


def test_local_emulator_resume_needs_the_logged_bes_state(setup, damaged):
    edit_line(damaged / "ticks.csv", KILLED_AT + 2, bes_soc="nan")
    before = snapshot(damaged)
    refused(replay(setup, damaged, "--resume"), "ticks.csv: line 152: bes_soc = nan",
            "resume without --local-emulator")
    assert snapshot(damaged) == before


# ------------------------------------------------------------ 2. one run per folder
def wait_paused(proc, point, timeout=120.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        ready, _, _ = select.select([proc.stderr], [], [], end - time.monotonic())
        if not ready:
            break
        line = proc.stderr.readline()
        if line == "":
            break
        if line.strip() == f"paused at {point}":
            return
    proc.kill()
    pytest.fail(f"the replay did not pause at {point}: {proc.communicate()}")


def run_paused_owner(setup, out, point, *extra, bus=("virtual", "faults"), timeout=120.0):
    env = {**os.environ, PAUSE: point, "PYTHONUNBUFFERED": "1"}
    env.pop(KILL, None)
    owner = subprocess.Popen(argv(setup, out, *extra, bus=bus), cwd=ROOT, env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wait_paused(owner, point, timeout)
    return owner


def test_two_resumes_on_one_folder_the_second_is_refused(setup, reference, tmp_path):
    out = tmp_path / "run"
    killed(setup, out, "tick:50")
    owner = run_paused_owner(setup, out, "tick:100", "--resume")  # holds the lock
    try:
        before = snapshot(out)
        for extra in (["--resume"], []):
            refused(replay(setup, out, *extra),
                    f"{out}: in use by another replay (PID {owner.pid})")
        assert snapshot(out) == before
    finally:
        os.kill(owner.pid, signal.SIGKILL)  # a killed owner leaves no lock behind
        owner.wait(30)
    ok(replay(setup, out, "--resume"))
    same_as_uninterrupted(out, reference)  # no tick doubled, none lost


# ------------------------------------------------------------ 3. damaged log and run file
def test_a_torn_last_line_is_dropped_and_said(setup, reference, damaged):
    log = damaged / "ticks.csv"
    good = log.read_bytes()
    torn = reference[KILLED_AT + 1]
    log.write_bytes(good + ",".join(torn.values()).encode()[:57])  # killed mid-write
    text = ok(replay(setup, damaged, "--resume")).stdout
    assert f"dropping the torn last line {KILLED_AT + 3} (57 bytes" in text
    events = read_events(damaged / "events.jsonl")
    assert [(e["event"], e["dropped_line"], e["bytes"]) for e in events] == [
        ("log_repaired", KILLED_AT + 3, 57)]
    same_as_uninterrupted(damaged, reference)


LINE_DAMAGE = [
    pytest.param(60, {"p_ace": "12.5.3"}, "line 60: p_ace = '12.5.3' is not a number",
                 id="middle-not-a-number"),
    pytest.param(60, {"tick": "70"}, "line 60: tick 70, expected 58", id="middle-tick"),
    pytest.param(60, {"ctl_rega": "inf"}, "line 60: ctl_rega = inf is not finite",
                 id="middle-inf-state"),
    pytest.param(KILLED_AT + 2, {"next_soc": "nan"},
                 f"line {KILLED_AT + 2}: next_soc = nan is not finite", id="last-nan-state"),
    pytest.param(KILLED_AT + 2, {"status": "okay"}, f"line {KILLED_AT + 2}: status = 'okay'",
                 id="last-complete-but-bad"),
]


@pytest.mark.parametrize("line, fields, message", LINE_DAMAGE)
def test_a_damaged_log_line_is_refused(setup, damaged, line, fields, message):
    edit_line(damaged / "ticks.csv", line, **fields)
    before = snapshot(damaged)
    refused(replay(setup, damaged, "--resume"), f"{damaged / 'ticks.csv'}: {message}",
            "only a torn last line may be dropped")
    assert snapshot(damaged) == before


def cut_line_60(log: Path) -> str:
    """Cut the tail off line 60 of a tick log; the start of the refusal it must cause."""
    lines = log.read_text().splitlines(keepends=True)
    lines[59] = lines[59][:40] + "\n"
    log.write_text("".join(lines))
    return f"ticks.csv: line 60: {lines[59].count(',') + 1} fields, expected"


def test_a_cut_middle_line_is_refused(setup, damaged):
    message = cut_line_60(damaged / "ticks.csv")
    before = snapshot(damaged)
    refused(replay(setup, damaged, "--resume"), message)
    assert snapshot(damaged) == before


RUN_DAMAGE = [
    pytest.param(lambda r: r.pop("ace_sha256"), "field 'ace_sha256' is missing", id="missing"),
    pytest.param(lambda r: r.update(ticks="300"), "field 'ticks' = '300' is not an integer",
                 id="ticks-string"),
    pytest.param(lambda r: r.update(dt_s=float("inf")), "field 'dt_s' = inf is not a finite",
                 id="dt-inf"),
    pytest.param(lambda r: r["initial_state"].update(soc=float("nan")),
                 "field 'initial_state.soc' = nan is not a finite number", id="soc-nan"),
    pytest.param(lambda r: r["initial_state"].pop("pe"), "field 'initial_state.pe' is missing",
                 id="state-missing"),
    pytest.param(lambda r: r.update(last_sequence=True), "field 'last_sequence' = True",
                 id="sequence-bool"),
    pytest.param(lambda r: r.update(last_sequence=1 << 21), "field 'last_sequence' = 2097152 "
                 "is not an integer in 0 … 2097150", id="sequence-range"),
    pytest.param(lambda r: r.pop("last_sequence"), "field 'last_sequence' is missing",
                 id="sequence-missing"),
    pytest.param(lambda r: r.pop("session"), "field 'session' is missing",
                 id="session-missing"),
]


@pytest.mark.parametrize("damage, message", RUN_DAMAGE)
def test_a_damaged_run_file_is_refused(setup, damaged, damage, message):
    run = json.loads((damaged / "run.json").read_text())
    damage(run)
    (damaged / "run.json").write_text(json.dumps(run, indent=2))
    before = snapshot(damaged)
    refused(replay(setup, damaged, "--resume"), f"{damaged / 'run.json'}: {message}")
    assert snapshot(damaged) == before


# ------------------------------------------------------------ 4. start-up killed
@pytest.fixture(scope="module")
def start_up_killed(setup):
    """Replays SIGKILLed in their start-up: after run.json, and after creating ticks.csv."""
    folders = {}
    for point in ("run-file", "log-created"):
        folders[point] = setup[0] / f"killed-{point}"
        killed(setup, folders[point], point)
    assert not (folders["run-file"] / "ticks.csv").exists()
    assert (folders["log-created"] / "ticks.csv").read_text().count("\n") == 1  # the header
    return folders


@pytest.mark.parametrize("how", ["--resume", "fresh"])
@pytest.mark.parametrize("point", ["run-file", "log-created", "no-run-file"])
def test_a_start_up_killed_anywhere_can_be_restarted_and_resumed(setup, reference, tmp_path,
                                                                 start_up_killed, point, how):
    out = tmp_path / "run"
    shutil.copytree(start_up_killed["run-file" if point == "run-file" else "log-created"], out)
    if point == "no-run-file":  # the old start-up order: ticks.csv created, run.json not yet
        (out / "run.json").unlink()
    extra = ["--resume"] if how == "--resume" else []
    text = ok(replay(setup, out, *extra)).stdout
    assert "ticks 0–299" in text
    same_as_uninterrupted(out, reference)


# ------------------------------------------------------------ 5. killed after the last tick
@pytest.mark.parametrize("point", [f"tick:{TICKS - 1}", "summary", "end"])
def test_a_kill_after_the_last_tick_leaves_nothing_stray_and_messages_are_true(
        setup, reference, tmp_path, point):
    out = tmp_path / "run"
    killed(setup, out, point)
    if point == "summary":
        assert list(out.glob(".summary.json.*.tmp")), "the kill should leave the temporary"
    before = snapshot(out)
    refused(replay(setup, out), "a replay log is already there; continue it with --resume")
    assert snapshot(out) == before
    text = ok(replay(setup, out, "--resume")).stdout
    assert f"all {TICKS} ticks are already logged" in text
    has_summary = point == "end"
    assert (out / "summary.json").is_file() == has_summary
    assert ("no summary.json" in text) == (not has_summary), text
    assert "wrote" not in text
    same_as_uninterrupted(out, reference)


# ------------------------------------------------------------ 6. over real SocketCAN
def in_process(setup, out, *extra, bus, capsys):
    """The replay command (``python -m runtime replay``) run in this process.

    The same parser, command and error handling as in a subprocess, without starting an
    interpreter (slow in the QEMU guest). Returns what a subprocess would.
    """
    args = argv(setup, out, *extra, bus=bus, command=["replay"])
    capsys.readouterr()
    code = runtime_main(args)
    captured = capsys.readouterr()
    return subprocess.CompletedProcess(args, code, captured.out, captured.err)


PROBE_ID = 0x7FF
"""A CAN id outside the message set: :func:`bus_silent` checks with it that it hears the bus."""


@contextlib.contextmanager
def bus_silent(channel: str):
    """Fail if any frame is sent on the SocketCAN ``channel`` during the block."""
    with (socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW) as listener,
          socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW) as probe):
        listener.bind((channel,))
        probe.bind((channel,))
        listener.settimeout(5.0)
        probe.send(CAN_FRAME.pack(PROBE_ID, 0, b""))
        assert CAN_FRAME.unpack(listener.recv(16))[0] == PROBE_ID, "the listener is deaf"
        yield
        listener.settimeout(0.2)
        try:
            frame = listener.recv(16)
        except TimeoutError:
            return
        pytest.fail(f"a frame was sent on {channel} (id 0x{CAN_FRAME.unpack(frame)[0]:03x})")


@pytest.mark.parametrize("bus", [VCAN])
def test_killed_in_start_up_mid_run_and_after_the_last_tick_and_two_resumes_on_vcan(
        setup, tmp_path, capsys, bus):
    """Classes 1, 2, 4 and 5 and the cut middle line of 3 on one folder, over a real vcan0.

    Three replay processes: one killed in its start-up (after creating ``ticks.csv``), a
    ``--resume`` of it paused after tick KILLED_AT while a second run on the folder is
    refused (then SIGKILLed: killed mid-run), and a ``--resume`` of that killed after the
    last tick, with its summary not yet renamed. The refusals and the last ``--resume``
    run in this process (:func:`in_process`). A refused run sends nothing on the bus; the
    log must equal the simulation to the last bit.
    """
    folder, config, w = setup
    out = tmp_path / "run"
    killed(setup, out, "log-created", bus=bus)
    assert (out / "ticks.csv").read_text().count("\n") == 1 and (out / "run.json").is_file()

    owner = run_paused_owner(setup, out, f"tick:{KILLED_AT}", "--resume", bus=bus,
                             timeout=300.0)
    try:
        before = snapshot(out)
        for extra in (["--resume"], []):
            refused(in_process(setup, out, *extra, bus=bus, capsys=capsys),
                    f"{out}: in use by another replay (PID {owner.pid})")
        assert snapshot(out) == before
    finally:
        os.kill(owner.pid, signal.SIGKILL)
        owner.wait(30)
    assert [int(r["tick"]) for r in read_log(out / "ticks.csv")] == list(range(KILLED_AT + 1))

    cut = tmp_path / "cut"
    shutil.copytree(out, cut)
    message = cut_line_60(cut / "ticks.csv")
    before = snapshot(cut)
    with bus_silent(bus[1]):
        refused(in_process(setup, cut, "--resume", bus=bus, capsys=capsys), message)
    assert snapshot(cut) == before

    killed(setup, out, "summary", "--resume", bus=bus)
    assert list(out.glob(".summary.json.*.tmp")), "the kill should leave the temporary"
    before = snapshot(out)
    with bus_silent(bus[1]):
        refused(in_process(setup, out, bus=bus, capsys=capsys),
                "a replay log is already there; continue it with --resume")
    assert snapshot(out) == before
    text = ok(in_process(setup, out, "--resume", bus=bus, capsys=capsys)).stdout
    assert f"all {TICKS} ticks are already logged" in text and "no summary.json" in text, text
    assert "wrote" not in text and not (out / "summary.json").exists()
    rows = read_log(out / "ticks.csv")
    assert [int(r["tick"]) for r in rows] == list(range(TICKS))
    assert np.array_equal(series(rows), offline_replay(load_config(config), "pjm", w, M).data)
    assert read_events(out / "events.jsonl") == []
    clean(out)
