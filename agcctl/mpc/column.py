"""The MPC column of the performance table: its pieces, their replays, and the joined metrics.

A column is planned as independent replays (:class:`MpcPiece`), so that they can run side
by side on worker processes or a Dask cluster and still give the same column bit for bit:

* the column itself, one piece over its whole span (``mpc.piece_days`` = 0, the chained
  replay), or pieces of ``mpc.piece_days`` each; a later piece starts
  ``mpc.warmup_ticks`` ticks before its first kept tick from the configuration's initial
  state and drops the warm-up's ticks;
* the two error-bar pieces (:mod:`agcctl.mpc.error_bar`), each at the column's replan
  interval and at the every-tick re-solve. A replay that is the same piece with the same
  setting as another is run once.

:func:`join_column` puts the kept ticks together in order (J over them as one series), sums
the counters and runs the causal controllers chained over the column's span from the same
initial state (docs/mpc.md, 'The table's MPC column').
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from agcctl.config import Config
from agcctl.errors import AgcctlError
from agcctl.metrics import ace2_mean, e2_mean, fallback_validity
from agcctl.model.loop import PlantState
from agcctl.mpc.error_bar import ErrorBar, error_pieces
from agcctl.mpc.run import BASELINES, replay_ticks, rivals_on, series_objective, simulate_mpc
from agcctl.timebase import check_day_ticks

__all__ = ["ColumnPlan", "MpcPiece", "PieceResult", "column_plan", "held_past_end",
           "join_column", "mpc_table_column", "piece_ace", "replay_piece", "with_replan"]


@dataclass(frozen=True)
class MpcPiece:
    """One replay of the column's plan.

    Attributes:
        start: First kept tick, in the test split.
        ticks: Ticks kept.
        warmup: Ticks replayed before ``start`` from the configuration's initial state,
            then dropped.
        replan: Replan interval m of the replay.
    """

    start: int
    ticks: int
    warmup: int
    replan: int


@dataclass(frozen=True)
class PieceResult:
    """What a piece's replay keeps: its kept ticks' P_ace and SoC, and its counters."""

    p_ace: np.ndarray
    soc: np.ndarray
    counts: dict[str, float]


@dataclass(frozen=True)
class ColumnPlan:
    """The replays of one size's column.

    Attributes:
        ticks: Ticks of the column, from the start of the split.
        column: The column's pieces, in order; their kept ticks are ticks 0 … ticks − 1.
        error: The error-bar pieces at the column's interval and at m = 1, by piece start:
            ``((piece at m, piece at 1), …)``.
        replan: The column's replan interval m.
        error_ticks: Length of an error-bar piece.
    """

    ticks: int
    column: tuple[MpcPiece, ...]
    error: tuple[tuple[MpcPiece, MpcPiece], ...]
    replan: int
    error_ticks: int

    @property
    def replays(self) -> tuple[MpcPiece, ...]:
        """Every distinct replay the plan needs, the column's first."""
        pieces = list(self.column) + [p for pair in self.error for p in pair]
        return tuple(dict.fromkeys(pieces))


def column_plan(cfg: Config, w_test: np.ndarray, n_ticks: int | None = None) -> ColumnPlan:
    """The replays of a size's MPC column on ``w_test``.

    Args:
        cfg: Configuration of the size (``mpc.table_replan_ticks``, ``mpc.error_days``,
            ``mpc.piece_days``, ``mpc.warmup_ticks``).
        w_test: Uncorrected ACE of the test split (MW).
        n_ticks: Ticks of the column, at most ``len(w_test)``; None means
            ``len(w_test) − N``.

    Returns:
        The plan. With ``mpc.table_replan_ticks`` = 1 the column is the every-tick re-solve
        and there are no error-bar pieces.

    Raises:
        AgcctlError: If ``w_test`` cannot hold ``n_ticks`` (None: the horizon).
        ConfigError: If ``mpc.error_days`` or ``mpc.piece_days`` is less than one tick.
    """
    n = len(w_test)
    if n_ticks is None:
        n_ticks = replay_ticks(cfg, n)
    elif not 1 <= n_ticks <= n:
        raise AgcctlError(f"MPC replay of {n_ticks} ticks needs {n_ticks} ticks of ACE, but "
                          f"the data have {n}")
    m, dt_s = cfg.mpc.table_replan_ticks, cfg.simulation.dt_s
    size = (n_ticks if cfg.mpc.piece_days == 0
            else check_day_ticks(f"{cfg.name}: mpc.piece_days =", cfg.mpc.piece_days, dt_s))
    column = tuple(MpcPiece(start, min(size, n_ticks - start),
                            min(cfg.mpc.warmup_ticks, start), m)
                   for start in range(0, n_ticks, size))
    piece = min(n_ticks, check_day_ticks(f"{cfg.name}: mpc.error_days =", cfg.mpc.error_days,
                                         dt_s))
    error = () if m == 1 else tuple(
        (MpcPiece(start, piece, 0, m), MpcPiece(start, piece, 0, 1))
        for start in error_pieces(w_test, piece, cfg.mpc.horizon_ticks))
    return ColumnPlan(n_ticks, column, error, m, piece)


