"""Days in ticks: the one conversion of a number of days to ticks of the loop."""

from __future__ import annotations

__all__ = ["SECONDS_PER_DAY", "day_ticks"]

SECONDS_PER_DAY = 86_400.0
"""Seconds of one day."""


def day_ticks(days: float, dt_s: float) -> int:
    """Ticks in ``days`` days at tick length ``dt_s``: ``round(days·86400/Δ)``.

    Args:
        days: A number of days (finite; the caller checks its range).
        dt_s: Tick length Δ (s).

    Returns:
        The number of ticks, rounded to the nearest integer.

    """
    return int(round(days * SECONDS_PER_DAY / dt_s))
