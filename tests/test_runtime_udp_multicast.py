"""The replay and the emulator as two processes on ``udp_multicast``, checked by an outsider.

The test makes its own network namespace (``unshare -n``: loopback up, a multicast route
on ``lo``), so no datagram leaves the machine, and runs this file's :func:`inside` there:
the emulator process (``python -m runtime emulator``), the replay process (``python -m
runtime replay``, lock-step) and a third node that neither of them wrote: a plain
python-can ``Bus`` that records every frame on the group and, while the replay runs,
sends junk — datagrams that are no python-can message and frames on an id outside the
message set. Outside the namespace the test decodes what the outsider heard with
cantools from ``configs/bes.dbc`` and an independent CRC-8, and checks every tick of
``ticks.csv`` against it: one setpoint carrying the logged session, sequence, mode and
RegD, then one status carrying the logged Pe and SoC. Both processes must survive the
junk and count it.

Where ``unshare -n`` is not permitted the test is skipped with one line saying so.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from runtime_support import ace_signal, generous_config, offline_replay, read_log, series

ROOT = Path(__file__).resolve().parents[1]
GROUP = "239.74.163.2"   # python-can's default udp_multicast group (IPv4)
PORT = 43113             # and port
OTHER_ID = 0x123         # an id outside the message set
TICKS = 300
JUNK = b"\x00not a python-can message"
NAMESPACE_SETUP = "ip link set lo up && ip route add 224.0.0.0/4 dev lo && exec \"$@\""


# ---------------------------------------------------------------------- in the namespace
class Outsider:
    """A python-can node on the group: records every frame, and sends junk when asked."""

    def __init__(self) -> None:
        import can

        self.bus = can.Bus(interface="udp_multicast", channel=GROUP)
        self.junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.frames: list[tuple[int, str]] = []
        self.unpackable = 0
        self.sent = {"junk": 0, "other_id": 0}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._listen, daemon=True)
        self._thread.start()

    def _listen(self) -> None:
        import can

        while not self._stop.is_set():
            try:
                msg = self.bus.recv(0.05)
            except can.CanOperationError:  # the junk: python-can cannot unpack it
                self.unpackable += 1
                continue
            if msg is not None and not msg.is_error_frame:
                self.frames.append((msg.arbitration_id, bytes(msg.data).hex()))

    def send_junk(self) -> None:
        import can

        self.junk.sendto(JUNK, (GROUP, PORT))
        self.sent["junk"] += 1
        self.bus.send(can.Message(arbitration_id=OTHER_ID, data=bytes(8), is_extended_id=False))
        self.sent["other_id"] += 1

    def close(self) -> None:
        time.sleep(0.3)  # what is on its way still comes in
        self._stop.set()
        self._thread.join()
        self.bus.shutdown()
        self.junk.close()


def inside(folder: Path) -> None:
    """The two processes and the outsider, in the namespace; results in ``folder``."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    bus = ["--interface", "udp_multicast", "--channel", GROUP]
    config = str(folder / "udp.toml")
    outsider = Outsider()
    emulator = subprocess.Popen([sys.executable, "-m", "runtime", "emulator", "--config", config,
                                 *bus, "--stats", str(folder / "emulator.json")], cwd=ROOT,
                                env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
    result = {}
    try:
        result["emulator_ready"] = emulator.stdout.readline()
        replay = subprocess.Popen([sys.executable, "-m", "runtime", "replay", "--config", config,
                                   *bus, "--data", str(folder / "ace.npy"), "--controller", "pjm",
                                   "--lockstep", "--no-progress", "--out", str(folder / "run")],
                                  cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)
        while replay.poll() is None:  # junk all through the replay's start and its ticks
            outsider.send_junk()
            time.sleep(0.002)
        result.update(zip(("replay_stdout", "replay_stderr"), replay.communicate()))
        result["replay_rc"] = replay.returncode
        time.sleep(0.3)  # the last junk reaches the emulator
    finally:
        emulator.send_signal(signal.SIGTERM)
        out, err = emulator.communicate(timeout=60)
        outsider.close()
    result.update(emulator_rc=emulator.returncode, emulator_stdout=out, emulator_stderr=err,
                  frames=outsider.frames, unpackable=outsider.unpackable, sent=outsider.sent)
    (folder / "outsider.json").write_text(json.dumps(result))


# ---------------------------------------------------------------------- the test
def crc8_j1850(can_id: int, payload: bytes) -> int:
    """CRC-8 SAE J1850 (poly 0x1D, init 0xFF, xorout 0xFF) over the id (2 bytes, LE) and
    the payload: written here from the DBC's comment, not taken from the runtime."""
    crc = 0xFF
    for byte in can_id.to_bytes(2, "little") + payload:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def namespace_refusal() -> str | None:
    """Why this host cannot make the test's network namespace (None: it can)."""
    if not sys.platform.startswith("linux") or not (shutil.which("unshare")
                                                    and shutil.which("ip")):
        return "needs Linux with unshare(1) and ip(8)"
    probe = subprocess.run(["unshare", "-n", "sh", "-c", NAMESPACE_SETUP, "sh", "true"],
                           capture_output=True, text=True)
    if probe.returncode != 0:
        return f"unshare -n is not permitted here: {probe.stderr.strip().splitlines()[-1:]}"
    return None


@pytest.fixture(scope="module")
def heard(tmp_path_factory):
    refusal = namespace_refusal()
    if refusal:
        pytest.skip(f"udp_multicast outsider test NOT RUN: {refusal}")
    folder = tmp_path_factory.mktemp("udp")
    (folder / "udp.toml").write_text(generous_config(60.0))
    w = ace_signal(TICKS, seed=41)
    np.save(folder / "ace.npy", w)
    proc = subprocess.run(["unshare", "-n", "sh", "-c", NAMESPACE_SETUP, "sh", sys.executable,
                           __file__, "--inside", str(folder)], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return folder, w, json.loads((folder / "outsider.json").read_text())


def test_both_processes_survive_the_junk_and_count_it_exactly(heard):
    folder, w, result = heard
    assert "ready" in result["emulator_ready"], result
    assert result["replay_rc"] == 0 and result["replay_stderr"] == "", result
    # stopped by SIGTERM after the replay: 143 and the one interrupted line, nothing else
    assert result["emulator_rc"] == 143, result
    assert result["emulator_stderr"].startswith("agcctl: error: interrupted (SIGTERM)"), result
    assert result["emulator_stderr"].count("\n") == 1, result
    sent = result["sent"]
    assert sent["junk"] > 10 and result["unpackable"] == sent["junk"]  # the outsider too
    emulator = json.loads((folder / "emulator.json").read_text())
    assert emulator["accepted"] == TICKS
    # everything was sent after the emulator was ready and before it stopped
    assert (emulator["undecodable"], emulator["ignored"]) == (sent["junk"], sent["other_id"])
    summary = json.loads((folder / "run" / "summary.json").read_text())
    assert summary["faults"] == 0 and summary["missing"] == 0
    assert 1 <= summary["undecodable"] <= sent["junk"]
    assert 1 <= summary["ignored"] <= sent["other_id"]
    assert summary["own_ids"] == TICKS  # on udp_multicast it hears its own setpoints


def test_every_tick_of_the_log_is_what_the_outsider_heard_on_the_bus(heard):
    import cantools

    folder, w, result = heard
    db = cantools.database.load_file(ROOT / "configs" / "bes.dbc")
    setpoint, status, heartbeat = (db.get_message_by_name(n) for n in (
        "RegD_Setpoint", "BES_Status", "BES_Heartbeat"))
    frames = []
    for can_id, text in result["frames"]:
        data = bytes.fromhex(text)
        if can_id in (setpoint.frame_id, status.frame_id, heartbeat.frame_id):
            assert data[7] == crc8_j1850(can_id, data[:7]), (can_id, text)
            frames.append((can_id, db.decode_message(can_id, data, decode_choices=False)))
    rows = read_log(folder / "run" / "ticks.csv")
    assert len(rows) == TICKS
    from agcctl.config import load_config
    from runtime.messages import BesMessages

    cfg = load_config(folder / "udp.toml")
    assert np.array_equal(series(rows), offline_replay(cfg, "pjm", w, BesMessages()).data)
    # lock-step: setpoint k, its status, then setpoint k + 1 (heartbeats anywhere)
    ticks = []
    for can_id, values in frames:
        if can_id == setpoint.frame_id:
            ticks.append((values, []))
        elif can_id == status.frame_id:
            assert ticks, "a status before any setpoint"
            ticks[-1][1].append(values)
    assert len(ticks) == TICKS
    for row, (sp, answers) in zip(rows, ticks):
        tick = row["tick"]
        assert (sp["Session"], sp["Sequence"]) == (int(row["session"]), int(row["sequence"]))
        assert sp["Mode"] == (1 if row["mode"] == "regulate" else 0), tick
        assert sp["RegD"] == pytest.approx(float(row["regd"]), abs=1e-9), tick
        assert len(answers) == 1, (tick, answers)
        st = answers[0]
        assert st["Sequence"] == int(row["sequence"]) % 256 and st["Mode"] == sp["Mode"]
        assert st["DeliveredPower"] == pytest.approx(float(row["next_pe"]), abs=1e-9), tick
        assert st["SoC"] == pytest.approx(float(row["next_soc"]), abs=1e-9), tick
    sequences = [int(r["sequence"]) for r in rows]
    assert sequences == list(range(sequences[0], sequences[0] + TICKS))  # never wraps
    beats = [v for i, v in frames if i == heartbeat.frame_id]
    assert beats and {b["Session"] for b in beats} == {int(rows[0]["session"])}
    run = json.loads((folder / "run" / "run.json").read_text())
    assert (run["session"], run["last_sequence"] + 1) == (int(rows[0]["session"]), sequences[0])


if __name__ == "__main__":
    if sys.argv[1:2] == ["--inside"]:
        inside(Path(sys.argv[2]))
