"""Closed-loop simulation: fast path equals the reference path; physical invariants hold."""

import numpy as np
import pytest
from conftest import DYNAMICS, synthetic_w, with_dynamics
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agcctl.config import BesConfig, Config, GeneratorConfig, LookupConfig
from agcctl.controllers import Observation, build_controller
from agcctl.errors import AgcctlError
from agcctl.model.loop import Plant, PlantState
from agcctl.sim.compiled import COLUMNS
from agcctl.sim.simulate import simulate, simulate_fast, simulate_reference


def run_both(cfg, name, w, table=None, state=None):
    plant = Plant.from_config(cfg)
    init = PlantState.from_config(cfg)
    ref_c = build_controller(cfg, name, table)
    fast_c = build_controller(cfg, name, table)
    if state:
        ref_c.reset(state)
        fast_c.reset(state)
    return (simulate_reference(ref_c, w, plant, init), simulate_fast(fast_c, w, plant, init),
            ref_c, fast_c)


def assert_agree(ref, fast):
    np.testing.assert_array_equal(fast.data, ref.data)  # the same numbers, bit for bit
    assert ref.final == fast.final


@pytest.mark.parametrize("dynamics", list(DYNAMICS))
@pytest.mark.parametrize("name", ["pjm", "lqr", "lookup"])
@pytest.mark.parametrize("size", [(200.0, 15.0), (400.0, 15.0), (200.0, 60.0)])
def test_fast_equals_reference(name, size, dynamics):
    cfg = with_dynamics(Config(bes=BesConfig(power_mw=size[0], duration_min=size[1])),
                        *DYNAMICS[dynamics])
    w = synthetic_w(20_000, seed=3)
    table = np.linspace(20.0, 1.0, 500) if name == "lookup" else None
    ref, fast, ref_c, fast_c = run_both(cfg, name, w, table)
    assert_agree(ref, fast)
    assert ref_c.state() == fast_c.state()


def test_agreement_covers_soc_limits_and_clipping():
    cfg = Config()
    ref, fast, _, _ = run_both(cfg, "lookup", synthetic_w(20_000, seed=3, scale=600.0))
    assert_agree(ref, fast)
    assert (ref["soc"] == 0.0).any() or (ref["soc"] == cfg.bes.energy_mwh).any()
    assert (np.abs(ref["regd"]) == cfg.bes.power_mw).any()


@pytest.mark.parametrize("dynamics", list(DYNAMICS))
def test_fast_path_continues_like_one_long_run(dynamics):
    cfg = with_dynamics(Config(), *DYNAMICS[dynamics])
    w = synthetic_w(6000, seed=5)
    plant = Plant.from_config(cfg)
    c = build_controller(cfg, "pjm")
    whole = simulate_fast(c, w, plant, PlantState.from_config(cfg))
    c = build_controller(cfg, "pjm")
    first = simulate_fast(c, w[:2500], plant, PlantState.from_config(cfg))
    second = simulate_reference(c, w[2500:], plant, first.final)
    assert np.array_equal(np.hstack([first.data, second.data]), whole.data)


def test_reference_accepts_any_protocol_controller(cfg):
    class Passive:
        name = "passive"

        def reset(self, state=None):
            pass

        def step(self, obs: Observation):
            return 0.0, 0.0

        def state(self):
            return {}

    w = synthetic_w(100)
    r = simulate(Passive(), w, Plant.from_config(cfg), PlantState.from_config(cfg))
    assert np.allclose(r["p_ace"], w)  # no response: corrected ACE is the uncorrected ACE
    with pytest.raises(TypeError, match="no compiled path"):
        simulate_fast(Passive(), w, Plant.from_config(cfg), PlantState.from_config(cfg))


def test_frame_columns_and_memory(cfg):
    w = synthetic_w(1000)
    r = simulate(build_controller(cfg, "lqr"), w, Plant.from_config(cfg),
                 PlantState.from_config(cfg))
    df = r.frame(start=np.datetime64("2026-01-01"))
    assert tuple(df.columns) == COLUMNS
    assert all(dt == np.float64 for dt in df.dtypes)
    assert df.index[1] - df.index[0] == np.timedelta64(2, "s")


def test_non_finite_ace_is_rejected(cfg):
    w = synthetic_w(10)
    w[4] = np.nan
    with pytest.raises(ValueError, match="tick 4"):
        simulate(build_controller(cfg, "pjm"), w, Plant.from_config(cfg),
                 PlantState.from_config(cfg))


sizes = st.tuples(st.floats(20.0, 400.0), st.floats(5.0, 120.0))
efficiencies = st.floats(0.5, 1.0)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(size=sizes, eta_c=efficiencies, eta_d=efficiencies, seed=st.integers(0, 10_000),
       scale=st.floats(10.0, 1500.0), soc0=st.floats(0.0, 1.0),
       name=st.sampled_from(["pjm", "lqr", "lookup"]), gain=st.floats(0.0, 100.0))
def test_invariants(size, eta_c, eta_d, seed, scale, soc0, name, gain):
    cfg = Config(
        bes=BesConfig(power_mw=size[0], duration_min=size[1], charge_efficiency=eta_c,
                      discharge_efficiency=eta_d, initial_soc_fraction=soc0),
        generator=GeneratorConfig(),
        lookup=LookupConfig(constant_gain=gain),
    )
    w = synthetic_w(3000, seed=seed, scale=scale)
    ref, fast, _, _ = run_both(cfg, name, w)
    assert_agree(ref, fast)
    soc = np.append(fast["soc"], fast.final.soc)
    pe = np.append(fast["pe"], fast.final.pe)
    e = cfg.bes.energy_mwh
    # SoC never leaves its bounds and |Pe| never exceeds C_d
    assert soc.min() >= 0.0 and soc.max() <= e
    assert np.abs(pe).max() <= cfg.bes.power_mw
    # energy bookkeeping with efficiencies closes: ΔS = Σ(η_c·charge − discharge/η_d)·Δ
    p = pe[1:]
    dh = 2.0 / 3600.0
    stored = dh * np.sum(eta_c * np.maximum(-p, 0.0) - np.maximum(p, 0.0) / eta_d)
    assert soc[-1] - soc[0] == pytest.approx(stored, abs=1e-9 * e * len(p) ** 0.5 + 1e-9)
    # the generator respects its ramp limit and capacity
    pg = np.append(fast["pg"], fast.final.pg)
    assert np.abs(np.diff(pg)).max() <= 400.0 / 300.0 * 2.0 + 1e-9
    assert np.abs(pg).max() <= 400.0


@pytest.mark.parametrize("dynamics", list(DYNAMICS))
def test_a_run_that_leaves_the_finite_numbers_is_refused_alike_on_both_paths(dynamics):
    """The compiled loop's finiteness probe finds what the value-by-value check finds."""
    cfg = with_dynamics(Config(), *DYNAMICS[dynamics])
    table = np.full(cfg.lookup.bins, 5.0)
    table[: cfg.lookup.bins // 2 - 20] = np.nan  # reached once the BES has discharged
    w = synthetic_w(20_000, seed=3, scale=600.0)
    messages = []
    for run in (simulate_reference, simulate_fast):
        with pytest.raises(AgcctlError, match="the loop left the range of finite") as info:
            run(build_controller(cfg, "lookup", table), w, Plant.from_config(cfg),
                PlantState.from_config(cfg))
        messages.append(str(info.value))
    assert messages[0] == messages[1]
    assert " at tick 0;" not in messages[0]
