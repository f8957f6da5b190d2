"""The BES emulator: the simulator's BES model behind the CAN message set, as its own process.

Run it with ``agcctl emulator`` or ``python -m runtime emulator``. It applies each
accepted RegD setpoint with :func:`agcctl.model.plant.bes_step` (the simulator's very function),
answers it with one status frame, and sends a heartbeat every
``emulator.heartbeat_interval_s``. Its own configuration file gives the BES (``[bes]``:
C_d, E, SoC bounds, initial SoC, efficiencies; ``[simulation] dt_s``), the bus (``[can]``)
and the heartbeat period (``[emulator]``).

A setpoint is applied at most once, and never an old one. The BES chooses a session at
random when it starts (its heartbeat says which); a setpoint of another session is
rejected (``rejected_session``), and within the session only a sequence above the last one
applied is taken (``rejected_stale`` otherwise: there is no window that wraps, so a
setpoint replayed from any time before is refused and cannot make later ones look old).
After the last sequence of the 21-bit range the BES goes on in the next session from 0.
A repeat of the last applied frame, byte for byte (a runtime resuming after a crash
sends it again), is answered with the same status and not applied again. Frames with a
wrong length, a bad checksum or a value outside its DBC range are rejected. Frames with
other ids, error frames and datagrams that are no CAN frame are counted and dropped.
"""

from __future__ import annotations

import secrets
import sys
import threading
import time
from collections.abc import Callable

from agcctl.config import Config
from agcctl.model.plant import BesParams, bes_params, bes_step, clip, lagged
from runtime.bus import UNHANDLED_COUNTERS, FrameLink, unhandled_counter
from runtime.fastcall import entry_point
from runtime.messages import (
    MODE_REGULATE,
    STATE_REGULATING,
    STATE_STANDBY,
    BesMessages,
    FrameError,
    Freshness,
    Heartbeat,
)

__all__ = ["BesEmulator", "EmulatorThread", "POLL_S", "serve"]

POLL_S = 0.1
"""Longest the serving loop blocks before it checks whether it should stop (s)."""


class BesEmulator:
    """The BES state machine behind the message set (no I/O).

    Args:
        messages: The message set.
        bes: BES parameters (the simulator's).
        soc: Initial state of charge (MWh).
        session: Session to start in (None: chosen at random).

    """

    def __init__(self, messages: BesMessages, bes: BesParams, soc: float,
                 session: int | None = None) -> None:
        self.messages = messages
        self.bes = bes
        self.soc = float(soc)
        self.pe = 0.0
        self.mode = 0
        self.counters = {"accepted": 0, "repeated": 0, "heartbeats": 0,
                         **dict.fromkeys(UNHANDLED_COUNTERS, 0),
                         "rejected_length": 0, "rejected_checksum": 0, "rejected_range": 0,
                         "rejected_session": 0, "rejected_stale": 0, "send_errors": 0}
        self._setpoint_id = messages.setpoint.frame_id
        self._sent_ids = (messages.status.frame_id, messages.heartbeat.frame_id)
        self._bes_step = entry_point(bes_step, self.soc, 0.0, 0.0, bes)
        self._clip = entry_point(clip, 0.0, bes.power_mw)
        self._lagged = entry_point(lagged, 0.0, 0.0, bes.response_alpha)
        self.state = Freshness(secrets.randbelow(messages.session_modulus)
                               if session is None else session, 0)
        """Session and sequence of the last setpoint applied (0 before any)."""
        self._last_frame = b""
        self._last_status = b""
        self._beat = 0

    @classmethod
    def from_config(cls, cfg: Config, messages: BesMessages,
                    session: int | None = None) -> BesEmulator:
        """Emulator of the configuration's BES, at its initial SoC, in session ``session``.

        Args:
            cfg: The configuration.
            messages: The message set.
            session: The session to start in (None: chosen at random).

        Returns:
            The emulator.

        Raises:
            ConfigError: If the DBC ranges do not cover this BES.

        """
        bes = bes_params(cfg.bes, cfg.simulation.dt_s)
        messages.check_covers(bes)
        return cls(messages, bes, cfg.bes.initial_soc_fraction * bes.energy_mwh, session)

    def restore(self, soc: float, pe: float, last: Freshness) -> None:
        """Continue from a logged state: a local emulator resumed with its replay.

        Args:
            soc: The BES's own SoC after the last logged tick (MWh, unrounded).
            pe: Its delivered power after that tick (MW), where a response lag goes on
                from (the logged value is the status frame's, rounded to its resolution).
            last: Session and sequence of that tick's setpoint (the next one follows it).

        """
        self.soc = float(soc)
        self.pe = float(pe)
        self.state = self.messages.applied(last)
        self._last_frame = self._last_status = b""

    def on_frame(self, can_id: int, data: bytes) -> bytes | None:
        """Handle one received frame.

        Args:
            can_id: Frame id.
            data: Frame bytes.

        Returns:
            The status frame to send, or None (not a setpoint, or rejected).

        """
        if can_id != self._setpoint_id:
            self.counters[unhandled_counter(can_id, self._sent_ids)] += 1
            return None
        try:
            setpoint = self.messages.decode_setpoint(data)
        except FrameError as exc:
            self.counters[f"rejected_{exc.reason}"] += 1
            return None
        if data == self._last_frame:
            self.counters["repeated"] += 1
            return self._last_status
        if setpoint.session != self.state.session:
            self.counters["rejected_session"] += 1
            return None
        if setpoint.sequence <= self.state.sequence:
            self.counters["rejected_stale"] += 1
            return None
        regd = setpoint.regd if setpoint.mode == MODE_REGULATE else 0.0
        power, soc = self._bes_step(self.soc, self.pe, regd, self.bes)
        # what the response lag alone delivers: below it, an SoC limit holds the power back
        wanted = self._lagged(self.pe, self._clip(regd, self.bes.power_mw),
                              self.bes.response_alpha)
        # Status fields: pe, soc, power_limit, soc_low_limit, soc_high_limit, fault, mode,
        # sequence (a plain tuple: cheaper than the NamedTuple in this hot path)
        status = self.messages.status.encode((
            power, soc, abs(regd) > self.bes.power_mw, power < wanted, power > wanted, 0,
            setpoint.mode, setpoint.sequence % self.messages.status_sequence_modulus))
        self.soc, self.pe, self.mode = soc, power, setpoint.mode
        self.state = self.messages.applied(Freshness(setpoint.session, setpoint.sequence))
        self._last_frame, self._last_status = data, status
        self.counters["accepted"] += 1
        return status

    def heartbeat(self) -> bytes:
        """The next heartbeat frame (advances the alive counter)."""
        frame = self.messages.encode_heartbeat(Heartbeat(
            soc=self.soc, state=STATE_REGULATING if self.mode == MODE_REGULATE
            else STATE_STANDBY, session=self.state.session, last_sequence=self.state.sequence,
            counter=self._beat))
        self._beat = (self._beat + 1) % self.messages.counter_modulus
        self.counters["heartbeats"] += 1
        return frame


