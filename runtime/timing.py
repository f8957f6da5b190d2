"""Timing of the real-time loop: absolute tick deadlines and their statistics.

A paced session has a fixed origin t0 on the monotonic clock; tick j of the session is due
at t0 + j·period, whatever happened before (no drift: a late tick does not move the next
one). The loop records, per tick, how late it started (the start jitter), how long the
status frame took after the setpoint went out, and whether the tick finished after the
next one was due (a deadline miss).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

__all__ = ["TickTimes", "WAKE_GUARD_S", "wait_until"]

WAKE_GUARD_S = 0.002
"""The last part of a wait is a plain sleep rather than a receive with timeout (s): a
socket timeout is rounded up to whole milliseconds, a sleep is not."""


def wait_until(target: float, clock: Callable[[], float], sleep: Callable[[float], None],
               service: Callable[[float], None]) -> None:
    """Return at monotonic time ``target``, handling bus traffic until shortly before it.

    Args:
        target: Monotonic time to return at (s).
        clock: Monotonic clock (s).
        sleep: Sleep function (s).
        service: Called with a timeout (s); waits at most that long for one frame and
            handles it.

    """
    stop_servicing = target - WAKE_GUARD_S
    while (left := stop_servicing - clock()) > 0:
        service(left)
    remaining = target - clock()
    if remaining > 0:
        sleep(remaining)


class TickTimes:
    """Per-tick timing of one session, in preallocated arrays (memory stays flat).

    Args:
        capacity: Most ticks the session can run.

    """

    def __init__(self, capacity: int) -> None:
        self.late_s = np.full(capacity, np.nan)
        self.rtt_s = np.full(capacity, np.nan)
        self.count = 0
        self.misses = 0

    def record(self, late_s: float, rtt_s: float, missed: bool) -> None:
        """Record one tick.

        Args:
            late_s: Start time minus due time (s); NaN in lock-step (nothing is due).
            rtt_s: Setpoint sent to status received (s); NaN when no status came.
            missed: The tick ended after the next tick was due.

        """
        self.late_s[self.count] = late_s
        self.rtt_s[self.count] = rtt_s
        self.count += 1
        self.misses += missed

    def summary(self) -> dict[str, float]:
        """Median, p99 and max of lateness and round trip (ms), and the deadline misses."""
        out: dict[str, float] = {"ticks": self.count, "deadline_misses": self.misses}
        for name, values in (("late", self.late_s), ("rtt", self.rtt_s)):
            v = values[:self.count]
            v = v[~np.isnan(v)] * 1e3
            stats = (np.median(v), np.percentile(v, 99), v.max()) if v.size else (math.nan,) * 3
            out.update({f"{name}_median_ms": float(stats[0]), f"{name}_p99_ms": float(stats[1]),
                        f"{name}_max_ms": float(stats[2])})
        return out
