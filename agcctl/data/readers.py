"""Readers for PJM regulation signals (RegA, RegD) and uncorrected ACE, with validation.

Accepted inputs (see ``docs/data-formats.md``):

* canonical long CSV (optionally gzip-compressed) or parquet: a ``timestamp`` column plus one
  or more of ``rega``, ``regd`` (p.u., in [-1, 1]) and ``ace_mw`` (MW, |ACE| at most
  :data:`ACE_LIMIT_MW`);
* PJM's wide monthly layout as CSV: a first column of times of day ``H:MM:SS`` and one column
  per date (``8/1/2017`` or ``2017-08-01``), or one column per signal (``RegDTest``);
* PJM workbooks (``.xlsx``) with sheets ``Traditional`` (RegA) and ``Dynamic`` (RegD) in the
  wide layout.

Times must be whole seconds within :data:`FIRST_TIME` ... :data:`LAST_TIME`. Every problem raises
:class:`agcctl.errors.DataError` with a one-line message naming the file, the row (1-based line
number of the file; data row for parquet) and the problem. Repairs are
opt-in through :class:`RepairOptions`; each repair that fires adds a line to
:attr:`SignalData.report`. All checks are vectorized with numpy.
"""

from __future__ import annotations

import datetime as dt
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from agcctl.atomic import atomic_path
from agcctl.errors import DataError
from agcctl.series import ACE_LIMIT_MW
from agcctl.timebase import SECONDS_PER_DAY, SECONDS_PER_HOUR, STEP_S

__all__ = ["FIRST_TIME", "LAST_TIME", "SIGNALS", "RepairOptions",
           "SignalData", "canonical_format", "read_signals", "segment_starts",
           "write_canonical"]

SIGNALS = ("rega", "regd", "ace_mw")
"""Canonical signal columns, in canonical order."""

FIRST_TIME = pd.Timestamp.min.ceil("D").as_unit("s")
"""Earliest accepted time, 1677-09-22 00:00:00: the first midnight datetime64[ns] holds (the
day of every sample must be one, see :meth:`SignalData.days`)."""

LAST_TIME = pd.Timestamp.max.floor("s").as_unit("s")
"""Latest accepted time, 2262-04-11 23:47:16: the last whole second datetime64[ns] holds."""

UNDATED_DAY = dt.date(1970, 1, 1)
"""Day on which times of an undated wide file (e.g. a 40-minute test signal) are placed."""

_NS = 1_000_000_000
_STEP = STEP_S * _NS
_HOUR = int(SECONDS_PER_HOUR) * _NS
_DAY = int(SECONDS_PER_DAY) * _NS
_DST_BEFORE = 3 * _HOUR  # DST changes happen on the local clock before 03:00
_MAX_SPAN = np.iinfo(np.int64).max  # ns, about 292 years: longest exact int64 difference
_CLIP_TOLERANCE = 1.05
_PER_UNIT = ("rega", "regd")
_DST_MODES = ("error", "drop-repeat")
_SHEETS = {"traditional": "rega", "dynamic": "regd"}
_SIGNAL_WORD = re.compile(r"(?<![a-z])(rega|regd|traditional|dynamic)(?:test)?(?![a-z])", re.I)
_TIME_OF_DAY = r"(?:\d+ days?,? )?\d{1,2}:\d{2}:\d{2}(?:\.\d+)?"
_EXCEL_TIME = r"1899-12-3[01] \d{2}:\d{2}:\d{2}(?:\.\d+)?"
_EXCEL_EPOCH = pd.Timestamp("1899-12-30")
_SECOND_TOLERANCE = 1e-3  # a time of day this close to a whole second is that second (Excel)
_DATE_HEADER = re.compile(r"\d{1,2}/\d{1,2}/\d{4}|\d{4}-\d{1,2}-\d{1,2}")
_DATE_FORMS = "M/D/YYYY or YYYY-MM-DD"
_MAGIC = {b"PAR1": "parquet", b"PK\x03\x04": "xlsx", b"\x1f\x8b": "gzip"}
_SUFFIX_KIND = {".parquet": "parquet", ".pq": "parquet", ".xlsx": "xlsx", ".xlsm": "xlsx"}


