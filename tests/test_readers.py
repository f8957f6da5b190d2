"""Tests of agcctl.data.readers: synthetic defects, repairs, real PJM files, writing."""

from __future__ import annotations

import datetime as dt
import re
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from tests_support import real_pjm_dir

from agcctl.data import RepairOptions, SignalData, read_signals, write_canonical
from agcctl.errors import DataError

T0 = pd.Timestamp("2016-03-01")
DAY_ROWS = 43_200


def real(name: str) -> Path:
    """Path of a real PJM file (tests marked ``real_data``; see tests/conftest.py)."""
    return real_pjm_dir() / name


def stamps(n: int, start: pd.Timestamp = T0, step: float = 2) -> list[pd.Timestamp]:
    return list(start + pd.to_timedelta(np.arange(n) * step, unit="s"))


def wave(n: int) -> np.ndarray:
    return 0.9 * np.sin(np.arange(n) / 50.0)


def write_long(path: Path, times, values, column: str = "regd") -> Path:
    """Long CSV: line 1 header, sample i on line i + 2."""
    lines = [f"timestamp,{column}"]
    lines += [f"{t:%Y-%m-%d %H:%M:%S}," + str(v) for t, v in zip(times, values)]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_wide(path: Path, times: list[str], columns: dict[str, list], corner: str = "") -> Path:
    """Wide CSV: a time-of-day column, then one column per header (shorter = empty cells)."""
    lines = [",".join([corner, *columns])]
    for i, t in enumerate(times):
        cells = [str(v[i]) if i < len(v) else "" for v in columns.values()]
        lines.append(",".join([t, *cells]))
    path.write_text("\n".join(lines) + "\n")
    return path


def day_times(start_s: int = 0, end_s: int = 86400) -> list[str]:
    """``H:MM:SS`` from start to end inclusive; 86400 is written ``0:00:00`` as PJM does."""
    out = []
    for s in range(start_s, end_s + 1, 2):
        s %= 86400
        out.append(f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}")
    return out


def raises(path: Path, *fragments: str, **kwargs) -> str:
    """Assert read_signals(path) raises a one-line DataError naming the file and fragments."""
    with pytest.raises(DataError) as info:
        read_signals(path, **kwargs)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, message
    return message


# --------------------------------------------------------------------------- defects


def test_not_found(tmp_path):
    raises(tmp_path / "missing.csv", "file not found")


def test_empty_file(tmp_path):
    path = tmp_path / "empty.csv"
    path.write_text("")
    raises(path, "file is empty")


def test_header_only(tmp_path):
    path = tmp_path / "header.csv"
    path.write_text("timestamp,regd\n")
    raises(path, "no data rows")


def test_gap_message_names_file_row_and_gap(tmp_path):
    times = stamps(2000)
    del times[1234:1236]  # 00:41:08 and 00:41:10
    path = write_long(tmp_path / "data.csv", times, wave(2000))
    message = raises(path)
    assert message == (
        f"{path}: row 1236: gap of 6 s after 2016-03-01 00:41:06 (expected 2 s step)"
    )


def test_nan(tmp_path):
    values = list(wave(50))
    values[10] = "nan"
    raises(write_long(tmp_path / "nan.csv", stamps(50), values), "row 12", "column 'regd'", "nan")


def test_empty_cell_is_nan(tmp_path):
    values = list(wave(50))
    values[20] = ""
    raises(write_long(tmp_path / "blank.csv", stamps(50), values), "row 22", "column 'regd'")


def test_one_second_step(tmp_path):
    path = write_long(tmp_path / "fast.csv", stamps(100, step=1), wave(100))
    raises(path, "row 3", "step is 1 s, expected 2 s", "typical step is 1 s")


def test_text_in_numeric_column(tmp_path):
    values = list(wave(50))
    values[5] = "abc"
    path = write_long(tmp_path / "text.csv", stamps(50), values)
    raises(path, "row 7, column 'regd': not a number: 'abc'")


def test_unparseable_timestamp(tmp_path):
    path = write_long(tmp_path / "ts.csv", stamps(20), wave(20))
    lines = path.read_text().splitlines()
    lines[4] = "2016-13-45 00:00:00,0.1"  # sample 3
    path.write_text("\n".join(lines) + "\n")
    raises(path, "row 5: cannot parse timestamp '2016-13-45 00:00:00'")


