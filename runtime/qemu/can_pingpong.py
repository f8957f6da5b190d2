"""CAN ping-pong round-trip benchmark between two processes on a SocketCAN channel.

The parent process sends frame ``0x100`` with a counter, a child process (started
with ``subprocess``, i.e. a fresh interpreter) answers each one with ``0x101``
carrying the same payload, and the parent waits for the answer before sending the
next frame. Prints round trips per second and RTT percentiles.

Usage (needs vcan0; e.g. inside the guest)::

    .ci/vcan-guest -- .venv/bin/python runtime/qemu/can_pingpong.py -n 1000
    .ci/vcan-guest -- .venv/bin/python runtime/qemu/can_pingpong.py -n 1000 --raw

``--raw`` uses the ``socket`` module directly instead of python-can, to separate
the library's per-frame overhead from the kernel/emulation cost.
"""

from __future__ import annotations

import argparse
import socket
import statistics
import struct
import subprocess
import sys
import time

__all__ = ["CAN_FRAME", "PING_ID", "PONG_ID", "PyCanBus", "RawBus", "SFF_MASK", "echo", "main",
           "open_bus", "ping"]

PING_ID = 0x100
PONG_ID = 0x101
CAN_FRAME = struct.Struct("=IB3x8s")  # struct can_frame
SFF_MASK = 0x7FF


class RawBus:
    """Minimal AF_CAN/CAN_RAW socket with a single-ID kernel filter."""

    def __init__(self, channel: str, rx_id: int) -> None:
        self.sock = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
        self.sock.setsockopt(
            socket.SOL_CAN_RAW, socket.CAN_RAW_FILTER, struct.pack("=II", rx_id, SFF_MASK)
        )
        self.sock.bind((channel,))

    def send(self, can_id: int, data: bytes) -> None:
        """Send one classic CAN frame."""
        self.sock.send(CAN_FRAME.pack(can_id, len(data), data.ljust(8, b"\0")))

    def recv(self, timeout: float) -> bytes | None:
        """Return the payload of the next frame, or None on timeout."""
        self.sock.settimeout(timeout)
        try:
            frame = self.sock.recv(CAN_FRAME.size)
        except TimeoutError:
            return None
        _, dlc, data = CAN_FRAME.unpack(frame)
        return data[:dlc]

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


class PyCanBus:
    """The same interface on top of python-can's socketcan backend."""

    def __init__(self, channel: str, rx_id: int) -> None:
        import can

        self._can = can
        self.bus = can.Bus(
            interface="socketcan",
            channel=channel,
            can_filters=[{"can_id": rx_id, "can_mask": SFF_MASK, "extended": False}],
        )

    def send(self, can_id: int, data: bytes) -> None:
        """Send one classic CAN frame."""
        self.bus.send(self._can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    def recv(self, timeout: float) -> bytes | None:
        """Return the payload of the next frame, or None on timeout."""
        msg = self.bus.recv(timeout=timeout)
        return None if msg is None else bytes(msg.data)

    def close(self) -> None:
        """Shut the bus down."""
        self.bus.shutdown()


def open_bus(raw: bool, channel: str, rx_id: int) -> RawBus | PyCanBus:
    """Open a bus that only receives ``rx_id``."""
    return RawBus(channel, rx_id) if raw else PyCanBus(channel, rx_id)


def echo(args: argparse.Namespace) -> int:
    """Child side: answer every ping with a pong carrying the same payload."""
    bus = open_bus(args.raw, args.channel, PING_ID)
    print("ready", flush=True)
    try:
        for _ in range(args.n + args.warmup):
            data = bus.recv(timeout=args.timeout)
            if data is None:
                print("echo: timed out waiting for ping", file=sys.stderr)
                return 1
            bus.send(PONG_ID, data)
    finally:
        bus.close()
    return 0


def ping(args: argparse.Namespace) -> int:
    """Parent side: start the echo child, time the round trips, print a summary."""
    bus = open_bus(args.raw, args.channel, PONG_ID)
    t_start = time.perf_counter()
    child = subprocess.Popen(
        [sys.executable, __file__, "--echo", *sys.argv[1:]],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        line = child.stdout.readline().strip() if child.stdout else ""
        if line != "ready":
            print(f"ping: echo process did not start (got {line!r})", file=sys.stderr)
            return 1
        t_ready = time.perf_counter()
        rtts = []
        for i in range(args.n + args.warmup):
            payload = struct.pack("<Q", i)
            t0 = time.perf_counter()
            bus.send(PING_ID, payload)
            data = bus.recv(timeout=args.timeout)
            t1 = time.perf_counter()
            if data != payload:
                print(f"ping: frame {i}: expected {payload.hex()}, got {data!r}", file=sys.stderr)
                return 1
            if i >= args.warmup:
                rtts.append(t1 - t0)
        total = sum(rtts)
        if child.wait(timeout=args.timeout) != 0:
            print("ping: echo process failed", file=sys.stderr)
            return 1
    finally:
        if child.poll() is None:
            child.kill()
        bus.close()
    q = statistics.quantiles(rtts, n=100)
    lib = "raw socket" if args.raw else "python-can"
    print(
        f"{lib} on {args.channel}: {len(rtts)} round trips in {total:.3f}s = "
        f"{len(rtts) / total:.0f} rt/s; RTT mean {1e3 * total / len(rtts):.3f} ms, "
        f"p50 {1e3 * q[49]:.3f} ms, p99 {1e3 * q[98]:.3f} ms, max {1e3 * max(rtts):.3f} ms; "
        f"echo process start {t_ready - t_start:.2f}s"
    )
    return 0


def main() -> int:
    """Command-line entry point."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("-n", type=int, default=1000, help="timed round trips (default 1000)")
    p.add_argument("--warmup", type=int, default=20, help="untimed round trips first")
    p.add_argument("--channel", default="vcan0")
    p.add_argument("--raw", action="store_true", help="use AF_CAN sockets directly")
    p.add_argument("--timeout", type=float, default=30.0, help="per-frame timeout, seconds")
    p.add_argument("--echo", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    return echo(args) if args.echo else ping(args)


if __name__ == "__main__":
    sys.exit(main())
