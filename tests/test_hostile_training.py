"""Hostile class 1: training must never write a number it did not compute.

The report: ``agcctl train --train-days 1 --soc-weight 1e308 --stride 60 --out t.npz`` wrote
gains of 6.9e-310 and exited 0 — every window cost overflowed to inf, the search never
improved on its inf start, and the gains came from uninitialised memory. The members: a w_e
that overflows the window cost, from the option, the config or the tuning grid; ACE that
overflows it; and, below the command line, a kernel run whose costs are not finite (the
backstop that names the window). Each must end in exit code 2 and one line, or a
TrainingError naming the window, never in a table.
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

from agcctl.config import load_config
from agcctl.controllers.lookup import lookup_params
from agcctl.errors import ConfigError, TrainingError
from agcctl.model.loop import Plant
from agcctl.parallel import LocalExecutor
from agcctl.training.fit import fit_table
from agcctl.training.initial import initial_states, window_starts
from agcctl.training.search import solve_windows
from agcctl.training.train import search_params, solve, solve_weights, train
from agcctl.training.tuning import TuningPoint, TuningResult


def ace_csv(folder: Path, values: np.ndarray, name: str = "ace.csv") -> Path:
    t = pd.date_range("2026-03-01", periods=values.size, freq=pd.Timedelta(seconds=2))
    path = folder / name
    pd.DataFrame({"timestamp": t.strftime("%Y-%m-%d %H:%M:%S"), "ace_mw": values}).to_csv(
        path, index=False)
    return path


def config_file(folder: Path, text: str) -> Path:
    path = folder / "c.toml"
    path.write_text("[bes]\npower_mw = 200.0\nduration_min = 15.0\n" + text)
    return path


@pytest.fixture
def folder(tmp_path):
    """A work folder holding an old table that a refused training must leave as it was."""
    (tmp_path / "t.npz").write_bytes(b"an old table")
    return tmp_path


MEMBERS = [
    # the reported command
    (["train", "--train-days", "1", "--soc-weight", "1e308", "--stride", "60", "--out",
      "t.npz"], "--soc-weight 1e+308"),
    (["train", "--train-days", "1", "--soc-weight", "1e304", "--out", "t.npz"],
     "--soc-weight 1e+304"),
    (["train", "--train-days", "1", "--soc-weight", "inf", "--out", "t.npz"], "--soc-weight inf"),
    (["train", "--train-days", "1", "--soc-weight", "nan", "--out", "t.npz"], "--soc-weight nan"),
    (["train", "--train-days", "1", "--tune", "--soc-weights", "10,1e304", "--out", "t.npz"],
     "--soc-weights: w_e = 1e+304"),
    (["table", "--profile", "quick", "--soc-weights", "1e308", "--out", "t.npz"],
     "--soc-weights: w_e = 1e+308"),
]


@pytest.mark.parametrize("args, expect", MEMBERS, ids=[" ".join(a[:5]) for a, _ in MEMBERS])
def test_overflowing_soc_weight_on_the_command_line(folder, args, expect):
    before = snapshot(folder)
    done = run_cli(*args, cwd=folder)
    assert done.returncode == 2, done.stderr
    assert_one_line(done.stderr, expect, "expected")
    assert snapshot(folder) == before


@pytest.mark.parametrize("text, args, expect", [
    ("[training]\nsoc_weight = 1e304\n", ["train"], "training.soc_weight = 1e+304"),
    ("[training]\nsoc_weight_grid = [60.0, 1e304]\n", ["train", "--tune"],
     "training.soc_weight_grid = [60.0, 1e+304]"),
    ("[training]\nsoc_weight = 1e304\n", ["table", "--no-tune"], "training.soc_weight"),
    ("[training]\ngain_max = 1e308\n", ["train"], "training.gain_max = 1e+308"),
    ("[training]\nreference_gain = inf\n", ["train"], "training.reference_gain = inf"),
])
def test_overflowing_settings_in_the_config(folder, text, args, expect):
    cfg = config_file(folder, text)
    where = (["--config", str(cfg)] if args[0] == "train" else ["--sizes", str(cfg)])
    before = snapshot(folder)
    done = run_cli(*args, *where, "--out", str(folder / "t.npz"), cwd=folder)
    assert done.returncode == 2, done.stderr
    assert_one_line(done.stderr, str(cfg), expect)
    assert snapshot(folder) == before


@pytest.mark.parametrize("value", [1e200, -1e300, 2e6])
def test_overflowing_ace_in_the_training_data(folder, value):
    w = 100.0 * np.sin(np.arange(3000) / 50.0)
    w[1234] = value
    data = ace_csv(folder, w)
    before = snapshot(folder)
    done = run_cli("train", "--data", str(data), "--out", str(folder / "t.npz"), cwd=folder)
    assert done.returncode == 2, done.stderr
    assert_one_line(done.stderr, "ace.csv", "row 1236", "'ace_mw'", "physical range")
    assert snapshot(folder) == before


@pytest.fixture(scope="module")
def setup():
    cfg = load_config("size-200mw-15min")
    w = synthetic_w(2_000, seed=3)
    plant, law = Plant.from_config(cfg), lookup_params(cfg)
    t0 = window_starts(w.size, cfg.training.window_ticks, 97)
    return cfg, w, plant, law, t0, initial_states(w, t0, cfg, plant, law)


def test_the_kernel_keeps_the_cost_that_overflowed_and_its_gain(setup):
    cfg, w, plant, law, t0, states = setup
    search = search_params(cfg)._replace(soc_weight=1e308)
    gains, costs = np.full(t0.size, -1.0), np.full(t0.size, -1.0)
    solve_windows(w, t0, states, cfg.training.window_ticks, search, plant, law, gains, costs)
    # every window overflows at the first gain evaluated (K_e = 0): that is what it holds,
    # the same on every run, not a number from uninitialised memory
    assert np.all(np.isinf(costs)) and np.all(gains == 0.0)


def test_solve_refuses_windows_whose_cost_is_not_finite(setup):
    cfg, w, plant, law, t0, states = setup
    search = search_params(cfg)._replace(soc_weight=1e308)
    with pytest.raises(TrainingError, match=r"training window 0 \(t0 = tick 0 of the training "
                       r"data\).* is inf at K_e = 0 MW/MWh with w_e = 1e\+308") as info:
        solve(w, t0, states, cfg, search, LocalExecutor(1))
    assert "\n" not in str(info.value)


def test_weights_searched_together_name_the_first_that_overflows(setup):
    cfg, w, plant, law, t0, states = setup
    with pytest.raises(TrainingError, match=r"training window 0 .* with w_e = 1e\+308"):
        solve_weights(w, t0, states, cfg, search_params(cfg), [60.0, 1e308, 1e307],
                      LocalExecutor(1))


def test_solve_refuses_a_nan_state_naming_its_window(setup):
    cfg, w, plant, law, t0, states = setup
    bad = states.copy()
    bad[3, 5] = np.nan  # the SoC at the start of window 5
    with pytest.raises(TrainingError, match=rf"training window 5 \(t0 = tick {t0[5]} .* is nan"):
        solve(w, t0, bad, cfg, search_params(cfg), LocalExecutor(1))


def test_fit_refuses_gains_that_are_not_finite(setup):
    cfg, *_ = setup
    with pytest.raises(TrainingError, match=r"training window 1: its K_e is nan"):
        fit_table(np.array([10.0, 20.0]), np.array([1.0, np.nan]), lookup_params(cfg), 1)


def test_train_refuses_an_overflowing_weight_given_to_the_api(setup):
    cfg, w, *_ = setup
    with pytest.raises(ConfigError, match=r"soc_weight 1e\+308: expected a number >= 0"):
        train(cfg, w, soc_weight=1e308, stride=97, executor=LocalExecutor(1))


def test_training_at_the_largest_weight_gives_finite_computed_gains(setup):
    cfg, w, *_ = setup
    cfg = dataclasses.replace(cfg, training=dataclasses.replace(cfg.training, min_bin_windows=1))
    one = train(cfg, w, soc_weight=1e12, stride=97, executor=LocalExecutor(1))
    two = train(cfg, w, soc_weight=1e12, stride=97, executor=LocalExecutor(2))
    assert np.all(np.isfinite(one.costs)) and np.all((one.gains >= 0)
                                                     & (one.gains <= cfg.training.gain_max))
    np.testing.assert_array_equal(one.f_soc, two.f_soc)


def test_tuning_result_is_strict_json_with_a_dominated_point():
    result = TuningResult((TuningPoint(1.0, 10.0, 2.0, 0.0, True),
                           TuningPoint(3.0, 11.0, 3.0, float("nan"), False)), 1.0,
                          {"pjm": (12.0, 4.0)}, 60)
    text = json.dumps(result.to_dict(), allow_nan=False)
    back = TuningResult.from_dict(json.loads(text))
    assert back.points[0] == result.points[0] and np.isnan(back.points[1].score)
