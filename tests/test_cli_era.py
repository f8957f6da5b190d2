"""The era of a run: ``--era`` selects the embedded data and the PJM law, and runs say it."""

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest
from hostile_support import assert_one_line, run_cli

from agcctl.cli.options import command_line_era
from agcctl.config import load_config
from agcctl.data import eras
from agcctl.data.ace import load_ace
from agcctl.perftable.regress import BASELINE_DIR, baseline_path


def test_the_embedded_data_of_each_era_is_its_own_surrogate():
    default, old = load_ace(None, "test"), load_ace(None, "test", era="2016")
    assert default.source == f"synthetic {eras.DEFAULT_ERA} surrogate"
    assert old.source == "synthetic 2016 surrogate"
    assert default.values.size == old.values.size == 15 * 43_200
    assert not np.array_equal(default.values, old.values)
    assert default.values.std() > 1.5 * old.values.std()  # the 2020 surrogate is the larger


def test_era_replaces_the_law_and_no_era_keeps_the_configs():
    cfg = load_config("size-200mw-15min")
    assert not eras.ERAS[eras.DEFAULT_ERA].law_differs_from(cfg.pjm)  # default law = era's
    same, era, said = command_line_era(cfg, None)
    assert same is cfg and era is eras.ERAS[eras.DEFAULT_ERA]
    assert said.startswith(f"era {eras.DEFAULT_ERA}: synthetic surrogate") and "post-2017" in said
    old, era, said = command_line_era(cfg, "2016", "ace.csv")
    assert era is eras.ERA_2016 and old.pjm == dataclasses.replace(
        cfg.pjm, conditional=False, neutrality_horizon_s=900.0)
    assert said.startswith("PJM pre-2017 RegD law") and "--era replaces" in said
    # a config that writes the pre-2017 law keeps it without --era and loses it with --era 2020
    mine = dataclasses.replace(cfg, pjm=old.pjm)
    kept, _, said = command_line_era(mine, None)
    assert kept.pjm == old.pjm and "pre-2017" in said and "of the config" in said
    back, _, _ = command_line_era(mine, "2020")
    assert back.pjm == cfg.pjm


def metrics(folder) -> dict:
    return json.loads((folder / "metrics.json").read_text())


def test_simulate_says_and_records_the_era_it_ran(tmp_path):
    runs = {}
    for name, extra in (("default", ()), ("old", ("--era", "2016"))):
        done = run_cli("simulate", "--controller", "pjm", "--out", name, *extra, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        runs[name] = (done.stdout, metrics(tmp_path / name))
    out, summary = runs["default"]
    assert f"era {eras.DEFAULT_ERA}: synthetic surrogate fitted to the" in out
    assert summary["era"] == eras.DEFAULT_ERA and "post-2017" in summary["law"]
    assert summary["data"] == f"synthetic {eras.DEFAULT_ERA} surrogate"
    out, summary = runs["old"]
    assert "era 2016: synthetic surrogate fitted to the 2016-03-01..07 RegD days" in out
    assert summary["era"] == "2016" and summary["law"].startswith("PJM pre-2017 RegD law")
    assert summary["data"] == "synthetic 2016 surrogate"
    assert summary["metrics"]["ace2_mean"] < 0.5 * runs["default"][1]["metrics"]["ace2_mean"]


def test_era_on_a_data_file_changes_the_law_not_the_data(tmp_path):
    w = np.cumsum(np.random.default_rng(3).normal(0, 8, 3000))
    index = pd.date_range("2026-01-01", periods=w.size, freq="2s", name="timestamp")
    pd.DataFrame({"ace_mw": w}, index=index).to_csv(tmp_path / "ace.csv")
    series = {}
    for name, extra in (("mine", ()), ("old", ("--era", "2016"))):
        done = run_cli("simulate", "--controller", "pjm", "--data", "ace.csv", "--out", name,
                       *extra, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        summary = metrics(tmp_path / name)
        assert summary["data"].endswith("ace.csv")
        series[name] = pd.read_parquet(tmp_path / name / "series.parquet")
    assert "era" not in metrics(tmp_path / "mine") and metrics(tmp_path / "old")["era"] == "2016"
    assert "post-2017" in metrics(tmp_path / "mine")["law"]
    assert "pre-2017" in metrics(tmp_path / "old")["law"]
    np.testing.assert_array_equal(series["mine"]["w"], series["old"]["w"])  # the same ACE
    assert not np.array_equal(series["mine"]["regd"], series["old"]["regd"])  # another law


@pytest.mark.parametrize("args, expect", [
    (("simulate", "--era", "2018"), "'2018'"),
    (("table", "--real-data", "--era", "2016"), "--real-data"),
])
def test_bad_era_use_is_one_line_and_exit_2(tmp_path, args, expect):
    done = run_cli(*args, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert "--era" in assert_one_line(done.stderr, expect)
    assert not (tmp_path / "out").exists()


def test_each_era_has_its_own_baseline_file():
    assert baseline_path("quick") == baseline_path("quick", eras.DEFAULT_ERA)
    assert baseline_path("quick") == BASELINE_DIR / "table-quick.json"
    assert baseline_path("full", "2016") == BASELINE_DIR / "table-full-2016.json"
    for profile in ("quick", "full"):  # both ship, for both eras
        assert baseline_path(profile).is_file() and baseline_path(profile, "2016").is_file()


def test_era_span_names_the_rule_change():
    day = pd.Timestamp
    assert eras.era_of_day(day("2017-01-08")) is eras.ERA_2016
    assert eras.era_of_day(day("2017-01-09")) is eras.ERA_2020
    assert eras.era_span(day("2016-03-01"), day("2016-03-07")).startswith("2016 (PJM pre-2017")
    assert eras.era_span(day("2020-07-16"), day("2020-07-22")).startswith("2020 (PJM post-2017")
    assert "spans PJM's RegD rule change of 2017-01-09" in eras.era_span(
        day("2016-12-01"), day("2017-02-01"))