def serve(link: FrameLink, emulator: BesEmulator, heartbeat_interval_s: float,
          should_stop: Callable[[], bool], clock: Callable[[], float] = time.monotonic) -> None:
    """Answer setpoints and send heartbeats until ``should_stop()`` is true.

    Heartbeats go out at absolute times start + n·interval (the first at once).

    Args:
        link: The bus.
        emulator: The BES.
        heartbeat_interval_s: Heartbeat period (s).
        should_stop: Checked at least every :data:`POLL_S` seconds.
        clock: Monotonic clock (s).

    """
    status_id = emulator.messages.status.frame_id
    heartbeat_id = emulator.messages.heartbeat.frame_id
    next_beat = clock()
    while not should_stop():
        now = clock()
        if now >= next_beat:
            _send(link, emulator, heartbeat_id, emulator.heartbeat())
            next_beat += heartbeat_interval_s
            if next_beat <= now:  # fell behind by more than a period: do not burst
                next_beat = now + heartbeat_interval_s
        frame = link.recv(min(next_beat - now, POLL_S))
        if frame is not None:
            reply = emulator.on_frame(*frame)
            if reply is not None:
                _send(link, emulator, status_id, reply)


def _send(link: FrameLink, emulator: BesEmulator, can_id: int, data: bytes) -> None:
    try:
        link.send(can_id, data)
    except OSError:  # e.g. ENOBUFS: the frame is lost, as on a real bus
        emulator.counters["send_errors"] += 1


class EmulatorThread:
    """An emulator served from a background thread of this process.

    For hosts without a CAN kernel (python-can ``virtual`` interface), the in-process
    tests and the benchmark.

    Args:
        emulator: The BES.
        link: Its own link to the bus.
        heartbeat_interval_s: Heartbeat period (s).

    """

    def __init__(self, emulator: BesEmulator, link: FrameLink,
                 heartbeat_interval_s: float) -> None:
        self.emulator = emulator
        self.link = link
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=serve, args=(link, emulator, heartbeat_interval_s, self._stop.is_set),
            name="bes-emulator", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop serving and close the link."""
        self._stop.set()
        self._thread.join()
        self.link.close()


if __name__ == "__main__":
    print("python -m runtime.emulator: error: moved; run python -m runtime emulator, or agcctl "
          "emulator (same options)", file=sys.stderr)
    sys.exit(2)
