"""The hindsight MPC in closed loop: protocol, quality, fallback, counters and bad input."""

import dataclasses
import itertools

import numpy as np
import pytest
from conftest import DYNAMICS, synthetic_w, with_dynamics

from agcctl.config import Config
from agcctl.controllers import Controller, Observation, build_controller
from agcctl.errors import AgcctlError, DataError
from agcctl.model.loop import Plant, PlantState
from agcctl.mpc import HindsightForecast, MpcController
from agcctl.mpc.run import objective, regrets, simulate_mpc
from agcctl.sim.simulate import simulate_reference

N = 30
TICKS = 150


def mpc_cfg(**mpc) -> Config:
    cfg = Config()
    return dataclasses.replace(cfg, mpc=dataclasses.replace(cfg.mpc, horizon_ticks=N, **mpc))


@pytest.fixture(scope="module")
def w():
    return synthetic_w(TICKS + N + 1, seed=7)


@pytest.fixture(scope="module")
def run(w):
    # the default has no time budget: the counters depend on the solver alone (the budget
    # itself is tested below)
    return simulate_mpc(mpc_cfg(), w, TICKS)


def test_follows_the_controller_protocol(w):
    assert isinstance(MpcController(mpc_cfg(), HindsightForecast(w)), Controller)


def test_beats_every_causal_controller_on_its_own_objective(run, w):
    assert len(run.result) == TICKS
    for name, row in regrets(mpc_cfg(), w, run).items():
        assert row["regret"] > 0, name


def test_with_the_loops_response_dynamics_it_still_beats_every_causal_controller(w):
    cfg = with_dynamics(mpc_cfg(), *DYNAMICS["filter+lag"])
    run = simulate_mpc(cfg, w, TICKS)
    c = run.stats.counts
    assert c["solve_failures"] == 0 and c["fallback_pjm_moves"] == 0
    for name, row in regrets(cfg, w, run).items():
        assert row["regret"] > 0, name
    # the commands (not the lagged deliveries) are bounded by C_d, to the solver tolerance
    assert abs(run.result["regd"]).max() <= cfg.bes.power_mw * (1 + 1e-4)


def test_counts_solves_and_keeps_plans_complementary(run):
    c = run.stats.counts
    assert c["replans"] == TICKS and c["solves"] >= TICKS
    assert c["status:solved"] == c["solves"] and c["solve_failures"] == 0
    assert c["fallback_pjm_moves"] == 0 and c["fallback_plan_moves"] == 0
    assert run.stats.max_simultaneous_mw < 0.01
    summary = run.stats.summary()
    assert summary["tick_median_ms"] > 0 and summary["iterations_median"] >= 1


def test_rega_is_the_shared_path(run, w):
    cfg = mpc_cfg()
    pjm = simulate_reference(build_controller(cfg, "pjm"), w[:TICKS], Plant.from_config(cfg),
                             PlantState.from_config(cfg))
    assert run.result["rega"][0] == pjm["rega"][0]


def test_no_time_budget_means_pjm_throughout(w):
    cfg = mpc_cfg(time_budget_s=1e-9)
    run = simulate_mpc(cfg, w, 40)
    pjm = simulate_reference(build_controller(cfg, "pjm"), w[:40], Plant.from_config(cfg),
                             PlantState.from_config(cfg))
    np.testing.assert_array_equal(run.result.data, pjm.data)
    c = run.stats.counts
    assert c["fallback_pjm_moves"] == 40 and c["time_limit"] == 40


def test_by_default_the_run_does_not_depend_on_the_clock(w, monkeypatch):
    import agcctl.mpc.controller as controller_module

    quick = simulate_mpc(mpc_cfg(), w, 40)
    clock = itertools.count(0.0, 5.0)  # every reading 5 s after the last: a very slow host
    monkeypatch.setattr(controller_module.time, "perf_counter", lambda: next(clock))
    slow = simulate_mpc(mpc_cfg(), w, 40)
    np.testing.assert_array_equal(slow.result.data, quick.result.data)
    assert slow.stats.counts["time_limit"] == 0 and slow.stats.counts["fallback_pjm_moves"] == 0
    budget = simulate_mpc(mpc_cfg(time_budget_s=1.0), w, 40)  # a budget does depend on it
    assert budget.stats.counts["fallback_pjm_moves"] == 40


def test_ace_far_smaller_than_the_battery_still_gives_a_bound():
    # a 10 MW sine against 200 MW / 15 min with the full horizon: the relaxation behind the
    # first plan does not converge here (before, no plan was ever made and every move was
    # PJM's); the first plan then starts from zeros
    cfg = Config()
    n = 43
    w = 10.0 * np.sin(2 * np.pi * np.arange(n + cfg.mpc.horizon_ticks + 1) * 2.0 / 600.0)
    run = simulate_mpc(cfg, w, n)
    c = run.stats.counts
    assert c["fallback_pjm_moves"] == 0 and c["fallback_plan_moves"] == 0
    for name, row in regrets(cfg, w, run, ("lqr", "pjm")).items():
        assert row["regret"] > 1.0, name


def test_replans_every_m_ticks(w):
    run = simulate_mpc(mpc_cfg(replan_ticks=4), w, 40)
    assert run.stats.counts["replans"] == 10
    assert run.stats.counts["fallback_plan_moves"] == 0


def test_soc_weight_trades_ace_for_soc(w):
    loose = simulate_mpc(mpc_cfg(), w, 80, soc_weight=0.0)
    tight = simulate_mpc(mpc_cfg(), w, 80, soc_weight=1000.0)
    e2 = [np.mean((r.result["soc"] - r.energy_mwh / 2) ** 2) for r in (loose, tight)]
    ace2 = [np.mean(r.result["p_ace"] ** 2) for r in (loose, tight)]
    assert e2[1] < e2[0] and ace2[1] > ace2[0]
    assert loose.objective == pytest.approx(objective(loose.result, 0.0, loose.energy_mwh))


def test_soc_outside_bounds_is_an_error(w):
    cfg = mpc_cfg()
    state = dataclasses.replace(PlantState.from_config(cfg), soc=cfg.bes.energy_mwh + 1)
    with pytest.raises(AgcctlError, match="infeasible state at tick 0: SoC"):
        simulate_mpc(cfg, w, 10, state=state)


def test_nan_in_the_forecast_is_an_error(w):
    bad = w.copy()
    bad[TICKS + 3] = np.nan
    with pytest.raises(DataError, match=rf"non-finite value at tick {TICKS + 3} \(nan"):
        simulate_mpc(mpc_cfg(), bad, 10)


def test_horizon_longer_than_the_data_is_an_error(w):
    with pytest.raises(AgcctlError, match="needs 181 ticks of ACE, but the data have"):
        simulate_mpc(mpc_cfg(), w[:100], 151)
    controller = MpcController(mpc_cfg(), HindsightForecast(w[:N]))
    with pytest.raises(DataError, match="needs ACE up to tick 30"):
        controller.step(Observation(w[0], 0.0, 25.0, 0.0, 0.0))


def test_negative_soc_weight_is_an_error(w):
    with pytest.raises(AgcctlError, match="w_e = -1.0"):
        simulate_mpc(mpc_cfg(), w, 10, soc_weight=-1.0)


def test_misaligned_observation_is_an_error(w):
    controller = MpcController(mpc_cfg(), HindsightForecast(w))
    with pytest.raises(AgcctlError, match="does not match the forecast at tick 0"):
        controller.step(Observation(w[1], 0.0, 25.0, 0.0, 0.0))
