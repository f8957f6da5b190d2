"""Compiled best-hindsight window cost and the bounded search for K_e (paper eq. 12).

A window starting at tick t0 runs the closed loop of docs/model.md for T ticks with the lookup
RegD law at a constant recharge gain K_e and costs

    J(K_e) = Σ_{k=t0}^{t0+T} (P_ace[k]² + w_e·e[k]²),   e = S − E/2,

the paper's sum over T + 1 states (the first is fixed by the initial state, the last is the
one the T-th command produces). The kernel evaluates :data:`LANES` windows side by side, each
with its own gain, in an inner loop over lanes that LLVM vectorizes; every lane is
independent, so a window's result does not depend on which windows share its block. A loop
without an ACE filter and a BES response lag (the default) runs a copy of the same loop
compiled with both lag factors known to be 1 (:func:`agcctl.model.loop.lag_free`), which
leaves out the lags' arithmetic and gives the same numbers.

The search per window (:func:`solve_windows`) is deterministic and uses a fixed number of
evaluations: a uniform coarse grid over [0, K_max], successive uniform fine grids inside the
bracket around the best point so far, then golden-section iterations inside the bracket
around the best fine point. The best gain seen anywhere is the answer, so the search never
does worse than its own grids; on the kinked, discontinuous objective (deadband, SoC and
power limits) it is compared with a dense grid by :func:`dense_grid_minimum`.

Trainings of several w_e on the same windows (:func:`solve_weighted_windows`) share the
coarse grid's simulations: a window's trajectory does not depend on w_e, so one simulation
gives J for every w_e (:func:`weighted_costs`); each w_e's result is bit for bit the one
:func:`solve_windows` finds with that w_e.

A cost that is not finite (an overflow) is never skipped over: the window's search stops
improving, and its outputs hold that cost and the gain that produced it, so that the caller
(:func:`agcctl.training.train.solve`) refuses the training and names the window. Every
output starts as NaN, so a value the search did not compute never looks like a result.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from agcctl.controllers.lookup import LookupParams, lookup_regd
from agcctl.model.loop import LOOP_STATE, Plant, command, lag_free, respond
from agcctl.model.plant import JIT

__all__ = ["GOLDEN", "LANES", "SearchParams", "WINDOW_STATE", "dense_grid_minimum", "lookup_tick",
           "search_block", "solve_weighted_windows", "solve_windows", "weighted_costs",
           "window_costs"]

LANES = 32
"""Windows evaluated side by side in one pass of :func:`window_costs`."""

WINDOW_STATE = LOOP_STATE
"""Rows of a window's initial-state array: the loop state (:data:`agcctl.model.loop.LOOP_STATE`)
at the start of tick t0."""

GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
"""Golden-section ratio 0.618…: the bracket shrinks by this factor per iteration."""


class SearchParams(NamedTuple):
    """Settings of the K_e search and the window objective.

    Attributes:
        soc_weight: w_e of J (MW²/MWh²).
        gain_max: Upper bound K_max of the search (MW/MWh); the lower bound is 0.
        coarse_points: Points of the uniform coarse grid over [0, K_max] (≥ 2).
        fine_points: Points of each uniform fine grid inside the bracket around the best
            point so far.
        fine_levels: Number of successive fine grids.
        golden_iterations: Golden-section iterations inside the best fine bracket.

    """

    soc_weight: float
    gain_max: float
    coarse_points: int
    fine_points: int
    fine_levels: int
    golden_iterations: int


@numba.njit(**JIT)
def lookup_tick(w_k: float, pg: float, setpoint: float, pe: float, soc: float,
                integral: float, seen: float, rega: float, gain: float, plant: Plant,
                law: LookupParams
                ) -> tuple[float, float, float, float, float, float, float, float]:
    """One tick of the closed loop with the lookup law at a constant recharge gain.

    The tick of :mod:`agcctl.model.loop` with the lookup law between its halves; the same
    numbers as :func:`agcctl.sim.compiled.closed_loop` with a constant f_SoC table.

    Returns:
        ``(P_ace[k], Pg[k+1], s[k], Pe[k+1], S[k+1], I[k+1], P̃_ace[k], RegA[k])``.

    """
    p_ace, seen, _, rega = command(w_k, pg, pe, integral, rega, seen, plant)
    regd = lookup_regd(seen, integral, soc, gain, law)
    pg, setpoint, pe, soc, integral = respond(pg, setpoint, pe, soc, integral, seen, rega,
                                              regd, plant)
    return p_ace, pg, setpoint, pe, soc, integral, seen, rega


@numba.njit(inline="always", **JIT)
def _block_fits(windows: np.ndarray, state: np.ndarray, gains: np.ndarray,
                cost_lanes: int) -> bool:
    """Whether a block's arrays have the shapes the kernels' loops (over LANES) index."""
    return (windows.shape[1] == LANES and state.shape[0] == len(WINDOW_STATE)
            and state.shape[1] == LANES and gains.shape[0] == LANES and cost_lanes == LANES)


@numba.njit(**JIT)
def window_costs(windows: np.ndarray, state: np.ndarray, gains: np.ndarray, cost: np.ndarray,
                 soc_weight: float, plant: Plant, law: LookupParams) -> None:
    """Cost J of each lane's window for that lane's gain.

    Args:
        windows: Uncorrected ACE of shape (T + 1, L), L = :data:`LANES` (a constant, so
            that the compiled lane loops have a known length): column j holds
            w[t0_j … t0_j + T].
        state: Initial states of shape (7, L), rows :data:`WINDOW_STATE`.
        gains: K_e per lane (MW/MWh), length L.
        cost: Output, J per lane, length L.
        soc_weight: w_e.
        plant: Plant parameters.
        law: Lookup law parameters (K^D_p, K^D_I, E/2, C_d).

    Raises:
        ValueError: If ``windows``, ``state``, ``gains`` or ``cost`` is not :data:`LANES`
            lanes wide, or ``state`` has not 7 rows.

    """
    if not _block_fits(windows, state, gains, cost.shape[0]):
        raise ValueError("window_costs: windows, state, gains and cost must have LANES "
                         "columns, and state 7 rows")
    if lag_free(plant):  # the same loop inlined, here compiled with both lag factors 1
        _window_costs(windows, state, gains, cost, soc_weight, plant, law)
    else:
        _window_costs(windows, state, gains, cost, soc_weight, plant, law)


@numba.njit(inline="always", **JIT)
def _window_costs(windows: np.ndarray, state: np.ndarray, gains: np.ndarray, cost: np.ndarray,
                  soc_weight: float, plant: Plant, law: LookupParams) -> None:
    """The loop of :func:`window_costs`, inlined into each of its branches."""
    n_ticks = windows.shape[0]
    pg, setpoint, pe, soc, integral, seen, rega = _start(state)
    mid = law.soc_mid_mwh
    for j in range(LANES):
        cost[j] = 0.0
    for k in range(n_ticks - 1):
        for j in range(LANES):
            e = soc[j] - mid
            (p_ace, pg[j], setpoint[j], pe[j], soc[j], integral[j], seen[j],
             rega[j]) = lookup_tick(windows[k, j], pg[j], setpoint[j], pe[j], soc[j],
                                    integral[j], seen[j], rega[j], gains[j], plant, law)
            cost[j] += p_ace * p_ace + soc_weight * e * e
    for j in range(LANES):
        p_ace = windows[n_ticks - 1, j] + pg[j] + pe[j]
        e = soc[j] - mid
        cost[j] += p_ace * p_ace + soc_weight * e * e


@numba.njit(**JIT)
def _start(state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                       np.ndarray, np.ndarray, np.ndarray]:
    """Copies of the rows of a block's initial states, in :data:`WINDOW_STATE` order."""
    return (state[0].copy(), state[1].copy(), state[2].copy(), state[3].copy(),
            state[4].copy(), state[5].copy(), state[6].copy())


