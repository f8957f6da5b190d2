"""Two-process replays over a real SocketCAN vcan0: determinism, crashes, faults, bad frames.

Runs where vcan0 exists: natively, or in the QEMU guest that ``tests/test_vcan_in_guest.py``
boots (``.ci/vcan-guest``, docs/vcan-qemu.md). Without vcan0 the tests FAIL.

Python in the TCG guest is 10-20x slower and imports are 20-40x slower, so only the first
test starts both programs as fresh interpreters (``python -m runtime emulator`` and
``python -m runtime replay``, ~1 min there); the others fork them from this warmed-up
process (still two OS processes on the real bus, each running the command's ``main``).
"""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from runtime_support import ace_signal, generous_config, offline_replay, read_log, series

from agcctl.config import load_config
from runtime.bus import open_link
from runtime.commands import main as runtime_main
from runtime.emulator import BesEmulator
from runtime.messages import BesMessages, FrameQuantization, Freshness
from runtime.ticklog import read_events
from runtime.vcan import is_can_interface, vcan_up

pytestmark = pytest.mark.vcan

CHANNEL = "vcan0"
ROOT = Path(__file__).resolve().parents[1]
M = BesMessages()
FORK = multiprocessing.get_context("fork")
# Generous: the guest has one slow vCPU shared by both processes.
CONFIG = generous_config(300.0, "[emulator]\nheartbeat_interval_s = 0.5\n")


@pytest.fixture(scope="module")
def channel():
    """vcan0, or a FAILED test saying how to get one."""
    if not is_can_interface(CHANNEL):
        where = "inside the vcan guest" if os.environ.get("VCAN_GUEST") else "on this host"
        pytest.fail(f"no {CHANNEL} {where}: run through .ci/vcan-guest (tests/"
                    "test_vcan_in_guest.py does) or 'agcctl vcan up'", pytrace=False)
    return CHANNEL


@pytest.fixture(scope="module")
def setup(tmp_path_factory, channel):
    """Config file, ACE file, and the compiled functions loaded before any fork."""
    folder = tmp_path_factory.mktemp("vcan")
    config = folder / "vcan.toml"
    config.write_text(CONFIG)
    cfg = load_config(config)
    BesEmulator.from_config(cfg, M)  # loads the compiled BES model before any fork
    for name in ("lookup", "pjm"):
        offline_replay(cfg, name, ace_signal(5), M)
    return folder, config, cfg


def wait_for(condition, timeout, what):
    end = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < end, f"timed out after {timeout} s waiting for {what}"
        time.sleep(0.05)


def log_length(path: Path) -> int:
    try:
        return max(path.read_text().count("\n") - 1, 0)
    except FileNotFoundError:
        return 0


def forked(command, argv):
    proc = FORK.Process(target=lambda: sys.exit(runtime_main([command, *argv])), daemon=True)
    proc.start()
    return proc


def start_emulator(config, channel, stats=None):
    argv = ["--config", str(config), "--channel", channel]
    proc = forked("emulator", argv + (["--stats", str(stats)] if stats else []))
    return proc


def stop(proc, expect=143):
    if proc.is_alive():
        os.kill(proc.pid, signal.SIGTERM)
    proc.join(60)
    assert proc.exitcode == expect, f"exit code {proc.exitcode}"


def scenario(folder, name, ticks, seed):
    """ACE of ``ticks`` ticks saved as ``<name>.npy``, and the replay's output folder."""
    w = ace_signal(ticks, seed=seed)
    np.save(folder / f"{name}.npy", w)
    return w, folder / f"{name}.npy", folder / name


def replay_argv(config, channel, ace, out, *extra):
    return ["--config", str(config), "--channel", channel, "--data", str(ace), "--out",
            str(out), "--no-progress", *extra]


