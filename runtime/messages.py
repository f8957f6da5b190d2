"""The BES message set: RegD setpoint, BES status and heartbeat, as configs/bes.dbc defines them.

:class:`BesMessages` reads the DBC file (the one place the layout is written down) and
gives typed encoders and decoders for the three frames, plus :class:`FrameQuantization`,
the rounding those frames apply, for the offline simulator
(:func:`agcctl.sim.simulate.simulate_reference` with ``quantize=``).
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

from agcctl.config import CONFIG_DIR
from agcctl.errors import ConfigError
from agcctl.model.plant import BesParams
from runtime.dbc import FrameCodec, FrameError, load_codecs

DEFAULT_DBC = CONFIG_DIR / "bes.dbc"
"""The message set shipped with agcctl."""

SETPOINT = "RegD_Setpoint"
STATUS = "BES_Status"
HEARTBEAT = "BES_Heartbeat"

MODE_STANDBY = 0
MODE_REGULATE = 1
"""Values of the setpoint's (and the status's) ``Mode`` signal."""

STATE_STANDBY = 0
STATE_REGULATING = 1
STATE_FAULT = 2
"""Values of the heartbeat's ``State`` signal."""


class Setpoint(NamedTuple):
    """Decoded RegD setpoint frame."""

    regd: float
    mode: int
    sequence: int


class Status(NamedTuple):
    """Decoded BES status frame: the answer to the setpoint with sequence ``sequence``."""

    pe: float
    soc: float
    power_limit: int
    soc_low_limit: int
    soc_high_limit: int
    fault: int
    mode: int
    sequence: int


class Heartbeat(NamedTuple):
    """Decoded BES heartbeat frame."""

    soc: float
    state: int
    last_sequence: int
    counter: int


SIGNALS: dict[str, tuple[str, ...]] = {
    SETPOINT: ("RegD", "Mode", "Sequence"),
    STATUS: ("DeliveredPower", "SoC", "PowerLimit", "SocLowLimit", "SocHighLimit", "Fault",
             "Mode", "Sequence"),
    HEARTBEAT: ("SoC", "State", "LastSequence", "Counter"),
}
"""The DBC signals of each message, in the field order of :class:`Setpoint`,
:class:`Status` and :class:`Heartbeat`."""


