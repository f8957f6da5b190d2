"""Smoke test for a real SocketCAN ``vcan0``.

Run it where vcan0 exists: natively (``ip link add dev vcan0 type vcan``) or in the
QEMU guest::

    .ci/vcan-guest -- .venv/bin/python -m pytest -m vcan tests/test_vcan_smoke.py -q

Without vcan0 the tests FAIL on purpose (a skipped CAN test would hide a broken
CI setup).
"""

from __future__ import annotations

import os
from pathlib import Path

import can
import pytest

CHANNEL = "vcan0"
# Generous: Python is ~16x slower inside the TCG guest.
RECV_TIMEOUT_S = 10.0
ARPHRD_CAN = 280

pytestmark = pytest.mark.vcan


def _vcan_present(channel: str = CHANNEL) -> bool:
    dev = Path("/sys/class/net") / channel
    try:
        return int((dev / "type").read_text().strip()) == ARPHRD_CAN
    except (OSError, ValueError):
        return False


def _require_vcan() -> str:
    """Return the channel name, or FAIL the test (not skip) when vcan0 is missing."""
    if not _vcan_present():
        where = "inside the vcan guest" if os.environ.get("VCAN_GUEST") else "on this host"
        pytest.fail(
            f"no {CHANNEL} {where}: run this test through .ci/vcan-guest "
            "(.ci/vcan-guest -- .venv/bin/python -m pytest -m vcan "
            "tests/test_vcan_smoke.py) or create it with "
            "'ip link add dev vcan0 type vcan && ip link set up vcan0'",
            pytrace=False,
        )
    return CHANNEL


def _open(channel: str, **kwargs) -> can.BusABC:
    return can.Bus(interface="socketcan", channel=channel, **kwargs)


def test_frame_travels_between_two_sockets() -> None:
    vcan_channel = _require_vcan()
    with _open(vcan_channel) as tx, _open(vcan_channel) as rx:
        sent = can.Message(arbitration_id=0x123, data=b"\x01\x02\x03\x04", is_extended_id=False)
        tx.send(sent)
        got = rx.recv(timeout=RECV_TIMEOUT_S)
        assert got is not None, f"no frame received on {vcan_channel} within {RECV_TIMEOUT_S}s"
        assert got.arbitration_id == 0x123
        assert not got.is_extended_id
        assert bytes(got.data) == b"\x01\x02\x03\x04"
        assert got.channel == vcan_channel
        # The sender does not see its own frame unless it asks for it.
        assert tx.recv(timeout=0.2) is None


def test_extended_id_and_kernel_filter() -> None:
    vcan_channel = _require_vcan()
    filters = [{"can_id": 0x18FF50E5, "can_mask": 0x1FFFFFFF, "extended": True}]
    with _open(vcan_channel) as tx, _open(vcan_channel, can_filters=filters) as rx:
        tx.send(can.Message(arbitration_id=0x100, data=b"\xaa", is_extended_id=False))
        tx.send(can.Message(arbitration_id=0x18FF50E5, data=bytes(range(8)), is_extended_id=True))
        got = rx.recv(timeout=RECV_TIMEOUT_S)
        assert got is not None, "filtered frame not received"
        assert got.is_extended_id
        assert got.arbitration_id == 0x18FF50E5
        assert bytes(got.data) == bytes(range(8))
        assert rx.recv(timeout=0.2) is None, "kernel filter let the 0x100 frame through"
