"""Hand-computed plant ticks: generator fleet and BES (docs/model.md, 'Generator fleet', 'BES')."""

import math

import pytest

from agcctl.config import BesConfig, GeneratorConfig
from agcctl.model.plant import bes_params, bes_step, generator_params, generator_step

DT = 2.0


def gen():
    return generator_params(GeneratorConfig(), DT)


def test_generator_params_derivation():
    p = gen()
    assert p.deadband_mw == pytest.approx(2.0)  # 0.5 % of 400 MW
    assert p.lag_alpha == pytest.approx(1 - math.exp(-2 / 30))
    assert p.ramp_mw_per_tick == pytest.approx(400 / 300 * 2)


def test_generator_deadband_holds_small_changes():
    p = gen()
    pg_next, s = generator_step(0.0, 10.0, 11.5, p)  # |11.5 - 10| < 2 MW
    assert s == 10.0
    assert pg_next == pytest.approx(p.lag_alpha * 10.0)


def test_generator_deadband_passes_large_changes_and_lag():
    p = gen()
    pg_next, s = generator_step(0.0, 0.0, 2.0, p)  # exactly db passes
    assert s == 2.0
    assert pg_next == pytest.approx((1 - math.exp(-1 / 15)) * 2.0)


def test_generator_ramp_limit():
    p = gen()
    pg_next, s = generator_step(100.0, 0.0, 400.0, p)
    # α·300 = 19.4 MW > rΔ = 2.667 MW
    assert pg_next == pytest.approx(100.0 + 400 / 150)
    pg_next, _ = generator_step(100.0, 0.0, -400.0, p)
    assert pg_next == pytest.approx(100.0 - 400 / 150)


def test_generator_capacity_clip():
    p = gen()
    pg_next, _ = generator_step(399.0, 0.0, 1000.0, p)  # 399 + rΔ would pass C_a
    assert pg_next == 400.0


def bes():
    return bes_params(BesConfig(), DT)


def test_bes_discharge_with_efficiency():
    p = bes()
    eta = math.sqrt(0.85)
    pe, soc = bes_step(25.0, 0.0, 100.0, p)
    assert pe == 100.0
    assert soc == pytest.approx(25.0 - (2 / 3600) * 100.0 / eta)


def test_bes_charge_with_efficiency():
    p = bes()
    eta = math.sqrt(0.85)
    pe, soc = bes_step(25.0, 0.0, -100.0, p)
    assert pe == -100.0
    assert soc == pytest.approx(25.0 + (2 / 3600) * 100.0 * eta)


def test_bes_power_clip():
    pe, _ = bes_step(25.0, 0.0, 500.0, bes())
    assert pe == 200.0
    pe, _ = bes_step(25.0, 0.0, -500.0, bes())
    assert pe == -200.0


def test_bes_discharge_limited_by_soc():
    p = bes()
    eta = math.sqrt(0.85)
    soc0 = 0.05  # MWh: can deliver at most η (S − 0)·3600/Δ = 83 MW
    pe, soc = bes_step(soc0, 0.0, 200.0, p)
    assert pe == pytest.approx(eta * soc0 * 3600 / 2)
    assert soc == pytest.approx(0.0, abs=1e-12)
    assert soc >= 0.0


def test_bes_charge_limited_by_soc():
    p = bes()
    eta = math.sqrt(0.85)
    soc0 = 50.0 - 0.05
    pe, soc = bes_step(soc0, 0.0, -200.0, p)
    assert pe == pytest.approx(-0.05 * 3600 / (eta * 2))
    assert soc == pytest.approx(50.0)
    assert soc <= 50.0


def test_bes_empty_delivers_nothing():
    pe, soc = bes_step(0.0, 0.0, 50.0, bes())
    assert pe == 0.0 and soc == 0.0
