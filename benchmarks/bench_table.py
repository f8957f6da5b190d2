"""Benchmark the whole performance table against its nightly targets, and where the time goes.

1. The work of ``agcctl table --profile full`` (six sizes, every window start, w_e tuned,
   the designed columns; no cache), run in this process through
   :func:`agcctl.perftable.run.run_size` for each size with every phase timed: the w_e
   tuning, the two final trainings (paper gains and designed gains), the search of the
   designed gains (with its own trainings), the test runs of the columns; inside those,
   the window searches (:func:`agcctl.training.train.solve_weights`: windows searched, one
   per window and w_e, seconds, window simulations). The first size also loads (or
   compiles) the compiled kernels.
2. The MPC bound: ``benchmarks/bench_mpc.py`` runs twice side by side (both cores busy, as
   the table runs two sizes at once) on the 200 MW / 15 min size; each reports its median
   re-solve per tick and the largest relative objective gap to Clarabel on sampled
   horizons. Then the table's own MPC column (:func:`agcctl.perftable.run.run_column`: one
   process per size, as many at once as there are cores) runs on the six trained sizes for
   ``--mpc-ticks`` ticks each, timed as a whole.
   ``mpc15_s`` is the wall time of ``agcctl table --profile full --with-mpc --mpc-days 15``:
   the table's work of step 1 plus the MPC column over 15 test days of six sizes, the
   sizes ``cores`` at a time (``⌈6 / cores⌉ × 15 × 43,200 ×`` the side-by-side median
   tick), extrapolated and labelled so; ``--mpc-days 15`` instead times the command itself
   (hours today).

The last line is for tracking::

    table: full_s=… mpc15_s=… mpc_tps=… windows_per_s=… evals_per_window=… max_rel_gap=…
    mpc_error=…

``mpc_error`` is the largest error bar of the MPC column over the sizes
(:mod:`agcctl.mpc.error_bar`), measured here on two pieces of ``--mpc-ticks`` each (the
table's own is measured on two whole days).
``mpc_tps`` is MPC ticks per second of the whole machine (both processes together).
``--quick`` runs the quick profile and 600-tick MPC replays (a few minutes) instead.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from contextlib import contextmanager
from pathlib import Path

import agcctl.perftable.run as table_run
import agcctl.training.train as training
from agcctl.config import SIZE_NAMES, load_config
from agcctl.parallel import LocalExecutor
from agcctl.perftable.mpc_column import MpcColumn
from agcctl.perftable.profiles import PROFILES
from agcctl.timebase import day_ticks

ROOT = Path(__file__).resolve().parents[1]
PHASES = {"tune_soc_weight": "w_e tuning", "train": "two trainings",
          "tune_gains": "designed gains", "test_metrics": "test runs"}
"""Functions of :mod:`agcctl.perftable.run` timed as phases, and their names in the report."""

MPC_LINE = re.compile(r"^mpc: tick_median_ms=(?P<tick>\S+) .*max_rel_gap=(?P<gap>\S+)$", re.M)
TABLE_DAYS = 15
"""Test days of the paper's split that the MPC bound should cover."""
FAILURES = ("solve_failures", "fallback_plan_moves", "fallback_pjm_moves")
"""MPC counters that must stay zero: the bound is only a bound when every tick solved."""


@contextmanager
def timed_phases(size_of: dict):
    """Time each phase function of run.py, and every window search, per size."""
    seconds: dict = defaultdict(float)
    searches = {"windows": 0, "seconds": 0.0, "evaluations": 0}
    saved = {name: getattr(table_run, name) for name in PHASES}
    saved_solve = training.solve_weights

    def wrap(name, fn):
        def timed(*args, **kwargs):
            started = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                seconds[size_of["name"], name] += time.perf_counter() - started
        return timed

    def solve(w, t0, states, cfg, search, soc_weights, *args, **kwargs):
        started = time.perf_counter()
        result = saved_solve(w, t0, states, cfg, search, soc_weights, *args, **kwargs)
        searches["seconds"] += time.perf_counter() - started
        searches["windows"] += int(t0.size) * len(soc_weights)  # one search per w_e
        searches["evaluations"] += round(int(t0.size) * len(soc_weights) * (
            training.evaluations_per_window(search, len(soc_weights))))
        return result

    for name, fn in saved.items():
        setattr(table_run, name, wrap(name, fn))
    training.solve_weights = solve
    try:
        yield seconds, searches
    finally:
        for name, fn in saved.items():
            setattr(table_run, name, fn)
        training.solve_weights = saved_solve


