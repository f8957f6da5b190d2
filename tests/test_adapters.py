"""The plant as a named python-control StateSpace, and laws adapted from python-control."""

import control
import law_support
import numpy as np
import pytest
from conftest import DYNAMICS, with_dynamics

from agcctl.analysis import linearize
from agcctl.config import config_from_dict, load_config
from agcctl.controllers import build_controller
from agcctl.controllers.adapters import register_gains, register_statespace
from agcctl.errors import AgcctlError
from agcctl.model.loop import Plant, PlantState
from agcctl.model.statespace import LAW_INPUTS, plant_statespace
from agcctl.sim.simulate import simulate

FAR_LIMITS = {
    "bes": {"power_mw": 1e4, "duration_min": 6.0, "charge_efficiency": 1.0,
            "discharge_efficiency": 1.0},
    "generator": {"capacity_mw": 1e5, "deadband_fraction": 0.0},
}
"""A plant whose limits a ±20 MW signal never reaches, and whose SoC update is linear."""


@pytest.fixture(autouse=True)
def unregister_adapted_laws():
    with law_support.registered_meanwhile():
        yield


def _same_poles(got, expected, tol=1e-8):
    got, expected = np.sort_complex(np.asarray(got)), np.sort_complex(np.asarray(expected))
    assert got.shape == expected.shape
    assert all(np.min(np.abs(got - z)) < tol for z in expected)
    assert all(np.min(np.abs(expected - z)) < tol for z in got)


@pytest.mark.parametrize("dynamics", list(DYNAMICS))
def test_the_plant_has_named_signals_and_is_the_simulators_tick(dynamics):
    cfg = with_dynamics(config_from_dict(FAR_LIMITS), *DYNAMICS[dynamics])
    plant = Plant.from_config(cfg)
    sys = plant_statespace(plant)
    assert sys.dt == 2.0 and sys.input_labels == ["w", "regd"]
    assert {"p_ace", "soc", "pe", "pg", "rega", *LAW_INPUTS} <= set(sys.output_labels)
    seen = ["ace_seen"] if cfg.agc.ace_filter_time_constant_s else []
    assert sys.state_labels == ["pg", "pe", "soc", "integral", *seen, "rega"]
    # open loop: RegD = 0 (a law with no gain), and a RegD the plant is driven with
    w = 10.0 * np.sin(np.arange(500) / 9.0)
    zero = build_controller(cfg, register_gains("test_no_regd", {}).name)
    sim = simulate(zero, w, plant, PlantState.from_config(cfg)).frame()
    lin = control.forced_response(sys, U=np.vstack([w, np.zeros_like(w)]))
    for name in ("p_ace", "pg", "rega"):
        np.testing.assert_allclose(lin.outputs[sys.output_labels.index(name)],
                                   sim[name].to_numpy(), atol=1e-9)


def _dlqr_controller(sys):
    """A python-control user's design: dlqr on the plant, as a StateSpace on what a law sees.

    The law sees the outputs LAW_INPUTS and its own last RegD (= Pe at the next tick
    without a BES lag), which together determine the plant state.
    """
    out = sys.output_labels
    rows = {name: sys.C[out.index(name)] for name in out}
    f = np.vstack([rows["p_ace"], rows["soc"]])
    a, b = sys.A, sys.B[:, [sys.input_labels.index("regd")]]
    k_x, _, _ = control.dlqr(a, b, f.T @ np.diag([1.0, 1e-3]) @ f + 1e-6 * np.eye(a.shape[0]),
                             np.array([[1.0]]))
    seen = np.vstack([rows[name] for name in LAW_INPUTS] + [rows["pe"]])
    g = k_x @ np.linalg.pinv(seen)
    np.testing.assert_allclose(g @ seen, k_x, atol=1e-9)  # the law's signals determine x
    g_y, g_pe = g[:, :-1], g[:, -1:]
    ctrl = control.ss(-g_pe, -g_y, -g_pe, -g_y, sys.dt, inputs=list(LAW_INPUTS),
                      outputs=["regd"], states=["regd_prev"], name="dlqr_law")
    return ctrl, np.linalg.eigvals(a - b @ k_x)


def test_a_dlqr_design_on_the_plant_adapted_to_a_law_has_the_feedback_loops_poles():
    cfg = config_from_dict(FAR_LIMITS)
    plant = Plant.from_config(cfg)
    sys = plant_statespace(plant)
    ctrl, designed = _dlqr_controller(sys)
    closed = control.interconnect([sys, ctrl], inplist=["w"], outlist=["p_ace"],
                                 check_unused=False)  # Pg and Pe: the law reads neither
    _same_poles(closed.poles(), np.append(designed, 0.0))  # + regd_prev − Pe, at z = 0
    law = register_statespace("test_dlqr", ctrl)
    controller = build_controller(cfg, law.name)
    loop = linearize(controller, plant)
    assert loop.nonlinear is None
    _same_poles(np.linalg.eigvals(loop.a), closed.poles())
    w = 20.0 * np.sin(np.arange(3000) / 17.0) + np.random.default_rng(0).normal(0, 5, 3000)
    sim = simulate(controller, w, plant, PlantState.from_config(cfg))
    expected = control.forced_response(closed, U=w).outputs
    assert np.max(np.abs(sim.frame()["p_ace"])) > 1.0
    np.testing.assert_allclose(sim.frame()["p_ace"].to_numpy(), expected, atol=1e-8)
    reference = simulate(build_controller(cfg, law.name), w, plant,
                         PlantState.from_config(cfg), fast=False)
    np.testing.assert_array_equal(reference.frame()["regd"], sim.frame()["regd"])


