"""The DBC-derived frame codecs: equal to cantools, CRC-8, validation, quantization."""

import math

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agcctl.config import BesConfig
from agcctl.errors import ConfigError
from agcctl.model.plant import bes_params
from runtime.dbc import FrameError, crc8, load_codecs
from runtime.messages import (
    DEFAULT_DBC,
    HEARTBEAT,
    SETPOINT,
    SIGNALS,
    STATUS,
    BesMessages,
    FrameQuantization,
    Freshness,
    Heartbeat,
    Status,
)

DB = cantools.database.load_file(str(DEFAULT_DBC))
MESSAGES = BesMessages()
CODECS = {SETPOINT: MESSAGES.setpoint, STATUS: MESSAGES.status, HEARTBEAT: MESSAGES.heartbeat}


def test_crc8_is_sae_j1850():
    assert crc8(b"123456789") == 0x4B  # the catalogued check value of CRC-8/SAE-J1850
    assert crc8(b"") == 0x00


def physical_values(name):
    """Hypothesis strategy: a physical value for every signal of message ``name``, in range."""
    codec = CODECS[name]
    parts = []
    for s in codec.signals:
        lo, hi = s.raw_min, s.raw_max
        if s.integer:
            parts.append(st.integers(lo, hi))
        else:
            parts.append(st.floats(lo * s.scale, hi * s.scale, allow_nan=False))
    return st.tuples(*parts)


def cantools_encode(name, values):
    """Encode with cantools, putting our CRC into the checksum signal."""
    msg = DB.get_message_by_name(name)
    codec = CODECS[name]
    signals = dict(zip(codec.names, values))
    unsigned = msg.encode({**signals, "Checksum": 0}, strict=True)
    return msg.encode({**signals, "Checksum": codec.checksum(unsigned)}, strict=True)


@pytest.mark.parametrize("name", [SETPOINT, STATUS, HEARTBEAT])
@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_codec_equals_cantools(name, data):
    values = data.draw(physical_values(name))
    codec = CODECS[name]
    ours = codec.encode(values)
    assert ours == cantools_encode(name, values)
    decoded = DB.get_message_by_name(name).decode(ours, decode_choices=False)
    assert codec.decode(ours) == tuple(decoded[n] for n in codec.names)
    assert ours[codec.checksum_byte] == decoded["Checksum"]


@pytest.mark.parametrize("name", [SETPOINT, STATUS, HEARTBEAT])
def test_layout_comes_from_the_dbc(name):
    msg = DB.get_message_by_name(name)
    codec = CODECS[name]
    assert codec.frame_id == msg.frame_id and codec.length == msg.length
    assert set(codec.names) | {"Checksum"} == {s.name for s in msg.signals}
    for s in codec.signals:
        ref = msg.get_signal_by_name(s.name)
        assert (s.start, s.length, s.signed, s.scale, s.offset) == (
            ref.start, ref.length, ref.is_signed, ref.scale, ref.offset)


def test_decode_rejects_length_checksum_and_range():
    frame = MESSAGES.encode_status(Status(12.5, 25.0, 0, 0, 0, 0, 1, 9))
    with pytest.raises(FrameError) as exc:
        MESSAGES.decode_status(frame[:7])
    assert exc.value.reason == "length"
    flipped = bytes([frame[0] ^ 0x01]) + frame[1:]
    with pytest.raises(FrameError) as exc:
        MESSAGES.decode_status(flipped)
    assert exc.value.reason == "checksum"
    # the same payload under another id fails: the id is part of the CRC
    assert MESSAGES.setpoint.checksum(frame) != frame[7]
    # SoC raw value beyond the DBC maximum of 200 MWh, with a valid checksum
    codec = MESSAGES.status
    word = int.from_bytes(frame, "little") | (((1 << 20) - 1) << 20)
    data = bytearray(word.to_bytes(8, "little"))
    data[7] = codec.checksum(data)
    with pytest.raises(FrameError) as exc:
        codec.decode(bytes(data))
    assert exc.value.reason == "range"


def test_encode_refuses_values_outside_the_dbc_range():
    with pytest.raises(ValueError, match="RegD"):
        MESSAGES.encode_setpoint(1000.1, 1, Freshness(0, 1))
    with pytest.raises(ValueError, match="Mode"):
        MESSAGES.encode_setpoint(1.0, 2, Freshness(0, 1))
    with pytest.raises(ValueError, match="Sequence"):
        MESSAGES.encode_setpoint(1.0, 1, Freshness(0, 1 << 21))