def test_fresh_processes_lockstep_replay_equals_the_simulation(setup, channel):
    folder, config, cfg = setup
    w, ace, out = scenario(folder, "fresh", 400, seed=11)
    stats = folder / "fresh-emulator.json"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    emulator = subprocess.Popen(
        [sys.executable, "-m", "runtime", "emulator", "--config", str(config), "--channel",
         channel, "--stats", str(stats)], cwd=ROOT, env=env, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    try:
        line = emulator.stdout.readline()
        assert "emulator: ready" in line, line + emulator.stdout.read()
        run = subprocess.run(
            [sys.executable, "-m", "runtime", "replay", "--lockstep",
             *replay_argv(config, channel, ace, out)], cwd=ROOT, env=env,
            capture_output=True, text=True, timeout=600)
        assert run.returncode == 0, run.stdout + run.stderr
    finally:
        emulator.send_signal(signal.SIGTERM)
        emulator.communicate(timeout=60)
    assert emulator.returncode == 143  # stopped by SIGTERM
    rows = read_log(out / "ticks.csv")
    assert np.array_equal(series(rows), offline_replay(cfg, "lookup", w, M).data)
    report = json.loads(stats.read_text())
    assert report["accepted"] == len(w) and report["rejected_checksum"] == 0
    print(run.stdout)


def test_replay_killed_with_sigkill_resumes_without_losing_or_doubling_a_tick(setup, channel):
    folder, config, cfg = setup
    w, ace, out = scenario(folder, "killed", 1500, seed=12)
    stats = folder / "killed-emulator.json"
    emulator = start_emulator(config, channel, stats)
    try:
        argv = replay_argv(config, channel, ace, out, "--lockstep", "--controller", "pjm")
        first = forked("replay", argv)
        wait_for(lambda: log_length(out / "ticks.csv") >= 400 or not first.is_alive(), 300,
                 "400 logged ticks")
        os.kill(first.pid, signal.SIGKILL)
        first.join(30)
        assert first.exitcode == -signal.SIGKILL, "the replay ended before it was killed"
        killed_at = log_length(out / "ticks.csv")
        assert killed_at < len(w)
        second = forked("replay", [*argv, "--resume"])
        second.join(600)
        assert second.exitcode == 0
    finally:
        stop(emulator)
    rows = read_log(out / "ticks.csv")
    assert [int(r["tick"]) for r in rows] == list(range(len(w)))
    assert np.array_equal(series(rows), offline_replay(cfg, "pjm", w, M).data)
    report = json.loads(stats.read_text())
    assert report["accepted"] == len(w) and report["rejected_stale"] == 0
    assert report["repeated"] in (0, 1)  # 1 if it died between sending and logging a tick


def test_emulator_killed_and_restarted_mid_replay(setup, channel):
    folder, config, cfg = setup
    w, ace, out = scenario(folder, "outage", 50, seed=13)
    speed = 5.0  # a tick every 0.4 s; a status may take up to 0.2 s (the slow guest)
    restarted = folder / "restarted.toml"  # the restarted BES comes back at 45 MWh
    restarted.write_text(CONFIG.replace("[bes]\n", "[bes]\ninitial_soc_fraction = 0.9\n"))
    emulator = start_emulator(config, channel)
    replay = forked("replay", replay_argv(config, channel, ace, out, "--speed",
                                                    str(speed)))
    try:
        wait_for(lambda: log_length(out / "ticks.csv") >= 15, 300, "15 logged ticks")
        os.kill(emulator.pid, signal.SIGKILL)
        emulator.join(30)
        logged_at_kill = log_length(out / "ticks.csv")
        time.sleep(2.0)  # ~5 ticks without a BES
        emulator = start_emulator(restarted, channel)
        replay.join(300)
        assert replay.exitcode == 0
    finally:
        stop(emulator)
    rows = read_log(out / "ticks.csv")
    assert [int(r["tick"]) for r in rows] == list(range(len(w)))
    lost = [int(r["tick"]) for r in rows if r["status"] == "missing"]
    assert lost, "the outage was not noticed"
    assert lost[0] <= logged_at_kill + 2, (lost[0], logged_at_kill)  # within 2 ticks
    assert lost == list(range(lost[0], lost[-1] + 1)), "the outage should be one episode"
    for r in rows[lost[0]:lost[-1] + 1]:
        assert float(r["regd"]) == 0.0 and float(r["next_pe"]) == 0.0
    assert {r["mode"] for r in rows[lost[0] + 1:lost[-1] + 3]} == {"standby"}
    # the restarted emulator starts from its configured SoC: a jump no tick can make, so
    # a fault; regulation resumes after the next status that follows the model again
    back = lost[-1] + 1
    assert rows[back]["status"] == "jump"
    assert float(rows[back]["next_soc"]) == FrameQuantization(M).soc(0.9 * cfg.bes.energy_mwh)
    assert {r["status"] for r in rows[back + 1:]} == {"ok"}
    assert {r["mode"] for r in rows[back + 2:]} == {"regulate"}
    # the restarted BES is in a new session: its heartbeat says so, the runtime numbers on
    # from it (setpoints of the old session were refused until then)
    events = read_events(out / "events.jsonl")
    assert [(e["event"], e.get("reason")) for e in events] == [
        ("fault", "no status"), ("fault", "freshness mismatch"), ("fault", "SoC jump"),
        ("recovered", None)]
    assert events[0]["tick"] == lost[0] and lost[0] <= events[1]["tick"] < back
    assert events[1]["heartbeat"]["last_sequence"] == 0
    assert [e["tick"] for e in events[2:]] == [back, back + 1]
    assert rows[back]["session"] == str(events[1]["heartbeat"]["session"])


def send_and_wait(link, data, timeout):
    """Send a setpoint; return the status answering it, or None."""
    link.send(M.setpoint.frame_id, data)
    end = time.monotonic() + timeout
    while (left := end - time.monotonic()) > 0:
        frame = link.recv(left)
        if frame is not None and frame[0] == M.status.frame_id:
            return M.decode_status(frame[1])
    return None


def test_bad_setpoints_are_rejected_counted_and_never_applied(setup, channel):
    folder, config, cfg = setup
    stats = folder / "bad-setpoints.json"
    link = open_link("socketcan", channel, [M.status.frame_id, M.heartbeat.frame_id])
    emulator = start_emulator(config, channel, stats)
    q = FrameQuantization(M)
    try:
        beats = []
        wait_for(lambda: (f := link.recv(0.1)) is not None and f[0] == M.heartbeat.frame_id
                 and not beats.append(f[1]), 300, "a heartbeat")
        session = M.decode_heartbeat(beats[0]).session

        def setpoint(regd, seq, session=session):
            return M.encode_setpoint(q.regd(regd), 1, Freshness(session, seq))

        good = setpoint(50.0, 10)
        assert send_and_wait(link, good, 10.0).soc == q.soc(emulator_soc_after(cfg, [50.0]))
        crc = bytearray(setpoint(-80.0, 11))
        crc[7] ^= 0x01
        word = (12_000_000 | 1 << 25 | session << 27 | 11 << 35)  # RegD 1200 MW: out of range
        big = bytearray(word.to_bytes(8, "little"))
        big[7] = M.setpoint.checksum(big)
        for bad in (bytes(crc), setpoint(-80.0, 11)[:7], bytes(big),
                    setpoint(-80.0, 9),    # stale: behind 10
                    setpoint(-80.0, 10),   # stale: 10 again, other RegD
                    setpoint(-80.0, 11, (session + 1) % 256)):  # another session
            assert send_and_wait(link, bad, 1.0) is None
        status = send_and_wait(link, setpoint(-80.0, 11), 10.0)
        assert status.sequence == 11
        assert status.soc == q.soc(emulator_soc_after(cfg, [50.0, -80.0]))  # only the good
    finally:
        stop(emulator)
        link.close()
    report = json.loads(stats.read_text())
    assert report["accepted"] == 2
    assert (report["rejected_checksum"], report["rejected_length"], report["rejected_range"],
            report["rejected_stale"], report["rejected_session"]) == (1, 1, 1, 2, 1)


def emulator_soc_after(cfg, regds):
    emu = BesEmulator.from_config(cfg, M, session=0)
    for i, regd in enumerate(regds, start=1):
        emu.on_frame(M.setpoint.frame_id, M.encode_setpoint(FrameQuantization(M).regd(regd),
                                                            1, Freshness(0, i)))
    return emu.soc


def test_bad_status_frames_are_rejected_counted_and_never_applied(setup, channel):
    """This process plays the BES: before every 10th answer it sends four bad twins."""
    folder, config, cfg = setup
    w, ace, out = scenario(folder, "bad-status", 300, seed=14)
    link = open_link("socketcan", channel, [M.setpoint.frame_id])
    bes = BesEmulator.from_config(cfg, M)
    replay = forked("replay", replay_argv(config, channel, ace, out, "--lockstep"))
    try:
        next_beat = 0.0
        while replay.is_alive() or replay.exitcode is None:
            if time.monotonic() >= next_beat:
                link.send(M.heartbeat.frame_id, bes.heartbeat())
                next_beat = time.monotonic() + 0.5
            frame = link.recv(0.1)
            if frame is None:
                continue
            reply = bes.on_frame(*frame)
            if reply is None:
                continue
            if bes.counters["accepted"] % 10 == 0:
                status = M.decode_status(reply)
                word = int.from_bytes(reply, "little") | (1 << 39)  # SoC + 104.9 MWh
                huge = bytearray(word.to_bytes(8, "little"))
                huge[7] = M.status.checksum(huge)
                for bad in (reply[:7] + bytes([reply[7] ^ 0x5A]), reply[:6], bytes(huge),
                            M.encode_status(status._replace(
                                sequence=(status.sequence + 255) % 256))):
                    link.send(M.status.frame_id, bad)
            link.send(M.status.frame_id, reply)
            if replay.exitcode is not None:
                break
        replay.join(60)
        assert replay.exitcode == 0
    finally:
        if replay.is_alive():
            replay.kill()
        link.close()
    rows = read_log(out / "ticks.csv")
    assert np.array_equal(series(rows), offline_replay(cfg, "lookup", w, M).data)
    summary = json.loads((out / "summary.json").read_text())
    assert (summary["rejected_checksum"], summary["rejected_length"], summary["rejected_range"],
            summary["rejected_stale"]) == (30, 30, 30, 30)
    assert summary["faults"] == 0


def test_vcan_up_creates_and_raises_an_interface(channel):
    assert vcan_up(channel) == f"{channel} is up"
    if os.geteuid() != 0:
        pytest.fail("creating a vcan interface needs root (the guest runs tests as root)",
                    pytrace=False)
    name = "vcan7"
    assert vcan_up(name) == f"{name} created and up"
    try:
        assert is_can_interface(name)
        assert vcan_up(name) == f"{name} is up"
    finally:
        subprocess.run(["ip", "link", "delete", name], check=True)