def test_duplicate(tmp_path):
    times = stamps(50)
    times[21] = times[20]
    raises(write_long(tmp_path / "dup.csv", times, wave(50)), "row 23", "duplicate", "row 22")


def test_unsorted(tmp_path):
    times = stamps(50)
    times[30], times[31] = times[31], times[30]
    raises(write_long(tmp_path / "unsorted.csv", times, wave(50)), "row 33", "unsorted")


def test_out_of_range_within_tolerance(tmp_path):
    values = list(wave(50))
    values[7] = 1.02
    path = write_long(tmp_path / "range.csv", stamps(50), values)
    raises(path, "row 9, column 'regd': value 1.02 outside [-1, 1]", "clip=True")


def test_out_of_range_beyond_tolerance_even_with_clip(tmp_path):
    values = list(wave(50))
    values[7] = -1.2
    path = write_long(tmp_path / "range.csv", stamps(50), values)
    raises(path, "row 9", "-1.2 outside", "tolerance", repair=RepairOptions(clip=True))


def test_ace_has_no_range_check(tmp_path):
    path = write_long(tmp_path / "ace.csv", stamps(50), 150 * wave(50), column="ace_mw")
    data = read_signals(path)
    assert list(data.frame.columns) == ["ace_mw"]
    assert data.frame["ace_mw"].abs().max() > 100


def test_no_signal_column(tmp_path):
    path = write_long(tmp_path / "other.csv", stamps(5), wave(5), column="power")
    raises(path, "no signal column", "'power'")


def test_unknown_layout(tmp_path):
    path = tmp_path / "junk.csv"
    path.write_text("a,b\nx,1\n")
    raises(path, "unknown layout")


def test_wrong_content_for_extension(tmp_path):
    path = tmp_path / "fake.parquet"
    path.write_text("timestamp,regd\n")
    raises(path, "not a valid .parquet file")


def test_wide_day_column_with_43199_rows(tmp_path):
    times = day_times()  # 43,201 rows: 0:00:00 .. 23:59:58, 0:00:00
    full = list(np.round(wave(DAY_ROWS + 1), 6))
    path = write_wide(tmp_path / "wide.csv", times, {"8/1/2017": full, "8/2/2017": full[:43_199]})
    raises(path, "column '8/2/2017'", "43,199 rows", "expected 43,201", signal="rega")


def test_wide_nan_names_row_and_column(tmp_path):
    values = list(np.round(wave(101), 6))
    values[40] = "nan"
    path = write_wide(tmp_path / "wide.csv", day_times(0, 200), {"8/1/2017": values})
    raises(path, "row 42, column '8/1/2017'", signal="regd")


def test_wide_text_names_row_and_column(tmp_path):
    values = list(np.round(wave(101), 6))
    values[3] = "x1"
    path = write_wide(tmp_path / "wide.csv", day_times(0, 200), {"2017-08-01": values})
    raises(path, "row 5, column '2017-08-01': not a number: 'x1'", signal="regd")


def test_wide_bad_time_of_day(tmp_path):
    times = day_times(0, 20)
    times[4] = "noon"
    path = write_wide(tmp_path / "wide.csv", times, {"8/1/2017": [0.0] * 11})
    raises(path, "row 6", "cannot read time of day 'noon'", signal="rega")


def test_wide_gap_in_time_column(tmp_path):
    times = day_times(0, 40)
    del times[5]
    path = write_wide(tmp_path / "wide.csv", times, {"8/1/2017": [0.0] * 20})
    raises(path, "row 7, column '8/1/2017': gap of 4 s after 2017-08-01 00:00:08", signal="rega")


def test_wide_signal_unknown_is_error(tmp_path):
    path = write_wide(tmp_path / "wide.csv", day_times(0, 20), {"8/1/2017": [0.0] * 11})
    raises(path, "RegA or RegD", "signal='rega'")


def test_wide_header_neither_date_nor_signal(tmp_path):
    path = write_wide(tmp_path / "w.csv", day_times(0, 20), {"RegA": [0] * 11, "foo": [0] * 11})
    raises(path, "column 'foo': header is neither a date (M/D/YYYY or YYYY-MM-DD) nor a signal")


