"""The BES emulator's frame handling: the simulator's bes_step, applied once per setpoint,
never an old one."""

import pytest

from agcctl.config import BesConfig, Config
from agcctl.model.plant import bes_params, bes_step
from runtime.emulator import BesEmulator
from runtime.messages import (
    MODE_REGULATE,
    MODE_STANDBY,
    STATE_REGULATING,
    STATE_STANDBY,
    BesMessages,
    FrameQuantization,
    Freshness,
)

M = BesMessages()
Q = FrameQuantization(M)
SP = M.setpoint.frame_id
SESSION = 7


@pytest.fixture
def emu():
    return BesEmulator.from_config(Config(), M, session=SESSION)


def setpoint(regd, seq, mode=MODE_REGULATE, session=SESSION):
    return M.encode_setpoint(Q.regd(regd), mode, Freshness(session, seq))


def test_each_setpoint_runs_bes_step_on_the_received_regd(emu):
    bes = bes_params(BesConfig(), 2.0)
    soc, pe = 25.0, 0.0
    for seq, regd in enumerate([12.34567, -150.0, 199.9, -3.3333333], start=1):
        status = M.decode_status(emu.on_frame(SP, setpoint(regd, seq)))
        pe, soc = bes_step(soc, pe, Q.regd(regd), bes)
        assert emu.soc == soc
        assert (status.pe, status.soc) == (Q.pe(pe), Q.soc(soc))
        assert (status.sequence, status.mode, status.fault) == (seq, MODE_REGULATE, 0)
    assert emu.counters["accepted"] == 4


def test_limit_flags():
    emu = BesEmulator.from_config(Config(bes=BesConfig(initial_soc_fraction=0.0)), M, SESSION)
    status = M.decode_status(emu.on_frame(SP, setpoint(250.0, 1)))  # empty: cannot discharge
    assert (status.power_limit, status.soc_low_limit, status.soc_high_limit) == (1, 1, 0)
    assert status.pe == 0.0
    status = M.decode_status(emu.on_frame(SP, setpoint(-50.0, 2)))
    assert (status.power_limit, status.soc_low_limit, status.soc_high_limit) == (0, 0, 0)
    full = BesEmulator.from_config(Config(bes=BesConfig(initial_soc_fraction=1.0)), M, SESSION)
    status = M.decode_status(full.on_frame(SP, setpoint(-10.0, 1)))
    assert (status.power_limit, status.soc_low_limit, status.soc_high_limit) == (0, 0, 1)


def test_standby_holds_zero_power_and_soc(emu):
    status = M.decode_status(emu.on_frame(SP, setpoint(80.0, 5, MODE_STANDBY)))
    assert (status.pe, status.soc, status.mode) == (0.0, Q.soc(25.0), MODE_STANDBY)
    assert emu.soc == 25.0
    assert M.decode_heartbeat(emu.heartbeat()).state == STATE_STANDBY
    emu.on_frame(SP, setpoint(80.0, 6))
    beat = M.decode_heartbeat(emu.heartbeat())
    assert beat.state == STATE_REGULATING and beat.soc == Q.soc(emu.soc) and beat.counter == 1


def test_repeat_is_answered_again_but_applied_once(emu):
    frame = setpoint(40.0, 7)
    first = emu.on_frame(SP, frame)
    soc = emu.soc
    assert emu.on_frame(SP, frame) == first
    assert emu.soc == soc and emu.counters["accepted"] == 1 and emu.counters["repeated"] == 1


@pytest.mark.parametrize("seq, regd", [(300, 41.0), (299, 40.0), (1, 40.0), (300 - 139, 40.0),
                                       (300 - 256 - 139 + 256, 40.0)])
def test_stale_sequences_are_rejected(emu, seq, regd):
    emu.on_frame(SP, setpoint(40.0, 300))
    soc = emu.soc
    assert emu.on_frame(SP, setpoint(regd, seq)) is None
    assert emu.soc == soc and emu.counters["rejected_stale"] == 1