@dataclass(frozen=True)
class RepairOptions:
    """Opt-in repairs; all are off by default, so every defect is a :class:`DataError`.

    Attributes:
        sort: Sort rows whose timestamps are out of order (stable sort).
        drop_duplicates: Keep the first of rows with the same timestamp.
        fill_gaps_max_s: Linearly interpolate gaps whose span (time between the samples on
            either side, as in "gap of 6 s") is at most this many seconds; 0 turns it off.
        fill_nan: Linearly interpolate runs of NaN whose span (between the valid samples on
            either side) is at most ``fill_gaps_max_s`` seconds, or at least isolated NaNs.
        clip: Clip RegA/RegD values within ±1.05 to [-1, 1] (beyond ±1.05 stays an error).
        dst: ``"error"`` (default) or ``"drop-repeat"``: drop the repeated clock hour of the
            DST fall-back (samples between 00:00 and 03:00 that are not later than an earlier
            sample; the first pass is kept) and accept the spring-forward skipped hour as a
            break between segments.
    """

    sort: bool = False
    drop_duplicates: bool = False
    fill_gaps_max_s: float = 0
    fill_nan: bool = False
    clip: bool = False
    dst: str = "error"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.fill_gaps_max_s) and self.fill_gaps_max_s >= 0):
            raise ValueError(f"fill_gaps_max_s must be a finite number >= 0, got "
                             f"{self.fill_gaps_max_s}")
        if self.dst not in _DST_MODES:
            raise ValueError(f"dst must be one of {_DST_MODES}, got {self.dst!r}")


@dataclass
class SignalData:
    """A validated 2-s signal set.

    Attributes:
        frame: Float64 columns among ``rega``, ``regd``, ``ace_mw`` on a sorted, unique
            ``DatetimeIndex`` named ``timestamp`` (naive local clock time, as PJM publishes).
        source: The file the data was read from.
        report: Validation and repair notes, one line each.
    """

    frame: pd.DataFrame
    source: str
    report: list[str] = field(default_factory=list)

    def segments(self) -> list[pd.DataFrame]:
        """Split the frame into contiguous pieces with an exact 2-s step.

        Returns:
            The pieces in time order (one piece when the data has no breaks).
        """
        bounds = np.r_[0, segment_starts(self.frame.index), len(self.frame)]
        return [self.frame.iloc[a:b] for a, b in zip(bounds[:-1], bounds[1:]) if b > a]

    def days(self) -> list[dt.date]:
        """Return the calendar days that have at least one sample, in order."""
        return [d.date() for d in self.frame.index.normalize().unique()]


def segment_starts(index: pd.DatetimeIndex) -> np.ndarray:
    """Positions where a new contiguous piece starts (the step is not exactly 2 s).

    Args:
        index: Timestamps in time order.

    Returns:
        Positions > 0, ascending; empty when the series is one contiguous piece.
    """
    t = index.to_numpy()
    return np.flatnonzero(np.diff(t) != np.timedelta64(STEP_S, "s")) + 1


@dataclass
class _Table:
    """Samples of one file (or sheet) in file order, before validation."""

    context: str  # "file.csv" or "book.xlsx: sheet 'Dynamic'", starts every message
    label: str  # "" or "sheet 'Dynamic': ", starts every report note
    times: np.ndarray  # datetime64 of any unit, naive local clock (_validate checks the range)
    values: dict[str, np.ndarray]  # signal -> float64
    rows: np.ndarray  # 1-based row of each sample in the file
    headers: dict[str, str]  # signal -> its column header (long and undated wide files)
    day_codes: np.ndarray | None = None  # dated wide files: day column of each sample
    day_names: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def error(self, pos: int, problem: str, signal: str | None = None) -> DataError:
        """Build the error for sample ``pos`` (index into the arrays)."""
        if self.day_codes is not None:
            column = self.day_names[self.day_codes[pos]]
        else:
            column = self.headers.get(signal) if signal else None
        return _error(self.context, problem, row=int(self.rows[pos]), column=column)


def read_signals(
    path: str | os.PathLike[str],
    *,
    repair: RepairOptions | None = None,
    signal: str | None = None,
    date: dt.date | str | None = None,
    allow_day_gaps: bool = True,
) -> SignalData:
    """Read and validate a regulation-signal file, detecting its format from its content.

    Args:
        path: Long CSV (``.csv``/``.csv.gz``), parquet, PJM wide CSV or PJM ``.xlsx`` workbook.
        repair: Opt-in repairs; ``None`` means none (every defect is an error).
        signal: ``"rega"`` or ``"regd"``: the signal of a wide CSV whose headers do not say
            it (date columns). Without it the file name is tried (``Traditional``/``RegA``,
            ``Dynamic``/``RegD``), else it is an error. Ignored for long files.
        date: Day on which the times of an undated wide file are placed (default 1970-01-01).
        allow_day_gaps: Accept a gap whose two sides lie on different calendar days as a
            break between segments (e.g. non-consecutive days); if False every gap is an error.

    Returns:
        The validated data; see :meth:`SignalData.segments` for contiguous pieces.

    Raises:
        DataError: The file is missing, unreadable or fails validation.
    """
    if signal not in (None, *_PER_UNIT):
        raise ValueError(f"signal must be 'rega' or 'regd', got {signal!r}")
    path = Path(path)
    name = str(path)
    repair = repair or RepairOptions()
    day = pd.Timestamp(date or UNDATED_DAY).date()
    kind = _sniff(path)
    if kind == "xlsx":
        tables = _workbook_tables(path, day)
    elif kind == "parquet":
        tables = [_long_table(_read_parquet(path), name, first_row=1)]
    else:
        df = _read_csv(path, gzip=kind == "gzip")
        if "timestamp" in (str(c).strip().lower() for c in df.columns):
            tables = [_long_table(df, name, first_row=2)]
        elif _first_is_time_of_day(df):
            if signal:
                fallback = (signal, "signal= argument")
            else:
                found = _signal_from_name(path.name)
                fallback = (found, "file name") if found else None
            tables = [_wide_table(df, name, "", fallback, day)]
        else:
            raise DataError(
                f"{name}: unknown layout: expected a 'timestamp' column (long format) or a "
                "first column of times of day H:MM:SS (PJM wide format)"
            )
    frames, report = [], []
    for table in tables:
        frame, notes = _validate(table, repair, allow_day_gaps)
        frames.append(frame)
        report += table.notes + notes
    return SignalData(_combine(frames, tables, name), name, report)


