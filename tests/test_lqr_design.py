"""LQR design with python-control reproduces the paper's gain (docs/lqr.md)."""

import numpy as np
import pytest
import scipy.signal

from agcctl.config import Config, LqrConfig, SimulationConfig, load_config
from agcctl.lqr_design import controller_gain, design_gain, design_matrices

PAPER_K = np.array([0.4309, -0.0339, 0.1210, 8.0])


def test_control_lqr_reproduces_the_paper_gain():
    k = design_gain(load_config("size-200mw-15min"), "lqr")
    # the paper's B has +1 on the energy drawn; ours has −1/3600 on e = S − E/2
    assert np.abs(k - PAPER_K * [1, 1, 1, -1]).max() < 5e-5


def test_other_design_constants_do_not_reproduce_it():
    cfg = load_config("size-200mw-15min")
    for lqr in (LqrConfig(design_rega_time_constant_s=120.0),
                LqrConfig(design_ki_per_s=0.4 / 60),
                LqrConfig(inertia_s=5.0)):
        k = design_gain(Config(bes=cfg.bes, lqr=lqr), "lqr")
        assert np.abs(k[:3] - PAPER_K[:3]).max() > 1e-3


def test_soc_gain_scales_with_energy():
    for name, expected in [("size-200mw-30min", -4.0), ("size-200mw-60min", -2.0),
                           ("size-400mw-15min", -4.0)]:
        assert design_gain(load_config(name), "lqr")[3] == pytest.approx(expected, rel=1e-6)


def test_dlqr_tends_to_lqr_for_short_ticks():
    cfg = load_config("size-200mw-15min")
    fine = Config(bes=cfg.bes, simulation=SimulationConfig(dt_s=0.0005))
    assert np.allclose(design_gain(fine, "dlqr"), design_gain(cfg, "lqr"), rtol=0.01, atol=1e-3)


def test_dlqr_stabilizes_the_2s_zoh_model():
    cfg = load_config("size-200mw-15min")
    a, b, _, _ = design_matrices(cfg)
    ad, bd, *_ = scipy.signal.cont2discrete((a, b, np.eye(4), np.zeros((4, 1))), 2.0)
    k = design_gain(cfg, "dlqr")
    assert np.all(np.abs(np.linalg.eigvals(ad - bd @ k[None, :])) < 1)


def test_design_model_is_stabilized():
    cfg = load_config("size-200mw-15min")
    a, b, _, _ = design_matrices(cfg)
    k = design_gain(cfg, "lqr")
    assert np.all(np.linalg.eigvals(a - b @ k[None, :]).real < 0)


def test_gain_source_selects():
    assert np.array_equal(controller_gain(Config()), np.array(Config().lqr.preset_gain))
    lqr = Config(lqr=LqrConfig(gain_source="lqr"))
    assert np.allclose(controller_gain(lqr), design_gain(lqr, "lqr"))
    with pytest.raises(ValueError, match="unknown LQR design method"):
        design_gain(Config(), "bogus")
