"""The compiled window cost and K_e search against the shared closed loop and a dense grid."""

import dataclasses

import numpy as np
import pytest
from conftest import DYNAMICS, synthetic_w, with_dynamics

from agcctl.config import load_config
from agcctl.controllers import build_controller
from agcctl.controllers.lookup import lookup_params
from agcctl.model.loop import PLANT_STATE, Plant, PlantState
from agcctl.sim.simulate import simulate_fast
from agcctl.training.initial import initial_states, reference_states, window_starts
from agcctl.training.search import (
    LANES,
    WINDOW_STATE,
    dense_grid_minimum,
    solve_weighted_windows,
    solve_windows,
    weighted_costs,
    window_costs,
)
from agcctl.training.train import search_params

T = 450


@pytest.fixture(scope="module", params=list(DYNAMICS))
def setup(request):
    cfg = with_dynamics(load_config("size-200mw-15min"), *DYNAMICS[request.param])
    plant = Plant.from_config(cfg)
    law = lookup_params(cfg)
    w = synthetic_w(20_000, seed=3)
    return cfg, plant, law, w


def reference_cost(cfg, plant, w_window, state, gain, soc_weight):
    """J of one window from simulate_fast with a constant table (the shared closed loop)."""
    ctrl = build_controller(cfg, "lookup", np.full(cfg.lookup.bins, gain))
    n = len(PLANT_STATE)
    ctrl.reset({"rega": state[n]})
    result = simulate_fast(ctrl, w_window, plant, PlantState(*state[:n]))
    cost = 0.0
    mid = cfg.bes.energy_mwh / 2
    for p_ace, soc in zip(result["p_ace"], result["soc"]):
        e = soc - mid
        cost += p_ace * p_ace + soc_weight * e * e
    return cost


def test_window_cost_equals_closed_loop(setup):
    cfg, plant, law, w = setup
    rng = np.random.default_rng(0)
    starts = rng.integers(0, w.size - T - 1, LANES)
    windows = np.stack([w[t: t + T + 1] for t in starts], axis=1)
    state = np.empty((len(WINDOW_STATE), LANES))
    state[0] = rng.uniform(-200, 200, LANES)
    state[1] = state[0] + rng.uniform(-5, 5, LANES)
    state[2] = rng.uniform(-150, 150, LANES)
    state[3] = rng.uniform(0, cfg.bes.energy_mwh, LANES)
    state[3, :3] = [0.0, cfg.bes.energy_mwh, cfg.bes.energy_mwh / 2]
    state[4] = rng.uniform(-100, 100, LANES)
    state[5] = rng.uniform(-300, 300, LANES)
    state[6] = rng.uniform(-300, 300, LANES)
    gains = rng.uniform(0, 100, LANES)
    cost = np.empty(LANES)
    window_costs(np.ascontiguousarray(windows), state, gains, cost, 60.0, plant, law)
    expected = [reference_cost(cfg, plant, windows[:, j], state[:, j], gains[j], 60.0)
                for j in range(LANES)]
    np.testing.assert_array_equal(cost, expected)


def test_cost_kernels_refuse_blocks_of_another_width(setup):
    cfg, plant, law, w = setup
    windows = np.ascontiguousarray(np.stack([w[:T + 1]] * (LANES - 1), axis=1))
    state = np.zeros((len(WINDOW_STATE), LANES - 1))
    state[3] = cfg.bes.energy_mwh / 2
    gains = np.ones(LANES - 1)
    with pytest.raises(ValueError, match="LANES columns"):
        window_costs(windows, state, gains, np.empty(LANES - 1), 60.0, plant, law)
    with pytest.raises(ValueError, match="LANES columns"):
        weighted_costs(windows, state, gains, np.array([1.0, 60.0]),
                       np.empty((2, LANES - 1)), plant, law)
    # windows of the right width, but a gain, state or cost array one lane short
    windows = np.ascontiguousarray(np.stack([w[:T + 1]] * LANES, axis=1))
    full_state = np.zeros((len(WINDOW_STATE), LANES))
    full_state[3] = cfg.bes.energy_mwh / 2
    for args in ((full_state, gains, np.empty(LANES)), (state, np.ones(LANES), np.empty(LANES)),
                 (full_state, np.ones(LANES), np.empty(LANES - 1))):
        with pytest.raises(ValueError, match="LANES columns"):
            window_costs(windows, *args, 60.0, plant, law)
    with pytest.raises(ValueError, match="one row per w_e"):
        weighted_costs(windows, full_state, np.ones(LANES), np.array([1.0, 60.0]),
                       np.empty((1, LANES)), plant, law)


def test_reference_states_follow_the_closed_loop(setup):
    cfg, plant, law, w = setup
    start = PlantState.from_config(cfg)
    initial = np.append(start.as_array(), 0.0)
    states = reference_states(w, initial, 8.0, plant, law)
    result = simulate_fast(build_controller(cfg, "lookup", np.full(cfg.lookup.bins, 8.0)), w,
                           plant, start)
    for name in ("pg", "pe", "soc", "integral"):
        np.testing.assert_array_equal(states[WINDOW_STATE.index(name)], result[name])
    np.testing.assert_array_equal(states[WINDOW_STATE.index("rega"), 1:], result["rega"][:-1])


