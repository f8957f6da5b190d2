"""Hostile frames and a stalled BES on python-can's ``virtual`` bus, in this process.

The replay runs as ``agcctl replay`` runs it (:func:`runtime.session.run_replay`); a
third bus on the same channel plays the outsider: it records every setpoint and sends
back old or forged ones. The cases:

1. the genuine setpoint of tick 60 sent again at tick 199 is refused, and every later
   setpoint is applied (an 8-bit window took it as 117 ahead and refused the next 117);
2. a forged setpoint far ahead in the sequence (valid CRC) is applied once, which the
   runtime notices from the next heartbeat: it numbers on from the BES's state, logs the
   mismatch and the SoC it did not explain, and regulates again within a few ticks;
3. a BES that stops for a second answers late: every setpoint it applied is in the log
   with what it executed (the tick's line, or a ``late_status`` event that amends it), and
   no SoC is taken up without a logged reason;
4. junk on the bus (error frames, frames on other ids, bad CRCs in a flood) is counted,
   and the event log stays bounded.

Each case is written against the runtime's public entry points only, so it runs on any
version of the runtime.
"""

from __future__ import annotations

import dataclasses
import threading
import time

import can
import numpy as np
import pytest
from runtime_support import ace_signal, offline_replay, read_log, series

from agcctl.config import Config
from runtime.bus import open_link
from runtime.emulator import BesEmulator, EmulatorThread
from runtime.messages import DEFAULT_DBC, BesMessages
from runtime.session import run_replay
from runtime.ticklog import read_events

M = BesMessages()
SP = M.setpoint.frame_id


class Outsider:
    """A third node on the virtual channel: records the setpoints, sends what it is told."""

    def __init__(self, channel: str) -> None:
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.setpoints: list[bytes] = []

    def drain(self) -> None:
        while (msg := self.bus.recv(0.0)) is not None:
            if msg.arbitration_id == SP and not msg.is_error_frame:
                self.setpoints.append(bytes(msg.data))

    def send(self, can_id: int, data: bytes, **flags) -> None:
        self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False,
                                  **flags))

    def close(self) -> None:
        self.bus.shutdown()


def with_sequence(frame: bytes, change) -> bytes:
    """The setpoint re-encoded with its Sequence signal changed (CRC valid)."""
    values = dict(zip(M.setpoint.names, M.setpoint.decode(frame)))
    values["Sequence"] = change(values["Sequence"])
    return M.setpoint.encode(tuple(values[n] for n in M.setpoint.names))


def lockstep(cfg: Config, w, out, channel: str, on_tick, **runtime):
    settings = dataclasses.replace(cfg.runtime, lockstep=True, **runtime)
    return run_replay(cfg, "pjm", w, "test", out, interface="virtual", channel=channel,
                      dbc=DEFAULT_DBC, settings=settings, local_emulator=True, on_tick=on_tick)


def test_the_setpoint_of_tick_60_sent_again_at_tick_199_is_refused_and_stalls_nothing(tmp_path):
    cfg = Config()
    w = ace_signal(300, seed=31)
    outsider = Outsider("replayed")

    def on_tick(replay):
        outsider.drain()
        if replay.tick == 198:  # between tick 198's status and tick 199's setpoint
            outsider.send(SP, outsider.setpoints[60])

    try:
        summary = lockstep(cfg, w, tmp_path, "replayed", on_tick)
    finally:
        outsider.close()
    rows = read_log(tmp_path / "ticks.csv")
    assert summary["emulator"]["rejected_stale"] == 1        # refused and counted
    assert summary["emulator"]["accepted"] == len(w)         # every genuine one applied
    assert summary["missing"] == 0 and summary["faults"] == 0
    assert {(r["mode"], r["status"]) for r in rows} == {("regulate", "ok")}
    # no hidden discharge: the battery ran exactly the simulation
    assert np.array_equal(series(rows), offline_replay(cfg, "pjm", w, M).data)


def test_a_forged_setpoint_far_ahead_is_noticed_from_the_heartbeat_and_stalls_nothing(
        tmp_path):
    cfg = Config()
    w = ace_signal(260, seed=32)
    outsider = Outsider("forged")

    def on_tick(replay):
        outsider.drain()
        if replay.tick == 99:
            outsider.send(SP, with_sequence(outsider.setpoints[99], lambda s: s + 50))

    try:
        summary = lockstep(cfg, w, tmp_path, "forged", on_tick, status_timeout_s=0.5)
    finally:
        outsider.close()
    rows = read_log(tmp_path / "ticks.csv")
    events = read_events(tmp_path / "events.jsonl")
    mismatch = [e for e in events if e.get("reason") == "freshness mismatch"]
    assert len(mismatch) == 1 and 99 <= mismatch[0]["tick"] <= 110
    # one heartbeat (1 s) at most of status timeouts (0.5 s each), then one standby tick
    assert 1 <= summary["missing"] <= 4, summary["missing"]
    assert {r["status"] for r in rows[110:]} == {"ok"}
    assert {r["mode"] for r in rows[110:]} == {"regulate"}
    # the forged RegD moved the battery: that is logged, with the amount
    unexplained = [e for e in events if e.get("reason") == "SoC unexplained"]
    assert unexplained and abs(sum(e["amount_mwh"] for e in unexplained)) > 1e-3


