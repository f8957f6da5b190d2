"""The replay's per-tick log: a CSV file written a line per tick and resumable after a crash.

Each line is one complete tick, written with a single ``write`` and flushed to the kernel
before the next tick starts, so a process killed at any moment (even SIGKILL) leaves every
finished tick in the file and at most one torn (unterminated) last line. Floats are
written with ``repr``, which reads back to the same bits, and each line holds the loop
state after its tick (plant, BES and controller), so a resume restarts exactly where the
last complete line ends.

:func:`scan_log` reads a log back for a resume and is strict: only a torn last line may be
dropped (that is all a crash can leave); any other line that does not parse, has a
non-finite value where the replay never writes one, or breaks the tick sequence is refused
with the file name and line number, because cutting the log there would re-run ticks that
a real BES has already executed.

Beside it, ``events.jsonl`` gets one JSON line per fault, recovery, rejected frame and log
repair; a number in an event that is not finite is written as ``null``, with the reason
under ``null_values`` (:func:`agcctl.json_text.json_text`).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agcctl.errors import AgcctlError
from agcctl.json_text import json_text

__all__ = ["EventLog", "FOLD_BURST", "INT_COLUMNS", "LogTail", "TEXT_COLUMNS", "TEXT_VALUES",
           "TickLog", "parse_row", "read_events", "scan_log"]

TEXT_VALUES = {"mode": frozenset({"regulate", "standby"}),
               "status": frozenset({"ok", "missing", "fault", "jump"})}
"""Columns of the tick log that hold words rather than numbers, and the words they take."""

TEXT_COLUMNS = frozenset(TEXT_VALUES)

INT_COLUMNS = frozenset({"tick", "session", "sequence"})
"""Columns of the tick log that hold integers (the tick and the setpoint's freshness)."""

FOLD_BURST = 20
"""Rate-limited events (:meth:`EventLog.write_folded`) written per key and second; the
rest are counted and written as one ``folded`` event."""


class TickLog:
    """Append-only CSV of ticks, flushed line by line.

    Args:
        path: The file.
        columns: Column names, in the order of :meth:`write`'s values.
        handle: The file, opened for appending text.

    """

    def __init__(self, path: Path, columns: Sequence[str], handle) -> None:
        self.path = path
        self.columns = tuple(columns)
        self._file = handle

    @classmethod
    def create(cls, path: Path, columns: Sequence[str]) -> TickLog:
        """Start a new log (replacing a file that holds no tick) with its header line.

        Args:
            path: The CSV file.
            columns: Its column names.

        Returns:
            The log, positioned after the header.

        """
        handle = path.open("w", encoding="utf-8")
        handle.write(",".join(columns) + "\n")
        handle.flush()
        return cls(path, columns, handle)

    @classmethod
    def resume(cls, path: Path, columns: Sequence[str], tail: LogTail | None) -> TickLog:
        """Continue a scanned log: drop its torn last line, if any, and append after the rest.

        Args:
            path: The CSV file.
            columns: Its column names.
            tail: What :func:`scan_log` found (None: there is no file yet).

        Returns:
            The log, positioned after its last complete line.

        """
        if tail is None or not tail.header:
            return cls.create(path, columns)
        if tail.torn_line is not None:
            with path.open("r+b") as raw:
                raw.truncate(tail.keep)
                raw.flush()
                os.fsync(raw.fileno())
        return cls(path, columns, path.open("a", encoding="utf-8"))

    def write(self, values: Sequence[Any]) -> None:
        """Append one tick and flush it (floats as ``repr``, so they read back exactly)."""
        self._file.write(",".join(map(str, values)) + "\n")
        self._file.flush()

    def close(self) -> None:
        """Close the file."""
        self._file.close()


def parse_row(columns: Sequence[str], line: str) -> dict[str, Any] | None:
    """Parse one log line; None if it is not a complete row.

    Args:
        columns: The log's column names.
        line: One line of the file, with its newline.

    Returns:
        The row by column: ``tick`` as int, text columns as str, the rest as float.

    """
    if not line.endswith("\n"):
        return None
    try:
        return _parse(columns, line, frozenset(columns))
    except ValueError:
        return None


def _parse(columns: Sequence[str], line: str, nan_ok: Collection[str]) -> dict[str, Any]:
    """The row of a complete line; ValueError saying what is wrong with it."""
    fields = line[:-1].split(",")
    if len(fields) != len(columns):
        raise ValueError(f"{len(fields)} fields, expected {len(columns)}")
    row: dict[str, Any] = {}
    for name, text in zip(columns, fields):
        if name in INT_COLUMNS:
            try:
                row[name] = int(text)
            except ValueError:
                raise ValueError(f"{name} = {text!r} is not an integer") from None
        elif name in TEXT_VALUES:
            if text not in TEXT_VALUES[name]:
                raise ValueError(f"{name} = {text!r}: expected one of "
                                 + ", ".join(sorted(TEXT_VALUES[name])))
            row[name] = text
        else:
            try:
                value = float(text)
            except ValueError:
                raise ValueError(f"{name} = {text!r} is not a number") from None
            if not math.isfinite(value) and name not in nan_ok:
                raise ValueError(f"{name} = {text} is not finite")
            row[name] = value
    return row


@dataclass(frozen=True)
class LogTail:
    """What :func:`scan_log` found in an existing tick log."""

    header: bool
    """The file starts with this replay's complete header line."""
    rows: int
    """Complete tick lines."""
    last: dict[str, Any] | None
    """The last complete tick (None if there is none)."""
    last_line: int
    """Line number of the last complete tick (1 = the header)."""
    keep: int
    """Bytes up to the end of the last complete line (where a resume appends)."""
    torn_line: int | None
    """Line number of a torn last line (no newline: a crash mid-write), which a resume drops."""
    torn_bytes: int
    """Length of that torn line."""


def scan_log(path: Path, columns: Sequence[str], *, nan_ok: Collection[str] = (),
             on_row: Callable[[dict[str, Any]], None] | None = None) -> LogTail | None:
    """Read and check a tick log before continuing it; change nothing.

    Args:
        path: The CSV file.
        columns: This replay's column names.
        nan_ok: Float columns that may hold ``nan`` or ``inf`` (all others must be finite).
        on_row: Called with every complete row, in order.

    Returns:
        The scan (``header`` false for an empty file or a torn header line: a log that
        was being created), or None if there is no file.

    Raises:
        AgcctlError: On other columns, or on any line other than a torn last line that is
            not a tick of this replay (bad field, non-finite value, tick out of sequence);
            the message names the file and the line.

    """
    header = ",".join(columns) + "\n"
    try:
        f = path.open("r", encoding="utf-8", newline="")
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise AgcctlError(f"{path}: cannot read the replay log: {exc.strerror}") from None
    with f:
        try:
            first = f.readline()
            if first != header:
                if not first.endswith("\n") and header.startswith(first):  # being created
                    return LogTail(False, 0, None, 1, 0, None, 0)
                raise AgcctlError(f"{path}: columns {first.strip()[:200]!r} differ from this "
                                  "replay's; resume with the same controller")
            keep, last, number, last_line = f.tell(), None, 1, 1
            for line in iter(f.readline, ""):
                number += 1
                if not line.endswith("\n"):  # the last line, cut short by a crash
                    return LogTail(True, number - 2, last, last_line, keep, number,
                                   len(line.encode("utf-8")))
                try:
                    row = _parse(columns, line, nan_ok)
                except ValueError as exc:
                    raise _corrupt(path, number, str(exc)) from None
                expected = 0 if last is None else last["tick"] + 1
                if row["tick"] != expected:
                    raise _corrupt(path, number, f"tick {row['tick']}, expected {expected}")
                if on_row is not None:
                    on_row(row)
                keep, last, last_line = f.tell(), row, number
        except UnicodeDecodeError as exc:
            raise _corrupt(path, number + 1, f"not UTF-8 text ({exc.reason})") from None
    return LogTail(True, number - 1, last, last_line, keep, None, 0)


def _corrupt(path: Path, line: int, problem: str) -> AgcctlError:
    return AgcctlError(f"{path}: line {line}: {problem}; refusing to resume: only a torn last "
                       "line may be dropped (cutting the log here would re-run ticks the BES "
                       "already executed)")


class EventLog:
    """JSON-lines file of faults, recoveries, rejected frames and repairs, flushed per event.

    Events that a flood on the bus can cause (rejected frames) go through
    :meth:`write_folded`: at most ``burst`` of one kind per second are written, the rest
    are counted and written as one ``folded`` event (``counts`` by kind, ``from``/``to``
    on the monotonic clock), so the file stays bounded however long the flood.

    Args:
        path: The file.
        truncate: Start it empty (a replay starting from tick 0) instead of appending.
        burst: Events of one kind written per second by :meth:`write_folded`.

    """

    def __init__(self, path: Path, truncate: bool = False, burst: int = FOLD_BURST) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = path.open("w" if truncate else "a", encoding="utf-8")
        self._burst = burst
        self._window = -math.inf
        self._written: dict[str, int] = {}
        self._folded: dict[str, int] = {}
        self._last_folded = -math.inf

    def write(self, **event: Any) -> None:
        """Append one event (as one line of valid JSON)."""
        self._file.write(json_text(event, indent=None))
        self._file.flush()

    def write_folded(self, now: float, **event: Any) -> None:
        """Append one event, or count it if ``burst`` of its kind came this second.

        Args:
            now: Monotonic time (s).
            **event: The event; its kind is ``event:frame:reason`` (those present).

        """
        if now - self._window >= 1.0:
            self._flush_folded()
            self._window = now
            self._written.clear()
        kind = ":".join(str(event[k]) for k in ("event", "frame", "reason") if k in event)
        if self._written.get(kind, 0) < self._burst:
            self._written[kind] = self._written.get(kind, 0) + 1
            self.write(**event)
        else:
            self._folded[kind] = self._folded.get(kind, 0) + 1
            self._last_folded = now

    def _flush_folded(self) -> None:
        if self._folded:
            self.write(event="folded", counts=dict(self._folded), **{
                "from": self._window, "to": self._last_folded})
            self._folded.clear()

    def close(self) -> None:
        """Write what was folded and close the file."""
        self._flush_folded()
        self._file.close()


def read_events(path: Path) -> list[dict[str, Any]]:
    """Read every event of an event log (an empty list if there is none).

    Args:
        path: The ``events.jsonl`` file.

    Returns:
        The events in order.

    """
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()
            if line.strip()]