def test_quantization_is_the_codec_round_trip():
    q = FrameQuantization(MESSAGES)
    for x in (0.0, 1e-9, -12.34567891, 199.99995, -200.0, math.pi):
        assert q.regd(x) == MESSAGES.decode_setpoint(MESSAGES.encode_setpoint(
            x, 1, Freshness(3, 5))).regd
        assert abs(q.regd(x) - x) <= 0.5e-4 + 1e-12
        assert q.regd(q.regd(x)) == q.regd(x)
    for pe, soc in ((12.3456, 25.00017), (-199.9994, 0.0), (0.0004, 50.0)):
        got = MESSAGES.decode_status(MESSAGES.encode_status(Status(pe, soc, 0, 0, 0, 0, 1, 0)))
        assert (got.pe, got.soc) == (q.pe(pe), q.soc(soc))
        assert abs(got.pe - pe) <= 0.5e-3 + 1e-12 and abs(got.soc - soc) <= 1e-4 + 1e-12
        beat = MESSAGES.decode_heartbeat(MESSAGES.encode_heartbeat(Heartbeat(soc, 1, 200, 17, 3)))
        assert beat.soc == q.soc(soc)


def test_freshness_never_wraps_within_a_session_and_goes_on_in_the_next():
    top = MESSAGES.sequence_max
    assert top == (1 << 21) - 1 and MESSAGES.session_modulus == 256
    assert MESSAGES.advance(Freshness(9, 0), 1) == Freshness(9, 1)
    assert MESSAGES.advance(Freshness(9, top - 1), 1) == Freshness(9, top)
    assert MESSAGES.advance(Freshness(9, top - 1), 2) == Freshness(10, 1)
    assert MESSAGES.advance(Freshness(255, top), 1) == Freshness(0, 1)
    assert MESSAGES.advance(Freshness(4, 5), 3 * top) == Freshness(7, 5)
    assert MESSAGES.applied(Freshness(9, top)) == Freshness(10, 0)
    for start, steps in ((Freshness(9, 7), 12), (Freshness(200, top - 3), 10),
                         (Freshness(255, 1), 5 * top)):
        assert MESSAGES.distance(start, MESSAGES.advance(start, steps)) == steps
        assert MESSAGES.distance(start, MESSAGES.applied(MESSAGES.advance(start, steps))) == steps
    assert MESSAGES.distance(Freshness(9, 7), Freshness(9, 6)) == -1


def test_the_dbc_must_be_version_2(tmp_path):
    with pytest.raises(ConfigError, match="VERSION 'agcctl-bes 1', expected 'agcctl-bes 2'"):
        BesMessages(edited_dbc(tmp_path, 'VERSION "agcctl-bes 2"', 'VERSION "agcctl-bes 1"'))


def test_covers_the_six_sizes_and_refuses_a_bigger_bes():
    for mw, minutes in ((200, 15), (200, 60), (400, 15)):
        MESSAGES.check_covers(bes_params(BesConfig(power_mw=mw, duration_min=minutes), 2.0))
    with pytest.raises(ConfigError, match=r"SoC range \[0, 200\] MWh does not cover"):
        MESSAGES.check_covers(bes_params(BesConfig(power_mw=400, duration_min=60), 2.0))
    with pytest.raises(ConfigError, match=r"RegD_Setpoint.RegD range"):
        MESSAGES.check_covers(bes_params(BesConfig(power_mw=1500, duration_min=1), 2.0))


def edited_dbc(tmp_path, old, new):
    path = tmp_path / "edited.dbc"
    text = DEFAULT_DBC.read_text()
    assert old in text
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize("old, new, expected", [
    (" SG_ Counter : 51|5@1+ ", " SG_ Counter : 55|5@0+ ", r"Counter: expected a little-endian"),
    (" SG_ Checksum : 56|8@1+ (1,0) [0|255] \"\" BES\n\nBO_ 257", "\nBO_ 257",
     r"RegD_Setpoint: expected an unsigned 8-bit byte-aligned signal 'Checksum'"),
    ("BO_ 258 BES_Heartbeat", "BO_ 258 BES_Alive", r"no message 'BES_Heartbeat'"),
    ("[-1000|1000]", "[-1000000|1000000]", r"RegD: range .* does not fit in 25 bits"),
    (" SG_ LastSequence : 30|21@1+ (1,0) [0|2097151]", " SG_ LastSequence : 30|21@1+ (1,0) "
     "[0|1048575]", r"RegD_Setpoint.Sequence and BES_Heartbeat.LastSequence must both count"),
    (" SG_ Fault : 43|1@1+", " SG_ Failure : 43|1@1+", r"BES_Status: signals .*expected"),
    ("VERSION", "VERSI0N garbage", r"not a valid DBC file"),
])
def test_bad_dbc_files_give_one_line_errors(tmp_path, old, new, expected):
    with pytest.raises(ConfigError, match=expected) as exc:
        BesMessages(edited_dbc(tmp_path, old, new))
    assert "\n" not in str(exc.value) and "edited.dbc" in str(exc.value)


def test_missing_dbc_file(tmp_path):
    with pytest.raises(ConfigError, match="DBC file not found"):
        load_codecs(tmp_path / "none.dbc", SIGNALS)


def test_heartbeat_soc_scaling_must_match_status(tmp_path):
    path = edited_dbc(tmp_path, ' SG_ SoC : 0|20@1+ (0.0002,0) [0|200] "MWh" AGC',
                      ' SG_ SoC : 0|20@1+ (0.0001,0) [0|100] "MWh" AGC')
    with pytest.raises(ConfigError, match="same scale and offset"):
        BesMessages(path)
