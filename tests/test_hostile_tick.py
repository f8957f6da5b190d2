"""Hostile class 2: a configured tick that is not the time step of the ACE data.

Every data file is read at PJM's 2-s step (the readers refuse any other) and the synthetic
default is sampled at it, so the loop's tick ``simulation.dt_s`` must be 2.0; before, a
config with ``dt_s = 5`` simulated 2-s samples as 5-s ticks without a word. The members are
each command that runs the loop on ACE data (simulate, train, table, regress, mpc, replay,
data reconstruct) with a config whose tick differs from the data's; each must stop with
exit code 2 and one line naming ``simulation.dt_s``, leaving its output folder as it was.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hostile_support import assert_one_line, run_cli, snapshot

from agcctl.config import TICK, config_from_dict
from agcctl.errors import ConfigError, DataError
from agcctl.timebase import STEP_S


def test_the_config_tick_is_the_time_base_step():
    assert TICK.low == TICK.high == float(STEP_S)


@pytest.mark.parametrize("dt", [5.0, 1.0, 2.5, 2.000001, 1.9999999, 4])
def test_a_tick_other_than_the_data_step_is_refused(dt):
    data = {"bes": {"power_mw": 200.0, "duration_min": 15.0}, "simulation": {"dt_s": dt}}
    with pytest.raises(ConfigError, match=rf"x\.toml: simulation\.dt_s = {dt!r}: expected "
                       r"2\.0, the time step of the ACE data") as info:
        config_from_dict(data, source="x.toml")
    assert "\n" not in str(info.value)


def test_the_data_step_itself_is_accepted():
    data = {"bes": {"power_mw": 200.0, "duration_min": 15.0}, "simulation": {"dt_s": 2}}
    assert config_from_dict(data).simulation.dt_s == 2.0


@pytest.fixture
def inputs(tmp_path):
    """A 2-s ACE file, a config with a 5-s tick and an output folder with an old file."""
    n = 3000
    t = pd.date_range("2026-03-01", periods=n, freq=pd.Timedelta(seconds=2))
    frame = pd.DataFrame({"timestamp": t.strftime("%Y-%m-%d %H:%M:%S"),
                          "ace_mw": 100.0 * np.sin(np.arange(n) / 50.0),
                          "rega": 0.1 * np.sin(np.arange(n) / 80.0),
                          "regd": 0.2 * np.sin(np.arange(n) / 20.0)})
    frame[["timestamp", "ace_mw"]].to_csv(tmp_path / "ace.csv", index=False)
    frame[["timestamp", "rega", "regd"]].to_csv(tmp_path / "signals.csv", index=False)
    cfg = tmp_path / "tick5.toml"
    cfg.write_text("[bes]\npower_mw = 200.0\nduration_min = 15.0\n[simulation]\ndt_s = 5.0\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / "metrics.json").write_text("{\"old\": true}\n")
    return tmp_path, cfg


COMMANDS = {
    "simulate": ["simulate", "--config", "{cfg}", "--data", "{dir}/ace.csv", "--out", "{out}"],
    "simulate-default-data": ["simulate", "--config", "{cfg}", "--out", "{out}"],
    "train": ["train", "--config", "{cfg}", "--data", "{dir}/ace.csv", "--out",
              "{out}/t.npz"],
    "tune": ["tune", "--config", "{cfg}", "--data", "{dir}/ace.csv", "--out", "{out}/t.toml"],
    "table": ["table", "--profile", "quick", "--sizes", "{cfg}", "--data", "{dir}/ace.csv",
              "--train-days", "0.03", "--no-cache", "--out", "{out}"],
    "regress": ["regress", "--sizes", "{cfg}", "--data", "{dir}/ace.csv", "--train-days",
                "0.03", "--update-baseline", "--baseline", "{out}/b.json"],
    "mpc": ["mpc", "--config", "{cfg}", "--data", "{dir}/ace.csv", "--days", "0.001", "--out",
            "{out}"],
    "replay": ["replay", "--config", "{cfg}", "--data", "{dir}/ace.csv", "--interface",
               "virtual", "--local-emulator", "--lockstep", "--ticks", "50", "--out", "{out}",
               "--no-progress"],
    "data-reconstruct": ["data", "reconstruct", "{dir}/signals.csv", "--config", "{cfg}",
                         "--out", "{out}/ace.csv"],
}


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_on_ace_data_stops_on_a_mismatched_tick(inputs, command):
    folder, cfg = inputs
    args = [a.format(cfg=cfg, dir=folder, out=folder / "out") for a in COMMANDS[command]]
    before = snapshot(folder)
    done = run_cli(*args, cwd=folder)
    assert done.returncode == 2, done.stderr
    assert_one_line(done.stderr, str(cfg), "simulation.dt_s = 5.0: expected 2.0",
                    "time step of the ACE data")
    assert snapshot(folder) == before


def test_a_synthetic_default_at_another_step_is_refused(monkeypatch):
    import agcctl.data.ace as inputs

    index = pd.date_range("2026-03-01", periods=100, freq=pd.Timedelta(seconds=1),
                          name="timestamp")
    monkeypatch.setattr(inputs, "default_dataset",
                        lambda **_: pd.DataFrame({"ace_mw": np.zeros(100)}, index=index))
    with pytest.raises(DataError, match=r"synthetic 2020 surrogate: time step 1 s .* expected 2 s"):
        inputs.load_ace(None)
