"""The ACE measurement filter and the BES response lag: their equations, defaults and refusals."""

import math

import numpy as np
import pytest
from conftest import with_dynamics
from hostile_support import assert_one_line, run_cli

from agcctl.config import Config
from agcctl.controllers import build_controller
from agcctl.errors import ConfigError
from agcctl.lqr_design import design_gain
from agcctl.model.agc import measure
from agcctl.model.loop import Plant, PlantState
from agcctl.model.plant import bes_step, lag_factor, lagged
from agcctl.sim.simulate import simulate


def test_zero_means_none_to_the_last_bit():
    assert lag_factor(2.0, 0.0) == 1.0
    for prev, target in [(0.1, 0.3), (1e300, -1e-300), (-7.25, 3.0)]:
        assert lagged(prev, target, 1.0) == target  # not prev + (target − prev)
    plant = Plant.from_config(Config())
    assert plant.agc.ace_gamma == 1.0 and plant.bes.response_alpha == 1.0


def test_the_ace_filter_is_the_exact_first_order_lag():
    cfg = with_dynamics(Config(), 30.0, 0.0)
    agc = Plant.from_config(cfg).agc
    seen, out = 0.0, []
    for _ in range(60):
        seen = measure(100.0, seen, agc)
        out.append(seen)
    t = 2.0 * np.arange(1, 61)
    np.testing.assert_allclose(out, 100.0 * (1 - np.exp(-t / 30.0)), rtol=1e-12)


def test_the_bes_lag_follows_a_step_and_stops_at_the_soc_limit():
    cfg = with_dynamics(Config(), 0.0, 4.0)
    bes = Plant.from_config(cfg).bes
    soc, pe, delivered = 0.5 * bes.energy_mwh, 0.0, []
    for _ in range(10):
        pe, soc = bes_step(soc, pe, 150.0, bes)
        delivered.append(pe)
    t = 2.0 * np.arange(1, 11)
    np.testing.assert_allclose(delivered, 150.0 * (1 - np.exp(-t / 4.0)), rtol=1e-12)
    pe, soc = bes_step(bes.soc_min_mwh + 1e-3, pe, 150.0, bes)  # nearly empty: held back
    assert pe < 150.0 * (1 - math.exp(-22 / 4.0)) and soc == pytest.approx(bes.soc_min_mwh)


def test_the_controllers_see_the_filtered_ace_the_metrics_the_raw_one():
    cfg = with_dynamics(Config(), 60.0, 0.0)
    w = np.r_[np.zeros(10), np.full(200, 100.0)]
    run = simulate(build_controller(cfg, "pjm"), w, Plant.from_config(cfg),
                   PlantState.from_config(cfg))
    assert run["p_ace"][10] == 100.0  # the ACE itself jumps at once
    plain = simulate(build_controller(Config(), "pjm"), w, Plant.from_config(Config()),
                     PlantState.from_config(Config()))
    # the AGC sees it rise slowly: less integrated, less RegA over the first minute
    assert 0 < abs(run["integral"][40]) < 0.6 * abs(plain["integral"][40])
    assert run.final.ace_seen != 0.0


@pytest.mark.parametrize("method", ["sampled", "loop"])
def test_the_2s_lqr_designs_refuse_a_response_they_do_not_model(method):
    with pytest.raises(ConfigError, match=r"^default: bes.response_time_constant_s = 3.0: the"):
        design_gain(with_dynamics(Config(), 0.0, 3.0), method)
    with pytest.raises(ConfigError, match=rf'the "{method}" design needs it 0'):
        design_gain(with_dynamics(Config(), 10.0, 0.0), method)
    design_gain(with_dynamics(Config(), 10.0, 3.0), "dlqr")  # the paper's model: no tick


@pytest.mark.parametrize("section, key, value", [
    ("bes", "response_time_constant_s", "-1.0"), ("agc", "ace_filter_time_constant_s", "90000"),
    ("bes", "response_time_constant_s", "1e9")])
def test_a_negative_or_longer_than_a_day_response_is_one_line(tmp_path, section, key, value):
    text = "[bes]\npower_mw = 200.0\nduration_min = 15.0\n"
    text += f"{key} = {value}\n" if section == "bes" else f"[{section}]\n{key} = {value}\n"
    (tmp_path / "bad.toml").write_text(text)
    done = run_cli("simulate", "--config", "bad.toml", "--out", "out", cwd=tmp_path)
    assert done.returncode == 2
    assert_one_line(done.stderr, f"bad.toml: {section}.{key} = ",
                    "expected a number of seconds from 0 (none) up to 86400 (one day)")
    assert not (tmp_path / "out").exists()


def test_a_table_of_a_loop_with_a_response_needs_no_designed(tmp_path):
    (tmp_path / "lag.toml").write_text(
        "[bes]\npower_mw = 200.0\nduration_min = 15.0\nresponse_time_constant_s = 2.0\n")
    done = run_cli("table", "--profile", "quick", "--sizes", "lag.toml", "--out", "out",
                   "--no-cache", cwd=tmp_path)
    assert done.returncode == 2
    assert_one_line(done.stderr, "bes.response_time_constant_s = 2.0", "--no-designed")
    assert not (tmp_path / "out").exists()
