"""The replay loop on a fake bus and clock: determinism, resume, faults, bad frames, pacing."""

import dataclasses
import math
import os

import numpy as np
import pytest
from conftest import DYNAMICS, with_dynamics
from runtime_support import FakeClock, LoopbackBes, ace_signal, offline_replay, read_log, series

from agcctl.config import BesConfig, Config
from agcctl.errors import AgcctlError
from runtime.emulator import BesEmulator
from runtime.messages import DEFAULT_DBC, BesMessages, FrameQuantization
from runtime.session import run_replay
from runtime.ticklog import FOLD_BURST, read_events

M = BesMessages()


class Crash(Exception):
    """Stands for the process dying."""


def replay(tmp_path, w, *, cfg=None, controller="lookup", emulator=None, lockstep=True,
           speed=1.0, resume=False, on_tick=None, setup=None, **runtime):
    """Run a replay against a BES emulator object on a fake bus and clock."""
    cfg = cfg or Config()
    clock = FakeClock()
    link = LoopbackBes(emulator or BesEmulator.from_config(cfg, M), clock)
    if setup is not None:
        setup(link)
    settings = dataclasses.replace(cfg.runtime, lockstep=lockstep, speed=speed, **runtime)
    summary = run_replay(cfg, controller, w, "test", tmp_path, interface="fake", channel="fake",
                         dbc=DEFAULT_DBC, settings=settings, resume=resume, on_tick=on_tick,
                         link=link, clock=clock, sleep=clock.sleep)
    return summary, link


@pytest.mark.parametrize("dynamics", list(DYNAMICS))
@pytest.mark.parametrize("controller", ["pjm", "lqr", "lookup"])
def test_lockstep_replay_equals_the_quantized_simulation_bit_for_bit(tmp_path, controller,
                                                                     dynamics):
    cfg = with_dynamics(Config(bes=BesConfig(power_mw=100.0, duration_min=5.0)),  # hits limits
                        *DYNAMICS[dynamics])
    w = ace_signal(3000, seed=1) * 2.5
    summary, _ = replay(tmp_path, w, cfg=cfg, controller=controller)
    rows = read_log(tmp_path / "ticks.csv")
    expected = offline_replay(cfg, controller, w, M)
    assert [int(r["tick"]) for r in rows] == list(range(len(w)))
    assert np.array_equal(series(rows), expected.data)
    assert {r["status"] for r in rows} == {"ok"} and summary["faults"] == 0
    last = rows[-1]
    assert {k: float(last[f"ctl_{k}"]) for k in expected.controller_state} == \
        expected.controller_state
    soc, regd = series(rows)[6], series(rows)[3]
    assert soc.min() == 0.0 and np.abs(regd).max() == cfg.bes.power_mw  # limits exercised


def test_quantization_changes_the_series_only_slightly(tmp_path):
    from agcctl.controllers import build_controller
    from agcctl.model.loop import Plant, PlantState
    from agcctl.sim.simulate import simulate_reference

    cfg = Config()
    w = ace_signal(2000, seed=2)
    quantized = offline_replay(cfg, "lookup", w, M)
    plain = simulate_reference(build_controller(cfg, "lookup"), w, Plant.from_config(cfg),
                               PlantState.from_config(cfg))
    assert not np.array_equal(quantized.data, plain.data)
    assert np.max(np.abs(quantized["soc"] - plain["soc"])) < 0.01
    assert np.max(np.abs(quantized["regd"] - plain["regd"])) < 0.05


@pytest.mark.parametrize("crash_tick, crash_after_send", [(700, False), (700, True),
                                                          (0, True)])
def test_resume_after_a_crash_loses_and_doubles_no_tick(tmp_path, crash_tick, crash_after_send):
    cfg = Config()
    w = ace_signal(1500, seed=3)
    emulator = BesEmulator.from_config(cfg, M)
    emulator.soc = 27.123456  # S[0] comes from the BES, before the first setpoint

    def crash_on_tick(r):
        if r.tick == crash_tick and not crash_after_send:
            raise Crash

    def crash_in_send(link):
        def tamper(accepted, frame):
            if accepted == crash_tick + 1:  # the BES applied tick 700; the log never gets it
                raise Crash
            return [frame]
        link.tamper = tamper

    with pytest.raises(Crash):
        replay(tmp_path, w, emulator=emulator, on_tick=crash_on_tick,
               setup=crash_in_send if crash_after_send else None)
    with (tmp_path / "ticks.csv").open("a") as f:
        f.write(f"{crash_tick + 1},1.0,2.0,3")  # a line cut short by the kill
    summary, _ = replay(tmp_path, w, emulator=emulator, resume=True)
    rows = read_log(tmp_path / "ticks.csv")
    assert [int(r["tick"]) for r in rows] == list(range(len(w)))
    expected = offline_replay(cfg, "lookup", w, M, soc0=27.123456)
    assert np.array_equal(series(rows), expected.data)
    assert summary["first_tick"] == (crash_tick if crash_after_send else crash_tick + 1)
    assert emulator.counters["repeated"] == int(crash_after_send)
    assert emulator.counters["accepted"] == len(w)


