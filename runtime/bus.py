"""The CAN bus from configuration, and a lean frame link on top of it.

:func:`open_bus` builds a python-can ``Bus`` from the ``[can]`` section (``interface``,
``channel``); the runtime and the emulator open it without receive filters, so every frame
on the bus reaches them and a frame they do not handle is counted
(:func:`unhandled_counter`), not dropped unseen. :func:`frame_link` wraps it in the
two-call interface the runtime and the emulator use, ``send(can_id, data)`` and
``recv(timeout) -> (can_id, data) | None``:

* on SocketCAN it reads and writes ``struct can_frame`` on the bus's own raw socket (the
  socket python-can opened, bound and filtered), which skips python-can's ``Message``
  objects and its ``select`` per call (in the QEMU guest of the CAN tests every system
  call and every Python object counts: see docs/runtime.md);
* on any other interface (``virtual`` in the in-process tests and benchmarks) it goes
  through python-can's ``Message`` API.

Nothing received ends the process: an error, remote or extended-id frame is reported as
:data:`NOT_A_DATA_FRAME`, and a datagram that python-can cannot unpack (``udp_multicast``
raises ``CanOperationError: could not unpack received message``) or a frame the socket
returns cut short as :data:`UNDECODABLE`, for the caller to count.
"""

from __future__ import annotations

import math
import select
import socket
import struct
from collections.abc import Collection, Sequence
from typing import Protocol

from agcctl.errors import AgcctlError

__all__ = ["FrameLink", "MessageLink", "NOT_A_DATA_FRAME", "SFF_MASK", "SocketcanLink",
           "UNDECODABLE", "UNHANDLED_COUNTERS", "frame_link", "open_bus", "open_link",
           "unhandled_counter"]

SFF_MASK = 0x7FF
"""Mask of an 11-bit (standard) CAN id."""

NOT_A_DATA_FRAME = -1
"""Id that :meth:`FrameLink.recv` reports for extended-id, remote and error frames."""

UNDECODABLE = -2
"""Id that :meth:`FrameLink.recv` reports for something received that is not a CAN frame."""

UNHANDLED_COUNTERS = ("ignored", "own_ids", "not_data", "undecodable")
"""Counters of received frames a program does not handle (:func:`unhandled_counter`)."""

_CAN_FRAME = struct.Struct("=IB3x8s")  # struct can_frame (linux/can.h)
_FLAGS = 0xE0000000  # CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_ERR_FLAG


class FrameLink(Protocol):
    """Send and receive classic CAN data frames with 11-bit ids."""

    def send(self, can_id: int, data: bytes) -> None:
        """Send one frame."""

    def recv(self, timeout: float) -> tuple[int, bytes] | None:
        """Next received frame as ``(can_id, data)``, or None after ``timeout`` seconds."""

    def close(self) -> None:
        """Release the bus."""


def unhandled_counter(can_id: int, sent_ids: Collection[int]) -> str:
    """The counter of a received frame that its receiver does not handle.

    Args:
        can_id: The id :meth:`FrameLink.recv` reported.
        sent_ids: The ids the receiver sends itself.

    Returns:
        ``not_data`` (error, remote or extended-id frame), ``undecodable`` (no CAN frame),
        ``own_ids`` (an id the receiver sends: on ``udp_multicast`` every node hears its
        own frames; elsewhere another node sends it) or ``ignored`` (any other id).

    """
    if can_id == NOT_A_DATA_FRAME:
        return "not_data"
    if can_id == UNDECODABLE:
        return "undecodable"
    return "own_ids" if can_id in sent_ids else "ignored"


def open_bus(interface: str, channel: str, receive_ids: Sequence[int] | None = None):
    """Open a python-can bus (receiving every frame, or only standard frames of some ids).

    Args:
        interface: python-can interface name (``socketcan``, ``virtual``, ...).
        channel: Channel, e.g. ``vcan0``.
        receive_ids: 11-bit ids to receive (kernel or python-can filters); None: all.

    Returns:
        The ``can.BusABC`` instance.

    Raises:
        AgcctlError: If the bus cannot be opened (one line, with a hint for SocketCAN).

    """
    import can  # imported here: slow to import, and only the runtime needs it

    filters = None if receive_ids is None else [
        {"can_id": i, "can_mask": SFF_MASK, "extended": False} for i in receive_ids]
    try:
        return can.Bus(interface=interface, channel=channel, can_filters=filters)
    except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
        hint = ("; create it with 'agcctl vcan up' (root, and a kernel with vcan) or run in "
                "the QEMU guest (.ci/vcan-guest)" if interface == "socketcan" else "")
        raise AgcctlError(f"cannot open CAN bus {interface}:{channel}: "
                          f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
                          f"{hint}") from None