def canonical_format(path: str | os.PathLike[str]) -> str:
    """The format :func:`write_canonical` writes to ``path``: ``"parquet"`` or ``"csv"``.

    Commands call it before their work, so that a bad ``--out`` fails first.

    Args:
        path: ``.parquet``/``.pq`` for parquet, ``.csv`` or ``.csv.gz`` for CSV.

    Raises:
        DataError: The extension names no supported format.
    """
    path = Path(path)
    if path.suffix.lower() in (".parquet", ".pq"):
        return "parquet"
    if "".join(s.lower() for s in path.suffixes[-2:]).endswith((".csv", ".csv.gz")):
        return "csv"
    raise DataError(f"{path}: unsupported output format (use .parquet, .csv or .csv.gz)")


def write_canonical(data: SignalData, path: str | os.PathLike[str]) -> Path:
    """Write ``data.frame`` in the canonical long format, atomically.

    The file is written through :func:`agcctl.atomic.atomic_path`, so readers never see a
    partial file.

    Args:
        data: The data to write.
        path: ``.parquet``/``.pq`` for parquet, ``.csv`` or ``.csv.gz`` for CSV.

    Returns:
        The path written.

    Raises:
        DataError: The extension names no supported format (:func:`canonical_format`).
    """
    path = Path(path)
    kind = canonical_format(path)
    table = data.frame.rename_axis("timestamp").reset_index()
    with atomic_path(path) as tmp:
        if kind == "parquet":
            table.to_parquet(tmp, index=False)
        else:
            table.to_csv(
                tmp,
                index=False,
                date_format="%Y-%m-%d %H:%M:%S",
                compression="gzip" if path.suffix.lower() == ".gz" else None,
            )
    return path


# --------------------------------------------------------------------------- file reading


def _error(context: str, problem: str, row: int | None = None, column: str | None = None):
    """Return a one-line DataError: ``context: row R, column 'C': problem``."""
    parts = [f"row {row}"] if row is not None else []
    parts += [f"column '{column}'"] if column else []
    where = ", ".join(parts)
    text = f"{context}: {where}: {problem}" if where else f"{context}: {problem}"
    return DataError(" ".join(text.split()))


def _show(value: object) -> str:
    """Short repr of a cell value for messages; a numpy scalar shows as its value (``0.0``)."""
    text = repr(value.item() if isinstance(value, np.generic) else value)
    return text if len(text) <= 40 else text[:37] + "..."


def _sniff(path: Path) -> str:
    """Return "csv", "gzip", "parquet" or "xlsx" from the first bytes of the file."""
    if not path.exists():
        raise DataError(f"{path}: file not found")
    if path.is_dir():
        raise DataError(f"{path}: is a directory, not a data file")
    try:
        with path.open("rb") as f:
            head = f.read(4)
    except OSError as e:  # e.g. permission denied
        raise DataError(f"{path}: cannot read: {e.strerror or e}") from None
    if not head:
        raise DataError(f"{path}: file is empty")
    kind = next((k for magic, k in _MAGIC.items() if head.startswith(magic)), "csv")
    expected = _SUFFIX_KIND.get(path.suffix.lower())
    if expected and expected != kind:
        raise DataError(f"{path}: not a valid {path.suffix} file (content looks like {kind})")
    return kind


