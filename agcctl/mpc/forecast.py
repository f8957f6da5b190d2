"""What a hindsight MPC knows of the future: the uncorrected ACE series, exactly."""

from __future__ import annotations

import numpy as np

from agcctl.errors import DataError
from agcctl.series import finite_series

__all__ = ["HindsightForecast"]


class HindsightForecast:
    """The whole uncorrected-ACE series, read ahead of the tick that the loop is at.

    Tick k of the loop is ``w[k]``; a plan made at tick k reads ``w[k+1 … k+N]``.

    Args:
        w: Uncorrected ACE per tick (MW), one-dimensional and finite.

    Raises:
        DataError: If ``w`` is not one-dimensional or holds a NaN or infinity.
    """

    def __init__(self, w: np.ndarray) -> None:
        w = np.array(finite_series(w, "MPC forecast: uncorrected ACE"))
        w.setflags(write=False)
        self.w = w

    def __len__(self) -> int:
        return self.w.shape[0]

    def window(self, tick: int, horizon: int) -> np.ndarray:
        """Return ``w[tick+1 … tick+horizon]``.

        Raises:
            DataError: If the series ends before ``tick + horizon``.
        """
        if tick < 0 or tick + horizon >= len(self):
            raise DataError(
                f"MPC forecast: a {horizon}-tick horizon at tick {tick} needs ACE up to tick "
                f"{tick + horizon}, but the series has ticks 0 … {len(self) - 1}")
        return self.w[tick + 1: tick + 1 + horizon]

    def at(self, tick: int) -> float:
        """Return ``w[tick]``."""
        return float(self.w[tick])
