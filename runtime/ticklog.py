"""The replay's per-tick log: a CSV file written a line per tick and resumable after a crash.

Each line is one complete tick, written with a single ``write`` and flushed to the kernel
before the next tick starts, so a process killed at any moment (even SIGKILL) leaves every
finished tick in the file and at most one partial last line. Floats are written with
``repr``, which reads back to the same bits, and each line holds the loop state after its
tick (plant and controller), so :func:`open_log` with ``resume=True`` restarts exactly
where the last complete line ends.

Beside it, ``events.jsonl`` gets one JSON line per fault, recovery and rejected frame.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agcctl.errors import AgcctlError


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
    fields = line[:-1].split(",")
    if len(fields) != len(columns):
        return None
    row: dict[str, Any] = {}
    try:
        for name, text in zip(columns, fields):
            row[name] = int(text) if name == "tick" else (
                text if name in TEXT_COLUMNS else float(text))
    except ValueError:
        return None
    return row


TEXT_COLUMNS = frozenset({"mode", "status"})
"""Columns of the tick log that hold words rather than numbers."""


def open_log(path: Path, columns: Sequence[str], resume: bool
             ) -> tuple[TickLog, dict[str, Any] | None]:
    """Create a tick log, or reopen one to continue it.

    Args:
        path: The CSV file.
        columns: Its column names.
        resume: Continue an existing file: keep its complete lines, drop a partial last
            line, and append after them.

    Returns:
        ``(log, last_row)``; ``last_row`` is the last complete tick (None for a new log or
        one without any).

    Raises:
        AgcctlError: If ``resume`` and the file is missing or has other columns, or if not
            ``resume`` and the file exists.

    """
    header = ",".join(columns) + "\n"
    if not resume:
        if path.exists():
            raise AgcctlError(f"{path}: a replay log is already there; continue it with "
                              "--resume or choose another --out")
        path.parent.mkdir(parents=True, exist_ok=True)
        handle = path.open("x", encoding="utf-8")
        handle.write(header)
        handle.flush()
        return TickLog(path, columns, handle), None
    if not path.is_file():
        raise AgcctlError(f"{path}: no replay log to resume")
    with path.open("r", encoding="utf-8", newline="") as f:
        first = f.readline()
        if first != header:
            raise AgcctlError(f"{path}: columns {first.strip()!r} differ from this replay's; "
                              "resume with the same controller")
        keep, last = f.tell(), None
        for line in iter(f.readline, ""):
            row = parse_row(columns, line)
            if row is None:
                break
            if last is not None and row["tick"] != last["tick"] + 1:
                raise AgcctlError(f"{path}: tick {row['tick']} follows tick {last['tick']}")
            keep, last = f.tell(), row
    with path.open("r+b") as raw:  # drop a partial last line (a crash mid-write)
        raw.truncate(keep)
        raw.flush()
        os.fsync(raw.fileno())
    return TickLog(path, columns, path.open("a", encoding="utf-8")), last


class EventLog:
    """JSON-lines file of faults, recoveries and rejected frames, flushed per event.

    Args:
        path: The file (appended to).

    """

    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = path.open("a", encoding="utf-8")

    def write(self, **event: Any) -> None:
        """Append one event."""
        self._file.write(json.dumps(event) + "\n")
        self._file.flush()

    def close(self) -> None:
        """Close the file."""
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
