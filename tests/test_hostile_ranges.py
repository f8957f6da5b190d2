"""Hostile class 4: numbers at the edge of their range, in a config file or on the command line.

Every numeric config key carries a :class:`agcctl.config.Range` and every numeric option of
the agcctl commands parses through :func:`agcctl.config.option_type`; the members of the
class are each key and each option with NaN, ±inf and values just outside its bounds. Each
must end in exit code 2 and exactly one line on stderr, with no traceback and no output.
The combinations the ranges allow (every size at its largest) must still compute finite
numbers, and an LQR design without a finite solution must be one line naming its keys.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hostile_support import assert_one_line, run_cli, snapshot

from agcctl.cli.app import build_parser, main
from agcctl.config import SECTIONS, Range, field_range

REQUIRED = {"bes": {"power_mw": 200.0, "duration_min": 15.0}}


def ace_csv(folder: Path, n: int = 400, amplitude: float = 100.0) -> Path:
    t = pd.date_range("2026-03-01", periods=n, freq=pd.Timedelta(seconds=2))
    path = folder / "ace.csv"
    pd.DataFrame({"timestamp": t.strftime("%Y-%m-%d %H:%M:%S"),
                  "ace_mw": amplitude * np.sin(np.arange(n) / 50.0)}).to_csv(path, index=False)
    return path


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return repr(value) if not isinstance(value, str) else json.dumps(value)


def write_config(path: Path, section: str, key: str, value) -> Path:
    data = {s: dict(v) for s, v in REQUIRED.items()}
    data.setdefault(section, {})[key] = value
    path.write_text("".join(f"[{s}]\n" + "".join(f"{k} = {toml_value(v)}\n"
                                                 for k, v in kv.items())
                            for s, kv in data.items()), encoding="utf-8")
    return path


def numeric_fields():
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            if isinstance(f.default, (int, float)) and not isinstance(f.default, bool):
                yield section, f


def outside(rng: Range) -> list:
    """Members of the class for one range: NaN, ±inf and values just beyond each bound."""
    if rng.integer:
        return [rng.low - 1, int(rng.high) + 1, 10**30]
    values = [math.nan, math.inf, -math.inf, rng.high * 10 if rng.high > 0 else rng.high + 1]
    if rng.low_open:
        values += [rng.low, rng.low - 1e-300]
    elif rng.low != rng.high:
        values.append(rng.low - max(abs(rng.low), 1e-3) / 10)
    else:
        values += [rng.low * 1.0000001, rng.low / 2]
    return values


CONFIG_MEMBERS = [(section, f.name, value)
                  for section, f in numeric_fields()
                  for value in outside(f.metadata["range"])]
LIST_MEMBERS = [
    ("lqr", "preset_gain", [math.nan, 0.0, 0.0, -8.0]),
    ("lqr", "preset_gain", [math.inf, 0.0, 0.0, -8.0]),
    ("lqr", "preset_gain", [1e7, 0.0, 0.0, -8.0]),
    ("lqr", "preset_gain", [True, 0.0, 0.0, -8.0]),
    ("training", "soc_weight_grid", [60.0, 1e304]),
    ("training", "soc_weight_grid", [60.0, math.nan]),
    ("training", "soc_weight_grid", [-1.0]),
]


def test_every_numeric_config_key_has_a_range():
    for section, f in numeric_fields():
        rng = f.metadata["range"]
        assert isinstance(rng, Range), f"{section}.{f.name}"
        assert rng.contains(f.default), f"{section}.{f.name}: default outside {rng}"
        assert rng.expected and f.metadata["expected"] == rng.expected
        assert field_range(f"{section}.{f.name}") is rng


@pytest.mark.parametrize("section, key, value", CONFIG_MEMBERS + LIST_MEMBERS)
def test_config_value_out_of_range_is_one_line(tmp_path, capsys, section, key, value):
    cfg = write_config(tmp_path / "edge.toml", section, key, value)
    data = ace_csv(tmp_path)
    before = snapshot(tmp_path)
    assert main(["simulate", "--config", str(cfg), "--data", str(data), "--out",
                 str(tmp_path / "out")]) == 2
    assert_one_line(capsys.readouterr().err, str(cfg), f"{section}.{key} = ", "expected")
    assert snapshot(tmp_path) == before


def option_actions():
    """(command path, option, accepted range) of every numeric option of agcctl."""
    found, plain = [], []

    def walk(parser: argparse.ArgumentParser, path: tuple[str, ...]) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, (*path, name))
            elif hasattr(action.type, "accepted"):
                found.append((path, action.option_strings[0], action.type.accepted))
            elif action.type in (int, float):
                plain.append((path[-1], action.option_strings[0]))

    walk(build_parser(), ())
    return found, plain


OPTIONS, PLAIN_OPTIONS = option_actions()


def test_every_numeric_option_uses_a_shared_validator():
    assert not PLAIN_OPTIONS, PLAIN_OPTIONS
    flags = {(path[-1], flag) for path, flag, _ in OPTIONS}
    for expected in [("train", "--soc-weight"), ("train", "--stride"), ("train", "--train-days"),
                     ("train", "--workers"), ("table", "--mpc-days"), ("table", "--trace-day"),
                     ("regress", "--rtol"), ("mpc", "--days"), ("mpc", "--soc-weight"),
                     ("import", "--fill-gaps"), ("calibrate", "--fit-days"),
                     ("calibrate", "--max-evaluations"), ("real-ace", "--seed"),
                     ("replay", "--ticks"), ("replay", "--speed"), ("emulator", "--duration")]:
        assert expected in flags, expected


OPTION_MEMBERS = [(path, flag, text)
                  for path, flag, rng in OPTIONS
                  for text in ["abc", *(repr(v) if isinstance(v, float) else str(v)
                                        for v in outside(rng))]]


@pytest.mark.parametrize("path, flag, text", OPTION_MEMBERS,
                         ids=[f"{' '.join(p)} {f} {t}" for p, f, t in OPTION_MEMBERS])
def test_option_value_out_of_range_is_one_line(tmp_path, capsys, monkeypatch, path, flag, text):
    monkeypatch.chdir(tmp_path)
    assert main([*path, f"{flag}={text}"]) == 2  # "=": argparse reads "-inf" as an option
    assert_one_line(capsys.readouterr().err, f"{flag} ", "expected")
    assert snapshot(tmp_path) == {}


@pytest.mark.parametrize("args, expect", [
    (["train", "--train-days", "1", "--soc-weight", "1e308", "--stride", "60", "--out", "t.npz"],
     "--soc-weight 1e+308: expected a number >= 0 up to 1e12"),
    (["train", "--stride", "0"], "--stride 0: expected a positive integer"),
    (["train", "--train-days", "1e308"], "--train-days 1e+308"),
    (["mpc", "--days", "1e-300"], "--days 1e-300: expected at least one tick"),
    (["table", "--with-mpc", "--mpc-days", "inf"], "--mpc-days inf"),
    (["regress", "--rtol", "nan"], "--rtol nan"),
    (["data", "calibrate", "--fit-seed", "-1"], "--fit-seed -1"),
    (["replay", "--speed", "0"], "--speed 0.0: expected a positive number from 0.001 up to 1e6"),
    (["replay", "--ticks", "1.5"], "--ticks '1.5': expected a positive integer up to 432000000"),
    (["emulator", "--duration", "inf"], "--duration inf: expected a positive number up to 8.64e8"),
])
def test_options_on_the_real_command_line(tmp_path, args, expect):
    (tmp_path / "keep.txt").write_text("untouched")
    before = snapshot(tmp_path)
    done = run_cli(*args, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert_one_line(done.stderr, expect)
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("command, section, key, value", [
    ("simulate", "bes", "power_mw", 1e300),
    ("simulate", "generator", "full_ramp_time_s", 1e-300),
    ("train", "training", "window_ticks", 10**12),
    ("train", "training", "soc_weight", 1e304),
    ("mpc", "mpc", "horizon_ticks", 0),
    ("mpc", "mpc", "cost_scale", math.inf),
    ("lqr", "lqr", "inertia_s", 1e-300),
    ("replay", "runtime", "speed", 1e-300),
])
def test_config_values_on_the_real_command_line(tmp_path, command, section, key, value):
    cfg = write_config(tmp_path / "edge.toml", section, key, value)
    data = ace_csv(tmp_path)
    args = [command, "--config", str(cfg)]
    if command != "lqr":
        args += ["--data", str(data), "--out", str(tmp_path / "out")]
    before = snapshot(tmp_path)
    done = run_cli(*args, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert_one_line(done.stderr, f"{section}.{key} = ", "expected")
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("lqr, method, source", [
    ({"design_ki_per_s": 0.0}, "control.lqr", "lqr"),  # singular Riccati: integrator lost
    ({"design_ki_per_s": 1e6, "design_rega_time_constant_s": 1e-3, "inertia_s": 1e-3},
     "control.dlqr", "dlqr"),  # the ZOH of the design model overflows
])
def test_lqr_design_without_a_finite_solution_is_one_line(tmp_path, lqr, method, source):
    body = ("[bes]\npower_mw = 200.0\nduration_min = 15.0\n[lqr]\n"
            + "".join(f"{k} = {v!r}\n" for k, v in lqr.items()))
    # the preset in use: the design is shown as none, with why, and the command goes on
    shown = tmp_path / "shown.toml"
    shown.write_text(body)
    done = run_cli("lqr", "--config", str(shown), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    row = next(line for line in done.stdout.splitlines()
               if line.strip().startswith(method) and "none:" in line)
    for word in ("no finite solution", "lqr.design_ki_per_s", "lqr.q_soc", "bes.duration_min",
                 "gain_source"):
        assert word in row, row
    # the design in use: one line, exit 2
    used = tmp_path / "used.toml"
    used.write_text(body + f'gain_source = "{source}"\n')
    done = run_cli("lqr", "--config", str(used), cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    line = assert_one_line(done.stderr, method, "no finite solution", "lqr.design_ki_per_s",
                           "lqr.q_soc", "bes.duration_min")
    assert "gain_source" in line


def test_the_largest_sizes_the_ranges_allow_compute_finite_numbers(tmp_path):
    """Products of valid values stay representable: every size and weight at its largest."""
    cfg = tmp_path / "huge.toml"
    cfg.write_text("[bes]\npower_mw = 1e6\nduration_min = 1e6\n"
                   "[generator]\ncapacity_mw = 1e6\n"
                   "[training]\nsoc_weight = 1e12\nmin_bin_windows = 1\ngain_max = 1e6\n")
    data = ace_csv(tmp_path, n=2000, amplitude=1e6)
    out = tmp_path / "t.npz"
    done = run_cli("train", "--config", str(cfg), "--data", str(data), "--stride", "97",
                   "--out", str(out), "--no-progress", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    with np.load(out) as table:
        assert np.all(np.isfinite(table["f_soc"])) and np.all(table["f_soc"] >= 0)
    sim = tmp_path / "sim"
    done = run_cli("simulate", "--config", str(cfg), "--data", str(data), "--fsoc", str(out),
                   "--out", str(sim), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    summary = json.loads((sim / "metrics.json").read_text(),
                         parse_constant=lambda c: pytest.fail(f"{c} in metrics.json"))
    assert all(v is None or math.isfinite(v) for v in summary["metrics"].values())
