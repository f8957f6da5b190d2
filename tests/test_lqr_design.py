"""LQR design with python-control reproduces the paper's gain (docs/lqr.md)."""

import numpy as np
import pytest
import scipy.signal

from agcctl.config import Config, LqrConfig, SimulationConfig, load_config
from agcctl.lqr_design import controller_gain, delayed, design_gain, design_matrices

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


def test_the_sampled_design_stabilizes_the_delayed_zoh_model():
    cfg = load_config("size-200mw-15min")
    a, b, q, _ = design_matrices(cfg)
    ad, bd, *_ = scipy.signal.cont2discrete((a, b, np.eye(4), np.zeros((4, 1))), 2.0)
    a5, b5, q5 = delayed(ad, bd, q)
    assert a5.shape == (5, 5) and np.array_equal(a5[:4, 4:], bd) and b5[4, 0] == 1.0
    assert np.array_equal(q5[:4, :4], q) and not q5[4].any()
    k = design_gain(cfg, "sampled")
    assert k.shape == (5,) and np.all(np.abs(np.linalg.eigvals(a5 - b5 @ k[None, :])) < 1)


@pytest.mark.parametrize("size", ["size-200mw-15min", "size-400mw-15min"])
def test_the_loop_design_places_the_simulated_loops_poles_where_dlqr_put_them(size):
    # dlqr's closed loop of the linear plant and the simulator's loop with the LQR law and
    # the mapped gain, linearized from the tick, are two computations of the same poles
    import control

    from agcctl.analysis import linearize
    from agcctl.controllers import build_controller
    from agcctl.model.linear import plant_matrices
    from agcctl.model.loop import Plant

    cfg = load_config(size)
    cfg = Config(bes=cfg.bes, generator=cfg.generator, lqr=LqrConfig(gain_source="loop"))
    plant = Plant.from_config(cfg)
    a, b, f = plant_matrices(plant, 0.5 * cfg.bes.energy_mwh)
    _, _, q, r = design_matrices(cfg)
    k_x, _, _ = control.dlqr(a, b, f.T @ q @ f * 2.0, r * 2.0)
    expected = np.linalg.eigvals(a - b @ k_x)
    loop = linearize(build_controller(cfg, "lqr"), plant)
    got = np.linalg.eigvals(loop.a)
    assert controller_gain(cfg).shape == (5,)
    assert all(np.min(np.abs(got - z)) < 1e-8 for z in expected)
    assert np.max(np.abs(got)) < 1.0
