"""Class 1: every OS error on an output or input path is one line and exit 2, no traceback.

Enumerates the commands that write files (simulate, mpc, train, data import, data
real-ace, replay, emulator --stats, table --cache, data calibrate --figures) against every
kind of unwritable output path, and the readers against an unreadable input file and a
parquet file whose time column is not called ``timestamp``. Each case runs the real command
line in a subprocess and checks the exit code, the single stderr line and that the
workspace is unchanged. Root ignores file permissions, so the permission cases run the
command with CAP_DAC_OVERRIDE dropped (or are skipped with one line where that fails).
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
import pytest
from test_hostile_io_support import (
    ace_csv,
    assert_one_line,
    needs_permissions,
    regd_csv,
    run,
    snapshot,
)

from agcctl.perftable.regress import BASELINE_DIR


@dataclass(frozen=True)
class Writer:
    """A command and where it writes: a folder (with a file it puts there) or a file."""

    name: str
    args: tuple[str, ...]
    option: str
    folder: bool
    member: str | None = None  # a file the command writes in its folder
    suffix: str = ".json"


WRITERS = (
    Writer("simulate", ("simulate", "--controller", "pjm", "--data", "{ace}"), "--out", True,
           "metrics.json"),
    Writer("mpc", ("mpc", "--data", "{ace}", "--days", "0.01", "--compare", "none"), "--out",
           True, "series.parquet"),
    Writer("train", ("train", "--data", "{ace}", "--stride", "50"), "--out", False,
           suffix=".npz"),
    Writer("data-import", ("data", "import", "{regd}"), "--out", False, suffix=".parquet"),
    Writer("data-real-ace", ("data", "real-ace"), "--out", False, suffix=".parquet"),
    Writer("replay", ("replay", "--interface", "virtual", "--local-emulator", "--lockstep",
                      "--ticks", "3", "--data", "{ace}"), "--out", True, "ticks.csv"),
    Writer("emulator-stats", ("emulator", "--interface", "virtual", "--duration", "0.2"),
           "--stats", False),
    Writer("table-cache", ("table", "--profile", "quick", "--sizes", "size-200mw-15min",
                           "--no-tune"), "--cache", True),
    Writer("calibrate-figures", ("data", "calibrate", "--no-fit", "--check-days", "1"),
           "--figures", True, "psd.png"),
)

CASES = ("file-where-folder-goes", "under-a-file", "read-only-folder", "unsearchable-folder",
         "proc", "sysfs", "folder-where-file-goes")
"""Kinds of unwritable output paths."""


@pytest.fixture
def workspace(tmp_path: Path) -> Path:
    """A folder with inputs, a plain file, a read-only and an unsearchable folder."""
    ace_csv(tmp_path / "ace.csv")
    regd_csv(tmp_path / "regd.csv")
    (tmp_path / "afile").write_text("not a folder\n")
    (tmp_path / "ro").mkdir()
    (tmp_path / "ro" / "old.txt").write_text("old\n")
    (tmp_path / "locked").mkdir()
    (tmp_path / "dir").mkdir()
    yield tmp_path
    for name in ("ro", "locked"):
        (tmp_path / name).chmod(0o755)


def _target(writer: Writer, case: str, ws: Path) -> tuple[str, bool]:
    """The output path of a case and whether it needs permissions to bite."""
    leaf = "out" if writer.folder else f"out{writer.suffix}"
    if case == "file-where-folder-goes":
        return ("afile" if writer.folder else f"afile/{leaf}"), False
    if case == "under-a-file":
        return f"afile/sub/{leaf}", False
    if case == "read-only-folder":
        (ws / "ro").chmod(0o555)
        return ("ro" if writer.folder else f"ro/{leaf}"), True
    if case == "unsearchable-folder":
        (ws / "locked").chmod(0)
        return f"locked/{leaf}", True
    if case == "proc":
        return f"/proc/agcctl-hostile-io/{leaf}", False
    if case == "sysfs":
        return f"/sys/agcctl-hostile-io{'' if writer.folder else writer.suffix}", False
    assert case == "folder-where-file-goes"
    if writer.folder:
        if writer.member is None:
            pytest.skip(f"{writer.name}: its folder has no fixed file names to block")
        (ws / "dir" / writer.member).mkdir()
        return "dir", False
    return "dir", False


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("writer", WRITERS, ids=[w.name for w in WRITERS])
def test_unwritable_output_is_one_line(workspace: Path, writer: Writer, case: str) -> None:
    target, permissions = _target(writer, case, workspace)
    if permissions:
        needs_permissions()
    args = [a.format(ace=workspace / "ace.csv", regd=workspace / "regd.csv")
            for a in writer.args]
    before = snapshot(workspace)
    result = run([*args, writer.option, target], workspace, drop_dac=permissions,
                 timeout=240)
    line = assert_one_line(result)
    assert target in line, line
    for name in ("ro", "locked"):
        (workspace / name).chmod(0o755)
    after = snapshot(workspace)
    for name in ("ro", "locked"):  # the chmod above changed only their modes
        after.pop(name, None)
        before.pop(name, None)
    assert after == before


READERS = (
    ("simulate", ("simulate", "--data", "{input}", "--out", "o")),
    ("mpc", ("mpc", "--data", "{input}", "--days", "0.01", "--out", "o")),
    ("train", ("train", "--data", "{input}", "--out", "o/t.npz")),
    ("data-import", ("data", "import", "{input}", "--out", "o/x.parquet")),
    ("data-info", ("data", "info", "{input}")),
    ("replay", ("replay", "--interface", "virtual", "--local-emulator", "--lockstep",
                "--data", "{input}", "--out", "o")),
)


@pytest.mark.parametrize("reader", READERS, ids=[r[0] for r in READERS])
def test_unreadable_input_is_one_line(tmp_path: Path, reader: tuple) -> None:
    needs_permissions()
    data = ace_csv(tmp_path / "ace.csv")
    data.chmod(0)
    try:
        before = snapshot(tmp_path)
        result = run([a.format(input=data) for a in reader[1]], tmp_path, drop_dac=True)
        assert_one_line(result, contains=str(data))
        assert "ermission denied" in result.stderr
        assert snapshot(tmp_path) == before
    finally:
        data.chmod(0o644)


@pytest.mark.parametrize("reader", READERS, ids=[r[0] for r in READERS])
def test_parquet_time_column_not_called_timestamp(tmp_path: Path, reader: tuple) -> None:
    frame = pd.read_csv(ace_csv(tmp_path / "ace.csv"))
    data = tmp_path / "ace.parquet"
    frame.rename(columns={"timestamp": "time"}).to_parquet(data, index=False)
    if reader[0] == "data-import":  # a RegD file with the same defect
        regd = pd.read_csv(regd_csv(tmp_path / "regd.csv"))
        regd.rename(columns={"timestamp": "Time"}).to_parquet(data, index=False)
    (tmp_path / "ace.csv").unlink()
    before = snapshot(tmp_path)
    result = run([a.format(input=data) for a in reader[1]], tmp_path)
    line = assert_one_line(result, contains=str(data))
    assert "'timestamp'" in line, line
    assert snapshot(tmp_path) == before


def test_unreadable_folder_above_an_input(tmp_path: Path) -> None:
    needs_permissions()
    ace_csv(tmp_path / "ace.csv")
    locked = tmp_path / "locked"
    locked.mkdir()
    os.replace(tmp_path / "ace.csv", locked / "ace.csv")
    locked.chmod(0)
    try:
        result = run(["simulate", "--data", "locked/ace.csv", "--out", "o"], tmp_path,
                     drop_dac=True)
        assert_one_line(result, contains="locked/ace.csv")
        assert not (tmp_path / "o").exists()
    finally:
        locked.chmod(0o755)


def _rega_regd_csv(path: Path) -> Path:
    """A file with RegA and RegD for ``agcctl data reconstruct``."""
    frame = pd.read_csv(regd_csv(path))
    frame["rega"] = 0.5 * frame["regd"]
    frame.to_csv(path, index=False)
    return path


OVERWRITES = (
    ("data-import", ("data", "import", "{input}", "--out", "{out}"), regd_csv),
    ("data-reconstruct", ("data", "reconstruct", "{input}", "--out", "{out}"), _rega_regd_csv),
)


@pytest.mark.parametrize("how", ("same-path", "other-spelling", "hard-link"))
@pytest.mark.parametrize("writer", OVERWRITES, ids=[w[0] for w in OVERWRITES])
def test_output_over_an_input_is_refused(tmp_path: Path, writer: tuple, how: str) -> None:
    source = writer[2](tmp_path / "in.csv")
    out = {"same-path": "in.csv", "other-spelling": f"sub/../{source.name}",
           "hard-link": "link.csv"}[how]
    (tmp_path / "sub").mkdir()
    if how == "hard-link":
        os.link(source, tmp_path / out)
    before = snapshot(tmp_path)
    result = run([a.format(input="in.csv", out=out) for a in writer[1]], tmp_path)
    line = assert_one_line(result, contains=out)
    assert "it is the input file in.csv" in line, line
    assert snapshot(tmp_path) == before


def test_train_and_regress_refuse_writing_over_their_input(tmp_path: Path) -> None:
    (tmp_path / "t.npz").write_bytes(b"not read: refused before")
    shutil.copy(BASELINE_DIR / "table-quick.json", tmp_path / "b.json")
    before = snapshot(tmp_path)
    for args, name in ((["train", "--data", "t.npz", "--out", "t.npz"], "t.npz"),
                       (["regress", "--baseline", "b.json", "--out", "b.json"], "b.json")):
        line = assert_one_line(run(args, tmp_path), contains=f"it is the input file {name}")
        assert f"cannot write {name}" in line, line
    assert snapshot(tmp_path) == before
