"""The BES emulator's frame handling: the simulator's bes_step, applied once per setpoint."""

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
)

M = BesMessages()
Q = FrameQuantization(M)
SP = M.setpoint.frame_id


@pytest.fixture
def emu():
    return BesEmulator.from_config(Config(), M)


def setpoint(regd, seq, mode=MODE_REGULATE):
    return M.encode_setpoint(Q.regd(regd), mode, seq)


def test_each_setpoint_runs_bes_step_on_the_received_regd(emu):
    bes = bes_params(BesConfig(), 2.0)
    soc, pe = 25.0, 0.0
    for seq, regd in enumerate([12.34567, -150.0, 199.9, -3.3333333]):
        status = M.decode_status(emu.on_frame(SP, setpoint(regd, seq)))
        pe, soc = bes_step(soc, pe, Q.regd(regd), bes)
        assert emu.soc == soc
        assert (status.pe, status.soc) == (Q.pe(pe), Q.soc(soc))
        assert (status.sequence, status.mode, status.fault) == (seq, MODE_REGULATE, 0)
    assert emu.counters["accepted"] == 4


def test_limit_flags():
    emu = BesEmulator.from_config(Config(bes=BesConfig(initial_soc_fraction=0.0)), M)
    status = M.decode_status(emu.on_frame(SP, setpoint(250.0, 0)))  # empty: cannot discharge
    assert (status.power_limit, status.soc_low_limit, status.soc_high_limit) == (1, 1, 0)
    assert status.pe == 0.0
    status = M.decode_status(emu.on_frame(SP, setpoint(-50.0, 1)))
    assert (status.power_limit, status.soc_low_limit, status.soc_high_limit) == (0, 0, 0)
    full = BesEmulator.from_config(Config(bes=BesConfig(initial_soc_fraction=1.0)), M)
    status = M.decode_status(full.on_frame(SP, setpoint(-10.0, 0)))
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


@pytest.mark.parametrize("seq, regd", [(7, 41.0), (6, 40.0), (136, 40.0)])
def test_stale_sequences_are_rejected(emu, seq, regd):
    emu.on_frame(SP, setpoint(40.0, 7))
    soc = emu.soc
    assert emu.on_frame(SP, setpoint(regd, seq)) is None
    assert emu.soc == soc and emu.counters["rejected_stale"] == 1


def test_sequence_may_jump_ahead_and_wrap(emu):
    emu.on_frame(SP, setpoint(1.0, 250))
    assert emu.on_frame(SP, setpoint(1.0, 3)) is not None  # 250 → 3 is 9 ahead
    assert emu.on_frame(SP, setpoint(1.0, 100)) is not None  # 97 ahead (< 128)
    assert emu.counters["accepted"] == 3


def corrupt_checksum(frame):
    return frame[:7] + bytes([frame[7] ^ 0xFF])


def out_of_range_regd():
    word = 20_000_000  # 2000 MW: beyond the DBC range of ±1000 MW
    data = bytearray(word.to_bytes(4, "little") + bytes([MODE_REGULATE, 0, 3, 0]))
    data[7] = M.setpoint.checksum(data)
    return bytes(data)


def bad_mode():
    data = bytearray(M.encode_setpoint(1.0, MODE_REGULATE, 3))
    data[4] = 3
    data[7] = M.setpoint.checksum(data)
    return bytes(data)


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


def test_other_ids_are_ignored(emu):
    assert emu.on_frame(M.status.frame_id, setpoint(10.0, 0)) is None
    assert emu.counters["ignored"] == 1 and emu.soc == 25.0
