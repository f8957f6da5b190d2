"""What the MPC loses when it must forecast the ACE instead of knowing it.

Replays, from the config's initial state, the first ``--hours`` of the first test day of
the default data with the MPC on each forecast (hindsight: the reference; persistence; an
AR(p) model fitted on the training split) and the causal built-in laws (the shipped
tables), and prints for each J = mean P_ace² + w_e · mean e² (w_e of the config's MPC), its
parts, and for the MPCs the wall time per tick (median, p99, max: what a 2-s tick of the
CAN replay has to hold) and the fallback counts. The last line is for tracking::

    mpc_forecast: hours=… j_hindsight=… j_persistence=… j_ar=… j_pjm=… j_lookup=…
    p99_tick_ms=… (the slowest causal MPC's p99)
"""

from __future__ import annotations

import argparse

import numpy as np
from bench_mpc import replay  # this script's folder is on the path

from agcctl.config import load_config
from agcctl.controllers import build_controller
from agcctl.data.ace import load_ace
from agcctl.model.loop import Plant, PlantState
from agcctl.mpc import ArForecast, HindsightForecast, MpcController, PersistenceForecast
from agcctl.mpc.forecast import AR_ORDER
from agcctl.mpc.run import objective
from agcctl.sim.simulate import simulate
from agcctl.timebase import SECONDS_PER_HOUR, STEP_S


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="size-200mw-15min")
    parser.add_argument("--hours", type=float, default=24.0)
    parser.add_argument("--order", type=int, default=AR_ORDER, help="AR order p")
    args = parser.parse_args()
    cfg = load_config(args.config)
    ticks = int(args.hours * SECONDS_PER_HOUR / STEP_S)
    test = load_ace(None, "test").values
    train = load_ace(None, "train").values
    w = test[:ticks]
    horizon = cfg.mpc.horizon_ticks
    forecasts = {"hindsight": HindsightForecast(test[:ticks + horizon + 1]),
                 "persistence": PersistenceForecast(),
                 "ar": ArForecast.fit(train, args.order)}
    soc_weight = None
    results: dict[str, float] = {}
    p99 = []
    print(f"{cfg.name}: {ticks} ticks of test day 1, horizon {horizon} ticks, "
          f"AR({args.order}) fitted on {train.size} training ticks")
    for name, forecast in forecasts.items():
        controller = MpcController(cfg, forecast)
        controller.reset()
        run, wall = replay(cfg, controller, w)
        soc_weight = run.soc_weight
        tick_ms = np.asarray(controller.stats.tick_s) * 1e3
        results[name] = run.objective
        counts = controller.stats.counts
        print(f"  mpc/{name:12s} J {run.objective:10.2f} MW²  wall {wall:7.1f} s  tick ms "
              f"median {np.median(tick_ms):.2f} p99 {np.percentile(tick_ms, 99):.2f} max "
              f"{tick_ms.max():.1f}  fallback plan/pjm moves "
              f"{counts['fallback_plan_moves']}/{counts['fallback_pjm_moves']}")
        if forecast.causal:
            p99.append(np.percentile(tick_ms, 99))
    plant, state = Plant.from_config(cfg), PlantState.from_config(cfg)
    for law in ("pjm", "lookup"):
        result = simulate(build_controller(cfg, law), w, plant, state)
        results[law] = objective(result, soc_weight, cfg.bes.energy_mwh)
        print(f"  {law:16s} J {results[law]:10.2f} MW²")
    print(f"mpc_forecast: hours={args.hours:g} j_hindsight={results['hindsight']:.2f} "
          f"j_persistence={results['persistence']:.2f} j_ar={results['ar']:.2f} "
          f"j_pjm={results['pjm']:.2f} j_lookup={results['lookup']:.2f} "
          f"p99_tick_ms={max(p99):.2f}")


if __name__ == "__main__":
    main()
