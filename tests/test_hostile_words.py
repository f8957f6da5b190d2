"""Class 6: the words of a message say what is true, and nothing passes without a word.

Members: ``agcctl lqr`` on a config with a BES response lag (it refused the whole command
naming ``gain_source = "sampled"``, which the config does not use) and a lag of 1e-300 s
(bit for bit no lag, yet refused); the regress fix-it hint (it left out ``--era``,
``--sizes`` and the data, so following it rewrote another baseline); raw control bytes of
a file echoed into an error line; "expected a integer"; ``--sizes X,X``; ``--soc-weights``
that nothing uses (``--no-tune --no-designed``); a file of this folder named like a
shipped size, read in its place without a word.
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
from pathlib import Path

import numpy as np
import pytest

from agcctl.cli import main
from agcctl.cli import table as cli_table
from agcctl.config import Range, load_config
from agcctl.errors import AgcctlError, run_command
from agcctl.lqr_design import design_gain

SIZE = "size-200mw-15min"


def _config(tmp_path: Path, lag: str, source: str = "preset") -> Path:
    path = tmp_path / "lagged.toml"
    path.write_text(f"[bes]\npower_mw = 200.0\nduration_min = 15.0\n"
                    f"response_time_constant_s = {lag}\n[lqr]\ngain_source = \"{source}\"\n")
    return path


def test_lqr_on_a_lagged_config_shows_the_designs_it_has(tmp_path, capsys):
    assert main(["lqr", "--config", str(_config(tmp_path, "0.5"))]) == 0
    out = capsys.readouterr().out
    sampled = next(line for line in out.splitlines() if "sampled" in line)
    assert "none: bes.response_time_constant_s = 0.5" in sampled
    assert "gain_source" not in sampled  # the config uses preset, not the sampled design
    assert "in use (lqr.gain_source = preset): 0.4309" in out


def test_a_lag_that_closes_within_a_tick_is_no_lag():
    cfg = load_config(SIZE)
    tiny = dataclasses.replace(cfg, bes=dataclasses.replace(cfg.bes,
                                                            response_time_constant_s=1e-300))
    for method in ("sampled", "loop"):
        np.testing.assert_array_equal(design_gain(tiny, method), design_gain(cfg, method))


def test_the_regress_hint_repeats_every_option_of_the_run():
    args = argparse.Namespace(profile="quick", sizes=f"{SIZE},size-300mw-15min", era="2016",
                              data="my data.csv", train_days=1.0, soc_weights="10,100",
                              baseline=Path("b.json"), controllers=[("pgain", "gentle.toml")],
                              mpc_days=0.5, with_mpc=True)
    assert shlex.split(cli_table._regress_again(args)) == [
        "agcctl", "regress", "--profile", "quick", "--sizes", f"{SIZE},size-300mw-15min",
        "--era", "2016", "--data", "my data.csv", "--train-days", "1", "--soc-weights",
        "10,100", "--baseline", "b.json", "--mpc-days", "0.5", "--with-mpc", "--controller",
        "pgain=gentle.toml", "--update-baseline"]


def test_control_bytes_of_a_file_are_escaped_in_the_error_line(capsys):
    def fails(_):
        raise AgcctlError("bad.csv: row 3: not a number: 'a\x00\x1b[31mb\rc'")

    assert run_command(fails, argparse.Namespace()) == 2
    err = capsys.readouterr().err
    assert err == "agcctl: error: bad.csv: row 3: not a number: 'a\\x00\\x1b[31mb c'\n"


def test_an_integer_range_says_an_integer():
    assert Range(0, 10, integer=True).expected == "an integer in [0, 10]"
    assert Range(0.5, 10).expected == "a number in [0.5, 10]"


def _one_error_line(capsys, *expect: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("agcctl: error:"), err
    for text in expect:
        assert text in err[0], err[0]
    return err[0]


@pytest.mark.parametrize("sizes", [f"{SIZE},{SIZE}", f"{SIZE},size-300mw-15min,{SIZE}.toml"])
def test_a_size_given_twice_is_refused(tmp_path, capsys, sizes):
    assert main(["table", "--profile", "quick", "--sizes", sizes, "--no-cache", "--out",
                 str(tmp_path / "t")]) == 2
    _one_error_line(capsys, "--sizes", "again")
    assert not (tmp_path / "t").exists()


def test_soc_weights_that_nothing_uses_are_refused(tmp_path, capsys):
    assert main(["table", "--profile", "quick", "--sizes", SIZE, "--no-tune", "--no-designed",
                 "--soc-weights", "10,100", "--no-cache", "--out", str(tmp_path / "t")]) == 2
    _one_error_line(capsys, "--soc-weights", "--no-tune --no-designed")


def test_a_local_file_named_like_a_size_is_said(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path(SIZE).write_text("[bes]\npower_mw = 123.0\nduration_min = 15.0\n")
    assert load_config(SIZE).bes.power_mw == 123.0  # a path is a path: the file is read
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"agcctl: warning: {SIZE}: reading the file")
    assert load_config(f"./{SIZE}").bes.power_mw == 123.0  # the file meant: no word
    assert capsys.readouterr().err == ""
    assert load_config("size-300mw-15min").bes.power_mw == 300.0  # no file of that name here