def test_dst_fall_back_repeated_hour_chronological(tmp_path):
    day = pd.Timestamp("2016-11-06")
    times = stamps(3600, day) + stamps(3600, day + pd.Timedelta("1h"))  # 00:00..01:59:58, again
    times += stamps(1800, day + pd.Timedelta("2h"))
    path = write_long(tmp_path / "fall.csv", times, wave(len(times)))
    raises(path, "row 3602", "01:00:00", "DST", "dst='drop-repeat'")


def test_dst_fall_back_repeated_hour_as_duplicates(tmp_path):
    day = pd.Timestamp("2016-11-06")
    first, repeat = stamps(1800, day), stamps(1800, day + pd.Timedelta("1h"))
    times = first + sorted(repeat + repeat) + stamps(1800, day + pd.Timedelta("2h"))
    path = write_long(tmp_path / "fall.csv", times, wave(len(times)))
    raises(path, "row 1803", "duplicate timestamp 2016-11-06 01:00:00", "DST")


def test_dst_spring_forward_gap(tmp_path):
    day = pd.Timestamp("2016-03-13")
    times = stamps(3600, day) + stamps(1800, day + pd.Timedelta("3h"))
    path = write_long(tmp_path / "spring.csv", times, wave(len(times)))
    raises(path, "row 3602", "gap of 3602 s after 2016-03-13 01:59:58", "DST")


def test_non_dst_hour_gap_does_not_mention_dst(tmp_path):
    times = stamps(3600, T0 + pd.Timedelta("10h")) + stamps(100, T0 + pd.Timedelta("13h"))
    message = raises(write_long(tmp_path / "gap.csv", times, wave(3700)), "gap of 3602 s")
    assert "DST" not in message


def test_day_gap_can_be_refused(tmp_path):
    times = stamps(100, T0 + pd.Timedelta("23h") + pd.Timedelta("56min")) + stamps(
        50, T0 + pd.Timedelta("3D")
    )
    path = write_long(tmp_path / "days.csv", times, wave(150))
    assert len(read_signals(path).segments()) == 2
    raises(path, "row 102", "gap of", allow_day_gaps=False)


def test_workbook_without_expected_sheets(tmp_path):
    path = tmp_path / "book.xlsx"
    pd.DataFrame({"time": ["0:00:00"], "8/1/2017": [0.1]}).to_excel(
        path, sheet_name="Sheet1", index=False
    )
    raises(path, "no sheet named 'Traditional' (RegA) or 'Dynamic' (RegD)", "'Sheet1'")


# --------------------------------------------------------------------------- hostile input


RANGE = "outside the supported range 1677-09-22 00:00:00 to 2262-04-11 23:47:16"


def write_csv(path: Path, *lines: str) -> Path:
    path.write_text("\n".join(lines) + "\n")
    return path


def clock(start: str, n: int, step: float = 2) -> list[str]:
    """``n`` ISO timestamps from ``start`` (any year 1-9999, beyond what pandas holds)."""
    t0 = dt.datetime.fromisoformat(start)
    return [(t0 + dt.timedelta(seconds=i * step)).isoformat(sep=" ") for i in range(n)]


@pytest.mark.parametrize("start", ["9999-12-31 00:00:00", "0001-01-01 00:00:00",
                                   "1000-06-15 00:00:00", "1677-09-21 00:12:44",
                                   "2262-04-12 00:00:00"])
def test_timestamp_outside_datetime64_ns_is_an_error(tmp_path, start):
    path = write_csv(tmp_path / "y.csv", "timestamp,ace_mw", *(f"{t},1.0" for t in clock(start, 4)))
    raises(path, f"row 2: timestamp {start} {RANGE} (pandas' datetime64[ns])")


def test_timestamps_running_past_the_last_second(tmp_path):
    times = clock("2262-04-11 23:47:10", 6)
    path = write_csv(tmp_path / "late.csv", "timestamp,regd", *(f"{t},0.1" for t in times))
    raises(path, f"row 6: timestamp 2262-04-11 23:47:18 {RANGE}")


@pytest.mark.parametrize("start", ["1677-09-22 00:00:00", "2262-04-11 23:47:14"])
def test_first_and_last_supported_seconds(tmp_path, start):
    path = write_csv(tmp_path / "end.csv", "timestamp,regd", *(f"{t},0.1" for t in clock(start, 2)))
    data = read_signals(path)
    assert data.frame.index[0] == pd.Timestamp(start)
    assert data.days() == [pd.Timestamp(start).date()]


