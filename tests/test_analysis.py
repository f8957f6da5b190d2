"""The linear sampled loop of ``agcctl analyze``: it is the simulator's loop for small signals."""

import json

import numpy as np
import pytest
from conftest import DYNAMICS, with_dynamics
from hostile_support import assert_one_line, run_cli

from agcctl.analysis import linearize, loop_report
from agcctl.config import config_from_dict, load_config
from agcctl.controllers import build_controller
from agcctl.model.loop import Plant, PlantState
from agcctl.sim.simulate import simulate_fast

FAR_LIMITS = {
    "bes": {"power_mw": 1e4, "duration_min": 6.0, "charge_efficiency": 1.0,
            "discharge_efficiency": 1.0},
    "generator": {"capacity_mw": 1e5, "deadband_fraction": 0.0},
}
"""A plant whose limits a ±20 MW signal never reaches, and whose SoC update is linear."""


@pytest.mark.parametrize("dynamics", list(DYNAMICS))
@pytest.mark.parametrize("name", ["pjm", "lqr", "lookup"])
def test_the_linear_model_gives_the_simulators_p_ace_for_small_signals(name, dynamics):
    cfg = with_dynamics(config_from_dict(FAR_LIMITS), *DYNAMICS[dynamics])
    plant = Plant.from_config(cfg)
    loop = linearize(build_controller(cfg, name), plant, soc_fraction=0.5)
    w = 20.0 * np.sin(np.arange(3000) / 17.0) + np.random.default_rng(0).normal(0, 5, 3000)
    sim = simulate_fast(build_controller(cfg, name), w, plant, PlantState.from_config(cfg))
    x = np.zeros(loop.a.shape[0])  # deviation from the operating point (an equilibrium)
    p_ace = np.empty(w.size)
    for k in range(w.size):
        p_ace[k] = loop.c[0] @ x + loop.d[0, 0] * w[k]
        x = loop.a @ x + loop.b[:, 0] * w[k]
    assert np.max(np.abs(sim["p_ace"])) > 5.0  # the loop did move
    np.testing.assert_allclose(p_ace, sim["p_ace"], rtol=0, atol=1e-9)


def test_the_paper_gains_put_a_pole_near_minus_one_and_a_smaller_gain_moves_it():
    cfg = load_config("size-400mw-15min")
    paper = loop_report(linearize(build_controller(cfg, "lookup"), Plant.from_config(cfg)))
    assert min(re for re, _ in paper["poles"]) < -0.95
    assert paper["gain_margin_db"] < 1.0
    half = config_from_dict({"bes": {"power_mw": 400.0, "duration_min": 15.0},
                             "lookup": {"kp": 0.5}})
    tuned = loop_report(linearize(build_controller(half, "lookup"), Plant.from_config(half)))
    assert -0.7 < min(re for re, _ in tuned["poles"]) and tuned["gain_margin_db"] > 3.0


def test_analyze_json_plot_and_bad_input_on_the_command_line(tmp_path):
    done = run_cli("analyze", "--controller", "lqr", "--json", "--plot", "fig", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    assert {"poles", "spectral_radius", "gain_margin_db", "phase_margin_deg"} <= set(report)
    assert report["spectral_radius"] < 1.0 and len(report["poles"]) == 6  # + RegD[k−1]
    assert sorted(p.name for p in (tmp_path / "fig").iterdir()) == ["bode.png", "nyquist.png",
                                                                    "poles.png"]
    for args, message in ((("--controller", "mpc"), "unknown controller 'mpc'; expected one of"),
                          (("--soc", "1.5"), "--soc 1.5: expected"),
                          (("--controller", "nope"), "unknown controller 'nope'")):
        done = run_cli("analyze", *args, cwd=tmp_path)
        assert done.returncode == 2
        assert_one_line(done.stderr, message)