def test_resume_must_replay_the_same_thing(tmp_path):
    w = ace_signal(50)
    replay(tmp_path, w)
    with pytest.raises(AgcctlError, match="the logged replay has ace_sha256"):
        replay(tmp_path, w + 1.0, resume=True)
    with pytest.raises(AgcctlError, match="already there; continue it with --resume"):
        replay(tmp_path, w)


def silence(link, ticks):
    """Make the BES fall silent for the setpoints of the given ticks."""
    sent = []

    def before_send():
        tick = len(sent)
        sent.append(tick)
        link.alive = tick not in ticks

    link.before_send = before_send


def test_bes_loss_is_detected_at_once_regd_zero_and_regulation_resumes(tmp_path):
    w = ace_signal(120, seed=4)
    summary, link = replay(tmp_path, w, lockstep=False, speed=1.0,
                           setup=lambda link: silence(link, range(40, 50)))
    rows = read_log(tmp_path / "ticks.csv")
    status = [r["status"] for r in rows]
    assert status[39] == "ok" and status[40:50] == ["missing"] * 10 and status[50] == "ok"
    assert rows[40]["mode"] == "regulate" and {r["mode"] for r in rows[41:51]} == {"standby"}
    assert rows[51]["mode"] == "regulate" and {r["mode"] for r in rows[51:]} == {"regulate"}
    for r in rows[40:51]:
        assert float(r["regd"]) == 0.0 and float(r["next_pe"]) == 0.0
    # while lost, SoC holds its last reported value
    assert {float(r["next_soc"]) for r in rows[40:50]} == {float(rows[39]["next_soc"])}
    events = read_events(tmp_path / "events.jsonl")
    assert [(e["event"], e["tick"]) for e in events] == [("fault", 40), ("recovered", 50)]
    assert events[0]["reason"] == "no status"
    assert summary["faults"] == 1 and summary["recoveries"] == 1
    assert summary["standby_ticks"] == 10 and summary["missing"] == 10
    standby = [d for t, i, d in link.sent if i == M.setpoint.frame_id][41:51]
    assert {M.decode_setpoint(d).mode for d in standby} == {0}


def test_lost_heartbeat_is_a_fault_within_two_ticks(tmp_path):
    w = ace_signal(60, seed=5)
    beat_stop = {}

    def setup(link):
        original = link._beats_until

        def beats_until(horizon):
            if link.clock.t >= 100.0 + 2.0 * 20:  # heartbeats stop during tick 20
                beat_stop.setdefault("t", link.clock.t)
                link._next_beat = horizon + 1.0
                return
            original(horizon)
        link._beats_until = beats_until

    replay(tmp_path, w, lockstep=False, setup=setup)
    events = read_events(tmp_path / "events.jsonl")
    assert events[0]["event"] == "fault" and events[0]["reason"] == "heartbeat lost"
    assert 20 < events[0]["tick"] <= 22
    rows = read_log(tmp_path / "ticks.csv")
    assert {r["mode"] for r in rows[events[0]["tick"]:]} == {"standby"}  # no recovery without
    assert {r["status"] for r in rows} == {"ok"}                         # heartbeats


def bad_copies(messages):
    """A status frame's bad twins, each arriving before the real one."""
    def tamper(accepted, frame):
        if accepted % 10:
            return [frame]
        status = messages.decode_status(frame)
        codec = messages.status
        stale = messages.encode_status(status._replace(sequence=(status.sequence - 1) % 256))
        word = int.from_bytes(frame, "little") | (1 << 39)  # SoC raw bit 19: 104.9 MWh more
        huge = bytearray(word.to_bytes(8, "little"))
        huge[7] = codec.checksum(huge)
        odd = messages.encode_status(status._replace(pe=status.pe + 1.0))
        return [odd[:7] + bytes([odd[7] ^ 0x5A]), odd[:7], stale, bytes(huge), frame]
    return tamper


def test_bad_status_frames_are_rejected_counted_and_never_applied(tmp_path):
    cfg = Config()
    w = ace_signal(400, seed=6)
    summary, _ = replay(tmp_path, w, cfg=cfg, setup=lambda link: setattr(
        link, "tamper", bad_copies(M)))
    rows = read_log(tmp_path / "ticks.csv")
    assert np.array_equal(series(rows), offline_replay(cfg, "lookup", w, M).data)
    bad_ticks = 40
    assert (summary["rejected_checksum"], summary["rejected_length"], summary["rejected_stale"],
            summary["rejected_range"]) == (bad_ticks,) * 4
    events = read_events(tmp_path / "events.jsonl")
    written = sum(e["event"] == "rejected" for e in events)
    folded = sum(sum(e["counts"].values()) for e in events if e["event"] == "folded")
    assert written + folded == 4 * bad_ticks  # every one logged or counted in a fold
    assert written == 4 * FOLD_BURST   # lock-step on the fake clock: all within a second
    assert summary["faults"] == 0


