"""Configuration files: defaults, the six sizes, and validation messages."""

import re
import tomllib

import pytest

from agcctl.config import (
    CONFIG_DIR,
    SIZE_NAMES,
    Config,
    config_from_dict,
    config_to_dict,
    load_config,
)
from agcctl.errors import ConfigError


def test_defaults_file_equals_builtin_defaults():
    data = tomllib.loads((CONFIG_DIR / "defaults.toml").read_text())
    assert data == config_to_dict(Config())


@pytest.mark.parametrize("name", SIZE_NAMES)
def test_size_files_load(name):
    cfg = load_config(name)
    mw, minutes = name.removeprefix("size-").removesuffix("min").split("mw-")
    assert cfg.bes.power_mw == float(mw)
    assert cfg.bes.energy_mwh == pytest.approx(float(mw) * float(minutes) / 60)
    assert cfg.generator.capacity_mw == 400.0


def test_load_by_path_and_default(tmp_path):
    assert load_config().name == "size-200mw-15min"
    p = tmp_path / "mine.toml"
    p.write_text("[bes]\npower_mw = 50\nduration_min = 30\n")
    assert load_config(p).bes.energy_mwh == 25.0


def write(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text("[bes]\npower_mw = 200.0\nduration_min = 15.0\n" + text)
    return p


@pytest.mark.parametrize("text, expected", [
    ("[generator]\ncapacity = 400\n", r"generator\.capacity: unknown key"),
    ("[nonsense]\nx = 1\n", r"unknown section \[nonsense\]"),
    ("[generator]\ncapacity_mw = -400.0\n", r"generator\.capacity_mw = -400\.0: expected a "
     r"positive number"),
    ("[bes.x]\n", r"bes\.x: unknown key"),
    ("[agc]\nki_per_min = \"fast\"\n", r"agc\.ki_per_min = 'fast': expected a number"),
    ("[lqr]\ngain_source = \"magic\"\n", r"lqr\.gain_source = 'magic': expected one of"),
    ("[lqr]\npreset_gain = [1, 2]\n", r"lqr\.preset_gain = \[1, 2\]: expected a list of 4"),
    ("[lookup]\nbins = 0\n", r"lookup\.bins = 0: expected a positive integer"),
    ("[pjm]\nconditional = 1\n", r"pjm\.conditional = 1: expected true or false"),
    ("[simulation]\ndt_s = nan\n", r"simulation\.dt_s = nan: expected a finite number"),
])
def test_validation_names_file_key_and_value(tmp_path, text, expected):
    p = write(tmp_path, text)
    with pytest.raises(ConfigError, match=expected) as info:
        load_config(p)
    assert str(p) in str(info.value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("key, value", [
    ("charge_efficiency", 0.0), ("charge_efficiency", 1.2), ("discharge_efficiency", -0.5),
    ("power_mw", -10.0), ("duration_min", 0.0), ("soc_min_fraction", 1.5),
])
def test_bes_ranges(tmp_path, key, value):
    data = {"bes": {"power_mw": 200.0, "duration_min": 15.0, key: value}}
    with pytest.raises(ConfigError, match=rf"bes\.{key} = {value!r}"):
        config_from_dict(data, source="x.toml")


def test_missing_required_key(tmp_path):
    p = tmp_path / "m.toml"
    p.write_text("[bes]\npower_mw = 200.0\n")
    with pytest.raises(ConfigError, match=r"bes\.duration_min: missing required key"):
        load_config(p)


def test_inconsistent_soc_bounds():
    data = {"bes": {"power_mw": 1.0, "duration_min": 1.0, "soc_min_fraction": 0.8,
                    "soc_max_fraction": 0.2}}
    with pytest.raises(ConfigError, match="soc_min_fraction"):
        config_from_dict(data)


@pytest.mark.parametrize("mpc, message", [
    ({"max_iter": 1}, "mpc.max_iter = 1: expected an integer >= 100 up to 1000000000"),
    ({"max_iter": 50}, "mpc.max_iter = 50: expected"),
    ({"eps_abs": 1e-300}, "mpc.eps_abs = 1e-300: expected a number from 1e-9 up to 1"),
    ({"eps_rel": 1e-10}, "mpc.eps_rel = 1e-10: expected a number from 1e-9"),
    ({"time_budget_s": 1e-9}, "mpc.time_budget_s = 1e-09: expected 0 (no budget) or at least "
                              "0.1 s"),
    ({"time_budget_s": 0.05}, "mpc.time_budget_s = 0.05: expected 0"),
    ({"check_termination": 200, "max_iter": 100},
     "mpc.check_termination = 200: expected at most mpc.max_iter = 100"),
    ({"cost_scale": 1e-300}, "mpc.cost_scale = 1e-300: expected a number from 1 up to 1e12"),
    ({"horizon_ticks": 1, "replan_ticks": 1}, "mpc.horizon_ticks = 1: expected"),
    ({"table_days": 1e-9}, "mpc.table_days = 1e-09: expected at least one tick of 2 s"),
    ({"error_days": 1e-9}, "mpc.error_days = 1e-09: expected at least one tick of 2 s"),
    ({"piece_days": 1e-9}, "mpc.piece_days = 1e-09: expected at least one tick of 2 s"),
    ({"piece_days": -1.0}, "mpc.piece_days = -1.0: expected 0 (one chained replay) or"),
    ({"horizon_ticks": 2, "replan_ticks": 2},
     "mpc.table_replan_ticks = 3: expected at most mpc.horizon_ticks = 2"),
])
def test_mpc_settings_that_cannot_work_are_refused(mpc, message):
    data = {"bes": {"power_mw": 1.0, "duration_min": 1.0}, "mpc": mpc}
    with pytest.raises(ConfigError, match="^x\\.toml: " + re.escape(message)):
        config_from_dict(data, source="x.toml")


def test_mpc_settings_at_their_limits_load():
    data = {"bes": {"power_mw": 1.0, "duration_min": 1.0},
            "mpc": {"max_iter": 100, "check_termination": 100, "eps_abs": 1e-9,
                    "eps_rel": 1e-9, "time_budget_s": 0.1, "cost_scale": 1.0,
                    "horizon_ticks": 2, "replan_ticks": 2, "table_replan_ticks": 2,
                    "table_days": 2 / 86400, "error_days": 2 / 86400, "piece_days": 2 / 86400,
                    "warmup_ticks": 0}}
    assert config_from_dict(data).mpc.horizon_ticks == 2
    data["mpc"]["time_budget_s"] = 0.0  # no budget
    assert config_from_dict(data).mpc.time_budget_s == 0.0


def test_replanning_less_often_than_the_horizon_is_refused():
    # the plan would run out before the next one: PJM's moves in between, under the MPC's name
    data = {"bes": {"power_mw": 1.0, "duration_min": 1.0},
            "mpc": {"horizon_ticks": 450, "replan_ticks": 451}}
    with pytest.raises(ConfigError, match=r"x\.toml: mpc\.replan_ticks = 451: expected at most "
                       r"mpc\.horizon_ticks = 450"):
        config_from_dict(data, source="x.toml")
    data["mpc"]["replan_ticks"] = 450
    assert config_from_dict(data).mpc.replan_ticks == 450


def test_not_found_and_not_toml(tmp_path):
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="is a folder; expected a TOML config file or one of: "
                       "size-200mw-15min"):
        load_config(tmp_path)
    p = tmp_path / "x.toml"
    p.write_text("[bes\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(p)