def _read_csv(path: Path, gzip: bool) -> pd.DataFrame:
    """Read a CSV keeping blank lines, so that row i is line i + 2 of the file.

    pandas renames a repeated column name (``ace_mw`` becomes ``ace_mw.1``), so the header
    line is read once more as written and checked for duplicates; and it silently takes the
    first fields of rows longer than the header (a trailing comma) as the index, which is an
    error here.
    """
    options = {"compression": "gzip" if gzip else None, "skip_blank_lines": False,
               "encoding": "utf-8-sig"}
    try:
        df = pd.read_csv(path, **options)
        header = pd.read_csv(path, header=None, nrows=1, dtype=str, **options).iloc[0]
    except pd.errors.EmptyDataError:
        raise DataError(f"{path}: file is empty") from None
    except (ValueError, OSError, EOFError) as e:  # ParserError and UnicodeDecodeError too
        raise _error(str(path), f"cannot read as CSV: {e}") from e
    if not isinstance(df.index, pd.RangeIndex):
        n = len(df.columns)
        raise _error(str(path), f"{n + df.index.nlevels} fields, but the header line names {n} "
                     "columns (a trailing comma?)", row=2)
    _check_unique_names(list(header), str(path))
    return _trim(df, str(path))


def _read_parquet(path: Path) -> pd.DataFrame:
    """Read a parquet file, turning a ``timestamp`` index back into a column."""
    import pyarrow.parquet as pq  # pandas' parquet engine; loaded only for parquet files

    try:
        _check_unique_names(pq.read_schema(path).names, str(path))
        df = pd.read_parquet(path)
    except DataError:
        raise
    except Exception as e:  # pyarrow raises several unrelated types
        raise _error(str(path), f"cannot read parquet: {e}") from e
    if "timestamp" not in df.columns and df.index.name == "timestamp":
        df = df.reset_index()
    return _trim(df, str(path))


def _check_unique_names(names: list[object], context: str) -> None:
    """Raise when two non-blank column names are equal, ignoring case and surrounding blanks."""
    seen: dict[str, str] = {}
    for name in names:
        key = "" if pd.isna(name) else str(name).strip().lower()
        if key in seen:
            raise _error(context, "duplicate column names (case-insensitive): "
                         f"'{seen[key]}' and '{name}'")
        if key:
            seen[key] = str(name)


def _trim(df: pd.DataFrame, context: str) -> pd.DataFrame:
    """Drop trailing empty rows and empty unnamed columns; an empty result is an error."""
    filled = df.notna().to_numpy()
    unnamed = [c is None or str(c).startswith("Unnamed:") for c in df.columns]
    df = df.loc[:, ~(np.asarray(unnamed, dtype=bool) & ~filled.any(axis=0))]
    last = np.flatnonzero(filled.any(axis=1))
    if last.size == 0:
        raise DataError(f"{context}: no data rows")
    return df.iloc[: last[-1] + 1]


def _workbook_tables(path: Path, day: dt.date) -> list[_Table]:
    """One wide table per ``Traditional``/``Dynamic`` sheet of a PJM workbook."""
    try:
        with pd.ExcelFile(path, engine="openpyxl") as book:
            sheets = {
                s: _SHEETS[s.strip().lower()]
                for s in book.sheet_names
                if s.strip().lower() in _SHEETS
            }
            if not sheets:
                found = ", ".join(f"'{s}'" for s in book.sheet_names)
                raise DataError(
                    f"{path}: no sheet named 'Traditional' (RegA) or 'Dynamic' (RegD); "
                    f"sheets found: {found}"
                )
            frames = pd.read_excel(book, sheet_name=list(sheets), header=0)
    except DataError:
        raise
    except Exception as e:  # openpyxl/zipfile raise several unrelated types
        raise _error(str(path), f"cannot read workbook: {e}") from e
    return [
        _wide_table(
            _trim(df, f"{path}: sheet '{s}'"),
            f"{path}: sheet '{s}'",
            f"sheet '{s}': ",
            (sheets[s], "sheet name"),
            day,
        )
        for s, df in frames.items()
    ]


def _signal_from_name(text: str) -> str | None:
    """``"rega"``/``"regd"`` if ``text`` names exactly one of them (RegA, Traditional, ...)."""
    found = {
        "regd" if word.lower() in ("regd", "dynamic") else "rega"
        for word in _SIGNAL_WORD.findall(text)
    }
    return found.pop() if len(found) == 1 else None


def _to_float(col: pd.Series, context: str, rows: np.ndarray, column: str) -> np.ndarray:
    """Float64 values of a column; text or True/False cells are an error naming row and column."""
    if pd.api.types.is_numeric_dtype(col) and not pd.api.types.is_bool_dtype(col):
        return col.to_numpy(dtype=np.float64, na_value=np.nan)
    num = pd.to_numeric(col.astype("string"), errors="coerce")  # as text, True is no number
    bad = (num.isna() & col.notna()).to_numpy()
    if bad.any():
        k = int(bad.argmax())
        raise _error(context, f"not a number: {_show(col.iloc[k])}", int(rows[k]), column)
    return num.to_numpy(dtype=np.float64, na_value=np.nan)


