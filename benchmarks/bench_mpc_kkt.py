"""Benchmark the linear algebra under the MPC's OSQP solve, and a structured alternative.

Every OSQP iteration solves its KKT system with a factor fixed within the solve. This
benchmark takes the QP of one tick of the MPC replay (200 MW / 15 min, N = 450, first test
day, after ``--ticks`` ticks of replay) and measures, side by side in one process, the
measurements interleaved over ``--rounds`` rounds (medians and ranges printed):

- **OSQP's iteration**: a solve from the tick's solution with the termination checks off,
  200 iterations, OSQP's own solve time over 200 (median of three solves);
- **QDLDL** (the factorization OSQP uses; the ``qdldl`` package, a dependency of cvxpy)
  solving OSQP's KKT matrix ``[P + σI, Aᵀ; A, −diag(1/ρ)]`` through its Python call, with
  OSQP's step sizes by row (ρ = 0.1; 10³ρ where l = u; 10⁻⁶ where the row is free), taken
  on the unscaled rows;
- the same system **reduced** to the variables, ``P + σI + Aᵀ diag(ρ) A``, with the columns
  in stage order (the problem is banded in time): its envelope (skyline) Cholesky factor,
  compiled with numba, solved for one right-hand side, and for ``--lanes`` problems at once
  (each with its own factor, the lanes innermost, as the training search runs its windows
  side by side); and the time of that factorization, which a solver for this structure
  would redo at every tick (the step sizes change with the direction pattern).

The last line is for tracking::

    kkt: osqp_iter_us=… qdldl_us=… skyline_us=… lanes_us_per_problem=… lanes=… factor_us=…

(one line in the output).
"""

from __future__ import annotations

import argparse
import os
import time

import numba
import numpy as np
import qdldl
import scipy.sparse as sp

from agcctl.config import load_config
from agcctl.data.ace import load_ace
from agcctl.model.loop import Plant, PlantState
from agcctl.mpc import HindsightForecast, MpcController
from agcctl.sim.simulate import simulate_reference

SIGMA = 1e-6
"""OSQP's default σ."""

RHO, RHO_EQ_FACTOR, RHO_MIN, RHO_TOL = 0.1, 1e3, 1e-6, 1e-4
"""OSQP's step size, its factor on equality rows, the step of free rows, the equality test."""

ITERATIONS = 200


