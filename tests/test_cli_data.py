"""``agcctl data``: import, info, reconstruct, real-ace; bad input is one line and exit 2."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from tests_support import real_pjm_dir

from agcctl.cli import main
from agcctl.config import Config
from agcctl.controllers import build_controller
from agcctl.data.readers import read_signals
from agcctl.model.loop import Plant, PlantState
from agcctl.sim.simulate import simulate

DAY = pd.Timestamp("2016-03-01")


def long_csv(path: Path, times, values, column="regd") -> Path:
    lines = [f"timestamp,{column}"] + [f"{t},{v:.6f}" for t, v in zip(times, values)]
    path.write_text("\n".join(lines) + "\n")
    return path


def stamps(n: int, start: pd.Timestamp = DAY) -> list[str]:
    return list((start + pd.to_timedelta(np.arange(n) * 2, unit="s")).strftime("%Y-%m-%d %H:%M:%S"))


def wave(n: int) -> np.ndarray:
    return 0.9 * np.sin(np.arange(n) / 50.0)


def time_of_day(n: int) -> list[str]:
    return [f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" for s in (np.arange(n) * 2 % 86400)]


def fails(capsys, tmp_path, *args: str, expect: str) -> None:
    """The command exits 2 with one stderr line containing ``expect``, writing nothing."""
    out = tmp_path / "out.parquet"
    code = main(["data", *args, "--out", str(out)] if args[0] == "import" else ["data", *args])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert "\n" not in err and expect in err, err
    assert not out.exists() and not Path(f"{out}.report.txt").exists()


# ------------------------------------------------------------------ import: good input


def test_import_writes_canonical_parquet_and_report(tmp_path, capsys):
    a = long_csv(tmp_path / "a.csv", stamps(900), wave(900))
    b = long_csv(tmp_path / "b.csv", stamps(900, DAY + pd.Timedelta("1D")), wave(900))
    out = tmp_path / "march.parquet"
    assert main(["data", "import", str(b), str(a), "--out", str(out)]) == 0
    data = read_signals(out)
    assert len(data.frame) == 1800 and data.frame.index.is_monotonic_increasing
    assert len(data.segments()) == 2
    report = Path(f"{out}.report.txt").read_text()
    assert "validation report" in report and "segments  2 contiguous" in report
    assert "hourly mileage" in capsys.readouterr().out


def test_import_pjm_wide_file_with_midnight_row(tmp_path, capsys):
    n = 43_201
    path = tmp_path / "08 2017 Dynamic.csv"
    frame = pd.DataFrame({"": time_of_day(n), "8/1/2017": np.round(wave(n), 6)})
    frame.to_csv(path, index=False)
    out = tmp_path / "aug.parquet"
    assert main(["data", "import", str(path), "--out", str(out)]) == 0
    assert len(read_signals(out).frame) == 43_200
    report = Path(f"{out}.report.txt").read_text()
    assert "dropped the final midnight row" in report and "read as regd" in report


def test_repeated_dst_hour_is_repaired_on_request_and_reported(tmp_path, capsys):
    day = pd.Timestamp("2016-11-06")
    times = stamps(3600, day) + stamps(1800, day + pd.Timedelta("1h"))  # 01:00 .. twice
    path = long_csv(tmp_path / "fall.csv", times, wave(len(times)))
    fails(capsys, tmp_path, "import", str(path), expect="DST")
    out = tmp_path / "fall.parquet"
    assert main(["data", "import", str(path), "--dst", "drop-repeat", "--out", str(out)]) == 0
    assert "dropped 1800 repeated samples (DST fall-back hour" in \
        Path(f"{out}.report.txt").read_text()


def test_spring_forward_gap_is_a_reported_segment_break_on_request(tmp_path, capsys):
    day = pd.Timestamp("2016-03-13")
    times = stamps(3600, day) + stamps(1800, day + pd.Timedelta("3h"))  # 02:00 .. skipped
    path = long_csv(tmp_path / "spring.csv", times, wave(len(times)))
    fails(capsys, tmp_path, "import", str(path), expect="DST spring-forward")
    out = tmp_path / "spring.parquet"
    assert main(["data", "import", str(path), "--dst", "drop-repeat", "--out", str(out)]) == 0
    report = Path(f"{out}.report.txt").read_text()
    assert "accepted 1 DST spring-forward gap(s)" in report and "segments  2" in report


def test_clip_repair_is_reported(tmp_path, capsys):
    values = wave(100)
    values[10] = 1.03
    path = long_csv(tmp_path / "c.csv", stamps(100), values)
    fails(capsys, tmp_path, "import", str(path), expect="RepairOptions(clip=True)")
    out = tmp_path / "c.parquet"
    assert main(["data", "import", str(path), "--clip", "--out", str(out)]) == 0
    assert "clipped 1 value(s)" in Path(f"{out}.report.txt").read_text()


# ------------------------------------------------------------------- import: bad input


def test_workbook_without_expected_sheets(tmp_path, capsys):
    path = tmp_path / "book.xlsx"
    pd.DataFrame({"time": ["0:00:00"], "8/1/2017": [0.1]}).to_excel(
        path, sheet_name="Sheet1", index=False)
    fails(capsys, tmp_path, "import", str(path), expect="no sheet named 'Traditional'")


def test_day_column_with_43199_rows(tmp_path, capsys):
    n = 43_201
    full = np.round(wave(n), 6)
    frame = pd.DataFrame({"": time_of_day(n), "8/1/2017": full,
                          "8/2/2017": np.r_[full[:43_199], [np.nan, np.nan]]})
    path = tmp_path / "08 2017 Traditional.csv"
    frame.to_csv(path, index=False)
    fails(capsys, tmp_path, "import", str(path), expect="43,199 rows of values, expected 43,201")


def test_mixed_time_zones(tmp_path, capsys):
    path = tmp_path / "tz.csv"
    path.write_text("timestamp,regd\n2016-03-01T00:00:00+00:00,0.1\n"
                    "2016-03-01T00:00:02-05:00,0.2\n")
    fails(capsys, tmp_path, "import", str(path), expect="cannot parse timestamps")


@pytest.mark.parametrize("clip", [False, True])
def test_signal_beyond_tolerance(tmp_path, capsys, clip):
    values = wave(100)
    values[40] = -1.2
    path = long_csv(tmp_path / "x.csv", stamps(100), values)
    fails(capsys, tmp_path, "import", str(path), *(["--clip"] if clip else []),
          expect="value -1.2 outside [-1, 1] (beyond the ±1.05 clip tolerance)")


def test_overlapping_files(tmp_path, capsys):
    a = long_csv(tmp_path / "a.csv", stamps(100), wave(100))
    b = long_csv(tmp_path / "b.csv", stamps(100, DAY + pd.Timedelta("100s")), wave(100))
    fails(capsys, tmp_path, "import", str(a), str(b), expect="appears in more than one file")


def test_signals_on_different_timestamps(tmp_path, capsys):
    a = long_csv(tmp_path / "a.csv", stamps(100), wave(100), column="rega")
    d = long_csv(tmp_path / "d.csv", stamps(100, DAY + pd.Timedelta("1D")), wave(100))
    fails(capsys, tmp_path, "import", str(a), str(d), expect="import signals with different")


T = ["2020-01-01 00:00:00", "2020-01-01 00:00:02", "2020-01-01 00:00:04"]
HOSTILE = {  # name: (lines of the file, extra options, the key words of the one-line error)
    "year 9999": (["timestamp,ace_mw", "9999-12-31 00:00:00,1", "9999-12-31 00:00:02,1"], [],
                  "row 2: timestamp 9999-12-31 00:00:00 outside the supported range "
                  "1677-09-22 00:00:00 to 2262-04-11 23:47:16"),
    "past 2262": (["timestamp,ace_mw", "2262-04-12 00:00:00,1", "2262-04-12 00:00:02,1"], [],
                  "row 2: timestamp 2262-04-12 00:00:00 outside the supported range"),
    "wide 9999": (["Time,12/31/9999", "0:00:00,0.1", "0:00:02,0.1"], ["--signal", "regd"],
                  "row 2, column '12/31/9999': timestamp 9999-12-31 00:00:00 outside"),
    "booleans": (["timestamp,ace_mw", *(f"{t},{v}" for t, v in zip(T, ["False", "True"] * 2))],
                 [], "row 2, column 'ace_mw': not a number: False"),
    "same name twice": (["timestamp,ace_mw,ace_mw", *(f"{t},1,2" for t in T)], [],
                        "duplicate column names (case-insensitive): 'ace_mw' and 'ace_mw'"),
    "no date": (["Time,2/30/2017", "0:00:00,0.1", "0:00:02,0.1"], ["--signal", "regd"],
                "column '2/30/2017': header is not a valid date (expected M/D/YYYY or "
                "YYYY-MM-DD)"),
    "no date nor signal": (["Time,hello", "0:00:00,0.1", "0:00:02,0.1"], ["--signal", "regd"],
                           "column 'hello': header is neither a date (M/D/YYYY or YYYY-MM-DD)"),
    "half seconds": (["timestamp,ace_mw", *(f"{t}.5,1" for t in T)], [],
                     "row 2: timestamp 2020-01-01 00:00:00.500000 has a fraction of a second"),
    "epoch seconds": (["timestamp,ace_mw", "1577836800,1", "1577836802,1"], [],
                      "row 2: cannot parse timestamp 1577836800"),
    "trailing commas": (["timestamp,ace_mw", *(f"{t},0.0," for t in T)], [],
                        "row 2: 3 fields, but the header line names 2 columns (a trailing comma?)"),
}


@pytest.mark.parametrize("command", ["import", "info"])
@pytest.mark.parametrize("case", list(HOSTILE))
def test_hostile_csv_is_one_line_and_exit_2(tmp_path, capsys, command, case):
    lines, options, expect = HOSTILE[case]
    path = tmp_path / "y.csv"
    path.write_text("\n".join(lines) + "\n")
    fails(capsys, tmp_path, command, str(path), *options, expect=expect)


def test_hostile_parquet_is_one_line_and_exit_2(tmp_path, capsys):
    import pyarrow as pa
    import pyarrow.parquet as pq

    dup = tmp_path / "dup.parquet"
    pq.write_table(pa.table([pa.array(pd.date_range(DAY, periods=3, freq="2s")), [1.0] * 3,
                             [2.0] * 3], names=["timestamp", "ace_mw", "ace_mw"]), dup)
    fails(capsys, tmp_path, "info", str(dup), expect="duplicate column names (case-insensitive): "
          "'ace_mw' and 'ace_mw'")
    late = tmp_path / "y3000.parquet"
    pd.DataFrame({"timestamp": pd.date_range("3000-01-01", periods=3, freq="2s", unit="us"),
                  "ace_mw": 1.0}).to_parquet(late, index=False)
    fails(capsys, tmp_path, "import", str(late), expect="row 1: timestamp 3000-01-01 00:00:00 "
          "outside the supported range")


def test_reconstruct_refuses_boolean_signals(tmp_path, capsys):
    src = tmp_path / "signals.parquet"
    pd.DataFrame({"timestamp": pd.date_range(DAY, periods=4, freq="2s"),
                  "rega": [True, False] * 2, "regd": [False, True] * 2}).to_parquet(src)
    fails(capsys, tmp_path, "reconstruct", str(src), "--out", str(tmp_path / "out.parquet"),
          expect="row 1, column 'rega': not a number: True")


@pytest.mark.parametrize("command", ["import", "reconstruct"])
@pytest.mark.parametrize("out", ["out.txt", ".csv", "out.csv.zip"])
def test_bad_output_format_is_refused_first(tmp_path, capsys, monkeypatch, command, out):
    import agcctl.cli.data

    def unexpected(*args, **kwargs):
        raise AssertionError("the input was read before the output was checked")

    monkeypatch.setattr(agcctl.cli.data, "read_signals", unexpected)
    monkeypatch.setattr("agcctl.data.importer.import_signals", unexpected)
    src = long_csv(tmp_path / "a.csv", stamps(10), wave(10))
    code = main(["data", command, str(src), "--out", str(tmp_path / out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err, err
    assert err == f"agcctl: error: {tmp_path / out}: unsupported output format (use .parquet, "\
        ".csv or .csv.gz)", err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]


def test_info_missing_file(tmp_path, capsys):
    fails(capsys, tmp_path, "info", str(tmp_path / "absent.csv"), expect="file not found")


# ------------------------------------------------------------------ info, reconstruct


@pytest.mark.real_data
def test_info_on_real_file(capsys):
    path = real_pjm_dir() / "pjm_rega_2017-08-01_02_16h-24h_2s_gmlc.csv"
    assert main(["data", "info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "28,800" in out and "segments  2 contiguous" in out and "rega" in out


def test_reconstruct_command(tmp_path, capsys):
    cfg = Config()
    w = 150.0 * np.sin(np.arange(3000) / 300.0)
    sim = simulate(build_controller(cfg, "pjm"), w, Plant.from_config(cfg),
                   PlantState.from_config(cfg))
    t = pd.date_range(DAY, periods=3000, freq="2s")
    src = tmp_path / "signals.parquet"
    pd.DataFrame({"timestamp": t, "rega": sim["rega"] / 400.0,
                  "regd": sim["regd"] / 200.0}).to_parquet(src, index=False)
    out = tmp_path / "ace.parquet"
    assert main(["data", "reconstruct", str(src), "--out", str(out),
                 "--config", "size-200mw-15min"]) == 0
    ace = read_signals(out).frame["ace_mw"].to_numpy()
    np.testing.assert_allclose(ace, w[:-1], atol=1e-6)