@numba.njit(**JIT)
def weighted_costs(windows: np.ndarray, state: np.ndarray, gains: np.ndarray,
                   soc_weights: np.ndarray, cost: np.ndarray, plant: Plant,
                   law: LookupParams) -> None:
    """Cost J of each lane's window for that lane's gain, for several w_e from one simulation.

    The window's trajectory does not depend on w_e, so one simulation gives J for every w_e;
    each J is summed term by term as :func:`window_costs` sums it, so it is the same number.

    Args:
        windows: Uncorrected ACE of shape (T + 1, L), L = :data:`LANES`.
        state: Initial states of shape (7, L).
        gains: K_e per lane (MW/MWh), length L.
        soc_weights: The values of w_e, length W.
        cost: Output of shape (W, L): ``cost[i, j]`` is lane j's J with ``soc_weights[i]``.
        plant: Plant parameters.
        law: Lookup law parameters.

    Raises:
        ValueError: If ``windows``, ``state``, ``gains`` or ``cost`` is not :data:`LANES`
            lanes wide, ``state`` has not 7 rows, or ``cost`` not one row per w_e.

    """
    if not (_block_fits(windows, state, gains, cost.shape[1])
            and cost.shape[0] == soc_weights.shape[0]):
        raise ValueError("weighted_costs: windows, state, gains and cost must have LANES "
                         "columns, state 7 rows and cost one row per w_e")
    if soc_weights.shape[0] == 1:  # the fused one-w_e loop is about 1.5x faster
        window_costs(windows, state, gains, cost[0], soc_weights[0], plant, law)
    elif lag_free(plant):  # the same loop inlined, here compiled with both lag factors 1
        _weighted_costs(windows, state, gains, soc_weights, cost, plant, law)
    else:
        _weighted_costs(windows, state, gains, soc_weights, cost, plant, law)


