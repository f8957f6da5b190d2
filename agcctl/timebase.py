"""The time base: the 2-s step, seconds per hour and day, and days in ticks.

Every ACE series the commands read and the loop itself are sampled at :data:`STEP_S`; every
other module takes the step and the hour from here.
"""

from __future__ import annotations

from agcctl.errors import ConfigError

__all__ = ["SECONDS_PER_DAY", "SECONDS_PER_HOUR", "STEP_S", "check_day_ticks",
           "day_ticks"]

STEP_S = 2
"""Time step of every ACE series the commands read and of the loop (s): PJM's regulation
signals are sampled every 2 s, the data readers accept only this step and the synthetic
default is sampled at it (an ``int``, so that it also makes ``numpy.timedelta64`` steps)."""

SECONDS_PER_HOUR = 3600.0
"""Seconds of one hour."""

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


def check_day_ticks(name: str, days: float, dt_s: float) -> int:
    """:func:`day_ticks`, refused where it is not at least one tick.

    Args:
        name: What gave the days, for the message (``--days``, ``FILE: mpc.table_days =``).
        days: A number of days (finite).
        dt_s: Tick length Δ (s).

    Returns:
        The number of ticks (≥ 1).

    Raises:
        ConfigError: ``NAME DAYS: expected at least one tick of Δ s (… days)``.

    """
    ticks = day_ticks(days, dt_s)
    if ticks < 1:
        raise ConfigError(f"{name} {days!r}: expected at least one tick of {dt_s:g} s "
                          f"({dt_s / SECONDS_PER_DAY:.2g} days)")
    return ticks
