"""Class 1: a cache entry that does not hold what its name says is never believed.

Members: a dataset of another length (or another era) under a key; a dataset edited (NaN);
a tuning entry whose ``chosen`` was changed to another grid value, set to NaN or off the
grid, or whose ``references`` is no mapping; a table entry of another w_e under the key;
an entry of an older agcctl (no stamp); a folder where an entry belongs. Each is rebuilt
with one warning line naming the file, or (the folder) refused before any work with one
error line naming it.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from agcctl.config import load_config
from agcctl.data.synthetic import default_dataset
from agcctl.errors import AgcctlError
from agcctl.fsoc_file import compatibility_key, make_table_file
from agcctl.perftable.run import TableCache
from agcctl.timebase import STEP_S, day_ticks
from agcctl.training.tuning import TuningPoint, TuningResult

DAY = day_ticks(1, STEP_S)


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("AGCCTL_CACHE", str(folder))
    return folder


def _entries(folder: Path) -> list[Path]:
    return sorted(folder.rglob("*.parquet"))


def _one_warning(err: str, path: Path) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("agcctl: warning: cache entry ") and str(path) in lines[0], err


def test_a_dataset_of_another_length_under_the_key_is_rebuilt(cache, capsys):
    default_dataset(1)
    (short,) = _entries(cache)
    default_dataset(2)
    (long,) = set(_entries(cache)) - {short}
    shutil.copyfile(short, long)  # the 1-day file under the 2-day key
    capsys.readouterr()
    frame = default_dataset(2)
    assert len(frame) == 2 * DAY
    _one_warning(capsys.readouterr().err, long)
    assert len(default_dataset(2)) == 2 * DAY  # rebuilt: believed from now on, silently
    assert capsys.readouterr().err == ""


def test_a_dataset_of_another_era_under_the_key_is_rebuilt(cache, capsys):
    a = default_dataset(1, era="2016")
    b = default_dataset(1, era="2020")
    assert not np.array_equal(a["ace_mw"], b["ace_mw"])
    first, second = _entries(cache)
    shutil.copyfile(first, second)
    capsys.readouterr()
    again = {era: default_dataset(1, era=era)["ace_mw"].to_numpy() for era in ("2016", "2020")}
    assert np.array_equal(again["2016"], a["ace_mw"])
    assert np.array_equal(again["2020"], b["ace_mw"])
    _one_warning(capsys.readouterr().err, second)


def test_an_edited_dataset_is_rebuilt(cache, capsys):
    clean = default_dataset(1)
    (path,) = _entries(cache)
    table = pq.read_table(path)  # keep its stamp, change one value
    values = table.column("ace_mw").to_numpy().copy()
    values[100] = np.nan
    pq.write_table(table.set_column(table.schema.get_field_index("ace_mw"), "ace_mw",
                                    pa.array(values)), path)
    capsys.readouterr()
    frame = default_dataset(1)
    assert np.all(np.isfinite(frame["ace_mw"])) and frame.equals(clean)
    _one_warning(capsys.readouterr().err, path)


def test_a_dataset_without_a_stamp_is_rebuilt(cache, capsys):
    clean = default_dataset(1)
    (path,) = _entries(cache)
    clean.to_parquet(path)  # as an older agcctl wrote it
    capsys.readouterr()
    assert default_dataset(1).equals(clean)
    err = capsys.readouterr().err
    _one_warning(err, path)
    assert "no provenance stamp" in err


def test_a_folder_for_a_dataset_is_refused_before_the_work(cache, monkeypatch):
    default_dataset(1)
    (path,) = _entries(cache)
    path.unlink()
    path.mkdir()
    monkeypatch.setattr("agcctl.data.synthetic.generate_ace",
                        lambda *a, **k: pytest.fail("generated before refusing"))
    with pytest.raises(AgcctlError, match="cache entry .*is a folder") as info:
        default_dataset(1)
    assert str(path) in str(info.value)


CFG = load_config()
W = np.linspace(-50.0, 50.0, 500)
SETTINGS = {"soc_weight_grid": [0.0, 1.0, 3.0], "stride": 60}


def _tuning(chosen: float = 1.0) -> TuningResult:
    points = tuple(TuningPoint(v, 10.0 - v, 1.0 + v, 0.1 * v, True) for v in (0.0, 1.0, 3.0))
    return TuningResult(points, chosen, {"pjm": (12.0, 4.0), "lqr": (11.0, 5.0)}, 60)


class _Counting:
    """A ``compute`` that records that it ran."""

    def __init__(self, result):
        self.result, self.calls = result, 0

    def __call__(self):
        self.calls += 1
        return self.result


def _tuning_entry(folder: Path) -> Path:
    compute = _Counting(_tuning())
    TableCache(folder).tuning(CFG, SETTINGS, W, compute)
    assert compute.calls == 1
    (path,) = folder.glob("tuning-*.json")
    return path


EDITS = {
    "chosen another grid value": lambda r: r.__setitem__("chosen", 3.0),
    "chosen NaN": lambda r: r.__setitem__("chosen", float("nan")),
    "chosen off the grid": lambda r: r.__setitem__("chosen", 301.0),
    "references a list": lambda r: r.__setitem__("references", []),
    "points missing": lambda r: r.pop("points"),
}


@pytest.mark.parametrize("edit", list(EDITS), ids=list(EDITS))
def test_an_edited_tuning_entry_is_rebuilt(tmp_path, capsys, edit):
    path = _tuning_entry(tmp_path)
    entry = json.loads(path.read_text())
    EDITS[edit](entry["result"])
    path.write_text(json.dumps(entry))
    compute = _Counting(_tuning())
    capsys.readouterr()
    result = TableCache(tmp_path).tuning(CFG, SETTINGS, W, compute)
    assert compute.calls == 1 and result.chosen == 1.0
    _one_warning(capsys.readouterr().err, path)
    compute = _Counting(_tuning())
    assert TableCache(tmp_path).tuning(CFG, SETTINGS, W, compute).chosen == 1.0
    assert compute.calls == 0 and capsys.readouterr().err == ""  # rebuilt and believed


def test_a_tuning_entry_of_an_older_agcctl_is_rebuilt(tmp_path, capsys):
    path = _tuning_entry(tmp_path)
    path.write_text(json.dumps(_tuning(3.0).to_dict()))  # no stamp, another choice
    compute = _Counting(_tuning())
    capsys.readouterr()
    assert TableCache(tmp_path).tuning(CFG, SETTINGS, W, compute).chosen == 1.0
    assert compute.calls == 1
    _one_warning(capsys.readouterr().err, path)


def test_a_tuning_entry_of_other_settings_under_the_key_is_rebuilt(tmp_path, capsys):
    path = _tuning_entry(tmp_path)
    other = {**SETTINGS, "stride": 120}
    TableCache(tmp_path).tuning(CFG, other, W, _Counting(_tuning(3.0)))
    (other_path,) = set(tmp_path.glob("tuning-*.json")) - {path}
    shutil.copyfile(other_path, path)
    compute = _Counting(_tuning())
    capsys.readouterr()
    assert TableCache(tmp_path).tuning(CFG, SETTINGS, W, compute).chosen == 1.0
    assert compute.calls == 1
    _one_warning(capsys.readouterr().err, path)


def test_a_chosen_w_e_off_the_grid_cannot_be_made():
    with pytest.raises(ValueError, match="not on its grid"):
        _tuning(301.0)


class _Trained:
    """What ``TableCache.table`` computes: something with a ``table_file()``."""

    def __init__(self, soc_weight: float):
        bins = CFG.lookup.bins
        training = {"soc_weight": soc_weight, "stride": 60}
        self.file = make_table_file(
            np.full(bins, 0.5 + soc_weight), np.full(bins, 5), np.full(bins, 0.5 + soc_weight),
            {"config_name": CFG.name, "config": {}, "compatibility": compatibility_key(CFG),
             "training": training, "soc_weight": soc_weight,
             "window_ticks": CFG.training.window_ticks, "windows": 10, "thin_bins": 0,
             "data": {"fingerprint": "x", "ticks": int(W.size), "source": "test"},
             "code": {"agcctl": "test"}})

    def table_file(self):
        return self.file


def test_a_table_of_another_w_e_under_the_key_is_rebuilt(tmp_path, capsys):
    cache = TableCache(tmp_path)
    settings = {"soc_weight": 1.0, "stride": 60}
    table, cached = cache.table(CFG, settings, W, _Counting(_Trained(1.0)))
    assert not cached
    (path,) = tmp_path.glob("table-*.npz")
    cache.table(CFG, {**settings, "soc_weight": 3.0}, W, _Counting(_Trained(3.0)))
    (other,) = set(tmp_path.glob("table-*.npz")) - {path}
    shutil.copyfile(other, path)
    compute = _Counting(_Trained(1.0))
    capsys.readouterr()
    again, cached = cache.table(CFG, settings, W, compute)
    assert compute.calls == 1 and not cached
    np.testing.assert_array_equal(again.f_soc, table.f_soc)
    _one_warning(capsys.readouterr().err, path)
    believed, cached = cache.table(CFG, settings, W, _Counting(_Trained(1.0)))
    assert cached and believed.metadata == table.metadata  # the stamp stays in the cache
    np.testing.assert_array_equal(believed.f_soc, table.f_soc)


def test_a_folder_for_a_table_entry_is_refused_before_the_work(tmp_path):
    cache = TableCache(tmp_path)
    settings = {"soc_weight": 1.0, "stride": 60}
    cache.table(CFG, settings, W, _Counting(_Trained(1.0)))
    (path,) = tmp_path.glob("table-*.npz")
    path.unlink()
    path.mkdir()
    compute = _Counting(_Trained(1.0))
    with pytest.raises(AgcctlError, match="is a folder") as info:
        cache.table(CFG, settings, W, compute)
    assert compute.calls == 0 and str(path) in str(info.value)
