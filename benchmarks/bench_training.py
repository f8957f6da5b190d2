"""Benchmark the best-hindsight training against a straightforward baseline, side by side.

On the 30 training days of the default data (200 MW / 15 min, T = 450 ticks):

- baseline: ``scipy.optimize.minimize_scalar`` (bounded) per window over the Python-loop
  simulator ``simulate_reference`` with the lookup controller at a constant gain;
- agcctl: the compiled lane search of ``agcctl.training`` on the same windows (same initial
  states), then on a large sample, then (unless ``--quick``) the full-resolution training of
  every window start (stride 1, about 1.3 M windows) through ``agcctl.training.train.train``,
  timed end to end (reference run, search, fit);
- grid agreement: on a sample of windows, the share where the search's J is within 1e-6
  (relative) of the minimum over a dense grid of 2001 gains on [0, K_max].

The last line is for tracking:

    training: windows_per_s=… baseline_windows_per_s=… ratio=… full_resolution_s=… grid_agreement=…

With ``--quick`` the full-resolution time is extrapolated from the sample rate (and says so).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from scipy.optimize import minimize_scalar

from agcctl.config import load_config
from agcctl.controllers import build_controller
from agcctl.controllers.lookup import lookup_params
from agcctl.model.loop import PLANT_STATE, Plant, PlantState
from agcctl.parallel import LocalExecutor
from agcctl.perftable.profiles import PROFILES
from agcctl.sim.simulate import simulate_reference
from agcctl.training.initial import initial_states, window_starts
from agcctl.training.search import dense_grid_minimum
from agcctl.training.train import evaluations_per_window, search_params, solve, train

SIZE = "size-200mw-15min"


def baseline_cost(cfg, plant, w_window, state, gain, soc_weight):
    ctrl = build_controller(cfg, "lookup", np.full(cfg.lookup.bins, gain))
    n = len(PLANT_STATE)
    ctrl.reset({"rega": state[n]})
    result = simulate_reference(ctrl, w_window, plant, PlantState(*state[:n]))
    e = result["soc"] - cfg.bes.energy_mwh / 2
    return float(np.sum(result["p_ace"] ** 2 + soc_weight * e * e))


def baseline_solve(cfg, plant, w, t0, states, search):
    gains, costs = [], []
    T = cfg.training.window_ticks
    for i, start in enumerate(t0):
        w_window = w[start: start + T + 1]
        res = minimize_scalar(
            lambda k, i=i, w_window=w_window: baseline_cost(cfg, plant, w_window, states[:, i],
                                                            k, search.soc_weight),
            bounds=(0.0, search.gain_max), method="bounded")
        gains.append(res.x)
        costs.append(res.fun)
    return np.array(gains), np.array(costs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="smaller samples; extrapolate the full-resolution time")
    parser.add_argument("--workers", type=int, default=None, help="threads (default: all cores)")
    parser.add_argument("--baseline-windows", type=int, default=None,
                        help="windows solved by the baseline (default 24, quick 8)")
    parser.add_argument("--sample-windows", type=int, default=None,
                        help="windows of the rate sample (default 100000, quick 20000)")
    parser.add_argument("--grid-windows", type=int, default=None,
                        help="windows of the dense-grid check (default 512, quick 96)")
    args = parser.parse_args()
    n_base = args.baseline_windows or (8 if args.quick else 24)
    n_sample = args.sample_windows or (20_000 if args.quick else 100_000)
    n_grid = args.grid_windows or (96 if args.quick else 512)

    cfg = load_config(SIZE)
    plant = Plant.from_config(cfg)
    law = lookup_params(cfg)
    search = search_params(cfg)
    T = cfg.training.window_ticks
    w = PROFILES["full"].split().train.values
    executor = LocalExecutor(args.workers)
    print(f"{SIZE}: {w.size:,} training ticks, T = {T}, w_e = {search.soc_weight:g}, "
          f"{evaluations_per_window(search):g} window simulations per window, "
          f"{executor.workers} worker(s), load {os.getloadavg()[0]:.2f}")

    t0_all = window_starts(w.size, T, 1)
    started = time.perf_counter()
    states_all = initial_states(w, t0_all, cfg, plant, law)
    print(f"reference run and initial states of {t0_all.size:,} windows: "
          f"{time.perf_counter() - started:.2f} s")
    rng = np.random.default_rng(2024)

    def sample(count):
        idx = np.sort(rng.choice(t0_all.size, count, replace=False))
        return t0_all[idx], np.ascontiguousarray(states_all[:, idx])

    solve(w, *sample(64), cfg, search, executor)  # compile or load the kernels

    t0_b, st_b = sample(n_base)
    started = time.perf_counter()
    base_gain, base_cost = baseline_solve(cfg, plant, w, t0_b, st_b, search)
    base_rate = n_base / (time.perf_counter() - started)
    started = time.perf_counter()
    ours_gain, ours_cost = solve(w, t0_b, st_b, cfg, search, executor)
    same_rate = n_base / (time.perf_counter() - started)
    check = baseline_cost(cfg, plant, w[t0_b[0]: t0_b[0] + T + 1], st_b[:, 0], ours_gain[0],
                          search.soc_weight)
    print(f"baseline (minimize_scalar over simulate_reference): {n_base} windows, "
          f"{base_rate:.2f} windows/s; agcctl J <= baseline J on "
          f"{np.mean(ours_cost <= base_cost * (1 + 1e-6)):.0%} of them (within 1e-6); "
          f"J of both paths at the same K_e: relative difference "
          f"{abs(check - ours_cost[0]) / ours_cost[0]:.1e}")
    print(f"agcctl on the same {n_base} windows: {same_rate:,.0f} windows/s (one padded block "
          f"of 32 lanes, one thread: {same_rate / base_rate:,.0f}x the baseline)")

    t0_s, st_s = sample(n_sample)
    started = time.perf_counter()
    solve(w, t0_s, st_s, cfg, search, executor)
    rate = n_sample / (time.perf_counter() - started)
    print(f"agcctl search: {n_sample:,} windows, {rate:,.0f} windows/s "
          f"({rate * evaluations_per_window(search) * T / 1e6:,.0f} M tick-evaluations/s)")

    if args.quick:
        full_s = t0_all.size / rate
        print(f"full resolution ({t0_all.size:,} windows): {full_s:.1f} s extrapolated "
              "from the sample rate (--quick)")
    else:
        started = time.perf_counter()
        trained = train(cfg, w, executor=executor)
        full_s = time.perf_counter() - started
        rate = trained.t0.size / full_s
        print(f"full resolution: {trained.t0.size:,} windows trained in {full_s:.1f} s "
              f"({rate:,.0f} windows/s end to end, {trained.metadata['thin_bins']} thin bins)")

    t0_g, st_g = sample(n_grid)
    _, costs = solve(w, t0_g, st_g, cfg, search, executor)
    dense_gain, dense_cost = np.empty(n_grid), np.empty(n_grid)
    started = time.perf_counter()
    dense_grid_minimum(w, t0_g, st_g, T, search, 2001, plant, law,
                       dense_gain, dense_cost)
    excess = (costs - dense_cost) / dense_cost
    agreement = float(np.mean(excess <= 1e-6))
    print(f"dense grid (2001 gains on [0, {search.gain_max:g}]) on {n_grid} windows "
          f"({time.perf_counter() - started:.1f} s): search within 1e-6 of it on "
          f"{agreement:.1%}, below it on {np.mean(excess < 0):.1%}; relative excess median "
          f"{np.median(excess):.1e}, p90 {np.quantile(excess, 0.9):.1e}, "
          f"p99 {np.quantile(excess, 0.99):.1e}, max {excess.max():.1e}")
    print(f"training: windows_per_s={rate:.0f} baseline_windows_per_s={base_rate:.3f} "
          f"ratio={rate / base_rate:.0f} full_resolution_s={full_s:.1f} "
          f"grid_agreement={agreement:.3f}")


if __name__ == "__main__":
    main()
