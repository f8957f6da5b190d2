"""The controller protocol and one hand-computed tick of each RegD law."""

import math

import numpy as np
import pytest

from agcctl.config import Config, LookupConfig, LqrConfig, PjmConfig
from agcctl.controllers import Controller, Observation, build_controller

BETA_A = 1 - math.exp(-2 / 150)


@pytest.mark.parametrize("name", ["pjm", "lqr", "lookup"])
def test_controllers_follow_the_protocol(cfg, name):
    c = build_controller(cfg, name)
    assert isinstance(c, Controller)
    rega, regd = c.step(Observation(p_ace=50.0, integral=1.0, soc=25.0))
    assert isinstance(rega, float) and isinstance(regd, float)
    state = c.state()
    c.reset(state)
    assert c.state() == state
    c.reset()
    assert all(v == 0.0 for v in c.state().values())
    with pytest.raises(ValueError, match="unknown state"):
        c.reset({"bogus": 1.0})


def test_all_controllers_share_the_rega_path(cfg):
    obs = [Observation(p_ace=50.0 * np.sin(k), integral=0.1 * k, soc=25.0) for k in range(20)]
    regas = []
    for name in ["pjm", "lqr", "lookup"]:
        c = build_controller(cfg, name)
        regas.append([c.step(o)[0] for o in obs])
    assert regas[0] == regas[1] == regas[2]


def test_pjm_tick_by_hand(cfg):
    c = build_controller(cfg, "pjm")
    c.reset({"rega": 0.0, "regd_fast": 5.0, "regd_energy": 1800.0 * 3.0})
    rega, regd = c.step(Observation(p_ace=-100.0, integral=10.0, soc=25.0))
    p_agc = -0.4 * 10.0
    assert rega == pytest.approx(BETA_A * p_agc)
    beta_d = 1 - math.exp(-2 / 10)
    fast = 5.0 + beta_d * ((p_agc - rega) - 5.0)
    assert regd == pytest.approx(fast - 3.0)  # neutrality −N/τ_N = −3 MW
    assert c.state()["regd_energy"] == pytest.approx(1800.0 * 3.0 + 2.0 * regd)


def test_pjm_conditional_neutrality_off_while_rega_saturated():
    cfg = Config()
    c = build_controller(cfg, "pjm")
    c.reset({"rega": 390.0, "regd_energy": 1800.0 * 3.0})
    rega, regd = c.step(Observation(p_ace=0.0, integral=-1000.0, soc=25.0))
    assert rega >= 0.95 * 400
    fast = c.state()["regd_fast"]
    assert regd == pytest.approx(fast)  # no −3 MW correction
    uncond = Config(pjm=PjmConfig(conditional=False, neutrality_horizon_s=900.0))
    c = build_controller(uncond, "pjm")
    c.reset({"rega": 390.0, "regd_energy": 900.0 * 3.0})
    _, regd = c.step(Observation(p_ace=0.0, integral=-1000.0, soc=25.0))
    assert regd == pytest.approx(c.state()["regd_fast"] - 3.0)


def test_lqr_tick_by_hand():
    cfg = Config(lqr=LqrConfig(preset_gain=(0.5, -0.1, 0.2, -8.0)))
    c = build_controller(cfg, "lqr")
    rega, regd = c.step(Observation(p_ace=40.0, integral=5.0, soc=30.0))
    expected = -(0.5 * 40.0 - 0.1 * rega + 0.2 * (0.4 * 5.0) - 8.0 * (30.0 - 25.0))
    assert regd == pytest.approx(expected)


def test_lookup_tick_by_hand_and_bins():
    table = np.arange(500, dtype=float) / 100.0
    cfg = Config()
    c = build_controller(cfg, "lookup", table=table)
    soc = 37.6  # S/E = 0.752 → bin 376
    _, regd = c.step(Observation(p_ace=20.0, integral=3.0, soc=soc))
    assert regd == pytest.approx(-1.0 * 20.0 - 0.8 * 3.0 + 3.76 * (soc - 25.0))
    _, regd_full = c.step(Observation(p_ace=0.0, integral=0.0, soc=50.0))  # S = E → last bin
    assert regd_full == pytest.approx(4.99 * 25.0)  # full: discharge toward E/2


def test_regd_is_clipped_to_power_rating(cfg):
    c = build_controller(cfg, "lookup")
    _, regd = c.step(Observation(p_ace=-1e4, integral=0.0, soc=25.0))
    assert regd == 200.0


def test_lookup_constant_gain_and_table_file(tmp_path):
    path = tmp_path / "f.csv"
    np.savetxt(path, np.full(500, 3.0), delimiter=",")
    cfg = Config(lookup=LookupConfig(fsoc_file=str(path)))
    c = build_controller(cfg, "lookup")
    assert np.all(c.table == 3.0)
    npz = tmp_path / "f.npz"
    np.savez(npz, f_soc=np.full(500, 2.0))
    c = build_controller(Config(lookup=LookupConfig(fsoc_file=str(npz))), "lookup")
    assert np.all(c.table == 2.0)
    c = build_controller(Config(lookup=LookupConfig(constant_gain=4.5)), "lookup")
    assert np.all(c.table == 4.5)
