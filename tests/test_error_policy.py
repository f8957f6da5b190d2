"""The error policy of agcctl.errors, and the renamed config keys that are still read."""

import inspect

import numpy as np
import pytest

from agcctl import config, errors
from agcctl.config import load_config
from agcctl.errors import AgcctlError, ConfigError, DataError, OptionError
from agcctl.series import ACE_LIMIT_MW, ace_series, finite_series


def test_every_bad_input_error_is_a_value_error_but_the_option_error():
    classes = [c for _, c in inspect.getmembers(errors, inspect.isclass)
               if issubclass(c, AgcctlError)]
    assert len(classes) >= 5
    assert all(issubclass(c, ValueError) for c in classes)
    assert not issubclass(OptionError, ValueError)  # argparse would hide its message


def test_one_except_value_error_catches_bad_input_from_the_library():
    with pytest.raises(ValueError, match="uncorrected ACE: non-finite value at tick 1"):
        finite_series([1.0, np.nan], "uncorrected ACE")


@pytest.mark.parametrize("values, message", [
    (np.zeros((2, 2)), "expected a one-dimensional series, got shape (2, 2)"),
    (np.array(5.0), "expected a one-dimensional series, got shape ()"),
    ([], "the series is empty"),
    ([0.0, 1.0, np.inf, np.nan], "non-finite value at tick 2 (inf; 2 in all)"),
    (["a"], "expected a series of numbers"),
])
def test_the_series_check_names_the_series_and_the_problem(values, message):
    with pytest.raises(DataError) as info:
        finite_series(values, "w", allow_empty=False)
    assert str(info.value) == f"w: {message}" or str(info.value).startswith(f"w: {message}")


def test_the_ace_series_check_applies_the_readers_range():
    assert ace_series([ACE_LIMIT_MW, -ACE_LIMIT_MW], "w").tolist() == [1e6, -1e6]
    with pytest.raises(DataError) as info:
        ace_series([0.0, 1.0, -1e300], "w")
    assert str(info.value) == ("w: value -1e+300 at tick 2 outside ±1e6 MW, the physical "
                               "range of uncorrected ACE")
    with pytest.raises(DataError, match=r"w: expected a one-dimensional series, got shape \(\)"):
        ace_series(np.array(5.0), "w")


def _lqr_config(tmp_path, body):
    path = tmp_path / "size.toml"
    path.write_text("[bes]\npower_mw = 200.0\nduration_min = 15.0\n[lqr]\n" + body)
    return path


def test_an_old_lqr_key_is_read_under_its_new_name_with_one_deprecation_line(
        tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(config, "_DEPRECATION_SAID", set())
    path = _lqr_config(tmp_path, "soc_weight = 5.0\nrega_weight = 2.0\n")
    first, second = load_config(path), load_config(path)
    assert first.lqr.q_soc == second.lqr.q_soc == 5.0 and first.lqr.q_rega == 2.0
    lines = capsys.readouterr().err.splitlines()
    assert lines == [
        f"agcctl: warning: {path}: lqr.soc_weight is deprecated, read as lqr.q_soc; rename it",
        f"agcctl: warning: {path}: lqr.rega_weight is deprecated, read as lqr.q_rega; "
        "rename it"]


def test_an_old_key_beside_its_new_name_is_refused(tmp_path):
    path = _lqr_config(tmp_path, "soc_weight = 5.0\nq_soc = 6.0\n")
    with pytest.raises(ConfigError, match="lqr.soc_weight: renamed lqr.q_soc, which is set "
                                          "too; remove the old key"):
        load_config(path)


def test_the_old_simulate_option_still_works_with_one_deprecation_line(tmp_path, capsys,
                                                                       monkeypatch):
    from agcctl.cli.app import build_parser

    monkeypatch.setattr(config, "_DEPRECATION_SAID", set())
    args = build_parser().parse_args(["simulate", "--table", "gains.csv"])
    assert args.fsoc == "gains.csv"
    assert capsys.readouterr().err == ("agcctl: warning: --table is deprecated, read as "
                                       "--fsoc; rename it\n")