def _long_table(df: pd.DataFrame, context: str, first_row: int) -> _Table:
    """Table of a long file: ``timestamp`` plus signal columns (names case-insensitive)."""
    names = {str(c).strip().lower(): str(c) for c in df.columns}  # unique: _read_csv/_parquet
    signals = [s for s in SIGNALS if s in names]
    found = ", ".join(f"'{c}'" for c in df.columns)
    if "timestamp" not in names:  # a parquet file's time column under another name
        raise _error(context, "no 'timestamp' column: the time column must be called "
                     f"timestamp; found {found}")
    if not signals:
        raise _error(context, f"no signal column: expected rega, regd or ace_mw; found {found}")
    rows = np.arange(len(df)) + first_row
    table = _Table(
        context,
        "",
        _parse_timestamps(df[names["timestamp"]], context, rows),
        {s: _to_float(df[names[s]], context, rows, names[s]) for s in signals},
        rows,
        {s: names[s] for s in signals},
    )
    ignored = [c for key, c in names.items() if key not in ("timestamp", *signals)]
    if ignored:
        table.notes.append(f"ignored columns: {', '.join(ignored)}")
    return table


def _parse_timestamps(col: pd.Series, context: str, rows: np.ndarray) -> np.ndarray:
    """Datetime64 (of the parsed unit) of ISO 8601 timestamps; a UTC offset is dropped."""
    if pd.api.types.is_datetime64_any_dtype(col):
        ts = col
    else:
        text = col.astype(str) if pd.api.types.is_numeric_dtype(col) else col  # no epochs
        try:
            ts = pd.to_datetime(text, format="ISO8601", errors="coerce")
        except (ValueError, TypeError) as e:  # e.g. mixed UTC offsets
            raise _error(context, f"cannot parse timestamps: {e}", column="timestamp") from e
    if isinstance(ts.dtype, pd.DatetimeTZDtype):
        ts = ts.dt.tz_localize(None)
    bad = ts.isna().to_numpy()
    if bad.any():
        k = int(bad.argmax())
        raw = col.iloc[k]
        problem = "missing timestamp" if pd.isna(raw) else f"cannot parse timestamp {_show(raw)}"
        raise _error(context, problem, int(rows[k]))
    return ts.to_numpy()


def _first_is_time_of_day(df: pd.DataFrame) -> bool:
    """Whether the first non-empty cell of the first column is a time of day ``H:MM:SS``."""
    first = df.iloc[:, 0].dropna()
    return not first.empty and re.fullmatch(_TIME_OF_DAY, str(first.iloc[0]).strip()) is not None


def _time_of_day(col: pd.Series, context: str, rows: np.ndarray) -> np.ndarray:
    """Int64 seconds after midnight (0..86400) of a wide file's time column.

    Accepts ``H:MM:SS`` text or Excel cells (times, timedeltas, day fractions, 1899-12-30/31
    datetimes for 24:00) on whole seconds (within :data:`_SECOND_TOLERANCE`).
    """
    text = col.astype(str).str.strip()
    is_text = text.str.fullmatch(_TIME_OF_DAY, na=False)
    secs = pd.to_timedelta(text.where(is_text), errors="coerce").dt.total_seconds().to_numpy()
    secs = np.where(np.isnan(secs), pd.to_numeric(col, errors="coerce").to_numpy() * 86400, secs)
    excel = (text.str.fullmatch(_EXCEL_TIME, na=False) & ~is_text).to_numpy()
    if excel.any():
        secs[excel] = (pd.to_datetime(text[excel]) - _EXCEL_EPOCH).dt.total_seconds().to_numpy()
    bad = ~(np.isfinite(secs) & (secs >= 0) & (secs <= 86400))
    secs = np.where(bad, 0.0, secs)  # the bad cells are reported below
    off = np.abs(secs - np.rint(secs)) > _SECOND_TOLERANCE
    if (bad | off).any():
        k = int((bad | off).argmax())
        raw = col.iloc[k]
        if pd.isna(raw):
            problem = "missing time of day"
        elif bad[k]:
            problem = (f"cannot read time of day {_show(raw)} (expected H:MM:SS within "
                       "0:00:00-24:00:00)")
        else:
            problem = (f"time of day {_show(raw)} has a fraction of a second (expected whole "
                       "seconds)")
        raise _error(context, problem, int(rows[k]))
    return np.rint(secs).astype(np.int64)


def _header_date(header: object, context: str) -> dt.date | None:
    """The date a wide column header names (``8/1/2017``, ``2017-08-01``, Excel date), if any.

    Raises:
        DataError: The header has the form of a date but is none (``2/30/2017``, ``13/1/2017``).
    """
    if isinstance(header, dt.datetime):
        return header.date()
    if isinstance(header, dt.date):
        return header
    text = str(header).strip()
    if not _DATE_HEADER.fullmatch(text):
        return None
    try:
        return dt.datetime.strptime(text, "%m/%d/%Y" if "/" in text else "%Y-%m-%d").date()
    except ValueError:
        raise _error(context, f"header is not a valid date (expected {_DATE_FORMS})",
                     column=text) from None


