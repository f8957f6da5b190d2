"""The hindsight-MPC column of the performance table and the regret of each controller.

The MPC replays the first ``mpc.table_days`` days of the test split (up to the whole split),
replanning every ``mpc.table_replan_ticks`` ticks, chained or in pieces with warm-ups
(``mpc.piece_days``), with its error bar against the every-tick re-solve
(:mod:`agcctl.mpc.column`, :mod:`agcctl.mpc.error_bar`). Its replays, of every size, run
side by side, one process each locally or on a Dask cluster's workers
(:func:`agcctl.perftable.run.run_column`). The causal controllers are run again on exactly
those ticks from the same initial state, with the size's w_e and trained table, so that
J = mean P_ace² + w_e·mean e² and the regret (J − J_mpc)/J_mpc compare like with like.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from agcctl.config import Config
from agcctl.errors import ConfigError
from agcctl.perftable.run import Rival
from agcctl.timebase import check_day_ticks

__all__ = ["MpcColumn", "mpc_ticks"]


def mpc_ticks(cfg: Config, days: float | None = None) -> int:
    """Ticks the MPC column replays: ``days`` (default ``mpc.table_days``) at the tick.

    Raises:
        ConfigError: If ``days`` is not a positive number or less than one tick, as for
            ``agcctl mpc --days``.
    """
    if days is None:
        return check_day_ticks(f"{cfg.name}: mpc.table_days =", cfg.mpc.table_days,
                               cfg.simulation.dt_s)
    if not (np.isfinite(days) and days > 0):
        raise ConfigError(f"--mpc-days {days}: expected a positive number of days")
    return check_day_ticks("--mpc-days", days, cfg.simulation.dt_s)


@dataclass(frozen=True)
class MpcColumn:
    """The MPC column, a :class:`~agcctl.perftable.run.PiecedColumn` that pickles.

    cvxpy and OSQP are imported only when a piece is planned or run.

    Attributes:
        days: Test days to replay from the start of the test split; None means each
            size's ``mpc.table_days``.
    """

    days: float | None = None

    def pieces(self, cfg: Config, w_test: np.ndarray, soc_weight: float
               ) -> tuple[Any, list[tuple[tuple, int]]]:
        """The size's :class:`~agcctl.mpc.column.ColumnPlan` and its replays' arguments.

        Each replay's weight is its ticks, warm-up included.
        """
        from agcctl.mpc.column import column_plan, piece_ace

        plan = column_plan(cfg, w_test, mpc_ticks(cfg, self.days))
        return plan, [((cfg, piece_ace(cfg, w_test, p), soc_weight, p), p.warmup + p.ticks)
                      for p in plan.replays]

    def run_piece(self, *args: Any) -> Any:
        """:func:`agcctl.mpc.column.replay_piece` of one replay."""
        from agcctl.mpc.column import replay_piece

        return replay_piece(*args)

    def join(self, cfg: Config, w_test: np.ndarray, soc_weight: float, plan: Any,
             results: list[Any], size_rivals: Mapping[str, Rival]) -> dict[str, float]:
        """The size's metrics, as :func:`agcctl.mpc.column.mpc_table_column` gives them.

        The causal controllers are named by their table column (``regret_proposed``,
        ``regret_lqr``, ``regret_pjm``, the designed columns' where the row has them, those
        of ``run_table(controllers=…)``, and ``objective_…``).
        """
        from agcctl.mpc.column import join_column

        return join_column(cfg, w_test, soc_weight, plan, results, size_rivals)