@numba.njit(inline="always", **JIT)
def _weighted_costs(windows: np.ndarray, state: np.ndarray, gains: np.ndarray,
                    soc_weights: np.ndarray, cost: np.ndarray, plant: Plant,
                    law: LookupParams) -> None:
    """The loop of :func:`weighted_costs` for several w_e, inlined into each of its branches."""
    n_ticks = windows.shape[0]
    pg, setpoint, pe, soc, integral, seen, rega = _start(state)
    ace2 = np.empty(LANES)
    dev = np.empty(LANES)
    mid = law.soc_mid_mwh
    cost[:, :] = 0.0
    for k in range(n_ticks - 1):
        for j in range(LANES):
            dev[j] = soc[j] - mid
            (p_ace, pg[j], setpoint[j], pe[j], soc[j], integral[j], seen[j],
             rega[j]) = lookup_tick(windows[k, j], pg[j], setpoint[j], pe[j], soc[j],
                                    integral[j], seen[j], rega[j], gains[j], plant, law)
            ace2[j] = p_ace * p_ace
        _accumulate(cost, ace2, dev, soc_weights)
    for j in range(LANES):  # the state the T-th command produces
        p_ace = windows[n_ticks - 1, j] + pg[j] + pe[j]
        dev[j] = soc[j] - mid
        ace2[j] = p_ace * p_ace
    _accumulate(cost, ace2, dev, soc_weights)


@numba.njit(**JIT)
def _accumulate(cost: np.ndarray, ace2: np.ndarray, dev: np.ndarray,
                soc_weights: np.ndarray) -> None:
    """Add one tick's P_ace² + w_e·e² to every lane's J, for each w_e."""
    for i in range(soc_weights.shape[0]):
        weight = soc_weights[i]
        for j in range(LANES):
            cost[i, j] += ace2[j] + weight * dev[j] * dev[j]


