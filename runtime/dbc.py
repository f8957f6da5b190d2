"""Frame codecs derived from a DBC file: cantools reads the layout once, plain integers pack it.

The DBC file is the single definition of every frame: id, length, and each signal's start
bit, length, signedness, scale, offset and range. :func:`load_codecs` reads it with
cantools and compiles each message into a :class:`FrameCodec`, whose ``encode`` and
``decode`` do the same arithmetic as cantools (``raw = round((value − offset) / scale)``,
``value = raw · scale + offset``) with a few integer operations, so the hot loop never
calls cantools. ``tests/test_runtime_dbc.py`` checks that both give the same bytes and
values.

Every frame carries a CRC-8 in one whole byte: SAE J1850 (polynomial 0x1D, initial value
0xFF, final XOR 0xFF) over the 11-bit frame id as two little-endian bytes followed by the
frame's other bytes in order. Including the id makes a valid payload sent under the wrong
id fail the check.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

from agcctl.errors import ConfigError

__all__ = ["CRC_INIT", "CRC_POLY", "CRC_TABLE", "CRC_XOR_OUT", "FrameCodec", "FrameError",
           "SignalLayout", "codec_source", "crc8", "load_codecs"]

CRC_POLY = 0x1D
"""CRC-8 SAE J1850 polynomial x^8 + x^4 + x^3 + x^2 + 1."""

CRC_INIT = 0xFF
CRC_XOR_OUT = 0xFF


def _crc_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


CRC_TABLE = _crc_table(CRC_POLY)


def crc8(data: bytes, state: int = CRC_INIT) -> int:
    """CRC-8 SAE J1850 of ``data``, continuing from register value ``state``.

    Args:
        data: Bytes to check.
        state: Register value to start from (the initial value 0xFF, or the register
            after a prefix, see :meth:`FrameCodec.checksum`).

    Returns:
        The checksum (register XOR 0xFF); ``crc8(b"123456789") == 0x4B``.

    """
    return _crc_register(data, state) ^ CRC_XOR_OUT


def _crc_register(data: bytes, state: int) -> int:
    table = CRC_TABLE
    for byte in data:
        state = table[state ^ byte]
    return state


class FrameError(ValueError):
    """A received frame is not acceptable.

    Attributes:
        reason: ``length`` (wrong number of bytes), ``checksum`` (CRC mismatch) or
            ``range`` (a signal outside the range the DBC gives it).

    """

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class SignalLayout(NamedTuple):
    """One signal of a frame, as the codec packs it (from the DBC)."""

    name: str
    start: int
    length: int
    signed: bool
    scale: float
    offset: float
    raw_min: int
    raw_max: int
    integer: bool
    unit: str


class FrameCodec:
    """Encoder and decoder of one message, compiled from its DBC definition.

    Signals other than the checksum are packed in the order of ``names``; ``encode``
    takes their physical values in that order and fills in the checksum, ``decode``
    checks length, checksum and ranges and returns them in that order.

    Both are generated as straight-line Python from the layout when the codec is built
    (:func:`codec_source`: every start bit, mask, scale and range becomes a literal), which
    makes them two to three times faster than a loop over the signals. The arithmetic is
    cantools': ``raw = round((value − offset) / scale)``, ``value = raw · scale + offset``.

    Args:
        name: Message name.
        frame_id: 11-bit CAN id.
        length: Frame length in bytes.
        signals: The signals other than the checksum.
        checksum_byte: Index of the byte that holds the CRC-8.

    """

    def __init__(self, name: str, frame_id: int, length: int,
                 signals: Sequence[SignalLayout], checksum_byte: int) -> None:
        self.name = name
        self.frame_id = frame_id
        self.length = length
        self.signals = tuple(signals)
        self.names = tuple(s.name for s in self.signals)
        self.checksum_byte = checksum_byte
        self._crc_state = _crc_register(frame_id.to_bytes(2, "little"), CRC_INIT)
        namespace = {"T": CRC_TABLE, "CRC0": self._crc_state, "codec": self,
                     "FrameError": FrameError}
        exec(codec_source(self), namespace)  # noqa: S102  (source built from the layout)
        self._encode, self._decode = namespace["encode"], namespace["decode"]

    def signal(self, name: str) -> SignalLayout:
        """The layout of signal ``name``."""
        return self.signals[self.names.index(name)]

    def checksum(self, data: bytes) -> int:
        """CRC-8 of a frame: over the id (2 bytes, little-endian) and every other byte."""
        cb = self.checksum_byte
        return crc8(data[:cb] + data[cb + 1:], self._crc_state)

    def to_raw(self, name: str, value: float) -> int:
        """Raw integer of one signal's physical value, as cantools computes it."""
        s = self.signal(name)
        return round(value) if s.integer else round((value - s.offset) / s.scale)

    def quantize(self, name: str, value: float) -> float:
        """The value a receiver decodes after ``value`` was sent in signal ``name``."""
        s = self.signal(name)
        raw = self.to_raw(name, value)
        if s.integer:
            return raw
        return raw * s.scale if s.offset == 0 else raw * s.scale + s.offset  # as decode

    def encode(self, values: Sequence[float]) -> bytes:
        """Pack physical values (in :attr:`names` order) into a frame with its checksum.

        Raises:
            ValueError: If a value lies outside its DBC range (a sender bug).

        """
        return self._encode(values)

    def decode(self, data: bytes) -> tuple:
        """Unpack a frame into physical values (in :attr:`names` order).

        Raises:
            FrameError: On a wrong length, a checksum mismatch, or a raw value outside
                the signal's DBC range.

        """
        return self._decode(data)

    def range_error(self, index: int, value: float) -> ValueError:
        """The error for encoding an out-of-range value of signal ``index``."""
        return ValueError(f"{self.name}.{self.names[index]} = {value!r} outside its DBC range")

    def decode_error(self, reason: str, detail: int | None) -> FrameError:
        """The error for a frame rejected for ``reason``.

        Args:
            reason: ``length``, ``checksum`` or ``range``.
            detail: The frame's length (``length``), or the signal's index (``range``).

        Returns:
            The error to raise.

        """
        if reason == "length":
            message = f"{self.name}: {detail} bytes, expected {self.length}"
        elif reason == "checksum":
            message = f"{self.name}: checksum mismatch"
        else:
            s = self.signals[detail]
            message = f"{self.name}.{s.name}: raw value outside [{s.raw_min}, {s.raw_max}]"
        return FrameError(reason, message)


