"""The trained f_SoC tables that ship with agcctl, and the command line that runs them."""

import json

import numpy as np
import pandas as pd
import pytest
from hostile_support import run_cli

from agcctl.cli.options import command_line_table
from agcctl.config import SIZE_NAMES, load_config
from agcctl.controllers import build_controller
from agcctl.controllers.lookup import shipped_table_path
from agcctl.data.eras import DEFAULT_ERA
from agcctl.fsoc_file import check_compatible, read_table_file
from agcctl.model.loop import Plant, PlantState
from agcctl.sim.simulate import simulate


@pytest.mark.parametrize("size", SIZE_NAMES)
def test_every_size_ships_a_full_profile_table_trained_for_its_own_config(size):
    cfg = load_config(size)
    path = shipped_table_path(cfg)
    stored = read_table_file(path)  # a missing or damaged file is a one-line ConfigError
    check_compatible(stored, cfg, path)  # a plant or law default changed: regenerate them
    assert stored.f_soc.shape == (cfg.lookup.bins,)
    # the full profile: the 30 training days of the default data, every window start
    assert stored.metadata["data"] == {**stored.metadata["data"], "ticks": 30 * 43_200,
                                       "source": f"synthetic {DEFAULT_ERA} surrogate"}
    assert stored.metadata["training"]["stride"] == 1
    table, said = command_line_table(cfg, None)
    np.testing.assert_array_equal(table, stored.f_soc)
    assert said.startswith(f"trained f_SoC shipped with agcctl ({size}.npz")


def write_ace(folder, seed: int, ticks: int) -> np.ndarray:
    """A random-walk ACE record at 2 s as ``folder/ace.csv``; returns it."""
    w = np.cumsum(np.random.default_rng(seed).normal(0, 8, ticks))
    index = pd.date_range("2026-01-01", periods=w.size, freq="2s", name="timestamp")
    pd.DataFrame({"ace_mw": w}, index=index).to_csv(folder / "ace.csv")
    return w


def test_simulate_runs_the_shipped_table_and_says_so(tmp_path):
    cfg = load_config("size-300mw-15min")
    w = write_ace(tmp_path, 5, 4000)
    done = run_cli("simulate", "--config", "size-300mw-15min", "--data", "ace.csv",
                   "--split", "all", "--out", "out", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "trained f_SoC shipped with agcctl (size-300mw-15min.npz" in done.stdout
    summary = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert summary["fsoc"].startswith("trained f_SoC shipped")
    series = pd.read_parquet(tmp_path / "out" / "series.parquet")
    shipped = read_table_file(shipped_table_path(cfg)).f_soc
    expected = simulate(build_controller(cfg, "lookup", shipped), w, Plant.from_config(cfg),
                        PlantState.from_config(cfg))
    np.testing.assert_array_equal(series["regd"].to_numpy(), expected["regd"])


def test_a_config_without_a_shipped_table_runs_the_constant_and_says_why(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text("[bes]\npower_mw = 250.0\nduration_min = 15.0\n")
    table, said = command_line_table(load_config(path), None)
    assert table is None and said == ("constant f_SoC = lookup.constant_gain = 8 MW/MWh "
                                      "(no trained table ships for 'mine')")
    other = tmp_path / "size-200mw-15min.toml"  # a shipped name, another plant
    other.write_text("[bes]\npower_mw = 200.0\nduration_min = 15.0\n[agc]\nki_per_min = 0.3\n")
    table, said = command_line_table(load_config(other), None)
    assert table is None and "was trained for another plant or law" in said


@pytest.mark.parametrize("size", SIZE_NAMES)
def test_every_size_ships_its_designed_gains_stable_in_the_2s_loop(size):
    from agcctl.analysis import fast_radius, linearize
    from agcctl.cli.options import designed_gains

    cfg = load_config(size)
    designed, table, said = designed_gains(cfg)
    assert (designed.lookup.kp, designed.lookup.ki_per_min) != (cfg.lookup.kp,
                                                                cfg.lookup.ki_per_min)
    assert said.startswith("gains designed for the 2-s loop, K^D_p = ")
    loop = linearize(build_controller(designed, "lookup", table), Plant.from_config(designed))
    assert fast_radius(np.linalg.eigvals(loop.a)) <= cfg.training.max_fast_radius


def test_simulate_and_analyze_run_the_designed_gains_and_say_so(tmp_path):
    from agcctl.cli.options import designed_gains

    cfg = load_config("size-400mw-15min")
    w = write_ace(tmp_path, 6, 3000)
    done = run_cli("simulate", "--config", "size-400mw-15min", "--data", "ace.csv", "--split",
                   "all", "--gains", "designed", "--out", "out", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "gains designed for the 2-s loop" in done.stdout
    designed, table, _ = designed_gains(cfg)
    expected = simulate(build_controller(designed, "lookup", table), w, Plant.from_config(cfg),
                        PlantState.from_config(cfg))
    series = pd.read_parquet(tmp_path / "out" / "series.parquet")
    np.testing.assert_array_equal(series["regd"].to_numpy(), expected["regd"])
    done = run_cli("analyze", "--config", "size-400mw-15min", "--gains", "designed", "--json",
                   cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["fast_radius"] <= 0.9
    refused = run_cli("simulate", "--controller", "pjm", "--gains", "designed", cwd=tmp_path)
    assert refused.returncode == 2 and "--gains designed: only for --controller lookup" in \
        refused.stderr