def _wide_table(
    df: pd.DataFrame,
    context: str,
    label: str,
    fallback: tuple[str, str] | None,
    day: dt.date,
) -> _Table:
    """Table of a PJM wide layout: a time-of-day column, then date or signal columns.

    Args:
        df: The sheet; first column times of day.
        context: Message prefix (file, sheet).
        label: Report-note prefix.
        fallback: (signal, where it came from) of date columns when the top-left cell names none.
        day: Day for undated files.
    """
    n = len(df)
    rows = np.arange(n) + 2
    secs = _time_of_day(df.iloc[:, 0], context, rows)
    columns = list(df.columns[1:])
    if not columns:
        raise _error(context, "no data columns after the time column")
    values = {c: _to_float(df[c], context, rows, str(c)) for c in columns}
    for c, v in values.items():  # one check per column, not per row
        filled = np.flatnonzero(~np.isnan(v))
        length = int(filled[-1]) + 1 if filled.size else 0
        if length != n:
            raise _error(
                context,
                f"{length:,} rows of values, expected {n:,} as in the time column "
                f"(first missing at row {length + 2})",
                column=str(c),
            )
    notes: list[str] = []
    keep = n
    if n > 1 and secs[-1] in (0, 86400) and secs[-2] > 0:  # the final midnight row
        keep = n - 1
        notes.append(
            f"{label}dropped the final midnight row {df.iloc[-1, 0]} (row {n + 1}) of "
            f"{len(columns)} column(s): it is the next day's 00:00:00"
        )
    clock, rows = secs[:keep].astype("timedelta64[s]"), rows[:keep]
    values = {c: v[:keep] for c, v in values.items()}

    dates = {c: _header_date(c, context) for c in columns}
    dated = sorted((c for c in columns if dates[c] is not None), key=dates.__getitem__)
    if dated:
        undated = [c for c in columns if dates[c] is None]
        if undated:
            raise _error(
                context, "header is not a date, but other columns are dates", column=str(undated[0])
            )
        for a, b in zip(dated, dated[1:]):
            if dates[a] == dates[b]:
                raise _error(context, f"columns '{a}' and '{b}' are the same date")
        sig = _signal_from_name(str(df.columns[0]))
        if not sig:
            if not fallback:
                raise _error(
                    context,
                    "cannot tell whether the date columns are RegA or RegD; "
                    "pass signal='rega' or signal='regd'",
                )
            sig = fallback[0]
            notes.append(f"{label}date columns read as {sig} (from the {fallback[1]})")
        return _Table(
            context,
            label,
            np.concatenate([np.datetime64(dates[c], "s") + clock for c in dated]),
            {sig: np.concatenate([values[c] for c in dated])},
            np.tile(rows, len(dated)),
            {},
            np.repeat(np.arange(len(dated)), keep),
            [str(c) for c in dated],
            notes,
        )

    signals: dict[str, str] = {}
    for c in columns:
        sig = _signal_from_name(str(c))
        if sig is None:
            raise _error(context, f"header is neither a date ({_DATE_FORMS}) nor a signal name "
                         "(RegA/RegD)", column=str(c))
        if sig in signals:
            raise _error(context, f"second {sig} column (first is '{signals[sig]}')", column=str(c))
        signals[sig] = c
    notes.append(f"{label}no dates in the file: times placed on {day}")
    return _Table(
        context,
        label,
        np.datetime64(day, "s") + clock,
        {s: values[c] for s, c in signals.items()},
        rows,
        {s: str(c) for s, c in signals.items()},
        notes=notes,
    )


# --------------------------------------------------------------------------- validation


def _stamp(t_ns: int) -> str:
    """Format an int64 ns timestamp as ``YYYY-MM-DD HH:MM:SS``."""
    return str(pd.Timestamp(int(t_ns)))


def _seconds(delta_ns: int) -> str:
    """Format a duration in ns as seconds without trailing zeros."""
    return f"{delta_ns / _NS:g}"


def _times_ns(t: _Table) -> np.ndarray:
    """Int64 ns of a table's times, checked.

    Each must be a whole second within FIRST_TIME ... LAST_TIME, and all lie within about
    292 years of each other, so that every difference of two is exact in int64 ns.
    """
    times = t.times
    out = (times < FIRST_TIME.to_datetime64()) | (times > LAST_TIME.to_datetime64())
    bad = out | (times != times.astype("datetime64[s]"))
    if bad.any():
        k = int(bad.argmax())
        stamp = pd.Timestamp(times[k])
        if out[k]:
            problem = (f"timestamp {stamp} outside the supported range {FIRST_TIME} to "
                       f"{LAST_TIME} (pandas' datetime64[ns])")
        else:
            problem = f"timestamp {stamp} has a fraction of a second (expected whole seconds)"
        raise t.error(k, problem)
    ns = times.astype("datetime64[ns]").view(np.int64)
    lo, hi = int(ns.argmin()), int(ns.argmax())
    if int(ns[hi]) - int(ns[lo]) > _MAX_SPAN:
        raise t.error(hi, f"timestamp {_stamp(ns[hi])} is more than 292 years after "
                      f"{_stamp(ns[lo])} (row {t.rows[lo]}): a file's times must lie within "
                      "292 years of each other")
    return ns