class BesMessages:
    """Typed encoders and decoders of the BES message set of a DBC file.

    Args:
        path: The DBC file (default ``configs/bes.dbc``).

    Raises:
        ConfigError: If the file does not define the three messages with the expected
            signals, or the sequence signals or SoC scalings disagree.

    """

    def __init__(self, path: str | Path = DEFAULT_DBC) -> None:
        self.path = Path(path)
        codecs = load_codecs(self.path, SIGNALS)
        self.setpoint: FrameCodec = codecs[SETPOINT]
        self.status: FrameCodec = codecs[STATUS]
        self.heartbeat: FrameCodec = codecs[HEARTBEAT]
        sequences = {(s.raw_min, s.raw_max) for s in (
            self.setpoint.signal("Sequence"), self.status.signal("Sequence"),
            self.heartbeat.signal("LastSequence"), self.heartbeat.signal("Counter"))}
        if len(sequences) != 1 or next(iter(sequences))[0] != 0:
            raise ConfigError(f"{self.path}: the Sequence, LastSequence and Counter signals "
                              "must all count from 0 over the same range")
        self.sequence_modulus = next(iter(sequences))[1] + 1
        soc_scalings = {(c.signal("SoC").scale, c.signal("SoC").offset)
                        for c in (self.status, self.heartbeat)}
        if len(soc_scalings) != 1:
            raise ConfigError(f"{self.path}: {STATUS}.SoC and {HEARTBEAT}.SoC must have the "
                              "same scale and offset")
        self.ids = {SETPOINT: self.setpoint.frame_id, STATUS: self.status.frame_id,
                    HEARTBEAT: self.heartbeat.frame_id}

    def check_covers(self, bes: BesParams) -> None:
        """Check that the frames can carry every value of a BES of these ratings.

        Args:
            bes: The BES parameters.

        Raises:
            ConfigError: If ±C_d (RegD and delivered power) or [S_min, S_max] (SoC) lie
                outside the DBC ranges.

        """
        needs = ((self.setpoint, "RegD", -bes.power_mw, bes.power_mw),
                 (self.status, "DeliveredPower", -bes.power_mw, bes.power_mw),
                 (self.status, "SoC", bes.soc_min_mwh, bes.soc_max_mwh),
                 (self.heartbeat, "SoC", bes.soc_min_mwh, bes.soc_max_mwh))
        for codec, name, lo, hi in needs:
            s = codec.signal(name)
            if codec.to_raw(name, lo) < s.raw_min or codec.to_raw(name, hi) > s.raw_max:
                raise ConfigError(
                    f"{self.path}: {codec.name}.{name} range [{s.raw_min * s.scale:g}, "
                    f"{s.raw_max * s.scale:g}] {s.unit} does not cover [{lo:g}, {hi:g}] "
                    "of this BES; use a DBC with a coarser scale")

    def sequence(self, tick: int, base: int = 0) -> int:
        """Sequence number of the setpoint of tick ``tick`` of a replay numbered from ``base``."""
        return (base + tick) % self.sequence_modulus

    def encode_setpoint(self, regd: float, mode: int, sequence: int) -> bytes:
        """Encode a RegD setpoint frame."""
        return self.setpoint.encode((regd, mode, sequence))

    def decode_setpoint(self, data: bytes) -> Setpoint:
        """Decode a RegD setpoint frame (raises :class:`~runtime.dbc.FrameError`)."""
        return Setpoint(*self.setpoint.decode(data))

    def encode_status(self, status: Status) -> bytes:
        """Encode a BES status frame."""
        return self.status.encode(status)

    def decode_status(self, data: bytes) -> Status:
        """Decode a BES status frame (raises :class:`~runtime.dbc.FrameError`)."""
        return Status(*self.status.decode(data))

    def encode_heartbeat(self, heartbeat: Heartbeat) -> bytes:
        """Encode a BES heartbeat frame."""
        return self.heartbeat.encode(heartbeat)

    def decode_heartbeat(self, data: bytes) -> Heartbeat:
        """Decode a BES heartbeat frame (raises :class:`~runtime.dbc.FrameError`)."""
        return Heartbeat(*self.heartbeat.decode(data))


class FrameQuantization:
    """The rounding of the BES frames, for the simulator's ``quantize`` option.

    ``regd`` is what the BES decodes from a setpoint, ``pe`` and ``soc`` what the runtime
    decodes from a status (or heartbeat) frame. Each is exactly the codec's
    encode-then-decode, so a simulation with this quantization computes the numbers a
    lock-step replay computes.

    Args:
        messages: The message set.

    """

    def __init__(self, messages: BesMessages) -> None:
        self._setpoint = messages.setpoint
        self._status = messages.status

    def regd(self, value: float) -> float:
        """RegD as the BES receives it (MW)."""
        return self._setpoint.quantize("RegD", value)

    def pe(self, value: float) -> float:
        """Delivered power as the runtime receives it (MW)."""
        return self._status.quantize("DeliveredPower", value)

    def soc(self, value: float) -> float:
        """State of charge as the runtime receives it (MWh)."""
        return self._status.quantize("SoC", value)


__all__ = [
    "DEFAULT_DBC", "HEARTBEAT", "MODE_REGULATE", "MODE_STANDBY", "SETPOINT", "STATE_FAULT",
    "STATE_REGULATING", "STATE_STANDBY", "STATUS", "BesMessages", "FrameError",
    "FrameQuantization", "Heartbeat", "Setpoint", "Status",
]