def codec_source(codec: FrameCodec) -> str:
    """Python source of the ``encode(values)`` and ``decode(data)`` functions of a codec.

    Args:
        codec: The codec (its layout, length and checksum byte).

    Returns:
        Source to execute with ``T`` (CRC table), ``CRC0`` (CRC register after the id),
        ``codec`` and ``FrameError`` defined.

    """
    n, cb, length = len(codec.signals), codec.checksum_byte, codec.length
    crc_bytes = [i for i in range(length) if i != cb]
    values = ", ".join(f"v{i}" for i in range(n))
    enc = ["def encode(values):", f"    {values}, = values"]
    dec = ["def decode(data):", f"    if len(data) != {length}:",
           "        raise codec.decode_error('length', len(data))", "    s = CRC0"]
    dec += [f"    s = T[s ^ data[{i}]]" for i in crc_bytes]
    dec += [f"    if data[{cb}] != s ^ {CRC_XOR_OUT}:",
            "        raise codec.decode_error('checksum', None)",
            "    w = int.from_bytes(data, 'little')"]
    words, outs = [], []
    for i, s in enumerate(codec.signals):
        mask = (1 << s.length) - 1
        if s.integer:
            enc.append(f"    r{i} = round(v{i})")
        elif s.offset == 0:
            enc.append(f"    r{i} = round(v{i} / {s.scale!r})")
        else:
            enc.append(f"    r{i} = round((v{i} - {s.offset!r}) / {s.scale!r})")
        enc += [f"    if not {s.raw_min} <= r{i} <= {s.raw_max}:",
                f"        raise codec.range_error({i}, v{i})"]
        words.append(f"((r{i} & {mask}) << {s.start})")
        dec.append(f"    r{i} = (w >> {s.start}) & {mask}")
        if s.signed:
            dec += [f"    if r{i} & {1 << (s.length - 1)}:", f"        r{i} -= {1 << s.length}"]
        dec += [f"    if not {s.raw_min} <= r{i} <= {s.raw_max}:",
                f"        raise codec.decode_error('range', {i})"]
        outs.append(f"r{i}" if s.integer else f"r{i} * {s.scale!r}" if s.offset == 0
                    else f"r{i} * {s.scale!r} + {s.offset!r}")
    enc += [f"    d = ({' | '.join(words)}).to_bytes({length}, 'little')", "    s = CRC0"]
    enc += [f"    s = T[s ^ d[{i}]]" for i in crc_bytes]
    enc.append(f"    return d[:{cb}] + bytes((s ^ {CRC_XOR_OUT},)) + d[{cb + 1}:]")
    dec.append(f"    return ({', '.join(outs)},)")
    return "\n".join(enc + dec) + "\n"