@numba.njit(**JIT)
def _evaluate(windows: np.ndarray, state: np.ndarray, gains: np.ndarray, cost: np.ndarray,
              best_gain: np.ndarray, best_cost: np.ndarray, failed: np.ndarray,
              search: SearchParams, plant: Plant,
              law: LookupParams) -> None:
    """Evaluate one pass and keep, per lane, the lowest cost seen (see :func:`_keep_best`)."""
    window_costs(windows, state, gains, cost, search.soc_weight, plant, law)
    _keep_best(gains, cost, best_gain, best_cost, failed)


@numba.njit(**JIT)
def _keep_best(gains: np.ndarray, cost: np.ndarray, best_gain: np.ndarray,
               best_cost: np.ndarray, failed: np.ndarray) -> None:
    """Keep, per lane, the lowest cost seen and its gain (the earlier on a tie).

    The first cost of a lane that is not finite marks the lane ``failed`` and is kept, with
    its gain, in ``best_cost`` and ``best_gain``; a failed lane is not updated again.
    """
    for j in range(gains.shape[0]):
        if failed[j]:
            continue
        if not math.isfinite(cost[j]):
            failed[j] = True
            best_cost[j] = cost[j]
            best_gain[j] = gains[j]
        elif cost[j] < best_cost[j]:
            best_cost[j] = cost[j]
            best_gain[j] = gains[j]


@numba.njit(**JIT)
def _bracket(centre: float, half_width: float, upper: float) -> tuple[float, float]:
    """The interval [centre − h, centre + h] shifted to lie within [0, upper]."""
    lo = centre - half_width
    hi = centre + half_width
    if lo < 0.0:
        lo, hi = 0.0, min(hi - lo, upper)
    elif hi > upper:
        lo, hi = max(lo - (hi - upper), 0.0), upper
    return lo, hi


@numba.njit(**JIT)
def _refine(windows: np.ndarray, state: np.ndarray, step: float, search: SearchParams,
            plant: Plant, law: LookupParams,
            best_gain: np.ndarray, best_cost: np.ndarray, failed: np.ndarray) -> None:
    """Fine grids, then golden section, around the best point so far.

    Each fine grid has ``fine_points`` points inside the bracket of ± one spacing of the
    previous grid around the best point (``step`` is the coarse spacing); the golden
    section runs in the bracket of ± one spacing of the last fine grid. ``best_gain``,
    ``best_cost`` and ``failed`` hold the best point on entry and are updated
    (see :func:`_evaluate`).
    """
    lanes = windows.shape[1]
    k_max = search.gain_max
    gains = np.empty(lanes)
    cost = np.empty(lanes)
    lo = np.empty(lanes)
    width = np.full(lanes, step)
    for _ in range(search.fine_levels):
        for j in range(lanes):
            lo[j], hi = _bracket(best_gain[j], width[j], k_max)
            width[j] = (hi - lo[j]) / (search.fine_points + 1)
        for f in range(search.fine_points):
            for j in range(lanes):
                gains[j] = lo[j] + (f + 1) * width[j]
            _evaluate(windows, state, gains, cost, best_gain, best_cost, failed, search, plant, law)
    a = np.empty(lanes)
    b = np.empty(lanes)
    x1 = np.empty(lanes)
    x2 = np.empty(lanes)
    for j in range(lanes):
        a[j], b[j] = _bracket(best_gain[j], width[j], k_max)
        x1[j] = b[j] - GOLDEN * (b[j] - a[j])
        x2[j] = a[j] + GOLDEN * (b[j] - a[j])
    f1 = np.empty(lanes)
    f2 = np.empty(lanes)
    _evaluate(windows, state, x1, f1, best_gain, best_cost, failed, search, plant, law)
    _evaluate(windows, state, x2, f2, best_gain, best_cost, failed, search, plant, law)
    left = np.empty(lanes, dtype=np.bool_)
    for _ in range(search.golden_iterations):
        for j in range(lanes):
            left[j] = f1[j] < f2[j]
            if left[j]:
                b[j], x2[j], f2[j] = x2[j], x1[j], f1[j]
                x1[j] = b[j] - GOLDEN * (b[j] - a[j])
                gains[j] = x1[j]
            else:
                a[j], x1[j], f1[j] = x1[j], x2[j], f2[j]
                x2[j] = a[j] + GOLDEN * (b[j] - a[j])
                gains[j] = x2[j]
        _evaluate(windows, state, gains, cost, best_gain, best_cost, failed, search, plant, law)
        for j in range(lanes):
            if left[j]:
                f1[j] = cost[j]
            else:
                f2[j] = cost[j]