def time_table(profile_name: str, workers: int | None) -> tuple[float, dict, dict, list, object]:
    """The table's work, timed: ``(wall_s, phase seconds, search totals, sizes, data)``."""
    profile = PROFILES[profile_name]
    configs = [load_config(name) for name in SIZE_NAMES]
    data = profile.split()
    executor = LocalExecutor(workers)
    size_of = {"name": ""}
    run = table_run.TableRun(profile, data)
    with timed_phases(size_of) as (seconds, searches), tempfile.TemporaryDirectory() as folder:
        cache = table_run.TableCache(folder)
        started = time.perf_counter()
        for cfg in configs:
            size_of["name"] = cfg.name
            run.sizes.append(table_run.run_size(cfg, data, profile, cache, executor, tune=True,
                                                design=True))
            print(f"  {cfg.name}: {run.sizes[-1].seconds:6.1f} s", flush=True)
        wall = time.perf_counter() - started
    return wall, seconds, searches, run.sizes, data


def mpc_side_by_side(ticks: int) -> tuple[list[float], list[float], float]:
    """Two ``bench_mpc.py`` at once: ``(median tick s of each, max gap of each, wall s)``."""
    cmd = [sys.executable, str(ROOT / "benchmarks" / "bench_mpc.py"), "--ticks", str(ticks),
           "--samples", "20", "--oracle-ticks", str(ticks)]
    started = time.perf_counter()
    procs = [subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True) for _ in range(2)]
    outputs = [proc.communicate()[0] for proc in procs]
    wall = time.perf_counter() - started
    ticks_s, gaps = [], []
    for proc, out in zip(procs, outputs, strict=True):
        match = MPC_LINE.search(out)
        if proc.returncode != 0 or match is None:
            sys.exit(f"bench_mpc.py failed (exit {proc.returncode}):\n{out[-3000:]}")
        ticks_s.append(float(match["tick"]) / 1e3)
        gaps.append(float(match["gap"]))
    return ticks_s, gaps, wall


def mpc_column_run(data, sizes: list, ticks: int, workers: int | None
                   ) -> tuple[float, int, list[dict]]:
    """The table's MPC column of ``sizes`` over ``ticks`` ticks each, with its error bar on
    two pieces of ``ticks`` each: ``(wall s, processes at once, each size's metrics)``."""
    executor = LocalExecutor(workers)
    day = day_ticks(1.0, sizes[0].cfg.simulation.dt_s)
    column = MpcColumn(days=ticks / day)
    started = time.perf_counter()
    results = table_run.run_column(column, sizes, data.test.pieces()[0], executor)
    wall = time.perf_counter() - started
    for size, metrics in zip(sizes, results, strict=True):
        if metrics["ticks"] != ticks or any(metrics.get(k, 0) for k in FAILURES):
            sys.exit(f"MPC column of {size.cfg.name}: {metrics}")
    return wall, min(executor.workers, len(sizes)), results