def _layout(path: Path, message, signal) -> SignalLayout:
    where = f"{path}: {message.name}.{signal.name}"
    if signal.byte_order != "little_endian":
        raise ConfigError(f"{where}: expected a little-endian (@1) signal")
    if signal.is_float:
        raise ConfigError(f"{where}: expected an integer signal, not IEEE float")
    scale, offset = signal.scale, signal.offset
    integer = scale == 1 and offset == 0
    lo, hi = ((-(1 << (signal.length - 1)), (1 << (signal.length - 1)) - 1) if signal.is_signed
              else (0, (1 << signal.length) - 1))

    def raw_of(value: float | None, default: int) -> int:
        if value is None:
            return default
        return round(value) if integer else round((value - offset) / scale)

    raw_min, raw_max = raw_of(signal.minimum, lo), raw_of(signal.maximum, hi)
    if not lo <= raw_min <= raw_max <= hi:
        raise ConfigError(f"{where}: range [{signal.minimum}, {signal.maximum}] does not fit "
                          f"in {signal.length} bits")
    return SignalLayout(signal.name, signal.start, signal.length, signal.is_signed, scale,
                        offset, raw_min, raw_max, integer, signal.unit or "")


def load_codecs(path: str | Path, messages: Mapping[str, Sequence[str]],
                checksum_signal: str = "Checksum", version: str | None = None
                ) -> dict[str, FrameCodec]:
    """Read a DBC file with cantools and compile the named messages.

    Args:
        path: The DBC file.
        messages: For each message to compile, the names of its signals other than the
            checksum, in the order its codec packs them.
        checksum_signal: Name of the CRC-8 signal every one of these messages must have
            (8 bits, byte-aligned, unsigned).
        version: The ``VERSION`` the file must declare (None: any).

    Returns:
        The codecs by message name.

    Raises:
        ConfigError: If the file is missing or not a valid DBC, declares another version,
            a message or one of its
            signals is missing or extra, or a signal uses a layout the codec does not
            support (big-endian, IEEE float, a range that does not fit its bits).

    """
    import cantools  # imported here: only start-up needs it

    path = Path(path)
    try:
        db = cantools.database.load_file(str(path), database_format="dbc", strict=True)
    except FileNotFoundError:
        raise ConfigError(f"{path}: DBC file not found") from None
    except (OSError, UnicodeDecodeError, cantools.database.Error, ValueError) as exc:
        raise ConfigError(f"{path}: not a valid DBC file: {str(exc).splitlines()[0]}") from None
    if version is not None and db.version != version:
        raise ConfigError(f"{path}: VERSION {db.version!r}, expected {version!r} (the message "
                          "set this runtime speaks; see docs/runtime.md)")
    codecs = {}
    for name, wanted in messages.items():
        try:
            message = db.get_message_by_name(name)
        except KeyError:
            raise ConfigError(f"{path}: no message {name!r}") from None
        if message.is_extended_frame or message.is_fd or message.length > 8:
            raise ConfigError(f"{path}: {name}: expected a classic CAN frame with an "
                              "11-bit id and at most 8 bytes")
        signals = {s.name: s for s in message.signals}
        crc = signals.pop(checksum_signal, None)
        if (crc is None or crc.length != 8 or crc.start % 8 or crc.is_signed
                or crc.byte_order != "little_endian"):
            raise ConfigError(f"{path}: {name}: expected an unsigned 8-bit byte-aligned "
                              f"signal {checksum_signal!r}")
        if set(signals) != set(wanted):
            raise ConfigError(f"{path}: {name}: signals {sorted(signals)}, expected "
                              f"{sorted(wanted)} and {checksum_signal!r}")
        layouts = [_layout(path, message, signals[s]) for s in wanted]
        codecs[name] = FrameCodec(name, message.frame_id, message.length, layouts,
                                  crc.start // 8)
    return codecs