class SocketcanLink:
    """Frame link over the raw socket of a python-can ``SocketcanBus``.

    The socket is made non-blocking once; a receive first tries to read (the answer is
    often queued already) and only then waits in ``poll``, so a frame costs two system
    calls at most and a changing timeout costs none.

    Args:
        bus: An open ``can.interfaces.socketcan.SocketcanBus``.

    """

    def __init__(self, bus) -> None:
        self.bus = bus
        self._sock: socket.socket = bus.socket
        self._sock.setblocking(False)
        self._poll = select.poll()
        self._poll.register(self._sock, select.POLLIN)

    def send(self, can_id: int, data: bytes) -> None:
        """Send one frame (raises OSError, e.g. ENOBUFS, when the kernel drops it)."""
        self._sock.send(_CAN_FRAME.pack(can_id, len(data), data))

    def recv(self, timeout: float) -> tuple[int, bytes] | None:
        """Next frame within ``timeout`` seconds, or None (``poll`` rounds up to 1 ms)."""
        try:
            frame = self._sock.recv(_CAN_FRAME.size)
        except BlockingIOError:
            if timeout <= 0 or not self._poll.poll(math.ceil(timeout * 1e3)):
                return None
            try:
                frame = self._sock.recv(_CAN_FRAME.size)
            except BlockingIOError:
                return None
        if len(frame) != _CAN_FRAME.size:
            return UNDECODABLE, frame
        can_id, dlc, data = _CAN_FRAME.unpack(frame)
        return (NOT_A_DATA_FRAME if can_id & _FLAGS else can_id), data[:dlc]

    def close(self) -> None:
        """Shut the bus down."""
        self.bus.shutdown()


class MessageLink:
    """Frame link through python-can ``Message`` objects (any interface).

    Args:
        bus: An open python-can bus.

    """

    def __init__(self, bus) -> None:
        import can

        self.bus = bus
        self._message = can.Message
        self._undecodable = can.CanOperationError

    def send(self, can_id: int, data: bytes) -> None:
        """Send one frame."""
        self.bus.send(self._message(arbitration_id=can_id, data=data, is_extended_id=False))

    def recv(self, timeout: float) -> tuple[int, bytes] | None:
        """Next frame within ``timeout`` seconds, or None."""
        try:
            msg = self.bus.recv(timeout=max(timeout, 0.0))
        except self._undecodable:  # e.g. a datagram on udp_multicast that is no CAN frame
            return UNDECODABLE, b""
        if msg is None:
            return None
        if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            return NOT_A_DATA_FRAME, bytes(msg.data)
        return msg.arbitration_id, bytes(msg.data)

    def close(self) -> None:
        """Shut the bus down."""
        self.bus.shutdown()


def frame_link(bus) -> SocketcanLink | MessageLink:
    """Wrap an open bus: the raw-socket link on SocketCAN, the ``Message`` link otherwise.

    Args:
        bus: An open python-can bus.

    Returns:
        The frame link.

    """
    if type(bus).__name__ == "SocketcanBus" and isinstance(getattr(bus, "socket", None),
                                                           socket.socket):
        return SocketcanLink(bus)
    return MessageLink(bus)


def open_link(interface: str, channel: str, receive_ids: Sequence[int] | None = None
              ) -> SocketcanLink | MessageLink:
    """:func:`open_bus` then :func:`frame_link`.

    Args:
        interface: python-can interface name.
        channel: Channel name.
        receive_ids: 11-bit ids to receive; None: every frame.

    Returns:
        The frame link.

    """
    return frame_link(open_bus(interface, channel, receive_ids))