def step_sizes(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """OSQP's ρ per row: ρ_min where free, 10³ρ where l = u (to RHO_TOL), else ρ."""
    rho = np.full(lower.shape, RHO)
    rho[upper - lower < RHO_TOL] = RHO * RHO_EQ_FACTOR
    rho[np.isinf(lower) & np.isinf(upper)] = RHO_MIN
    return rho


def envelope(matrix: sp.csr_array) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Packed lower envelope of a symmetric matrix: ``(first, ptr, values)``.

    Row i holds columns ``first[i] … i`` at ``values[ptr[i] : ptr[i + 1]]`` (diagonal last).
    """
    lower = sp.coo_array(sp.tril(matrix))
    n = matrix.shape[0]
    first = np.arange(n)
    np.minimum.at(first, lower.row, lower.col)
    ptr = np.concatenate([[0], np.cumsum(np.arange(n) - first + 1)])
    values = np.zeros(ptr[-1])
    values[ptr[lower.row] + lower.col - first[lower.row]] = lower.data
    return first, ptr, values


@numba.njit
def factor(first, ptr, values, lanes):
    """Envelope Cholesky ``M = L Lᵀ`` of ``values`` for every lane (same matrix here)."""
    out = np.empty((values.shape[0], lanes))
    for lane in range(lanes):
        for i in range(first.shape[0]):
            fi, pi = first[i], ptr[i] - first[i]
            for j in range(fi, i + 1):
                pj = ptr[j] - first[j]
                s = values[pi + j]
                for k in range(max(fi, first[j]), j):
                    s -= out[pi + k, lane] * out[pj + k, lane]
                out[pi + j, lane] = np.sqrt(s) if j == i else s / out[pj + j, lane]
    return out


@numba.njit
def solve_one(first, ptr, lower, b, x, repeats):
    """``repeats`` solves of ``L Lᵀ x = b`` with a factor of one problem (a 1-d array)."""
    n = b.shape[0]
    for _ in range(repeats):
        for i in range(n):
            f, p = first[i], ptr[i] - first[i]
            s = b[i]
            for j in range(f, i):
                s -= lower[p + j] * x[j]
            x[i] = s / lower[p + i]
        for i in range(n - 1, -1, -1):
            f, p = first[i], ptr[i] - first[i]
            x[i] /= lower[p + i]
            xi = x[i]
            for j in range(f, i):
                x[j] -= lower[p + j] * xi


@numba.njit
def solve_lanes(first, ptr, lower, b, x, repeats):
    """``repeats`` solves of every lane's ``L Lᵀ x = b`` at once (lanes innermost)."""
    n, lanes = b.shape
    for _ in range(repeats):
        for i in range(n):
            f, p = first[i], ptr[i] - first[i]
            for lane in range(lanes):
                x[i, lane] = b[i, lane]
            for j in range(f, i):
                for lane in range(lanes):
                    x[i, lane] -= lower[p + j, lane] * x[j, lane]
            for lane in range(lanes):
                x[i, lane] /= lower[p + i, lane]
        for i in range(n - 1, -1, -1):
            f, p = first[i], ptr[i] - first[i]
            for lane in range(lanes):
                x[i, lane] /= lower[p + i, lane]
            for j in range(f, i):
                for lane in range(lanes):
                    x[j, lane] -= lower[p + j, lane] * x[i, lane]


def timed(fn, repeats: int) -> float:
    """Seconds per call of ``fn(repeats)`` (which runs ``repeats`` times)."""
    t0 = time.perf_counter()
    fn(repeats)
    return (time.perf_counter() - t0) / repeats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=300,
                        help="ticks of MPC replay before the QP is taken (default 300)")
    parser.add_argument("--rounds", type=int, default=7, help="interleaved rounds (default 7)")
    parser.add_argument("--repeats", type=int, default=300,
                        help="solves per measurement (default 300)")
    parser.add_argument("--lanes", type=int, default=8,
                        help="problems solved at once in the lane solve (default 8)")
    args = parser.parse_args()
    for name in ("ticks", "rounds", "repeats", "lanes"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} {getattr(args, name)}: expected a whole number >= 1")

    cfg = load_config("size-200mw-15min")
    w = load_ace(None, "test").values
    controller = MpcController(cfg, HindsightForecast(w))
    simulate_reference(controller, w[:args.ticks], Plant.from_config(cfg),
                       PlantState.from_config(cfg))
    qp = controller.qp
    lower, upper = qp.bounds(controller.model.values)
    rho = step_sizes(lower, upper)
    A, P, n, m = sp.csr_array(qp.A), sp.csr_array(qp.P), qp.n, qp.m

    kkt = sp.csc_matrix(sp.block_array([[P + SIGMA * sp.eye_array(n), A.T],
                                        [A, sp.diags_array(-1.0 / rho)]]))
    ldl = qdldl.Solver(kkt)
    rhs_kkt = np.random.default_rng(0).standard_normal(n + m)

    order = np.lexsort((np.arange(n), qp.column_stages()))
    reduced = (P + SIGMA * sp.eye_array(n) + A.T @ sp.diags_array(rho) @ A).tocsr()
    reduced = sp.csr_array(reduced[order][:, order])
    first, ptr, values = envelope(reduced)
    lanes = args.lanes
    factor(first, ptr, values, 1)  # compiles
    t0 = time.perf_counter()
    lower_one = np.ascontiguousarray(factor(first, ptr, values, 1)[:, 0])
    factor_s = time.perf_counter() - t0
    lower_lanes = factor(first, ptr, values, lanes)
    rhs = np.random.default_rng(1).standard_normal(n)
    x = np.zeros(n)
    rhs_lanes = np.repeat(rhs[:, None], lanes, axis=1)
    x_lanes = np.zeros((n, lanes))
    solve_one(first, ptr, lower_one, rhs, x, 1)
    solve_lanes(first, ptr, lower_lanes, rhs_lanes, x_lanes, 1)
    residual = np.linalg.norm(reduced @ x - rhs) / np.linalg.norm(rhs)
    residual_kkt = np.linalg.norm(kkt @ ldl.solve(rhs_kkt) - rhs_kkt) / np.linalg.norm(rhs_kkt)
    if not np.array_equal(x_lanes, np.repeat(x[:, None], lanes, axis=1)):
        raise SystemExit("bench_mpc_kkt: the lane solve differs from the one-problem solve")

    solver = qp.solver
    solver.update_settings(max_iter=ITERATIONS, check_termination=0, eps_abs=1e-14,
                           eps_rel=1e-14)

    def osqp_iteration() -> float:
        solves = []
        for _ in range(3):
            solver.warm_start(x=qp.x, y=qp.y)
            solves.append(solver.solve(raise_error=False).info.solve_time / ITERATIONS)
        return float(np.median(solves))

    def qdldl_solve(repeats: int) -> None:
        for _ in range(repeats):
            ldl.solve(rhs_kkt)

    times: dict[str, list[float]] = {"osqp_iter": [], "qdldl": [], "skyline": [], "lanes": []}
    for _ in range(args.rounds):
        times["osqp_iter"].append(osqp_iteration())
        times["qdldl"].append(timed(qdldl_solve, args.repeats))
        times["skyline"].append(timed(
            lambda r: solve_one(first, ptr, lower_one, rhs, x, r), args.repeats))
        times["lanes"].append(timed(
            lambda r: solve_lanes(first, ptr, lower_lanes, rhs_lanes, x_lanes, r),
            args.repeats) / lanes)

    print(f"{cfg.name}: QP after {args.ticks} ticks: n = {n}, m = {m}, KKT {n + m} rows "
          f"({kkt.nnz:,} nonzeros); reduced system {n} rows, half-bandwidth "
          f"{int(np.max(np.arange(n) - first))}, envelope {ptr[-1]:,}; load average "
          + " ".join(f"{v:.2f}" for v in os.getloadavg()))
    print(f"  residuals: QDLDL {residual_kkt:.1e}, skyline {residual:.1e}")
    labels = {"osqp_iter": "OSQP iteration", "qdldl": "QDLDL solve of OSQP's KKT",
              "skyline": "skyline solve, one problem",
              "lanes": f"skyline solve, {lanes} at once, per problem"}
    med = {k: float(np.median(v)) * 1e6 for k, v in times.items()}
    for key, label in labels.items():
        v = np.asarray(times[key]) * 1e6
        print(f"  {label:44s} median {med[key]:7.1f} µs  (range {v.min():.1f} – "
              f"{v.max():.1f}); / OSQP iteration "
              f"{np.median(np.asarray(times[key]) / np.asarray(times['osqp_iter'])):.2f}")
    print(f"  skyline factorization, one problem {factor_s * 1e6:.0f} µs")
    print(f"kkt: osqp_iter_us={med['osqp_iter']:.1f} qdldl_us={med['qdldl']:.1f} "
          f"skyline_us={med['skyline']:.1f} lanes_us_per_problem={med['lanes']:.1f} "
          f"lanes={lanes} factor_us={factor_s * 1e6:.0f}")


if __name__ == "__main__":
    main()