def test_times_more_than_292_years_apart(tmp_path):
    lines = [f"{t},0.1" for t in clock("1677-09-22 00:00:00", 2) + clock("2262-04-11 23:47:14", 2)]
    raises(write_csv(tmp_path / "ends.csv", "timestamp,regd", *lines),
           "row 5: timestamp 2262-04-11 23:47:16 is more than 292 years after 1677-09-22 00:00:00 "
           "(row 2)")


def test_parquet_microsecond_timestamps_in_year_3000(tmp_path):
    path = tmp_path / "y3000.parquet"
    times = pd.date_range("3000-01-01", periods=4, freq="2s", unit="us")
    pd.DataFrame({"timestamp": times, "ace_mw": 1.0}).to_parquet(path)
    raises(path, f"row 1: timestamp 3000-01-01 00:00:00 {RANGE}")


@pytest.mark.parametrize("header", ["8/1/0001", "12/31/9999"])
def test_wide_date_outside_datetime64_ns(tmp_path, header):
    path = write_csv(tmp_path / "w.csv", f"Time,{header}", "0:00:00,0.1", "0:00:02,0.1")
    raises(path, f"row 2, column '{header}': timestamp", RANGE, signal="regd")


def test_wide_day_running_past_the_last_second(tmp_path):
    path = write_csv(tmp_path / "w.csv", "Time,4/11/2262", "23:47:16,0.1", "23:47:18,0.1")
    raises(path, f"row 3, column '4/11/2262': timestamp 2262-04-11 23:47:18 {RANGE}",
           signal="regd")


@pytest.mark.parametrize(("cells", "expect"), [
    (["False", "True", "False", "True"], "row 2, column 'ace_mw': not a number: False"),
    (["True", "", "False", "True"], "row 2, column 'ace_mw': not a number: True"),
    (["1.0", "True", "0.5", "0.2"], "row 3, column 'ace_mw': not a number: 'True'"),
])
def test_true_false_is_not_a_number(tmp_path, cells, expect):
    lines = [f"{t},{c}" for t, c in zip(clock("2020-01-01 00:00:00", 4), cells)]
    raises(write_csv(tmp_path / "b.csv", "timestamp,ace_mw", *lines), expect)


def test_boolean_parquet_column_is_not_a_number(tmp_path):
    path = tmp_path / "b.parquet"
    pd.DataFrame({"timestamp": stamps(4), "regd": [True, False, True, False]}).to_parquet(path)
    raises(path, "row 1, column 'regd': not a number: True")


def test_wide_true_false_column_is_not_a_number(tmp_path):
    path = write_wide(tmp_path / "w.csv", day_times(0, 6), {"RegD": ["True", "False"] * 2})
    raises(path, "row 2, column 'RegD': not a number: True")


@pytest.mark.parametrize(("header", "second"), [("ace_mw,ace_mw", "ace_mw"),
                                                ("ace_mw,ACE_MW", "ACE_MW")])
def test_duplicate_csv_column_names(tmp_path, header, second):
    lines = [f"{t},1,2" for t in clock("2020-01-01 00:00:00", 3)]
    path = write_csv(tmp_path / "d.csv", f"timestamp,{header}", *lines)
    raises(path, f"duplicate column names (case-insensitive): 'ace_mw' and '{second}'")