class StallingLink:
    """The emulator's link; ``stall_s`` set makes its next receive wait that long first
    (the emulator neither answers nor sends heartbeats meanwhile, as if SIGSTOPped)."""

    def __init__(self, link) -> None:
        self.link = link
        self.stall_s = 0.0

    def send(self, can_id: int, data: bytes) -> None:
        self.link.send(can_id, data)

    def recv(self, timeout: float):
        if self.stall_s:
            stall, self.stall_s = self.stall_s, 0.0
            time.sleep(stall)
        return self.link.recv(timeout)

    def close(self) -> None:
        self.link.close()


class Recording(BesEmulator):
    """A BES that records the status of every setpoint it applied."""

    applied: list[bytes]

    def on_frame(self, can_id, data):
        before = self.counters["accepted"]
        reply = super().on_frame(can_id, data)
        if self.counters["accepted"] > before:
            self.applied.append(reply)
        return reply


def test_a_bes_that_stops_answering_for_a_while_is_logged_with_what_it_executed(tmp_path):
    cfg = Config()
    w = ace_signal(70, seed=33) * 2.0
    base = BesEmulator.from_config(cfg, M)
    emulator = Recording(M, base.bes, base.soc)
    emulator.applied = []
    link = StallingLink(open_link("virtual", "stalled", [SP]))
    bes = EmulatorThread(emulator, link, cfg.emulator.heartbeat_interval_s)

    def on_tick(replay):
        if replay.tick == 29:
            link.stall_s = 1.2  # 6 ticks of 0.2 s

    settings = dataclasses.replace(cfg.runtime, speed=10.0, status_timeout_s=0.1)
    try:
        summary = run_replay(cfg, "pjm", w, "test", tmp_path, interface="virtual",
                             channel="stalled", dbc=DEFAULT_DBC, settings=settings,
                             on_tick=on_tick)
    finally:
        bes.stop()
    rows = read_log(tmp_path / "ticks.csv")
    events = read_events(tmp_path / "events.jsonl")
    assert summary["missing"] >= 3
    assert emulator.counters["accepted"] == len(w) == len(emulator.applied)
    late = {e["tick"]: e for e in events if e["event"] == "late_status"}
    assert late, events
    for tick, (row, frame) in enumerate(zip(rows, emulator.applied)):
        status = M.decode_status(frame)
        if row["status"] == "ok":
            assert (float(row["next_pe"]), float(row["next_soc"])) == (status.pe, status.soc)
        else:  # the battery executed it: the late status amends the tick
            assert tick in late, (tick, row["status"])
            assert (late[tick]["pe"], late[tick]["soc"]) == (status.pe, status.soc), tick
    # every SoC the runtime took up it can account for: its own tick, or a logged event
    explained = {e["tick"] for e in events if e["event"] == "late_status"
                 or e.get("reason") in ("SoC jump", "SoC unexplained")}
    for before, after in zip(rows, rows[1:]):
        if float(after["soc"]) != float(before["next_soc"]):
            assert any(int(before["tick"]) - 8 <= t <= int(after["tick"]) for t in explained), (
                before["tick"], after["tick"])


def test_junk_on_the_bus_is_counted_survived_and_folded_in_the_event_log(tmp_path):
    cfg = Config()
    w = ace_signal(200, seed=34)
    outsider = Outsider("junk")
    flood = threading.Event()

    def on_tick(replay):
        outsider.drain()
        if replay.tick == 50:
            outsider.send(0x123, bytes(8))                       # another id
            outsider.send(0x100, bytes(8), is_error_frame=True)  # an error frame
            outsider.send(SP, bytes(3))                          # too short
        if replay.tick == 60:
            flood.set()
            for _ in range(2000):  # bad-CRC statuses: the runtime rejects every one
                outsider.send(M.status.frame_id, bytes(8))

    try:
        summary = lockstep(cfg, w, tmp_path, "junk", on_tick)
    finally:
        outsider.close()
    rows = read_log(tmp_path / "ticks.csv")
    assert len(rows) == len(w) and {r["status"] for r in rows} == {"ok"}
    assert summary["rejected_checksum"] == 2000  # exact under the flood
    assert summary["emulator"]["rejected_length"] == 1
    assert summary["ignored"] == 1 and summary["emulator"]["ignored"] == 1  # 0x123
    assert summary["own_ids"] == 1                   # the short setpoint
    assert summary["emulator"]["own_ids"] == 2000    # the flood of statuses
    assert summary["not_data"] == 1 and summary["emulator"]["not_data"] == 1
    events = read_events(tmp_path / "events.jsonl")
    assert len(events) < 300  # bounded: the flood is folded (20 a second and kind)
    folded = sum(sum(e["counts"].values()) for e in events if e["event"] == "folded")
    written = sum(e["event"] == "rejected" and e["reason"] == "checksum" for e in events)
    assert written + folded == 2000


@pytest.fixture(autouse=True)
def _no_stray_threads():
    before = threading.active_count()
    yield
    deadline = time.monotonic() + 5
    while threading.active_count() > before and time.monotonic() < deadline:
        time.sleep(0.05)