def test_a_gain_vector_is_the_lookup_law_with_a_constant_f_soc():
    cfg = config_from_dict({"bes": {"power_mw": 200.0, "duration_min": 15.0},
                            "lookup": {"kp": 0.5}})
    plant = Plant.from_config(cfg)
    lookup = build_controller(cfg, "lookup")
    p = lookup.params
    law = register_gains("test_pi_soc", {"p_ace_seen": p.kp, "integral": p.ki,
                                         "soc": -cfg.lookup.constant_gain})
    gains = build_controller(cfg, law.name)
    _same_poles(np.linalg.eigvals(linearize(gains, plant).a),
                np.linalg.eigvals(linearize(lookup, plant).a))
    w = 600.0 * np.sin(np.arange(4000) / 40.0)  # reaches the plant's limits and the clip
    a = simulate(gains, w, plant, PlantState.from_config(cfg)).frame()
    b = simulate(lookup, w, plant, PlantState.from_config(cfg)).frame()
    assert np.max(np.abs(b["regd"])) == pytest.approx(cfg.bes.power_mw)
    np.testing.assert_allclose(a["p_ace"], b["p_ace"], rtol=0, atol=1e-8)


def test_the_adapter_refuses_what_a_law_cannot_be():
    import control

    with pytest.raises(AgcctlError, match="a law reads only p_ace_seen"):
        register_gains("test_bad_gain", {"pg": 1.0})
    two = control.ss(np.zeros((3, 3)), np.zeros((3, 1)), np.zeros((1, 3)), 0, 2.0,
                     inputs=["soc"], outputs=["regd"])
    with pytest.raises(AgcctlError, match="3 states, a law has at most 2"):
        register_statespace("test_three", two)
    with pytest.raises(AgcctlError, match="must be discrete"):
        register_statespace("test_ct", control.ss([], [], [], [[1.0]], inputs=["soc"]))
    with pytest.raises(AgcctlError, match="input.s. pg: a law reads only"):
        register_statespace("test_pg", control.ss([], [], [], [[1.0]], 2.0, inputs=["pg"]))
    slow = register_statespace("test_dt", control.ss([], [], [], [[1.0]], 4.0,
                                                     inputs=["soc"]))
    with pytest.raises(AgcctlError, match="dt 4 s is not the tick"):
        build_controller(load_config("size-200mw-15min"), slow.name)


def test_an_adapted_law_replays_lock_step_bit_for_bit_as_it_simulates(tmp_path):
    import dataclasses

    from runtime_support import FakeClock, LoopbackBes, ace_signal, offline_replay, read_log
    from runtime_support import series as log_series

    from agcctl.config import BesConfig, Config
    from runtime.emulator import BesEmulator
    from runtime.messages import DEFAULT_DBC, BesMessages
    from runtime.session import run_replay

    cfg = Config(bes=BesConfig(power_mw=100.0, duration_min=5.0))  # reaches the limits
    ctrl, _ = _dlqr_controller(plant_statespace(Plant.from_config(config_from_dict(FAR_LIMITS))))
    law = register_statespace("test_replayed", ctrl)
    w = ace_signal(1500, seed=2) * 2.5
    messages, clock = BesMessages(), FakeClock()
    link = LoopbackBes(BesEmulator.from_config(cfg, messages), clock)
    run_replay(cfg, law.name, w, "test", tmp_path, interface="fake", channel="fake",
               dbc=DEFAULT_DBC, settings=dataclasses.replace(cfg.runtime, lockstep=True),
               link=link, clock=clock, sleep=clock.sleep)
    rows = read_log(tmp_path / "ticks.csv")
    expected = offline_replay(cfg, law.name, w, messages)
    assert np.array_equal(log_series(rows), expected.data)
    regd = log_series(rows)[3]
    assert np.abs(regd).max() == cfg.bes.power_mw  # the clip was reached
    assert float(rows[-1]["ctl_test_replayed_s0"]) == expected.controller_state[
        "test_replayed_s0"]


def test_an_adapted_law_is_named_on_the_command_line(tmp_path, capsys, monkeypatch):
    import json

    from agcctl.analysis import loop_report
    from agcctl.cli import main

    monkeypatch.chdir(tmp_path)
    law = register_gains("test_cli_gains", {"p_ace_seen": 0.5, "soc": -8.0})
    assert main(["analyze", "--controller", law.name, "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    cfg = load_config("size-200mw-15min")
    expected = loop_report(linearize(build_controller(cfg, law.name), Plant.from_config(cfg)))
    assert report["controller"] == law.name and report["stability"] == expected["stability"]
    assert report["gain_margin_db"] == pytest.approx(expected["gain_margin_db"], abs=1e-9)
    assert report["nonlinear"] is None