def test_window_starts_count_and_short_data():
    from agcctl.errors import TrainingError

    assert window_starts(1000, 450, 1).size == 550  # the paper's H − T windows
    np.testing.assert_array_equal(window_starts(1000, 450, 100), [0, 100, 200, 300, 400, 500])
    assert window_starts(451, 450, 1).tolist() == [0]
    with pytest.raises(TrainingError, match="shorter than one window"):
        window_starts(450, 450, 1)


def solve_sample(cfg, plant, law, w, count, seed=1):
    t0 = np.sort(np.random.default_rng(seed).choice(w.size - T, count, replace=False))
    states = initial_states(w, t0, cfg, plant, law)
    search = search_params(cfg)
    gains, costs = np.empty(count), np.empty(count)
    solve_windows(w, t0, states, T, search, plant, law, gains, costs)
    return t0, states, search, gains, costs


def test_search_matches_a_dense_grid_on_most_windows(setup):
    cfg, plant, law, w = setup
    t0, states, search, gains, costs = solve_sample(cfg, plant, law, w, 96)
    dense_gain, dense_cost = np.empty(t0.size), np.empty(t0.size)
    dense_grid_minimum(w, t0, states, T, search, 2001, plant, law,
                       dense_gain, dense_cost)
    excess = (costs - dense_cost) / dense_cost
    # the objective is discontinuous (deadband) with many local minima; docs/training.md
    # reports the agreement measured on the default data (about 80 % within 1e-6)
    assert np.mean(excess <= 1e-6) >= 0.6
    assert np.median(excess) <= 1e-6
    assert np.all((gains >= 0) & (gains <= search.gain_max))


def test_search_is_never_worse_than_its_coarse_grid(setup):
    cfg, plant, law, w = setup
    t0, states, search, gains, costs = solve_sample(cfg, plant, law, w, 40, seed=2)
    coarse_gain, coarse_cost = np.empty(t0.size), np.empty(t0.size)
    dense_grid_minimum(w, t0, states, T, search, search.coarse_points, plant, law, coarse_gain,
                       coarse_cost)
    assert np.all(costs <= coarse_cost)


def test_search_result_does_not_depend_on_block_neighbours(setup):
    cfg, plant, law, w = setup
    t0, states, search, gains, costs = solve_sample(cfg, plant, law, w, 70, seed=4)
    for first in (0, 5, 33):  # shift which windows share a block of lanes
        part_gain, part_cost = np.empty(t0.size - first), np.empty(t0.size - first)
        solve_windows(w, t0[first:].copy(), np.ascontiguousarray(states[:, first:]), T, search,
                      plant, law, part_gain, part_cost)
        np.testing.assert_array_equal(part_gain, gains[first:])
        np.testing.assert_array_equal(part_cost, costs[first:])


def test_costs_for_several_weights_are_the_one_weight_costs_bit_for_bit(setup):
    cfg, plant, law, w = setup
    rng = np.random.default_rng(7)
    t0 = np.sort(rng.choice(w.size - T, LANES, replace=False))
    states = initial_states(w, t0, cfg, plant, law)
    windows = np.ascontiguousarray(np.stack([w[t: t + T + 1] for t in t0], axis=1))
    gains = rng.uniform(0, 5, LANES)
    weights = np.array([0.0, 1.0, 60.0, 1e3])
    cost = np.empty((weights.size, LANES))
    weighted_costs(windows, states, gains, weights, cost, plant, law)
    for i, v in enumerate(weights):
        one = np.empty(LANES)
        window_costs(windows, states, gains, one, v, plant, law)
        np.testing.assert_array_equal(cost[i], one)


def test_searches_of_several_weights_are_the_one_weight_searches_bit_for_bit(setup):
    cfg, plant, law, w = setup
    t0, states, search, *_ = solve_sample(cfg, plant, law, w, 70, seed=6)
    weights = np.array([1.0, 60.0, 300.0])
    gains, costs = np.empty((3, t0.size)), np.empty((3, t0.size))
    solve_weighted_windows(w, t0, states, T, search, weights, plant, law, gains, costs)
    for i, v in enumerate(weights):
        one_gain, one_cost = np.empty(t0.size), np.empty(t0.size)
        solve_windows(w, t0, states, T, search._replace(soc_weight=v), plant, law, one_gain,
                      one_cost)
        np.testing.assert_array_equal(gains[i], one_gain)
        np.testing.assert_array_equal(costs[i], one_cost)
    # the weights' searches differ: the shared coarse grid does not make them one search
    assert not np.array_equal(gains[0], gains[2])


def test_stratified_initial_soc_covers_every_bin(setup):
    cfg, plant, law, w = setup
    cfg = dataclasses.replace(cfg, training=dataclasses.replace(cfg.training,
                                                                initial_soc="stratified"))
    t0 = window_starts(w.size, T, 1)
    soc = initial_states(w, t0, cfg, plant, law)[WINDOW_STATE.index("soc")]
    bins = (soc / cfg.bes.energy_mwh * cfg.lookup.bins).astype(int)
    counts = np.bincount(bins, minlength=cfg.lookup.bins)
    assert counts.size == cfg.lookup.bins and counts.min() >= t0.size // cfg.lookup.bins
    assert soc[0] == pytest.approx(0.5 * cfg.bes.energy_mwh / cfg.lookup.bins)
