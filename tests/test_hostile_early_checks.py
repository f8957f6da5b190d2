"""Class 5: what cannot succeed is refused before the work, in one line naming the key or path.

Members: ``emulator --stats`` under a file (it served, then failed to write the report);
``data calibrate --write-params`` of a missing file (it ran the check and wrote three
figures, then failed); ``mpc.horizon_ticks = 1`` (refused at run time without naming the
key); a folder where a cache entry belongs (found only after the work: see
``test_hostile_cache``).
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from test_hostile_io_support import command

from agcctl.config import load_config
from agcctl.errors import ConfigError


def _one_line(result: subprocess.CompletedProcess, *expect: str) -> str:
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1, (result.returncode, result.stderr)
    assert lines[0].startswith("agcctl: error:"), lines
    for text in expect:
        assert text in lines[0], lines[0]
    return lines[0]


def test_emulator_stats_under_a_file_is_refused_before_serving(tmp_path: Path):
    (tmp_path / "file").write_text("a file, not a folder\n")
    result = subprocess.run(command("emulator", "--interface", "virtual", "--channel",
                                    "early-stats", "--duration", "30", "--stats",
                                    "file/emu.json"),
                            cwd=tmp_path, capture_output=True, text=True, timeout=300)
    _one_line(result, "file/emu.json")
    assert "emulator: ready" not in result.stdout


@pytest.mark.real_data
def test_calibrate_write_params_of_a_missing_file_is_refused_before_the_check(tmp_path: Path):
    result = subprocess.run(command("data", "calibrate", "--no-fit", "--check-days", "1",
                                    "--figures", "figs", "--write-params", "missing.toml"),
                            cwd=tmp_path, capture_output=True, text=True, timeout=1200)
    _one_line(result, "missing.toml", "--write-params")
    assert not (tmp_path / "figs").exists() and not (tmp_path / "missing.toml").exists()


@pytest.mark.parametrize("ticks", [1, 0])
def test_an_mpc_horizon_under_two_ticks_is_refused_naming_the_key(tmp_path: Path,
                                                                  ticks: int):
    path = tmp_path / "short.toml"
    path.write_text(f"[bes]\npower_mw = 200.0\nduration_min = 15.0\n"
                    f"[mpc]\nhorizon_ticks = {ticks}\nreplan_ticks = 1\n")
    with pytest.raises(ConfigError, match=f"mpc.horizon_ticks = {ticks}: expected an integer "
                                          ">= 2"):
        load_config(path)
