"""Import of PJM regulation-signal files into one canonical record, with a validation report."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from agcctl.data.readers import RepairOptions, SignalData, read_signals
from agcctl.data.signal_stats import AT_LIMIT, hourly_mileage
from agcctl.errors import DataError
from agcctl.timebase import SECONDS_PER_HOUR, STEP_S

__all__ = ["describe", "import_signals"]

_PER_UNIT = ("rega", "regd")


def import_signals(paths: Sequence[str | Path], repair: RepairOptions | None = None,
                   signal: str | None = None) -> SignalData:
    """Read, validate and join several signal files (e.g. PJM's monthly files).

    Each file is read by :func:`agcctl.data.readers.read_signals`; the report lists every
    file's notes and repairs. Files of the same signal are stacked in time (overlapping
    timestamps are an error); different signals are joined and must cover the same
    timestamps.

    Args:
        paths: The files, in any order.
        repair: Opt-in repairs, applied to every file.
        signal: Signal of wide CSVs whose headers and names do not say it.

    Returns:
        The joined record; ``source`` names every file.

    Raises:
        DataError: A file fails validation, two files overlap, or the signals differ in
            their timestamps.

    """
    if not paths:
        raise DataError("no input files given")
    columns: dict[str, list[tuple[str, pd.Series]]] = {}
    report = []
    for path in paths:
        data = read_signals(path, repair=repair, signal=signal)
        report += [f"{path}: {note}" for note in data.report]
        report.append(f"{path}: {len(data.frame):,} samples of {', '.join(data.frame.columns)}, "
                      f"{data.frame.index[0]} to {data.frame.index[-1]}")
        for name in data.frame.columns:
            columns.setdefault(name, []).append((str(path), data.frame[name]))
    joined = {}
    for name, parts in columns.items():
        series = pd.concat([s for _, s in parts]).sort_index(kind="stable")
        repeated = series.index.duplicated()
        if repeated.any():
            when = series.index[repeated][0]
            files = [f for f, s in parts if when in s.index]
            raise DataError(f"{' and '.join(files)}: {name} at {when} appears in more than "
                            "one file (overlapping records)")
        joined[name] = series
    frame = pd.concat(joined, axis=1)
    holes = frame.isna().any(axis=1)
    if holes.any():
        when = frame.index[holes.to_numpy()][0]
        absent = [c for c in frame.columns if pd.isna(frame.loc[when, c])]
        raise DataError(f"{', '.join(str(p) for p in paths)}: {', '.join(absent)} has no "
                        f"sample at {when} where {', '.join(set(frame.columns) - set(absent))} "
                        "has one; import signals with different timestamps separately")
    frame = frame[[c for c in ("rega", "regd", "ace_mw") if c in frame.columns]]
    frame.index.name = "timestamp"
    return SignalData(frame, ", ".join(str(p) for p in paths), report)


def describe(data: SignalData) -> list[str]:
    """Summary lines of a record: span, days, segments, and per-signal statistics."""
    frame = data.frame
    segments = data.segments()
    lines = [f"samples   {len(frame):,} ({STEP_S}-s step), {frame.index[0]} to {frame.index[-1]}",
             f"days      {len(data.days())}: " + ", ".join(str(d) for d in data.days()[:10])
             + (" ..." if len(data.days()) > 10 else ""),
             f"segments  {len(segments)} contiguous"]
    ticks_per_hour = int(SECONDS_PER_HOUR) // STEP_S
    for name in frame.columns:
        x = frame[name].to_numpy()
        text = (f"{name:9s} min {x.min():.4g}  max {x.max():.4g}  mean {x.mean():.4g}  "
                f"std {x.std():.4g}")
        if name in _PER_UNIT:
            parts = [s[name].to_numpy() for s in segments if len(s) >= ticks_per_hour]
            mileage = hourly_mileage(parts, ticks_per_hour) if parts else np.array([np.nan])
            text += (f"  at +-1 {np.mean(np.abs(x) >= AT_LIMIT):.2%}  "
                     f"hourly mileage {np.mean(mileage):.3g}")
        lines.append(text)
    return lines
