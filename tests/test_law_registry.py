"""A RegD law added from outside the package: one class, one registration, every loop runs it.

The toy law is a pure proportional RegD, ``RegD = clip(−k·P_ace, ±C_d)``. Registered here,
it runs in the compiled loop, the reference loop and the real-time replay, and those agree
as they do for the built-in laws.
"""

from __future__ import annotations

from typing import NamedTuple

import law_support
import numpy as np
import pytest
from law_support import GAIN, ProportionalController
from runtime_support import FakeClock, LoopbackBes, ace_signal, offline_replay, read_log, series

from agcctl.config import BesConfig, Config
from agcctl.controllers import build_controller
from agcctl.controllers.registry import LAWS, get_law, register_law
from agcctl.errors import AgcctlError
from agcctl.model.loop import Plant, PlantState
from agcctl.sim.simulate import compiled, simulate, simulate_fast, simulate_reference
from runtime.emulator import BesEmulator
from runtime.messages import DEFAULT_DBC, BesMessages
from runtime.session import run_replay


@pytest.fixture(scope="module", autouse=True)
def registered():
    yield from law_support.registered(ProportionalController)


@pytest.fixture(scope="module")
def loop():
    cfg = Config(bes=BesConfig(power_mw=100.0, duration_min=5.0))  # small: hits its limits
    return cfg, Plant.from_config(cfg), ace_signal(4000, seed=3) * 2.5


def test_the_law_is_found_by_name_and_runs_compiled(loop):
    cfg, _, _ = loop
    controller = build_controller(cfg, "proportional")
    assert get_law("proportional") is ProportionalController and compiled(controller)


def test_compiled_loop_equals_reference_loop_bit_for_bit(loop):
    cfg, plant, w = loop
    fast = simulate_fast(build_controller(cfg, "proportional"), w, plant,
                         PlantState.from_config(cfg))
    ref = simulate_reference(build_controller(cfg, "proportional"), w, plant,
                             PlantState.from_config(cfg))
    np.testing.assert_array_equal(fast.data, ref.data)
    assert fast.final == ref.final and fast.controller_state == ref.controller_state


def test_the_series_follow_the_toy_law_and_the_limits_are_reached(loop):
    cfg, plant, w = loop
    sim = simulate(build_controller(cfg, "proportional"), w, plant, PlantState.from_config(cfg))
    expected = np.clip(-GAIN * sim["p_ace"], -cfg.bes.power_mw, cfg.bes.power_mw)
    np.testing.assert_array_equal(sim["regd"], expected)
    pjm = simulate(build_controller(cfg, "pjm"), w, plant, PlantState.from_config(cfg))
    assert not np.array_equal(sim["regd"], pjm["regd"])
    assert np.abs(sim["regd"]).max() == cfg.bes.power_mw


def test_lockstep_replay_of_the_toy_law_equals_the_quantized_simulation(tmp_path, loop):
    cfg, _, w = loop
    w = w[:1500]
    messages = BesMessages()
    clock = FakeClock()
    link = LoopbackBes(BesEmulator.from_config(cfg, messages), clock)
    settings = cfg.runtime.__class__(**{**cfg.runtime.__dict__, "lockstep": True})
    summary = run_replay(cfg, "proportional", w, "test", tmp_path, interface="fake",
                         channel="fake", dbc=DEFAULT_DBC, settings=settings, link=link,
                         clock=clock, sleep=clock.sleep)
    rows = read_log(tmp_path / "ticks.csv")
    assert summary["faults"] == 0 and len(rows) == len(w)
    np.testing.assert_array_equal(series(rows),
                                  offline_replay(cfg, "proportional", w, messages).data)


def test_a_table_given_to_a_law_without_one_is_refused(loop):
    cfg, _, _ = loop
    with pytest.raises(AgcctlError, match="proportional: this law takes no f_SoC table"):
        build_controller(cfg, "proportional", table=np.ones(3))


def test_a_controller_built_for_another_plant_is_refused(loop):
    cfg, plant, w = loop
    other = Config(agc=cfg.agc.__class__(**{**cfg.agc.__dict__, "kp": 0.5}))
    with pytest.raises(AgcctlError, match="its RegA path is not the plant's .*kp 0.5 vs 0.0"):
        simulate_fast(build_controller(other, "pjm"), w[:10], plant, PlantState.from_config(cfg))


@pytest.mark.parametrize("bad, message", [
    (dict(name="pjm"), "already registered"),
    (dict(name="not a name"), "not an identifier"),
    (dict(params_type=dict), "params_type must be a NamedTuple"),
    (dict(law=lambda *a: a), "must be a numba.njit function"),
    (dict(state_names=("a", "b", "c")), "3 states, at most 2"),
])
def test_a_bad_law_is_refused_at_registration(bad, message):
    class Bad(ProportionalController):
        pass
    Bad.name = "bad_law"

    class BadParams(NamedTuple):
        x: float
    Bad.params_type = BadParams
    for key, value in bad.items():
        setattr(Bad, key, value)
    with pytest.raises(ValueError, match=message):
        register_law(Bad)
    assert "bad_law" not in LAWS
