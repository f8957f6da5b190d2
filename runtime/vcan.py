"""``agcctl vcan up``: create and raise a virtual SocketCAN interface where the kernel has one."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path

from agcctl.errors import AgcctlError

__all__ = ["ARPHRD_CAN", "is_can_interface", "kernel_has_vcan", "vcan_up"]

ARPHRD_CAN = 280
"""Link type of CAN interfaces in ``/sys/class/net/<name>/type``."""


def is_can_interface(channel: str) -> bool:
    """True if network interface ``channel`` exists and is a CAN interface."""
    try:
        return int((Path("/sys/class/net") / channel / "type").read_text()) == ARPHRD_CAN
    except (OSError, ValueError):
        return False


def kernel_has_vcan() -> bool:
    """True if the running kernel has the vcan driver loaded, built in, or as a module file."""
    if Path("/sys/module/vcan").exists():
        return True
    modules = Path("/lib/modules") / platform.release()
    try:
        if "vcan.ko" in (modules / "modules.builtin").read_text():
            return True
    except OSError:
        pass
    return any(modules.glob("kernel/drivers/net/can/vcan.ko*"))


def _ip(*args: str) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(["ip", *args], capture_output=True, text=True, check=False)
    except FileNotFoundError:
        raise AgcctlError("the ip command (iproute2) is not installed") from None


def vcan_up(channel: str = "vcan0") -> str:
    """Create the vcan interface ``channel`` if needed and set it up.

    Args:
        channel: Interface name.

    Returns:
        A one-line report of what was done.

    Raises:
        AgcctlError: If the kernel has no vcan, the caller is not root, or ``ip`` fails
            (one line, saying which).

    """
    no_vcan = (f"this kernel ({platform.release()}) has no vcan support; run the CAN tests "
               "in the QEMU guest (.ci/vcan-guest, docs/vcan-qemu.md) or use --interface "
               "virtual with --local-emulator")
    created = False
    if not is_can_interface(channel):
        if os.geteuid() != 0:
            raise AgcctlError(f"cannot create {channel}: "
                              + (no_vcan if not kernel_has_vcan() else
                                 "needs root (sudo agcctl vcan up)"))
        add = _ip("link", "add", "dev", channel, "type", "vcan")
        if add.returncode != 0:
            why = add.stderr.strip().splitlines()[0] if add.stderr.strip() else "failed"
            raise AgcctlError(f"cannot create {channel} (ip: {why}): "
                              + (no_vcan if not kernel_has_vcan() else "see ip's message"))
        created = True
    if os.geteuid() != 0 and not created:
        up = _ip("link", "show", "up", "dev", channel)
        if channel in up.stdout:
            return f"{channel} is up"
        raise AgcctlError(f"{channel} exists but is down; setting it up needs root "
                          "(sudo agcctl vcan up)")
    up = _ip("link", "set", "up", "dev", channel)
    if up.returncode != 0:
        raise AgcctlError(f"cannot set {channel} up (ip: {up.stderr.strip()})")
    return f"{channel} created and up" if created else f"{channel} is up"