def test_an_old_setpoint_replayed_is_refused_and_stalls_nothing(emu):
    """Old frames never wrap round into the future: the next genuine one is applied."""
    old = setpoint(100.0, 61)
    for seq in range(1, 200):
        emu.on_frame(SP, setpoint(1.0, seq) if seq != 61 else old)
    soc = emu.soc
    assert emu.on_frame(SP, old) is None and emu.soc == soc
    assert emu.on_frame(SP, setpoint(2.0, 200)) is not None
    assert emu.counters["rejected_stale"] == 1 and emu.counters["accepted"] == 200


def test_a_setpoint_of_another_session_is_refused(emu):
    assert emu.on_frame(SP, setpoint(10.0, 1, session=SESSION + 1)) is None
    assert emu.counters["rejected_session"] == 1 and emu.soc == 25.0
    assert M.decode_heartbeat(emu.heartbeat()).session == SESSION


def test_sequence_may_jump_ahead_and_the_session_goes_on_after_the_last(emu):
    emu.on_frame(SP, setpoint(1.0, 250))
    assert emu.on_frame(SP, setpoint(1.0, 1000)) is not None
    assert emu.on_frame(SP, setpoint(1.0, M.sequence_max)) is not None
    beat = M.decode_heartbeat(emu.heartbeat())
    assert (beat.session, beat.last_sequence) == (SESSION + 1, 0)
    assert emu.on_frame(SP, setpoint(1.0, M.sequence_max)) is not None  # the repeat
    assert emu.on_frame(SP, setpoint(1.0, 1, session=SESSION)) is None
    nxt = M.advance(Freshness(SESSION, M.sequence_max), 1)
    assert nxt == Freshness(SESSION + 1, 1)
    assert emu.on_frame(SP, setpoint(1.0, nxt.sequence, session=nxt.session)) is not None
    assert emu.counters["accepted"] == 4 and emu.counters["repeated"] == 1


def corrupt_checksum(frame):
    return frame[:7] + bytes([frame[7] ^ 0xFF])


def raw_setpoint(regd_raw, mode, seq):
    word = ((regd_raw & (1 << 25) - 1) | mode << 25 | SESSION << 27 | seq << 35)
    data = bytearray(word.to_bytes(8, "little"))
    data[7] = M.setpoint.checksum(data)
    return bytes(data)


def out_of_range_regd():
    return raw_setpoint(12_000_000, MODE_REGULATE, 3)  # 1200 MW: beyond the DBC's ±1000 MW


def bad_mode():
    return raw_setpoint(10_000, 3, 3)


@pytest.mark.parametrize("make, reason", [
    (lambda: corrupt_checksum(setpoint(10.0, 3)), "checksum"),
    (lambda: setpoint(10.0, 3)[:6], "length"),
    (lambda: setpoint(10.0, 3) + b"\0", "length"),
    (out_of_range_regd, "range"),
    (bad_mode, "range"),
])
def test_bad_frames_are_rejected_and_never_applied(emu, make, reason):
    assert emu.on_frame(SP, make()) is None
    assert emu.soc == 25.0 and emu.counters["accepted"] == 0
    assert emu.counters[f"rejected_{reason}"] == 1
    assert emu.on_frame(SP, setpoint(10.0, 3)) is not None  # the sequence was not consumed


def test_other_ids_error_frames_and_junk_are_counted(emu):
    from runtime.bus import NOT_A_DATA_FRAME, UNDECODABLE

    assert emu.on_frame(0x123, setpoint(10.0, 1)) is None
    for _ in range(2):
        assert emu.on_frame(M.status.frame_id, setpoint(10.0, 1)) is None
    assert emu.on_frame(NOT_A_DATA_FRAME, b"") is None
    assert emu.on_frame(UNDECODABLE, b"") is None
    assert {k: emu.counters[k] for k in ("ignored", "own_ids", "not_data", "undecodable")} == {
        "ignored": 1, "own_ids": 2, "not_data": 1, "undecodable": 1}
    assert emu.soc == 25.0 and emu.counters["accepted"] == 0