def _validate(t: _Table, repair: RepairOptions, allow_day_gaps: bool):
    """Check (and repair where asked) a table; return (frame, report notes)."""
    notes: list[str] = []
    ts = _times_ns(t)
    pos, vals = np.arange(len(ts)), dict(t.values)

    def take(index: np.ndarray) -> None:
        nonlocal ts, pos
        ts, pos = ts[index], pos[index]
        for s in vals:
            vals[s] = vals[s][index]

    if repair.dst == "drop-repeat" and ts.size:
        repeat = np.r_[False, ts[1:] <= np.maximum.accumulate(ts)[:-1]] & (ts % _DAY < _DST_BEFORE)
        if repeat.any():
            take(~repeat)
            notes.append(
                f"{t.label}dropped {int(repeat.sum())} repeated samples "
                "(DST fall-back hour, first pass kept)"
            )

    d = np.diff(ts)
    back = np.flatnonzero(d < 0)
    if back.size:
        if not repair.sort:
            i = int(back[0])
            raise t.error(pos[i + 1], _unsorted_problem(ts[i], ts[i + 1]))
        take(np.argsort(ts, kind="stable"))
        notes.append(f"{t.label}sorted rows ({back.size} out of order)")
        d = np.diff(ts)

    dup = np.flatnonzero(d == 0)
    if dup.size:
        if not repair.drop_duplicates:
            i = int(dup[0])
            raise t.error(pos[i + 1], _duplicate_problem(ts[dup + 1], int(t.rows[pos[i]])))
        take(np.r_[True, d != 0])
        notes.append(f"{t.label}dropped {dup.size} rows with duplicate timestamps (kept first)")
        d = np.diff(ts)

    fill_at = _check_steps(t, ts, pos, d, repair, allow_day_gaps, notes)
    for s, v in vals.items():
        vals[s] = _check_values(t, s, ts, pos, v, repair, notes)
    if fill_at.size:
        ts, vals = _fill_gaps(ts, vals, fill_at)
        notes.append(f"{t.label}filled {fill_at.size} gap(s) by linear interpolation")

    index = pd.DatetimeIndex(ts.view("datetime64[ns]"), name="timestamp")
    breaks = int(np.count_nonzero(np.diff(ts) != _STEP))
    if breaks:
        notes.append(f"{t.label}{breaks + 1} contiguous segments (see SignalData.segments())")
    frame = pd.DataFrame({s: vals[s] for s in SIGNALS if s in vals}, index=index)
    return frame, notes


def _unsorted_problem(before: int, after: int) -> str:
    """Message for a backward step; mentions DST when the clock goes back one hour."""
    text = f"timestamp {_stamp(after)} is earlier than the previous {_stamp(before)} (unsorted)"
    if before - after == _HOUR - _STEP and after % _DAY < _DST_BEFORE:
        return (
            f"{text}: the clock goes back 1 hour, which looks like the DST fall-back "
            "repeated hour; RepairOptions(dst='drop-repeat') drops the repeat"
        )
    return f"{text}; RepairOptions(sort=True) sorts"