def test_a_frame_rejected_between_two_ticks_is_logged_under_the_tick_it_came_in(tmp_path):
    links = []

    def on_tick(r):
        if r.tick == 10:  # tick 11 is due 2 s after tick 10: a bad status 0.5 s after it
            links[0]._push(r.clock() + 0.5, M.status.frame_id, bytes(8))

    summary, _ = replay(tmp_path, ace_signal(20), lockstep=False, on_tick=on_tick,
                        setup=links.append)
    events = read_events(tmp_path / "events.jsonl")
    assert [(e["event"], e["reason"], e["tick"]) for e in events] == [
        ("rejected", "checksum", 10)]
    assert summary["rejected_checksum"] == 1


def test_status_with_fault_flag_means_standby(tmp_path):
    def tamper(accepted, frame):
        if accepted == 30:
            return [M.encode_status(M.decode_status(frame)._replace(fault=1))]
        return [frame]

    replay(tmp_path, ace_signal(60), setup=lambda link: setattr(link, "tamper", tamper))
    rows = read_log(tmp_path / "ticks.csv")
    assert rows[29]["status"] == "fault" and float(rows[29]["regd"]) == 0.0
    assert rows[30]["mode"] == "standby" and rows[30]["status"] == "ok"
    assert rows[31]["mode"] == "regulate"
    events = read_events(tmp_path / "events.jsonl")
    assert [(e["event"], e["tick"]) for e in events] == [("fault", 29), ("recovered", 30)]


def test_paced_ticks_start_at_absolute_deadlines_without_drift(tmp_path):
    w = ace_signal(50)
    speed = 4.0
    period = 2.0 / speed
    starts = []

    def on_tick(r):
        starts.append(r.clock())
        if r.tick == 10:
            r.clock.t += 0.7  # this tick overruns by 0.2 s (> period)

    summary, link = replay(tmp_path, w, lockstep=False, speed=speed, on_tick=on_tick)
    sent = np.array([t for t, i, _ in link.sent if i == M.setpoint.frame_id])
    t0 = sent[0]
    late = sent - (t0 + period * np.arange(len(w)))
    assert np.all(np.abs(np.delete(late, 11)) < 1e-9)  # every tick but the one after 10
    assert late[11] == pytest.approx(0.2 + 2e-4, abs=1e-6)
    assert summary["deadline_misses"] == 1
    rows = read_log(tmp_path / "ticks.csv")
    assert float(rows[11]["late_ms"]) == pytest.approx(200.2, abs=1e-3)
    assert summary["late_max_ms"] == pytest.approx(200.2, abs=1e-3)


def test_no_heartbeat_at_start_is_a_one_line_error(tmp_path):
    def mute(link):
        link.alive = False
    with pytest.raises(AgcctlError, match="no BES heartbeat within 10 s"):
        replay(tmp_path, ace_signal(10), setup=mute)


def test_fresh_replay_starts_from_the_bes_reported_soc(tmp_path):
    emulator = BesEmulator.from_config(Config(), M)
    emulator.soc = 31.23456789
    replay(tmp_path, ace_signal(5), emulator=emulator)
    first = read_log(tmp_path / "ticks.csv")[0]
    assert float(first["soc"]) == FrameQuantization(M).soc(31.23456789) == 31.2346


def test_quantized_simulation_continues_from_its_final_state():
    from agcctl.controllers import build_controller
    from agcctl.model.loop import Plant, PlantState
    from agcctl.sim.simulate import simulate, simulate_reference

    cfg = Config()
    plant, q = Plant.from_config(cfg), FrameQuantization(M)
    w = ace_signal(3000, seed=8)
    whole = offline_replay(cfg, "pjm", w, M)
    c = build_controller(cfg, "pjm")
    first = simulate(c, w[:1234], plant, PlantState.from_config(cfg), quantize=q)
    second = simulate_reference(c, w[1234:], plant, first.final, quantize=q)
    assert np.array_equal(np.hstack([first.data, second.data]), whole.data)
    assert first.final.soc != q.soc(first.final.soc)  # final holds the BES's own SoC