def held_past_end(w: np.ndarray, n_ticks: int, horizon_ticks: int) -> np.ndarray:
    """``w``, its last value held for the plans of a replay that runs to its end.

    A replay of ``n_ticks`` ticks reads N = ``horizon_ticks`` ticks ahead; where that
    passes the end of the data (the MPC column over the whole test split) the plans made in
    the last N ticks see the last ACE value held, as a persistence forecast would.

    Returns:
        ``w`` itself where it covers ``n_ticks`` + N ticks, else ``w`` followed by its last
        value up to that length.
    """
    missing = n_ticks + horizon_ticks - len(w)
    return w if missing <= 0 else np.concatenate([w, np.full(missing, w[-1])])


def piece_ace(cfg: Config, w_test: np.ndarray, piece: MpcPiece) -> np.ndarray:
    """The ACE a piece's replay reads: from its warm-up's first tick, N ticks past its end."""
    replayed = piece.warmup + piece.ticks
    first = piece.start - piece.warmup
    w = np.asarray(w_test)[first:first + replayed + cfg.mpc.horizon_ticks]
    return held_past_end(w, replayed, cfg.mpc.horizon_ticks)


def with_replan(cfg: Config, replan_ticks: int) -> Config:
    """``cfg`` with ``mpc.replan_ticks`` set to ``replan_ticks``."""
    return dataclasses.replace(cfg, mpc=dataclasses.replace(cfg.mpc, replan_ticks=replan_ticks))


def replay_piece(cfg: Config, w: np.ndarray, soc_weight: float, piece: MpcPiece,
                 progress: bool = False) -> PieceResult:
    """Replay one piece from the configuration's initial state and keep its ticks.

    Args:
        cfg: Configuration of the size.
        w: The piece's ACE (:func:`piece_ace`).
        soc_weight: w_e of the MPC's objective.
        piece: The piece.
        progress: Show a progress bar on stderr.

    Returns:
        P_ace and SoC of the ticks after the warm-up, and the replay's counters.
    """
    run = simulate_mpc(with_replan(cfg, piece.replan), w, piece.warmup + piece.ticks,
                       soc_weight=soc_weight, progress=progress)
    return PieceResult(np.asarray(run.result["p_ace"][piece.warmup:]),
                       np.asarray(run.result["soc"][piece.warmup:]),
                       {k: float(v) for k, v in run.stats.counts.items()})


def join_column(cfg: Config, w_test: np.ndarray, soc_weight: float, plan: ColumnPlan,
                results: Sequence[PieceResult],
                rivals: Mapping[str, tuple[Config, str, np.ndarray | None]]
                ) -> dict[str, float]:
    """The column's metrics from its replays (:attr:`ColumnPlan.replays`' results, in order).

    Args:
        cfg: Configuration of the size.
        w_test: Uncorrected ACE of the test split (MW).
        soc_weight: w_e of J.
        plan: The plan.
        results: One per :attr:`ColumnPlan.replays`, in that order.
        rivals: The causal controllers by the name to report them under, as in
            :func:`agcctl.mpc.run.rival_regrets`; each runs chained over the column's ticks
            from the configuration's initial state.

    Returns:
        As :func:`mpc_table_column`.
    """
    by_piece = dict(zip(plan.replays, results, strict=True))
    kept = [by_piece[p] for p in plan.column]
    p_ace = np.concatenate([r.p_ace for r in kept])
    soc = np.concatenate([r.soc for r in kept])
    j = series_objective(p_ace, soc, soc_weight, cfg.bes.energy_mwh)
    out = {"ace2_mean": ace2_mean(p_ace), "e2_mean": e2_mean(soc, cfg.bes.energy_mwh),
           "objective": j, "ticks": float(plan.ticks), "pieces": float(len(plan.column)),
           "warmup_ticks": float(max(p.warmup for p in plan.column))}
    pairs = [(by_piece[at_m], by_piece[at_1]) for at_m, at_1 in plan.error]
    bar = ErrorBar(plan.replan, plan.error_ticks, tuple(at_m.start for at_m, _ in plan.error),
                   tuple(series_objective(r.p_ace, r.soc, soc_weight, cfg.bes.energy_mwh)
                         for r, _ in pairs),
                   tuple(series_objective(r.p_ace, r.soc, soc_weight, cfg.bes.energy_mwh)
                         for _, r in pairs))
    out.update(bar.metrics())
    counts: dict[str, float] = {}
    for result in kept:
        for key, value in result.counts.items():
            counts[key] = counts.get(key, 0.0) + value
    out.update(sorted(counts.items()))
    out.update(fallback_validity(counts, plan.ticks))
    compared = rivals_on(w_test, plan.ticks, PlantState.from_config(cfg), soc_weight,
                         cfg.bes.energy_mwh, j, rivals)
    for name, row in compared.items():
        out[f"objective_{name}"] = row["objective"]
        out[f"regret_{name}"] = row["regret"]
    return out


