"""Hostile class 5: hand-edited f_SoC table files (.npz).

A table file is checked as a whole when it is read (agcctl.fsoc_file.read_table_file): its
arrays, and every metadata field of ``METADATA_FIELDS`` present, of its type and range, and
finite. The members: each field missing, of a wrong type, NaN or infinite (also deep inside
the config it records), metadata that is not an object, and damaged arrays. Each must end in
exit code 2 and one line naming the file and the field, with no output written.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import synthetic_w
from hostile_support import assert_one_line, run_cli, snapshot

from agcctl.cli import main
from agcctl.config import load_config
from agcctl.errors import ConfigError
from agcctl.fsoc_file import FORMAT, METADATA_FIELDS, read_table_file, save_table
from agcctl.parallel import LocalExecutor
from agcctl.training.train import train


@pytest.fixture(scope="module")
def trained():
    cfg = load_config("size-200mw-15min")
    quick = dataclasses.replace(cfg, training=dataclasses.replace(cfg.training,
                                                                  min_bin_windows=1))
    return train(quick, synthetic_w(3_000, seed=2), stride=50, executor=LocalExecutor(1))


@pytest.fixture
def folder(tmp_path):
    n = 400
    t = pd.date_range("2026-03-01", periods=n, freq=pd.Timedelta(seconds=2))
    pd.DataFrame({"timestamp": t.strftime("%Y-%m-%d %H:%M:%S"),
                  "ace_mw": 80.0 * np.sin(np.arange(n) / 30.0)}).to_csv(tmp_path / "ace.csv",
                                                                          index=False)
    return tmp_path


def write_table(path: Path, trained, metadata=None, **arrays) -> Path:
    """A table file as a hand edit leaves it: Python's json writes NaN and Infinity."""
    table = trained.table_file()
    content = {"f_soc": table.f_soc, "counts": table.counts, "raw_mean": table.raw_mean,
               "metadata": np.array(json.dumps(table.metadata if metadata is None
                                               else metadata))}
    content.update(arrays)
    np.savez(path, **{k: v for k, v in content.items() if v is not None})
    return path


def simulate(folder: Path, table: Path) -> list[str]:
    return ["simulate", "--controller", "lookup", "--fsoc", str(table), "--data",
            str(folder / "ace.csv"), "--out", str(folder / "out")]


def edited(trained, edit) -> dict:
    meta = json.loads(json.dumps(trained.table_file().metadata))
    edit(meta)
    return meta


def drop(name):
    return lambda m: m.pop(name)


def put(path, value):
    def edit(meta):
        target = meta
        *parents, last = path.split(".")
        for p in parents:
            target = target[p]
        target[last] = value
    return edit


WRONG = {"format_version": "1", "config_name": 7, "config": [], "compatibility": "bes",
         "training": None, "soc_weight": "60", "window_ticks": 450.5, "windows": True,
         "thin_bins": -1, "data": 3, "code": "x"}
METADATA_MEMBERS = (
    [(f"missing {n}", drop(n), f"metadata field {n} is missing") for n in METADATA_FIELDS]
    + [(f"wrong {n}", put(n, v), f"metadata field {n} = {v!r}: expected")
       for n, v in WRONG.items()]
    + [("missing format", drop("format"), "metadata format None"),
       ("other format", put("format", "csv"), "metadata format 'csv'"),
       ("newer version", put("format_version", 99), "format version 99 is newer"),
       ("nan soc_weight", put("soc_weight", float("nan")), "soc_weight = nan"),
       ("inf soc_weight", put("soc_weight", float("inf")), "soc_weight = inf"),
       ("huge soc_weight", put("soc_weight", 1e308), "soc_weight = 1e+308"),
       ("nan gain_max", put("training.gain_max", float("nan")),
        "metadata field training.gain_max = nan: expected a finite number"),
       ("inf in the config", put("config.bes.power_mw", float("-inf")),
        "metadata field config.bes.power_mw = -inf"),
       ("nan in a grid", put("training.soc_weight_grid", [1.0, float("nan")]),
        "metadata field training.soc_weight_grid.1 = nan"),
       ("nan compatibility", put("compatibility", {"bes.power_mw": float("nan")}),
        "metadata field compatibility.bes.power_mw = nan")]
)


@pytest.mark.parametrize("name, edit, expect", METADATA_MEMBERS,
                         ids=[m[0] for m in METADATA_MEMBERS])
def test_edited_metadata_is_one_line_naming_file_and_field(folder, capsys, trained, name, edit,
                                                          expect):
    table = write_table(folder / "t.npz", trained, edited(trained, edit))
    before = snapshot(folder)
    assert main(simulate(folder, table)) == 2
    assert_one_line(capsys.readouterr().err, str(table), expect)
    assert snapshot(folder) == before


@pytest.mark.parametrize("metadata", [[1, 2], "text", 3, None])
def test_metadata_that_is_no_object_is_refused(folder, capsys, trained, metadata):
    table = folder / "t.npz"
    np.savez(table, f_soc=trained.f_soc, metadata=np.array(json.dumps(metadata)))
    assert main(simulate(folder, table)) == 2
    assert_one_line(capsys.readouterr().err, str(table), "table metadata is",
                    "expected a JSON object")


def bad_f_soc(trained, value):
    f = trained.f_soc.copy()
    f[17] = value
    return f


