"""A RegD law added from outside the package: one class, one registration, every loop runs it.

The toy law is a pure proportional RegD, ``RegD = clip(−k·P_ace, ±C_d)``, with k from its
config section ``[proportional]``. Registered here, it runs in the compiled loop, the
reference loop and the real-time replay, and those agree as they do for the built-in laws.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import law_support
import numba
import numpy as np
import pytest
from law_support import GAIN, ProportionalConfig, ProportionalController, ProportionalParams
from runtime_support import FakeClock, LoopbackBes, ace_signal, offline_replay, read_log, series

from agcctl.config import GAIN as GAIN_RANGE
from agcctl.config import LAW_SECTIONS, BesConfig, Config, config_field, config_from_dict
from agcctl.controllers import build_controller
from agcctl.controllers.registry import LAWS, get_law, register_law, unregister_law
from agcctl.errors import AgcctlError, ConfigError
from agcctl.model.loop import Plant, PlantState
from agcctl.sim.simulate import compiled, simulate, simulate_fast, simulate_reference
from runtime.emulator import BesEmulator
from runtime.messages import DEFAULT_DBC, BesMessages
from runtime.session import run_replay


@pytest.fixture(scope="module", autouse=True)
def registered():
    yield from law_support.registered(ProportionalController)
    assert "proportional" not in LAWS and "proportional" not in LAW_SECTIONS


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


def test_the_gain_comes_from_the_law_section_of_the_config(loop):
    _, plant, w = loop
    size = {"bes": {"power_mw": 100.0, "duration_min": 5.0}}
    cfg = config_from_dict({**size, "proportional": {"gain": 0.3}}, "gain.toml")
    controller = build_controller(cfg, "proportional")
    assert type(controller.params) is ProportionalParams and controller.params.gain == 0.3
    assert build_controller(config_from_dict(size), "proportional").params.gain == GAIN
    sim = simulate(controller, w, plant, PlantState.from_config(cfg))
    np.testing.assert_array_equal(sim["regd"], np.clip(-0.3 * sim["p_ace"], -100.0, 100.0))


@pytest.mark.parametrize("section, message", [
    ({"gain": -1.0}, r"gain\.toml: proportional\.gain = -1\.0: expected a number >= 0"),
    ({"gain": "big"}, r"gain\.toml: proportional\.gain = 'big': expected a number"),
    ({"gian": 1.0}, r"gain\.toml: proportional\.gian: unknown key; expected one of gain"),
])
def test_a_bad_value_of_the_law_section_names_file_key_and_value(section, message):
    with pytest.raises(ConfigError, match=message):
        config_from_dict({"bes": {"power_mw": 1.0, "duration_min": 1.0},
                          "proportional": section}, "gain.toml")


def test_a_subclass_under_another_name_shares_the_law_and_its_parameter_type():
    class Twin(ProportionalController):
        name = "proportional_twin"

    register_law(Twin)
    try:
        cfg = config_from_dict({"bes": {"power_mw": 1.0, "duration_min": 1.0},
                                "proportional_twin": {"gain": 0.5}})
        assert build_controller(cfg, "proportional_twin").params.gain == 0.5
        assert build_controller(cfg, "proportional").params.gain == GAIN
    finally:
        unregister_law("proportional_twin")
    assert get_law("proportional") is ProportionalController


def test_a_parameter_type_of_another_law_function_is_refused():
    class Other(ProportionalController):
        name = "other_law"
        law = numba.njit(lambda p_ace, integral, soc, rega, p_agc, s0, s1, p, table:
                         (0.0, s0, s1))

    with pytest.raises(ValueError, match="ProportionalParams is the parameter type of law "
                       "'proportional', which runs another law function"):
        register_law(Other)
    assert "other_law" not in LAWS


@dataclasses.dataclass
class NotFrozen:
    gain: float = config_field(1.0, "1", "a gain", GAIN_RANGE)


@dataclasses.dataclass(frozen=True)
class PlainField:
    gain: float = 1.0


@dataclasses.dataclass(frozen=True)
class ListDefault:
    gains: list = config_field(None, "1", "gains")


@pytest.mark.parametrize("name, config_type, message", [
    ("bad_law", dict, "config_type must be a frozen dataclass"),
    ("bad_law", NotFrozen, "config_type must be a frozen dataclass"),
    ("bad_law", PlainField, r"PlainField\.gain is not declared with agcctl\.config\.config_field"),
    ("bad_law", ListDefault, r"ListDefault\.gains: the default None is not a bool"),
    ("training", ProportionalConfig, r"\[training\] is a built-in section of another type"),
])
def test_a_bad_config_section_is_refused_at_registration(name, config_type, message):
    class Bad(ProportionalController):
        pass
    Bad.name, Bad.config_type = name, config_type
    with pytest.raises(ValueError, match=message):
        register_law(Bad)
    assert name not in LAWS and name not in LAW_SECTIONS


def test_a_built_in_law_is_not_unregistered():
    with pytest.raises(ValueError, match="'pjm' is built in"):
        unregister_law("pjm")
    assert "pjm" in LAWS
