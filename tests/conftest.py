import numpy as np
import pytest
from scipy.signal import lfilter

from agcctl.config import Config


@pytest.fixture
def cfg() -> Config:
    return Config()


def synthetic_w(n: int, seed: int = 0, scale: float = 250.0) -> np.ndarray:
    """Small ACE-like test signal: a slow and a fast AR(1) component plus a step event."""
    rng = np.random.default_rng(seed)
    fast = lfilter([0.2], [1, -0.96], rng.standard_normal(n))
    slow = lfilter([0.01], [1, -0.999], rng.standard_normal(n))
    w = scale * (fast / max(fast.std(), 1e-9) * 0.4 + slow / max(slow.std(), 1e-9))
    w[n // 3: n // 2] += scale
    return w