ARRAY_MEMBERS = [
    ("nan gain", lambda t: {"f_soc": bad_f_soc(t, np.nan)}, "array f_soc, bin 17 = nan"),
    ("inf gain", lambda t: {"f_soc": bad_f_soc(t, np.inf)}, "array f_soc, bin 17 = inf"),
    ("negative gain", lambda t: {"f_soc": bad_f_soc(t, -1.0)}, "array f_soc, bin 17 = -1.0"),
    ("huge gain", lambda t: {"f_soc": bad_f_soc(t, 1e300)}, "array f_soc, bin 17 = 1e+300: "
     "expected a number >= 0 up to 1e6 MW/MWh, as lookup.constant_gain"),
    ("gain above the cap", lambda t: {"f_soc": bad_f_soc(t, 1.000001e6)},
     "array f_soc, bin 17 = 1000001.0: expected a number >= 0 up to 1e6"),
    ("complex gains", lambda t: {"f_soc": t.f_soc * (1 + 1j)},
     "array f_soc: expected real numbers (gains in MW/MWh), got dtype complex128"),
    ("bool gains", lambda t: {"f_soc": t.f_soc > 5.0},
     "array f_soc: expected real numbers (gains in MW/MWh), got dtype bool"),
    ("2-D gains", lambda t: {"f_soc": t.f_soc.reshape(20, 25)}, "array f_soc has shape (20, 25)"),
    ("no gains", lambda t: {"f_soc": np.zeros(0)}, "array f_soc has shape (0,)"),
    ("short counts", lambda t: {"counts": t.fitted.counts[:10]}, "array counts has shape (10,)"),
    ("float counts", lambda t: {"counts": t.fitted.counts + 0.5}, "array counts: expected"),
    ("negative counts", lambda t: {"counts": -t.fitted.counts - 1}, "array counts: expected"),
    ("inf mean", lambda t: {"raw_mean": np.full(500, np.inf)}, "array raw_mean: expected"),
]


@pytest.mark.parametrize("name, arrays, expect", ARRAY_MEMBERS,
                         ids=[m[0] for m in ARRAY_MEMBERS])
def test_edited_arrays_are_one_line(folder, capsys, trained, name, arrays, expect):
    table = write_table(folder / "t.npz", trained, **arrays(trained))
    assert main(simulate(folder, table)) == 2
    assert_one_line(capsys.readouterr().err, str(table), expect)


def test_a_gain_at_the_cap_of_lookup_constant_gain_is_read(folder, trained):
    table = write_table(folder / "t.npz", trained, f_soc=bad_f_soc(trained, 1e6))
    assert read_table_file(table).f_soc[17] == 1e6


def test_csv_tables_are_checked_like_npz_in_one_line_without_warnings(folder, trained):
    plain = folder / "plain.npz"
    np.savez(plain, f_soc=np.full(500, 1e300))
    huge = folder / "huge.csv"
    huge.write_text("8.0\n" * 3 + "1e300\n" * 497)
    empty = folder / "empty.csv"
    empty.write_text("")
    members = [(plain, "array f_soc, bin 0 = 1e+300: expected a number >= 0 up to 1e6"),
               (huge, "f_SoC table, bin 3 = 1e+300: expected a number >= 0 up to 1e6 MW/MWh"),
               (empty, "f_SoC table has shape (0,), expected (500,)")]
    for table, expect in members:
        done = run_cli("analyze", "--fsoc", str(table), cwd=folder)
        assert done.returncode == 2, done.stderr
        assert_one_line(done.stderr, str(table), expect)  # one line: no numpy warning either


@pytest.mark.parametrize("name, edit, expect", [
    ("nan soc_weight", put("soc_weight", float("nan")), "metadata field soc_weight = nan"),
    ("missing windows", drop("windows"), "metadata field windows is missing"),
    ("wrong thin_bins", put("thin_bins", "3"), "metadata field thin_bins = '3'"),
])
def test_edited_table_on_the_real_command_line(folder, trained, name, edit, expect):
    table = write_table(folder / "t.npz", trained, edited(trained, edit))
    cfg = folder / "with-table.toml"  # also through lookup.fsoc_file of a config
    cfg.write_text(f"[bes]\npower_mw = 200.0\nduration_min = 15.0\n[lookup]\nfsoc_file = "
                   f"{json.dumps(str(table))}\n")
    before = snapshot(folder)
    for args in (simulate(folder, table),
                 ["simulate", "--config", str(cfg), "--data", str(folder / "ace.csv"),
                  "--out", str(folder / "out")]):
        done = run_cli(*args, cwd=folder)
        assert done.returncode == 2, done.stderr
        assert_one_line(done.stderr, str(table), expect)
    assert snapshot(folder) == before


def test_the_trained_table_reads_back_and_bad_metadata_is_never_written(tmp_path, trained):
    path = tmp_path / "t.npz"
    trained.save(path)
    assert read_table_file(path).metadata["format"] == FORMAT
    table = trained.table_file()
    bad = dataclasses.replace(table, metadata={**table.metadata, "soc_weight": float("nan")})
    with pytest.raises(ConfigError, match="soc_weight = nan"):
        save_table(tmp_path / "bad.npz", bad)
    assert not (tmp_path / "bad.npz").exists()
    with pytest.raises(ConfigError, match=r"t\.csv: unsupported output format for an f_SoC "
                       r"table \(use \.npz\)"):
        save_table(tmp_path / "t.csv", table)
    assert not (tmp_path / "t.csv").exists()