@numba.njit(**JIT)
def search_block(windows: np.ndarray, state: np.ndarray, search: SearchParams,
                 soc_weights: np.ndarray, plant: Plant, law: LookupParams,
                 best_gain: np.ndarray, best_cost: np.ndarray) -> None:
    """Minimize J over K_e ∈ [0, K_max] for each lane's window and each w_e: coarse, refine.

    The coarse grid is the same for every w_e, so its simulations are shared
    (:func:`weighted_costs`); the refinement depends on the best coarse point and runs
    once per w_e. Each w_e's result is the one a search with that w_e alone finds.

    Args:
        windows: ACE windows of shape (T + 1, L).
        state: Initial states of shape (7, L).
        search: Search settings; its ``soc_weight`` is not used.
        soc_weights: The values of w_e, length W.
        plant: Plant parameters.
        law: Lookup law parameters.
        best_gain: Output of shape (W, L), the minimizing K_e per w_e and lane.
        best_cost: Output of shape (W, L), J at that K_e; where a J was not finite, that J,
            and ``best_gain`` holds the K_e that gave it.

    """
    lanes = windows.shape[1]
    n_weights = soc_weights.shape[0]
    gains = np.empty(lanes)
    cost = np.empty((n_weights, lanes))
    failed = np.zeros((n_weights, lanes), dtype=np.bool_)
    best_gain[:, :] = np.nan
    best_cost[:, :] = np.inf
    step = search.gain_max / (search.coarse_points - 1)
    for g in range(search.coarse_points):
        gains[:] = g * step
        weighted_costs(windows, state, gains, soc_weights, cost, plant, law)
        for i in range(n_weights):
            _keep_best(gains, cost[i], best_gain[i], best_cost[i], failed[i])
    for i in range(n_weights):
        weighted = SearchParams(soc_weights[i], search.gain_max, search.coarse_points,
                                search.fine_points, search.fine_levels,
                                search.golden_iterations)
        _refine(windows, state, step, weighted, plant, law, best_gain[i], best_cost[i],
                failed[i])


@numba.njit(**JIT)
def _load_block(w: np.ndarray, t0: np.ndarray, state: np.ndarray, first: int,
                windows: np.ndarray, block_state: np.ndarray) -> int:
    """Copy windows ``first …`` into a block; pad a short last block with its last window.

    Returns:
        The number of real (unpadded) windows in the block.

    """
    n_ticks, lanes = windows.shape
    count = min(lanes, t0.shape[0] - first)
    for j in range(lanes):
        i = first + min(j, count - 1)
        for k in range(n_ticks):
            windows[k, j] = w[t0[i] + k]
        for r in range(block_state.shape[0]):
            block_state[r, j] = state[r, i]
    return count


