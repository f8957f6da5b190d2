"""Benchmark the hindsight MPC: per-tick re-solve, solution quality, 1-day replay, oracle.

Replays the MPC (N = 450, replan every tick) on the first test day of the embedded
synthetic dataset of an era (``--era``, default 2020) for the 200 MW / 15 min size, timing
every tick. On problems sampled from that run it then compares, side by side in the same
process: the warm-started compiled OSQP solve of the run, a cold-started compiled OSQP solve,
cvxpy's own OSQP path
(``problem.solve(solver=cp.OSQP, warm_start=True)``, to show cvxpy's per-solve overhead)
and Clarabel (the reference for the objective). It reports how loose the charge/discharge
relaxation is on the same problems, the regret of the causal controllers, and solves the
full-horizon oracle over the replayed ticks. The last line is for tracking::

    mpc: tick_median_ms=… tick_p99_ms=… solver_median_ms=… cold_median_ms=…
         clarabel_median_ms=… max_rel_gap=…

(one line in the output).

``--quick`` replays 1,500 ticks and solves a 3,600-tick oracle (about a minute).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
import warnings
from collections import Counter

import cvxpy as cp
import numpy as np

from agcctl.config import load_config
from agcctl.data.ace import load_ace
from agcctl.data.eras import DEFAULT_ERA, ERAS
from agcctl.model.loop import Plant, PlantState
from agcctl.mpc import HindsightForecast, MpcController
from agcctl.mpc.controller import osqp_settings
from agcctl.mpc.oracle import solve_oracle
from agcctl.mpc.qp import CompiledQp
from agcctl.mpc.run import MpcRun, regrets
from agcctl.sim.simulate import simulate_reference

DAY = 43_200
SIMULTANEOUS_MW = 1e-3
"""A stage charges and discharges at once when both parts exceed this (MW)."""


def load() -> str:
    return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def stats(values, scale=1e3) -> str:
    v = np.asarray(values, dtype=float) * scale
    return (f"median {np.median(v):8.2f}  p90 {np.percentile(v, 90):8.2f}  "
            f"p99 {np.percentile(v, 99):8.2f}  max {np.max(v):8.2f}")


class Recorder:
    """Wraps the controller's solve and keeps the problems of sampled solves."""

    def __init__(self, controller, every: int) -> None:
        self.controller, self.every = controller, every
        self.solve = controller.qp.solve
        self.samples: list[tuple[dict, object]] = []
        self.calls = 0
        controller.qp.solve = self

    def __call__(self, *args, **kwargs):
        values = {k: v.copy() for k, v in self.controller.model.values.items()}
        info = self.solve(*args, **kwargs)
        if self.calls % self.every == self.every // 2 and info.solved:
            self.samples.append((values, info))
        self.calls += 1
        return info


def replay(cfg, controller, w) -> tuple[MpcRun, float]:
    """Replay ``controller`` on ``w`` from the config's initial state: the run, its wall time."""
    state = PlantState.from_config(cfg)
    t0 = time.perf_counter()
    result = simulate_reference(controller, w, Plant.from_config(cfg), state)
    wall = time.perf_counter() - t0
    return MpcRun(result, controller.stats, controller.model.soc_weight, cfg.bes.energy_mwh,
                  state), wall


def compare_solvers(cfg, model, samples):
    """Cold OSQP, cvxpy's OSQP path and Clarabel on the sampled problems."""
    settings = osqp_settings(cfg)
    cold_qp = CompiledQp(model.problem, settings)
    opts = {"eps_abs": settings.eps_abs, "eps_rel": settings.eps_rel,
            "max_iter": settings.max_iter, "polishing": settings.polishing,
            "check_termination": settings.check_termination, "alpha": settings.alpha}
    rows = []
    for values, warm in samples:
        cold_qp.cold_start()
        cold = cold_qp.solve(values=values)
        for p in model.problem.parameters():
            p.value = values[p.id].copy()
        t0 = time.perf_counter()
        with warnings.catch_warnings():  # an inaccurate status is reported below
            warnings.simplefilter("ignore", UserWarning)
            model.problem.solve(solver=cp.OSQP, warm_start=True, **opts)
        cvx_wall = time.perf_counter() - t0
        cvx_solver = model.problem.solver_stats.solve_time
        cvx_status = model.problem.status
        t0 = time.perf_counter()
        model.problem.solve(solver=cp.CLARABEL)
        cla_wall = time.perf_counter() - t0
        ref = model.problem.value
        rows.append({"warm_obj": warm.objective, "warm_it": warm.iterations,
                     "warm_status": warm.status, "cold_s": cold.total_s,
                     "cold_solver_s": cold.solver_s, "cold_it": cold.iterations,
                     "cold_status": cold.status, "cold_obj": cold.objective,
                     "cvx_wall_s": cvx_wall, "cvx_solver_s": cvx_solver,
                     "cvx_status": cvx_status,
                     "cla_wall_s": cla_wall,
                     "cla_solver_s": model.problem.solver_stats.solve_time, "cla_obj": ref,
                     "cla_it": model.problem.solver_stats.num_iters})
    return rows