def mpc_table_column(cfg: Config, w_test: np.ndarray, w_e: float, *,
                     table: np.ndarray | None = None, n_ticks: int | None = None,
                     progress: bool = False,
                     rivals: Mapping[str, tuple[Config, str, np.ndarray | None]] | None = None
                     ) -> dict[str, float]:
    """The MPC column of the performance table for one storage size, with the regrets.

    Replays the MPC with w_e on ``w_test`` from the config's initial state for ``n_ticks``
    ticks (reading N ticks further ahead), replanning every ``mpc.table_replan_ticks``
    ticks, chained or in pieces with warm-ups (``mpc.piece_days``), measures its error bar
    against the every-tick re-solve (:mod:`agcctl.mpc.error_bar`), then runs the causal
    controllers (by default PJM, LQR and the lookup controller with ``table``) on the same
    ticks from the same state. The replays run one after another here;
    :func:`agcctl.perftable.run.run_column` runs them side by side, to the same numbers.

    Cost: one OSQP solve per replan, a few ms each (``docs/mpc.md`` has the measured
    figures), so minutes per simulated day, plus the error bar's pieces (two at m = 1).

    Args:
        cfg: Configuration of the storage size.
        w_test: Uncorrected ACE of the test period (MW).
        w_e: SoC weight of the objective (≥ 0).
        table: The lookup controller's f_SoC table; None means its configured source.
        n_ticks: Ticks to replay, at most ``len(w_test)``; None means ``len(w_test) − N``.
            Past ``len(w_test) − N`` the last plans see the last ACE value held
            (:func:`held_past_end`).
        progress: Show a progress bar per replay on stderr.
        rivals: The causal controllers instead, by the name to report them under, as in
            :func:`agcctl.mpc.run.rival_regrets` (a table row's columns, designed ones
            included).

    Returns:
        ``ace2_mean`` (MW²), ``e2_mean`` (MWh²), ``objective`` J (MW²), ``ticks``,
        ``pieces``, ``warmup_ticks``, :meth:`ErrorBar.metrics
        <agcctl.mpc.error_bar.ErrorBar.metrics>` (``replan_ticks``, ``error_bar``, …), the
        counters summed over the column's pieces (``solves``, ``solve_failures``,
        ``time_limit``, ``fallback_plan_moves``, ``fallback_pjm_moves``, ...),
        :func:`~agcctl.metrics.fallback_validity`'s ``fallback_share`` and ``valid``
        (1.0 or 0.0), and for each causal controller c ``objective_<c>`` and
        ``regret_<c>`` = (J_c − J_mpc) / J_mpc.

    Raises:
        AgcctlError: If ``w_test`` cannot cover ``n_ticks``, or on the bad input
            :func:`agcctl.mpc.run.simulate_mpc` rejects.
    """
    plan = column_plan(cfg, w_test, n_ticks)
    results = [replay_piece(cfg, piece_ace(cfg, w_test, p), w_e, p, progress)
               for p in plan.replays]
    if rivals is None:
        rivals = {name: (cfg, name, table if name == "lookup" else None) for name in BASELINES}
    return join_column(cfg, w_test, w_e, plan, results, rivals)