def test_a_new_replay_numbers_on_from_the_bes_last_sequence(tmp_path):
    cfg = Config()
    emulator = BesEmulator.from_config(cfg, M)
    w = ace_signal(300, seed=9)
    # a BES that applied nothing reports LastSequence 0: the first replay sends 1 … 100
    replay(tmp_path / "first", w[:100], emulator=emulator)
    soc = emulator.soc
    summary, link = replay(tmp_path / "second", w, emulator=emulator)
    sequences = [M.decode_setpoint(d).sequence for _, i, d in link.sent
                 if i == M.setpoint.frame_id]
    assert sequences[:3] == [101, 102, 103] and sequences[-1] == 101 + 299  # never wraps
    assert summary["faults"] == 0 and emulator.counters["rejected_stale"] == 0
    rows = read_log(tmp_path / "second" / "ticks.csv")
    assert np.array_equal(series(rows), offline_replay(cfg, "lookup", w, M, soc0=soc).data)


def test_a_bes_restarted_behind_the_runtime_is_a_soc_jump_fault(tmp_path):
    cfg = Config()
    w = ace_signal(120, seed=10)
    emulator = BesEmulator.from_config(cfg, M)

    def crash(r):
        if r.tick == 59:
            raise Crash

    with pytest.raises(Crash):
        replay(tmp_path, w, emulator=emulator, on_tick=crash)
    # the runtime died and the BES was re-initialised at its configured SoC meanwhile
    logged = float(read_log(tmp_path / "ticks.csv")[-1]["next_soc"])
    restarted = BesEmulator.from_config(cfg, M)
    assert abs(restarted.soc - logged) > 0.2
    summary, _ = replay(tmp_path, w, emulator=restarted, resume=True)
    rows = read_log(tmp_path / "ticks.csv")
    assert rows[60]["status"] == "jump"
    assert abs(float(rows[60]["next_soc"]) - 25.0) < 0.13  # one tick from 25.0 MWh
    assert rows[61]["mode"] == "standby" and rows[61]["status"] == "ok"
    assert {r["mode"] for r in rows[62:]} == {"regulate"}
    events = read_events(tmp_path / "events.jsonl")
    # a restarted BES is in a new session: its first heartbeat says so, before tick 60
    assert [(e["event"], e.get("reason"), e["tick"]) for e in events] == [
        ("fault", "freshness mismatch", 59), ("fault", "SoC jump", 60), ("recovered", None, 61)]
    assert events[0]["heartbeat"] == {"session": restarted.state.session, "last_sequence": 0}
    assert rows[60]["session"] == str(restarted.state.session) and rows[60]["sequence"] == "1"
    assert events[1]["soc_from"] == logged
    assert events[1]["soc_to"] == float(rows[60]["next_soc"])
    assert (summary["faults"], summary["soc_jumps"], summary["resyncs"],
            summary["recoveries"]) == (2, 1, 1, 1)


def test_a_soc_jump_during_an_outage_is_logged_too(tmp_path):
    cfg = Config()
    emulator = BesEmulator.from_config(cfg, M)

    def setup(link):
        silence(link, range(30, 34))
        before = link.before_send

        def before_send():
            before()
            if len(link.sent) == 33:  # the BES comes back, re-initialised, at tick 34
                emulator.soc = 40.0
        link.before_send = before_send

    summary, _ = replay(tmp_path, ace_signal(60, seed=11), emulator=emulator, lockstep=False,
                        setup=setup)
    events = read_events(tmp_path / "events.jsonl")
    assert [(e["event"], e.get("reason"), e["tick"]) for e in events] == [
        ("fault", "no status", 30), ("fault", "SoC jump", 34), ("recovered", None, 35)]
    assert events[1]["limit_mwh"] == pytest.approx(5 * 200 * 2 / 3600 / math.sqrt(0.85)
                                                   + 2e-4, rel=1e-6)  # 5 ticks since a status
    assert summary["faults"] == 2 and summary["soc_jumps"] == 1


def test_an_output_folder_has_one_owner(tmp_path):
    from runtime.outdir import LOCK_FILE, FolderLock

    with pytest.raises(AgcctlError, match="no replay to resume"):
        FolderLock.acquire(tmp_path / "none", create=False)
    assert not (tmp_path / "none").exists()
    lock = FolderLock.acquire(tmp_path / "out", create=True)
    assert (tmp_path / "out" / LOCK_FILE).read_text() == f"{os.getpid()}\n"
    with pytest.raises(AgcctlError, match=rf"out: in use by another replay \(PID {os.getpid()}\)"):
        FolderLock.acquire(tmp_path / "out", create=True)  # flock: per open file, not process
    lock.release()
    assert not (tmp_path / "out").exists()  # it made the folder and left it empty
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / LOCK_FILE).write_text("99999999\n")  # left by a killed run: no lock
    FolderLock.acquire(tmp_path / "out", create=False).release()
    assert list((tmp_path / "out").iterdir()) == []