@numba.njit(**JIT)
def solve_windows(w: np.ndarray, t0: np.ndarray, state: np.ndarray, window_ticks: int,
                  search: SearchParams, plant: Plant,
                  law: LookupParams, gains: np.ndarray, costs: np.ndarray) -> None:
    """Solve paper eq. 12 for each window start in ``t0``, with w_e = ``search.soc_weight``.

    Args:
        w: Uncorrected ACE (MW); window i uses w[t0[i] … t0[i] + T].
        t0: Window starts, int64.
        state: Initial states of shape (7, len(t0)), rows :data:`WINDOW_STATE`.
        window_ticks: T.
        search: Search settings and w_e.
        plant: Plant parameters.
        law: Lookup law parameters.
        gains: Output, K_e per window (MW/MWh), contiguous.
        costs: Output, J per window, contiguous; not finite where the search met a J that
            was not finite (then ``gains`` holds the K_e that gave it).

    """
    n = t0.shape[0]
    solve_weighted_windows(w, t0, state, window_ticks, search, np.full(1, search.soc_weight),
                           plant, law, gains.reshape((1, n)), costs.reshape((1, n)))


@numba.njit(**JIT)
def solve_weighted_windows(w: np.ndarray, t0: np.ndarray, state: np.ndarray,
                           window_ticks: int, search: SearchParams, soc_weights: np.ndarray,
                           plant: Plant, law: LookupParams, gains: np.ndarray,
                           costs: np.ndarray) -> None:
    """Solve paper eq. 12 for each window start in ``t0`` and each w_e of ``soc_weights``.

    The same numbers as :func:`solve_windows` run once per w_e, with the coarse grid's
    window simulations shared between the values of w_e (:func:`search_block`).

    Args:
        w: Uncorrected ACE (MW).
        t0: Window starts, int64.
        state: Initial states of shape (7, len(t0)).
        window_ticks: T.
        search: Search settings; its ``soc_weight`` is not used.
        soc_weights: The values of w_e, length W.
        plant: Plant parameters.
        law: Lookup law parameters.
        gains: Output of shape (W, len(t0)), K_e per w_e and window (MW/MWh).
        costs: Output of shape (W, len(t0)), J per w_e and window (see
            :func:`solve_windows`).

    """
    n_weights = soc_weights.shape[0]
    windows = np.empty((window_ticks + 1, LANES))
    block_state = np.empty((len(WINDOW_STATE), LANES))
    block_gain = np.full((n_weights, LANES), np.nan)
    block_cost = np.full((n_weights, LANES), np.nan)
    for first in range(0, t0.shape[0], LANES):
        count = _load_block(w, t0, state, first, windows, block_state)
        search_block(windows, block_state, search, soc_weights, plant, law, block_gain,
                     block_cost)
        gains[:, first:first + count] = block_gain[:, :count]
        costs[:, first:first + count] = block_cost[:, :count]


@numba.njit(**JIT)
def dense_grid_minimum(w: np.ndarray, t0: np.ndarray, state: np.ndarray, window_ticks: int,
                       search: SearchParams, points: int, plant: Plant, law: LookupParams,
                       gains: np.ndarray, costs: np.ndarray) -> None:
    """Minimize J per window over a uniform grid of ``points`` gains on [0, K_max].

    The check of :func:`solve_windows` (same arguments and outputs, plus the grid size).
    """
    windows = np.empty((window_ticks + 1, LANES))
    block_state = np.empty((len(WINDOW_STATE), LANES))
    lane_gains = np.empty(LANES)
    cost = np.empty(LANES)
    block_gain = np.full(LANES, np.nan)
    block_cost = np.full(LANES, np.nan)
    failed = np.zeros(LANES, dtype=np.bool_)
    step = search.gain_max / (points - 1)
    for first in range(0, t0.shape[0], LANES):
        count = _load_block(w, t0, state, first, windows, block_state)
        block_gain[:] = np.nan
        block_cost[:] = np.inf
        failed[:] = False
        for g in range(points):
            lane_gains[:] = g * step
            _evaluate(windows, block_state, lane_gains, cost, block_gain, block_cost, failed,
                      search, plant, law)
        gains[first:first + count] = block_gain[:count]
        costs[first:first + count] = block_cost[:count]
