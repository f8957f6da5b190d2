"""Measure what running several MPC replays in lock step costs in ADMM iterations.

A solver that takes several QPs at once (one per lane, lanes innermost, as the training
search runs its windows) and advances them together must iterate until the slowest lane of
the batch has converged: in lock step, every lane of a tick pays the largest iteration count
of that tick's batch. This benchmark replays the MPC (the config's settings, OSQP) on
``--lanes`` windows of ``--ticks`` ticks, one starting at each of the first test days, each
from the config's initial state, and counts the OSQP iterations of every tick (a tick that
solves twice counts both). Iteration counts are deterministic, so nothing here is timed.
For batches of 2, 4, … up to ``--lanes`` lanes (the first days), it prints the mean
iterations per tick and the mean over ticks of the batch's largest, and their ratio: the
factor by which lock step multiplies the iterations a batched solver must run per problem.
The last line is for tracking::

    lockstep: lanes=… mean_iterations=… mean_max_iterations=… penalty=…

(for the largest batch).
"""

from __future__ import annotations

import argparse

import numpy as np
from bench_mpc import replay  # this script's folder is on the path

from agcctl.config import load_config
from agcctl.data.ace import load_ace
from agcctl.mpc import HindsightForecast, MpcController

DAY = 43_200


def tick_iterations(config: str, day: int, ticks: int) -> np.ndarray:
    """OSQP iterations of each tick after the first of a replay from test day ``day``."""
    cfg = load_config(config)
    start = day * DAY
    w = load_ace(None, "test").values[start:start + ticks + cfg.mpc.horizon_ticks + 1]
    controller = MpcController(cfg, HindsightForecast(w))
    controller.reset()
    per_tick = np.zeros(ticks, dtype=np.int64)
    step, solve = controller.step, controller.qp.solve
    tick = [-1]

    def counted_step(*args, **kwargs):
        tick[0] += 1
        return step(*args, **kwargs)

    def counted_solve(*args, **kwargs):
        info = solve(*args, **kwargs)
        if tick[0] >= 0:  # the first plan's passes (in reset) are not a tick's
            per_tick[tick[0]] += info.iterations
        return info

    controller.step, controller.qp.solve = counted_step, counted_solve
    replay(cfg, controller, w[:ticks])
    return per_tick[1:]  # tick 0 settles the first plan's patterns: not a re-solve


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="size-200mw-15min", help="size or config file")
    parser.add_argument("--lanes", type=int, default=8, help="windows, one per test day (8)")
    parser.add_argument("--ticks", type=int, default=1_500, help="ticks per window (1,500)")
    args = parser.parse_args()
    if not 2 <= args.lanes <= 14:
        parser.error(f"--lanes {args.lanes}: expected 2 … 14 (the test split's days, "
                     "less a horizon)")
    if not 1 <= args.ticks <= DAY:
        parser.error(f"--ticks {args.ticks}: expected 1 … {DAY}")
    rows = []
    for day in range(args.lanes):
        rows.append(tick_iterations(args.config, day, args.ticks))
        r = rows[-1]
        print(f"test day {day}: iterations per tick mean {r.mean():6.2f}  p90 "
              f"{np.percentile(r, 90):4.0f}  p99 {np.percentile(r, 99):4.0f}  max {r.max()}")
    it = np.stack(rows)
    sizes = sorted({2 ** k for k in range(1, 5) if 2 ** k <= args.lanes} | {args.lanes})
    for lanes in sizes:
        mean, worst = it[:lanes].mean(), it[:lanes].max(axis=0).mean()
        print(f"{lanes:2d} lanes: mean {mean:6.2f}  mean of the batch's largest {worst:6.2f}  "
              f"penalty {worst / mean:5.3f}")
    print(f"lockstep: lanes={args.lanes} mean_iterations={mean:.2f} "
          f"mean_max_iterations={worst:.2f} penalty={worst / mean:.3f}")

if __name__ == "__main__":
    main()
