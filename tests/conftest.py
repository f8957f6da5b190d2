from pathlib import Path

import numpy as np
import pytest

from agcctl.config import Config

ARPHRD_CAN = 280


def vcan_present(channel: str = "vcan0") -> bool:
    """True when the kernel has a CAN interface named ``channel`` (e.g. a vcan)."""
    try:
        return int((Path("/sys/class/net") / channel / "type").read_text()) == ARPHRD_CAN
    except (OSError, ValueError):
        return False


_DESELECTED_VCAN: list[str] = []


def pytest_collection_modifyitems(config, items):
    """Without vcan0 here, vcan tests run in the QEMU guest (tests/test_vcan_in_guest.py)."""
    if vcan_present() or config.getoption("-m"):
        return
    keep, drop = [], []
    for item in items:
        (drop if item.get_closest_marker("vcan") else keep).append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep
        _DESELECTED_VCAN.extend(item.nodeid for item in drop)


def pytest_terminal_summary(terminalreporter):
    if _DESELECTED_VCAN:
        terminalreporter.write_line(
            f"NOTE: no vcan0 on this host: {len(_DESELECTED_VCAN)} vcan tests were taken out "
            "of this process and run inside the QEMU guest by "
            "tests/test_vcan_in_guest.py (see docs/vcan-qemu.md)", yellow=True, bold=True)


@pytest.fixture
def cfg() -> Config:
    return Config()


def synthetic_w(n: int, seed: int = 0, scale: float = 250.0) -> np.ndarray:
    """Small ACE-like test signal: a slow and a fast AR(1) component plus a step event."""
    from scipy.signal import lfilter  # imported here: slow to import inside the vcan guest

    rng = np.random.default_rng(seed)
    fast = lfilter([0.2], [1, -0.96], rng.standard_normal(n))
    slow = lfilter([0.01], [1, -0.999], rng.standard_normal(n))
    w = scale * (fast / max(fast.std(), 1e-9) * 0.4 + slow / max(slow.std(), 1e-9))
    w[n // 3: n // 2] += scale
    return w