def relaxation_tightness(model, samples):
    """Solve each sampled problem with both directions open (Clarabel) and measure."""
    out = []
    for values, _ in samples:
        for p in model.problem.parameters():
            p.value = values[p.id].copy()
        model.problem.solve(solver=cp.CLARABEL)
        fixed = model.problem.value
        model.discharge_cap.value = np.ones(model.horizon)
        model.charge_cap.value = np.ones(model.horizon)
        model.problem.solve(solver=cp.CLARABEL)
        both = np.minimum(model.p_d.value, model.p_c.value) * model.power_base_mw
        out.append((np.sum(both > SIMULTANEOUS_MW), float(np.max(both)),
                    (fixed - model.problem.value) / fixed))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="1,500 replay ticks and a 3,600-tick oracle")
    parser.add_argument("--ticks", type=int, default=None, help="replay ticks (default a day)")
    parser.add_argument("--samples", type=int, default=30,
                        help="sampled problems for the solver comparison (>= 20)")
    parser.add_argument("--oracle-ticks", type=int, default=None,
                        help="ticks of the oracle (default: the replay's)")
    parser.add_argument("--era", choices=sorted(ERAS), default=DEFAULT_ERA,
                        help="whose synthetic test split and PJM law (default %(default)s)")
    parser.add_argument("--alpha", type=float, default=None,
                        help="OSQP relaxation parameter instead of the config's mpc.alpha "
                             "(e.g. 1.6, OSQP's own default, to compare side by side)")
    args = parser.parse_args()
    ticks = args.ticks or (1_500 if args.quick else DAY)
    oracle_ticks = args.oracle_ticks or (3_600 if args.quick else ticks)

    era = ERAS[args.era]
    cfg = era.loop_config(load_config("size-200mw-15min"))
    if args.alpha is not None:
        cfg = dataclasses.replace(cfg, mpc=dataclasses.replace(cfg.mpc, alpha=args.alpha))
    n_horizon = cfg.mpc.horizon_ticks
    w = load_ace(None, "test", era=era.name).values[: max(ticks, oracle_ticks) + n_horizon + 1]
    print(f"{cfg.name}, era {era.name}: N = {n_horizon}, replan every {cfg.mpc.replan_ticks} tick, "
          f"budget {cfg.mpc.time_budget_s or 'none'} s, OSQP eps {cfg.mpc.eps_abs:g}, alpha "
          f"{cfg.mpc.alpha:g}, polishing {cfg.mpc.polishing}; {load()}")

    # ---- closed-loop replay, every tick timed ----------------------------------------
    controller = MpcController(cfg, HindsightForecast(w))
    recorder = Recorder(controller, max(1, ticks // args.samples))
    run, wall = replay(cfg, controller, w[:ticks])
    st = run.stats
    tick_s, solver_s = np.asarray(st.tick_s[1:]), np.asarray(st.solver_s[1:])
    solve_s = np.asarray(st.solve_s[1:])
    print(f"\nreplay: {ticks:,} ticks in {wall:.1f} s ({wall / 60:.2f} min); {load()}")
    print(f"  per tick, total          {stats(tick_s)} ms")
    print(f"  per solve, OSQP run time {stats(solver_s)} ms")
    print(f"  per solve, around OSQP   {stats(solve_s - solver_s)} ms (parameter map, update)")
    print(f"  per tick, OSQP run time  {stats(st.tick_solver_s[1:])} ms")
    print(f"  per tick, besides OSQP   {stats(tick_s - np.asarray(st.tick_solver_s[1:]))} ms "
          "(RegA path, clip pattern, parameter map, plan)")
    print(f"  iterations per solve     {stats(st.iterations[1:], 1)}")
    print(f"  counters {dict(sorted(st.counts.items()))}")
    print(f"  largest min(discharge, charge) of a plan: {st.max_simultaneous_mw:.2e} MW")
    print(f"  J = {run.objective:.1f} MW²")
    for name, row in regrets(cfg, w, run).items():
        print(f"  {name:7s} J = {row['objective']:10.1f}  regret = {row['regret']:+.3f}")

    # ---- side-by-side solver comparison on sampled problems -------------------------
    controller_model = controller.model
    samples = recorder.samples[: args.samples]
    rows = compare_solvers(cfg, controller_model, samples)
    col = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    gaps = np.abs(col["warm_obj"] - col["cla_obj"]) / np.abs(col["cla_obj"])
    cold_gaps = np.abs(col["cold_obj"] - col["cla_obj"]) / np.abs(col["cla_obj"])
    print(f"\n{len(rows)} sampled problems; {load()}")
    print(f"  compiled OSQP, warm (run)  iterations {stats(col['warm_it'], 1)}")
    print(f"  compiled OSQP, cold        {stats(col['cold_s'])} ms; iterations "
          f"{stats(col['cold_it'], 1)}")
    print(f"  cvxpy OSQP path, wall      {stats(col['cvx_wall_s'])} ms")
    print(f"  cvxpy OSQP path, solver    {stats(col['cvx_solver_s'])} ms")
    print(f"  cvxpy overhead per solve   {stats(col['cvx_wall_s'] - col['cvx_solver_s'])} ms")
    print(f"  Clarabel via cvxpy, wall   {stats(col['cla_wall_s'])} ms; solver "
          f"{stats(col['cla_solver_s'])} ms")
    print(f"  Clarabel iterations        {stats(col['cla_it'], 1)}")
    print(f"  |J_osqp − J_clarabel| / J_clarabel: warm max {gaps.max():.2e} median "
          f"{np.median(gaps):.2e}; cold max {cold_gaps.max():.2e}")
    print("  statuses: " + "; ".join(
        f"{label} {dict(Counter(str(v) for v in col[key]))}" for label, key in (
            ("warm", "warm_status"), ("cold", "cold_status"), ("cvxpy OSQP", "cvx_status"))))
    tight = relaxation_tightness(controller_model, samples)
    loose = [t for t in tight if t[0] > 0]
    print(f"  relaxation (both directions open): {len(loose)}/{len(tight)} problems charge and "
          f"discharge at once, in {np.mean([t[0] for t in tight]):.0f} of {n_horizon} stages "
          f"on average, up to {max(t[1] for t in tight):.1f} MW; its objective is "
          f"{100 * np.median([t[2] for t in tight]):.2f} % (median) below the "
          "direction-fixed plan's")

    # ---- full-horizon oracle ---------------------------------------------------------
    starts = {"the relaxation": None}
    if oracle_ticks == ticks:
        starts["the MPC run's RegD"] = run.result["regd"]
    for label, initial in starts.items():
        t0 = time.perf_counter()
        oracle = solve_oracle(cfg, w[: oracle_ticks + 1], initial_regd=initial)
        c = oracle.stats.counts
        print(f"\noracle over {oracle_ticks:,} ticks, started from {label}: built in "
              f"{oracle.build_s:.1f} s, solved in {oracle.solve_s:.1f} s ({c['solves']} solves, "
              f"{c['direction_flips']} flips, statuses "
              f"{ {k: v for k, v in c.items() if k.startswith('status')} }), total "
              f"{time.perf_counter() - t0:.1f} s; {load()}")
        print(f"  J = {oracle.objective:.1f} MW² (model, ticks 1 … n; relaxation "
              f"{oracle.relaxed_objective:.1f}), {oracle.replay_objective:.1f} MW² (its plan "
              f"open loop on the true plant, ticks 0 … n−1); ace2_mean {oracle.ace2_mean:.1f} "
              f"MW², e2_mean {oracle.e2_mean:.2f} MWh²")
        if oracle_ticks == ticks:
            gap = (oracle.replay_objective - run.objective) / run.objective
            print(f"  MPC replay J = {run.objective:.1f} MW² on the same ticks: the oracle's "
                  f"plan on the true plant is {100 * gap:+.2f} % from it")
    print(f"mpc: tick_median_ms={np.median(tick_s) * 1e3:.3f} "
          f"tick_p99_ms={np.percentile(tick_s, 99) * 1e3:.3f} "
          f"solver_median_ms={np.median(solver_s) * 1e3:.3f} "
          f"cold_median_ms={np.median(col['cold_s']) * 1e3:.3f} "
          f"clarabel_median_ms={np.median(col['cla_wall_s']) * 1e3:.3f} "
          f"max_rel_gap={gaps.max():.3e}")


if __name__ == "__main__":
    main()