def _duplicate_problem(dups: np.ndarray, first_row: int) -> str:
    """Message for duplicate timestamps; mentions DST when a whole hour is repeated."""
    first = int(dups[0])
    same_day = dups[dups // _DAY == first // _DAY]
    text = f"duplicate timestamp {_stamp(first)} (also at row {first_row})"
    if (
        same_day.size == _HOUR // _STEP
        and same_day[-1] - first == _HOUR - _STEP
        and first % _DAY < _DST_BEFORE
    ):
        return (
            f"{text}: one whole hour is repeated, which looks like the DST fall-back; "
            "RepairOptions(dst='drop-repeat') or drop_duplicates=True keeps the first"
        )
    return f"{text}; RepairOptions(drop_duplicates=True) keeps the first"


def _check_steps(t, ts, pos, d, repair, allow_day_gaps, notes) -> np.ndarray:
    """Check that steps are 2 s; return the indices (into ``d``) of gaps to fill."""
    odd = np.flatnonzero(d != _STEP)
    if not odd.size:
        return odd
    step = d[odd]
    gap = (step > _STEP) & (step % _STEP == 0)
    fill = gap & (step <= repair.fill_gaps_max_s * _NS)
    day_break = gap & ~fill & allow_day_gaps & (ts[odd] // _DAY != ts[odd + 1] // _DAY)
    dst_gap = gap & (step == _HOUR + _STEP) & (ts[odd] % _DAY < _DST_BEFORE)
    accept_dst = dst_gap & ~fill & ~day_break & (repair.dst == "drop-repeat")
    bad = ~(fill | day_break | accept_dst)
    if bad.any():
        k = int(bad.argmax())
        i, s = int(odd[k]), int(step[k])
        after = _stamp(ts[i])
        if not gap[k]:
            typical = int(np.median(d))
            hint = f"; the typical step is {_seconds(typical)} s" if typical != _STEP else ""
            problem = f"step is {_seconds(s)} s, expected {STEP_S} s (after {after}){hint}"
        else:
            problem = f"gap of {_seconds(s)} s after {after} (expected {STEP_S} s step)"
            if dst_gap[k]:
                problem += (
                    ": the clock skips 1 hour, which looks like the DST spring-forward; "
                    "RepairOptions(dst='drop-repeat') accepts it as a segment break"
                )
        raise t.error(pos[i + 1], problem)
    if accept_dst.any():
        notes.append(
            f"{t.label}accepted {int(accept_dst.sum())} DST spring-forward gap(s) as segment breaks"
        )
    return odd[fill]


def _check_values(t, s, ts, pos, v, repair, notes) -> np.ndarray:
    """Check a signal for NaN and range, repairing when asked; return the (new) values."""
    bad = ~np.isfinite(v)
    if bad.any() and repair.fill_nan:
        max_span = max(repair.fill_gaps_max_s * _NS, 2 * _STEP)
        idx = np.arange(v.size)
        prev = np.maximum.accumulate(np.where(bad, -1, idx))
        nxt = np.minimum.accumulate(np.where(bad, v.size, idx)[::-1])[::-1]
        ok = bad & (prev >= 0) & (nxt < v.size)
        span = ts[np.minimum(nxt, v.size - 1)] - ts[np.maximum(prev, 0)]
        ok &= span <= max_span
        if ok.any():
            v = v.copy()
            rel = (ts - ts[0]).astype(np.float64)
            v[ok] = np.interp(rel[ok], rel[~bad], v[~bad])
            bad &= ~ok
            notes.append(f"{t.label}{s}: interpolated {int(ok.sum())} NaN value(s)")
    if bad.any():
        k = int(bad.argmax())
        raise t.error(pos[k], f"missing or non-finite value ({v[k]})", signal=s)
    if s not in _PER_UNIT:
        out = np.abs(v) > ACE_LIMIT_MW
        if out.any():
            k = int(out.argmax())
            limit = f"{ACE_LIMIT_MW:g}".replace("e+0", "e")
            raise t.error(pos[k], f"value {v[k]:g} outside ±{limit} MW, the physical range "
                          "of uncorrected ACE", signal=s)
        return v
    limit = _CLIP_TOLERANCE if repair.clip else 1.0
    out = np.abs(v) > limit
    if out.any():
        k = int(out.argmax())
        if abs(v[k]) > _CLIP_TOLERANCE:
            hint = f"beyond the ±{_CLIP_TOLERANCE} clip tolerance"
        else:
            hint = "RepairOptions(clip=True) clips it"
        raise t.error(pos[k], f"value {v[k]:g} outside [-1, 1] ({hint})", signal=s)
    outside = np.abs(v) > 1
    if outside.any():
        notes.append(f"{t.label}{s}: clipped {int(outside.sum())} value(s) to [-1, 1]")
        v = np.clip(v, -1.0, 1.0)
    return v


def _fill_gaps(ts: np.ndarray, vals: dict[str, np.ndarray], at: np.ndarray):
    """Insert 2-s samples into the gaps after indices ``at``, linearly interpolated."""
    count = (ts[at + 1] - ts[at]) // _STEP - 1
    k = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    new = np.repeat(ts[at], count) + (k + 1) * _STEP
    rel, new_rel = (ts - ts[0]).astype(np.float64), (new - ts[0]).astype(np.float64)
    order = np.argsort(np.r_[ts, new], kind="stable")
    out = {s: np.r_[v, np.interp(new_rel, rel, v)][order] for s, v in vals.items()}
    return np.r_[ts, new][order], out


def _combine(frames: list[pd.DataFrame], tables: list[_Table], name: str) -> pd.DataFrame:
    """Join the frames of several sheets, which must cover the same timestamps."""
    first = frames[0]
    for frame, table in zip(frames[1:], tables[1:]):
        if not frame.index.equals(first.index):
            raise _error(
                name,
                f"{tables[0].label}{len(first):,} samples, {first.index[0]} to "
                f"{first.index[-1]}; {table.label}{len(frame):,} samples, {frame.index[0]} to "
                f"{frame.index[-1]}: sheets must cover the same timestamps",
            )
    frame = pd.concat(frames, axis=1) if len(frames) > 1 else first
    return frame[[s for s in SIGNALS if s in frame.columns]]
