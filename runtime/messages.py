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

DBC_VERSION = "agcctl-bes 2"
"""The ``VERSION`` of the message set this runtime speaks (2: session and 21-bit sequence)."""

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
    session: int
    sequence: int


class Freshness(NamedTuple):
    """Where a setpoint stands in the BES's order: its session and its sequence in it.

    As the BES's state (a heartbeat's Session and LastSequence) it is the last setpoint
    applied, sequence 0 before any.
    """

    session: int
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
    session: int
    last_sequence: int
    counter: int


SIGNALS: dict[str, tuple[str, ...]] = {
    SETPOINT: ("RegD", "Mode", "Session", "Sequence"),
    STATUS: ("DeliveredPower", "SoC", "PowerLimit", "SocLowLimit", "SocHighLimit", "Fault",
             "Mode", "Sequence"),
    HEARTBEAT: ("SoC", "State", "Session", "LastSequence", "Counter"),
}
"""The DBC signals of each message, in the field order of :class:`Setpoint`,
:class:`Status` and :class:`Heartbeat`."""


class BesMessages:
    """Typed encoders and decoders of the BES message set of a DBC file.

    Args:
        path: The DBC file (default ``configs/bes.dbc``).

    Raises:
        ConfigError: If the file is not version :data:`DBC_VERSION`, does not define the
            three messages with the expected signals, or the session, sequence or SoC
            signals disagree.

    """

    def __init__(self, path: str | Path = DEFAULT_DBC) -> None:
        self.path = Path(path)
        codecs = load_codecs(self.path, SIGNALS, version=DBC_VERSION)
        self.setpoint: FrameCodec = codecs[SETPOINT]
        self.status: FrameCodec = codecs[STATUS]
        self.heartbeat: FrameCodec = codecs[HEARTBEAT]
        for pair in (("Session", "Session"), ("Sequence", "LastSequence")):
            a, b = self.setpoint.signal(pair[0]), self.heartbeat.signal(pair[1])
            if (a.raw_min, a.raw_max) != (b.raw_min, b.raw_max) or a.raw_min != 0:
                raise ConfigError(f"{self.path}: {SETPOINT}.{pair[0]} and {HEARTBEAT}."
                                  f"{pair[1]} must both count from 0 over the same range")
        self.sequence_max = self.setpoint.signal("Sequence").raw_max
        """Largest setpoint sequence; after it the BES goes on in the next session."""
        self.session_modulus = self.setpoint.signal("Session").raw_max + 1
        for codec, name in ((self.status, "Sequence"), (self.heartbeat, "Counter")):
            s = codec.signal(name)
            if s.raw_min != 0 or (s.raw_max + 1) & s.raw_max:
                raise ConfigError(f"{self.path}: {codec.name}.{name} must count from 0 over "
                                  "a power of two")
        self.status_sequence_modulus = self.status.signal("Sequence").raw_max + 1
        self.counter_modulus = self.heartbeat.signal("Counter").raw_max + 1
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

    def advance(self, last: Freshness, steps: int) -> Freshness:
        """The freshness ``steps`` setpoints after ``last``.

        Sequences run 1 … :attr:`sequence_max` in a session; after the last one the BES
        goes on in the next session (mod 256) from 0, so ``(s, sequence_max)`` and
        ``(s + 1, 0)`` are the same state.

        Args:
            last: A BES state (or a setpoint's freshness).
            steps: How many setpoints later (≥ 0).

        Returns:
            The freshness of that setpoint.

        """
        position = last.sequence + steps
        if position <= self.sequence_max:
            return Freshness(last.session, position)
        epochs, sequence = divmod(position - 1, self.sequence_max)
        return Freshness((last.session + epochs) % self.session_modulus, sequence + 1)

    def applied(self, setpoint: Freshness) -> Freshness:
        """The BES's state after applying the setpoint of this freshness.

        Args:
            setpoint: The setpoint's session and sequence.

        Returns:
            The same, or ``(session + 1, 0)`` after the last sequence of a session.

        """
        if setpoint.sequence < self.sequence_max:
            return setpoint
        return Freshness((setpoint.session + 1) % self.session_modulus, 0)

    def distance(self, start: Freshness, state: Freshness) -> int:
        """How many setpoints ``state`` lies after ``start`` (0 … 256 sessions' worth).

        Args:
            start: A freshness.
            state: A later freshness (or a BES state).

        Returns:
            The number of setpoints from one to the other, counting sessions forward.

        """
        sessions = (state.session - start.session) % self.session_modulus
        return sessions * self.sequence_max + state.sequence - start.sequence

    def encode_setpoint(self, regd: float, mode: int, freshness: Freshness) -> bytes:
        """Encode a RegD setpoint frame."""
        return self.setpoint.encode((regd, mode, freshness.session, freshness.sequence))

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
    "DBC_VERSION", "DEFAULT_DBC", "HEARTBEAT", "MODE_REGULATE", "MODE_STANDBY", "SETPOINT",
    "STATE_FAULT", "STATE_REGULATING", "STATE_STANDBY", "STATUS", "BesMessages", "FrameError",
    "FrameQuantization", "Freshness", "Heartbeat", "Setpoint", "Status",
]