def test_duplicate_parquet_column_names(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = tmp_path / "d.parquet"
    times = pa.array(pd.date_range(T0, periods=3, freq="2s"))
    pq.write_table(pa.table([times, [1.0, 2, 3], [1.0, 2, 3]],
                            names=["timestamp", "ace_mw", "ace_mw"]), path)
    message = raises(path, "duplicate column names (case-insensitive): 'ace_mw' and 'ace_mw'")
    assert "FieldRef" not in message


@pytest.mark.parametrize("header", ["2/30/2017", "13/1/2017", "2017-02-30"])
def test_wide_header_that_is_no_valid_date(tmp_path, header):
    path = write_wide(tmp_path / "w.csv", day_times(0, 20), {header: [0.1] * 11})
    raises(path, f"column '{header}': header is not a valid date (expected M/D/YYYY or "
           "YYYY-MM-DD)", signal="regd")


def test_wide_single_column_must_be_a_date_or_name_its_signal(tmp_path):
    path = write_wide(tmp_path / "RegD.csv", day_times(0, 20), {"hello": [0.1] * 11})
    raises(path, "column 'hello': header is neither a date (M/D/YYYY or YYYY-MM-DD)",
           signal="regd")


@pytest.mark.parametrize("first", ["2020-01-01 00:00:00.5", "2020-01-01 00:00:00.000001"])
def test_fraction_of_a_second_in_a_timestamp(tmp_path, first):
    times = clock(first, 4)
    path = write_csv(tmp_path / "f.csv", "timestamp,regd", *(f"{t},0.1" for t in times))
    raises(path, f"row 2: timestamp {pd.Timestamp(first)} has a fraction of a second "
           "(expected whole seconds)")


def test_fraction_of_a_second_in_parquet(tmp_path):
    path = tmp_path / "f.parquet"
    times = pd.date_range("2020-01-01 00:00:00.5", periods=4, freq="2s")
    pd.DataFrame({"timestamp": times, "regd": 0.1}).to_parquet(path)
    raises(path, "row 1: timestamp 2020-01-01 00:00:00.500000 has a fraction of a second")


def test_fraction_of_a_second_in_a_time_of_day(tmp_path):
    path = write_wide(tmp_path / "w.csv", ["0:00:00", "0:00:02.5"], {"8/1/2017": [0.1, 0.1]})
    raises(path, "row 3: time of day '0:00:02.5' has a fraction of a second", signal="regd")


@pytest.mark.parametrize(("cell", "shown"), [("0.0", "0.0"), ("1577836800", "1577836800")])
def test_unparseable_number_shows_plain_value(tmp_path, cell, shown):
    path = write_csv(tmp_path / "n.csv", "timestamp,regd", f"{cell},0.1")
    message = raises(path, f"row 2: cannot parse timestamp {shown}")
    assert "np." not in message


def test_trailing_comma_on_every_row(tmp_path):
    lines = [f"{t},0.1," for t in clock("2020-01-01 00:00:00", 3)]
    path = write_csv(tmp_path / "t.csv", "timestamp,regd", *lines)
    raises(path, "row 2: 3 fields, but the header line names 2 columns (a trailing comma?)")


# --------------------------------------------------------------------------- formats


def wide_sheet(
    n: int, shift: float = 0.0, dates=("8/1/2017", "8/2/2017"), start_s: int = 0
) -> pd.DataFrame:
    """A wide sheet as in PJM's workbooks: Excel times of day from ``start_s``, 2-s step."""
    midnight = dt.datetime(2000, 1, 1)
    times = [(midnight + dt.timedelta(seconds=start_s + 2 * i)).time() for i in range(n)]
    frame = pd.DataFrame({"": times})
    for k, d in enumerate(dates):
        frame[d] = np.round(wave(n) * (1 - 0.1 * k) + shift, 6)
    return frame


def test_workbook_with_both_sheets(tmp_path):
    path = tmp_path / "07 2017.xlsx"
    with pd.ExcelWriter(path, engine="openpyxl") as writer:
        wide_sheet(300).to_excel(writer, sheet_name="Traditional", index=False)
        wide_sheet(300, 0.05).to_excel(writer, sheet_name="Dynamic", index=False)
    data = read_signals(path)
    assert list(data.frame.columns) == ["rega", "regd"]
    assert len(data.frame) == 600
    assert data.days() == [dt.date(2017, 8, 1), dt.date(2017, 8, 2)]
    assert data.frame.index[300] == pd.Timestamp("2017-08-02 00:00:00")
    np.testing.assert_allclose(data.frame["regd"] - data.frame["rega"], 0.05, atol=1e-9)


def test_workbook_full_day_with_midnight_row(tmp_path):
    sheet = wide_sheet(301, dates=("2017-08-01",), start_s=86400 - 600)  # 23:50:00 .. 24:00:00
    sheet[""] = sheet[""].astype(object)
    sheet.loc[300, ""] = dt.timedelta(days=1)  # Excel's 24:00:00 (written as the number 1)
    path = tmp_path / "book.xlsx"
    sheet.to_excel(path, sheet_name="Dynamic", index=False)
    data = read_signals(path)
    assert len(data.frame) == 300
    assert data.frame.index[0] == pd.Timestamp("2017-08-01 23:50:00")
    assert data.frame.index[-1] == pd.Timestamp("2017-08-01 23:59:58")
    assert any("midnight" in line for line in data.report)


def test_workbook_sheets_must_match(tmp_path):
    path = tmp_path / "book.xlsx"
    with pd.ExcelWriter(path, engine="openpyxl") as writer:
        wide_sheet(300).to_excel(writer, sheet_name="Traditional", index=False)
        wide_sheet(200).to_excel(writer, sheet_name="Dynamic", index=False)
    raises(path, "same timestamps")


def test_workbook_nan_names_sheet_row_column(tmp_path):
    sheet = wide_sheet(50)
    sheet.loc[9, "8/2/2017"] = np.nan
    path = tmp_path / "book.xlsx"
    sheet.to_excel(path, sheet_name="Dynamic", index=False)
    raises(path, "sheet 'Dynamic': row 11, column '8/2/2017'")


def test_wide_full_days_are_contiguous(tmp_path):
    values = list(np.round(wave(DAY_ROWS + 1), 6))
    columns = {"2017-08-02": values, "2017-08-01": values}  # order of columns does not matter
    path = write_wide(tmp_path / "08 2017 Dynamic.csv", day_times(), columns)
    data = read_signals(path)
    assert list(data.frame.columns) == ["regd"]
    assert len(data.frame) == 2 * DAY_ROWS
    assert len(data.segments()) == 1
    assert any("file name" in line for line in data.report)


def test_wide_signal_argument(tmp_path):
    path = write_wide(tmp_path / "wide.csv", day_times(0, 20), {"8/1/2017": [0.5] * 11})
    data = read_signals(path, signal="rega")
    assert list(data.frame.columns) == ["rega"]
    assert (data.frame["rega"] == 0.5).all()


def test_wide_undated_signal_columns(tmp_path):
    columns = {"RegA": [0.1] * 11, "RegD": [0.2] * 11, "": [""] * 11}
    path = write_wide(tmp_path / "test.csv", day_times(0, 20), columns)
    data = read_signals(path, date="2021-05-04")
    assert list(data.frame.columns) == ["rega", "regd"]
    assert data.frame.index[0] == pd.Timestamp("2021-05-04")


def test_parquet_rows_are_data_rows(tmp_path):
    values = wave(20)
    values[4] = np.nan
    path = tmp_path / "x.parquet"
    pd.DataFrame({"timestamp": stamps(20), "rega": values}).to_parquet(path)
    raises(path, "row 5, column 'rega'")


def test_gzip_content_detected(tmp_path):
    frame = pd.DataFrame({"timestamp": stamps(30), "regd": wave(30)})
    path = tmp_path / "x.csv.gz"
    frame.to_csv(path, index=False, compression="gzip")
    assert len(read_signals(path).frame) == 30


# --------------------------------------------------------------------------- repairs


def test_repair_sort(tmp_path):
    times = stamps(50)
    times[30], times[31] = times[31], times[30]
    data = read_signals(
        write_long(tmp_path / "u.csv", times, wave(50)), repair=RepairOptions(sort=True)
    )
    assert data.frame.index.is_monotonic_increasing and len(data.frame) == 50
    assert any("sorted" in line for line in data.report)


def test_repair_drop_duplicates_keeps_first(tmp_path):
    times = stamps(50)
    times.insert(21, times[20])
    values = list(wave(50))
    values.insert(21, 0.777)
    path = write_long(tmp_path / "d.csv", times, values)
    data = read_signals(path, repair=RepairOptions(drop_duplicates=True))
    assert len(data.frame) == 50
    assert data.frame["regd"].iloc[20] == pytest.approx(values[20])
    assert any("duplicate" in line for line in data.report)


def test_repair_fill_gaps(tmp_path):
    times, values = stamps(50), [float(i) / 100 for i in range(50)]
    del times[10:12], values[10:12]
    path = write_long(tmp_path / "g.csv", times, values)
    raises(path, "gap of 6 s", repair=RepairOptions(fill_gaps_max_s=4))
    data = read_signals(path, repair=RepairOptions(fill_gaps_max_s=6))
    assert len(data.frame) == 50 and len(data.segments()) == 1
    np.testing.assert_allclose(data.frame["regd"].to_numpy(), np.arange(50) / 100)
    assert any("filled 1 gap" in line for line in data.report)


def test_repair_fill_nan(tmp_path):
    values = [float(i) / 100 for i in range(50)]
    values[10] = "nan"
    path = write_long(tmp_path / "n.csv", stamps(50), values)
    data = read_signals(path, repair=RepairOptions(fill_nan=True))
    assert data.frame["regd"].iloc[10] == pytest.approx(0.10)
    assert any("interpolated 1 NaN" in line for line in data.report)
    values[11:14] = ["nan"] * 3  # run of 4 NaN: span 10 s
    path = write_long(tmp_path / "n.csv", stamps(50), values)
    raises(path, "row 12", repair=RepairOptions(fill_nan=True))
    data = read_signals(path, repair=RepairOptions(fill_nan=True, fill_gaps_max_s=10))
    np.testing.assert_allclose(data.frame["regd"].to_numpy(), np.arange(50) / 100)


def test_repair_fill_nan_not_at_edges(tmp_path):
    values = list(wave(20))
    values[0] = "nan"
    path = write_long(tmp_path / "edge.csv", stamps(20), values)
    raises(path, "row 2", repair=RepairOptions(fill_nan=True, fill_gaps_max_s=100))


def test_repair_clip(tmp_path):
    values = list(wave(50))
    values[7], values[8] = 1.02, -1.04
    path = write_long(tmp_path / "c.csv", stamps(50), values)
    data = read_signals(path, repair=RepairOptions(clip=True))
    assert data.frame["regd"].iloc[7] == 1.0 and data.frame["regd"].iloc[8] == -1.0
    assert any("clipped 2" in line for line in data.report)


@pytest.mark.parametrize("as_duplicates", [False, True])
def test_repair_dst_drop_repeat(tmp_path, as_duplicates):
    day = pd.Timestamp("2016-11-06")
    repeat = stamps(1800, day + pd.Timedelta("1h"))
    if as_duplicates:
        times = stamps(1800, day) + sorted(repeat + repeat)
    else:
        times = stamps(3600, day) + repeat
    times += stamps(1800, day + pd.Timedelta("2h"))
    path = write_long(tmp_path / "fall.csv", times, wave(len(times)))
    for repair in (
        RepairOptions(dst="drop-repeat"),
        RepairOptions(sort=True, drop_duplicates=True),
    ):
        data = read_signals(path, repair=repair)
        assert len(data.frame) == 5400 and len(data.segments()) == 1
        first = pd.Series(wave(len(times)), index=times).groupby(level=0).first()
        np.testing.assert_array_equal(data.frame["regd"].to_numpy(), first.to_numpy())


def test_repair_dst_spring_forward_is_segment_break(tmp_path):
    day = pd.Timestamp("2016-03-13")
    times = stamps(3600, day) + stamps(1800, day + pd.Timedelta("3h"))
    path = write_long(tmp_path / "spring.csv", times, wave(len(times)))
    data = read_signals(path, repair=RepairOptions(dst="drop-repeat"))
    assert [len(s) for s in data.segments()] == [3600, 1800]
    assert any("spring-forward" in line for line in data.report)


def test_repair_options_checked():
    with pytest.raises(ValueError):
        RepairOptions(dst="fold")
    with pytest.raises(ValueError):
        RepairOptions(fill_gaps_max_s=-1)


def test_no_repair_no_report(tmp_path):
    data = read_signals(write_long(tmp_path / "ok.csv", stamps(50), wave(50)))
    assert data.report == [] and data.frame.index.name == "timestamp"
    assert data.frame["regd"].dtype == np.float64


# --------------------------------------------------------------------------- writing


@pytest.mark.parametrize("name", ["out.parquet", "out.csv", "out.csv.gz"])
def test_write_canonical_round_trip(tmp_path, name):
    data = read_signals(write_long(tmp_path / "in.csv", stamps(500), wave(500)))
    target = tmp_path / name
    target.write_text("old")  # replaced atomically
    assert write_canonical(data, target) == target
    again = read_signals(target)
    pd.testing.assert_frame_equal(again.frame, data.frame, check_freq=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["in.csv", name])


def test_write_canonical_failure_keeps_old_file(tmp_path, monkeypatch):
    data = SignalData(
        pd.DataFrame({"regd": wave(5)}, index=pd.DatetimeIndex(stamps(5), name="timestamp")),
        "memory",
    )
    target = tmp_path / "out.parquet"
    target.write_text("old")

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(pd.DataFrame, "to_parquet", boom)
    with pytest.raises(OSError, match="disk full"):
        write_canonical(data, target)
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.parquet"]


def test_write_canonical_unknown_extension(tmp_path):
    data = read_signals(write_long(tmp_path / "in.csv", stamps(5), wave(5)))
    with pytest.raises(DataError, match=re.escape("unsupported output format")):
        write_canonical(data, tmp_path / "out.txt")


# --------------------------------------------------------------------------- real PJM files


@pytest.mark.real_data
def test_real_regd_2016_week():
    path = real("pjm_regd_2016-03-01_to_07_2s_bolunxu.csv.gz")
    start = time.perf_counter()
    data = read_signals(path)
    elapsed = time.perf_counter() - start
    frame = data.frame
    assert frame.shape == (302_400, 1) and list(frame.columns) == ["regd"]
    assert frame.index[0] == pd.Timestamp("2016-03-01 00:00:00")
    assert frame.index[-1] == pd.Timestamp("2016-03-07 23:59:58")
    assert len(data.segments()) == 1 and len(data.days()) == 7
    assert frame["regd"].min() == -1.0 and frame["regd"].max() == 1.0
    daily = frame["regd"].groupby(frame.index.date).mean()
    assert daily.between(-0.0315, -0.0035).all()
    assert elapsed < 2.0, f"reading took {elapsed:.2f} s"


@pytest.mark.real_data
def test_real_regd_2020_three_days():
    data = read_signals(real("pjm_regd_2020-07-16_17_22_2s.csv.gz"))
    frame = data.frame
    assert frame.shape == (129_600, 1)
    assert data.days() == [dt.date(2020, 7, 16), dt.date(2020, 7, 17), dt.date(2020, 7, 22)]
    assert [len(s) for s in data.segments()] == [2 * DAY_ROWS, DAY_ROWS]  # 16-17 are consecutive
    assert frame["regd"].min() == -1.0 and frame["regd"].max() == 1.0
    by_day = frame["regd"].groupby(frame.index.date)
    np.testing.assert_allclose(by_day.mean(), [-0.050, -0.149, -0.016], atol=0.0015)
    assert list(by_day.apply(lambda s: int((s.abs() == 1).sum()))) == [5110, 6347, 5250]
    with pytest.raises(DataError, match="gap of"):
        read_signals(real("pjm_regd_2020-07-16_17_22_2s.csv.gz"), allow_day_gaps=False)


@pytest.mark.real_data
def test_real_rega_2017_wide_partial_days():
    path = real("pjm_rega_2017-08-01_02_16h-24h_2s_gmlc.csv")
    data = read_signals(path)  # RegA from the file name
    again = read_signals(path, signal="rega")
    pd.testing.assert_frame_equal(data.frame, again.frame)
    frame = data.frame
    assert frame.shape == (2 * 14_400, 1) and list(frame.columns) == ["rega"]
    assert [len(s) for s in data.segments()] == [14_400, 14_400]
    assert frame.index[0] == pd.Timestamp("2017-08-01 16:00:00")
    assert frame.index[-1] == pd.Timestamp("2017-08-02 23:59:58")
    assert frame["rega"].min() == -1.0 and frame["rega"].max() <= 0.93
    means = frame["rega"].groupby(frame.index.date).mean()
    np.testing.assert_allclose(means, [-0.46, -0.54], atol=0.006)


@pytest.mark.real_data
@pytest.mark.parametrize(
    ("name", "signal", "low", "high"),
    [
        ("pjm_regd_40min_test_signal_mesmo.csv", "regd", -1.0, 0.998),
        ("pjm_rega_40min_test_signal_mesmo.csv", "rega", -1.0, 1.0),
    ],
)
def test_real_40min_test_signals(name, signal, low, high):
    data = read_signals(real(name))
    frame = data.frame
    assert list(frame.columns) == [signal] and len(frame) == 1201
    assert len(data.segments()) == 1
    assert frame.index[-1] - frame.index[0] == pd.Timedelta("40min")
    assert frame[signal].min() == low and frame[signal].max() == pytest.approx(high, abs=5e-4)