def mpc_table_run(days: int) -> float:
    """Wall seconds of ``agcctl table --profile full --with-mpc --mpc-days DAYS``."""
    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "agcctl", "table", "--profile", "full",
                        "--with-mpc", "--mpc-days", str(days), "--no-cache", "--no-progress",
                        "--out", out], cwd=ROOT, check=True)
        return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="the quick profile and 600-tick MPC replays")
    parser.add_argument("--workers", type=int, default=None, help="threads (default: all cores)")
    parser.add_argument("--mpc-ticks", type=int, default=None,
                        help="ticks of each side-by-side MPC replay (default 3000, quick 600)")
    parser.add_argument("--mpc-days", type=int, default=None,
                        help="time the table with its MPC column over this many test days "
                             "instead of extrapolating (15: hours today)")
    args = parser.parse_args()
    profile = "quick" if args.quick else "full"
    mpc_ticks = args.mpc_ticks or (600 if args.quick else 3_000)
    print(f"agcctl table --profile {profile}: {len(SIZE_NAMES)} sizes, w_e tuned, designed "
          f"columns, no cache; load average {os.getloadavg()[0]:.2f}", flush=True)
    wall, seconds, searches, sizes, data = time_table(profile, args.workers)
    print(f"{'size':20s} " + " ".join(f"{label:>15s}" for label in PHASES.values())
          + f" {'other':>8s} {'total':>8s}")
    for size in sizes:
        parts = [seconds[size.cfg.name, name] for name in PHASES]
        print(f"{size.cfg.name:20s} " + " ".join(f"{p:15.1f}" for p in parts)
              + f" {size.seconds - sum(parts):8.1f} {size.seconds:8.1f}")
    totals = {label: sum(seconds[s.cfg.name, name] for s in sizes)
              for name, label in PHASES.items()}
    print("share of the wall time: " + ", ".join(f"{label} {t / wall:.0%}"
                                                 for label, t in totals.items()))
    rate = searches["windows"] / searches["seconds"]
    per_window = searches["evaluations"] / searches["windows"]
    print(f"window searches: {searches['windows']:,} windows in {searches['seconds']:.1f} s "
          f"({searches['seconds'] / wall:.0%} of the wall time), {rate:,.0f} windows/s, "
          f"{per_window:.1f} window simulations per window")
    print(f"table: {wall:.1f} s wall (target 600 s)", flush=True)

    ticks_s, gaps, mpc_wall = mpc_side_by_side(mpc_ticks)
    tick = statistics.median(ticks_s)
    tps = sum(1.0 / t for t in ticks_s)
    print(f"MPC (200 MW / 15 min, N = 450, every tick re-solved), two replays of {mpc_ticks:,} "
          f"ticks side by side in {mpc_wall:.0f} s: median tick "
          + " and ".join(f"{t * 1e3:.2f} ms" for t in ticks_s)
          + f"; {tps:,.0f} ticks/s together (target 1,080); max gap to Clarabel "
          f"{max(gaps):.2e} (target 1e-4)", flush=True)
    column_wall, at_once, columns = mpc_column_run(data, sizes, mpc_ticks, args.workers)
    replan = int(columns[0]["replan_ticks"])
    error = max(c["error_bar"] for c in columns)
    print(f"the table's MPC column (a plan every {replan} ticks), {len(sizes)} sizes x "
          f"{mpc_ticks:,} ticks, {at_once} processes at once, with its error bar (two pieces of "
          f"{mpc_ticks:,} ticks, each also re-solved every tick): {column_wall:.1f} s with "
          "process start, compilation and the causal controllers' runs; error bar "
          + ", ".join(f"{c['error_bar']:.1e}" for c in columns)
          + f" (largest {error:.2e}, target 5e-4)", flush=True)
    day = day_ticks(1.0, load_config(SIZE_NAMES[0]).simulation.dt_s)
    if args.mpc_days is not None:
        mpc15 = mpc_table_run(args.mpc_days)
        print(f"agcctl table --profile full --with-mpc --mpc-days {args.mpc_days}: {mpc15:.0f} s")
    else:
        # per size: 2 pieces re-solved every tick (tick s each) and, at the column's interval,
        # the column and the second piece; from the short run: t_m = (size s - 2 L t_1) / 2 L,
        # which also holds each replay's process start and model compilation (seconds each):
        # an upper bound, loose for short replays
        rounds = math.ceil(len(sizes) / at_once)
        per_size = column_wall / rounds
        tick_m = max((per_size - 2 * mpc_ticks * tick) / (2 * mpc_ticks), 0.0)
        column15 = rounds * day * ((TABLE_DAYS + 1) * tick_m + 2 * tick)
        mpc15 = wall + column15
        print(f"agcctl table --profile full --with-mpc --mpc-days {TABLE_DAYS}: {wall:,.0f} s "
              f"table + {column15:,.0f} s MPC column ({rounds} rounds of {at_once} sizes side by "
              f"side x {day:,} ticks x ({TABLE_DAYS} + 1 days x {tick_m * 1e3:.2f} ms at m = "
              f"{replan} + 2 days x {tick * 1e3:.2f} ms at m = 1)) = {mpc15:,.0f} s "
              "EXTRAPOLATED, an upper bound: the tick at m includes each short replay's "
              "process start and compilation (target 3,600 s)")
    print(f"table: full_s={wall:.1f} mpc15_s={mpc15:.0f} mpc_tps={tps:.0f} "
          f"windows_per_s={rate:.0f} evals_per_window={per_window:.1f} "
          f"max_rel_gap={max(gaps):.3e} mpc_error={error:.3e}")


if __name__ == "__main__":
    main()
