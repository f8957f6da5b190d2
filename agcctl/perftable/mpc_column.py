"""The hindsight-MPC column of the performance table and the regret of each controller.

The MPC replays the first ``mpc.table_days`` days of the test split (up to the whole split),
replanning every ``mpc.table_replan_ticks`` ticks, with its error bar against the
every-tick re-solve (:mod:`agcctl.mpc.error_bar`); the sizes run side by side, one process
each (:func:`agcctl.perftable.run.run_table`). The causal
controllers are run again on exactly those ticks from the same initial state, with the
size's w_e and trained table, so that J = mean P_ace² + w_e·mean e² and the regret
(J − J_mpc)/J_mpc compare like with like.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from agcctl.config import Config
from agcctl.errors import ConfigError
from agcctl.parallel import progress_enabled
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
    """The MPC column, a :data:`~agcctl.perftable.run.ColumnFn` that pickles.

    Attributes:
        days: Test days to replay from the start of the test split; None means each
            size's ``mpc.table_days``.
        progress: Show a progress bar per size where :func:`agcctl.parallel.progress_enabled`
            allows (in the command's own process, on a terminal).
    """

    days: float | None = None
    progress: bool = False

    def __call__(self, cfg: Config, w_test: np.ndarray, soc_weight: float,
                 f_soc: np.ndarray, rivals: Mapping[str, Rival]) -> dict[str, float]:
        """Replay the MPC on one size's test split and run the row's causal columns beside it.

        Returns:
            The metrics of :func:`agcctl.mpc.run.mpc_table_column`, the causal controllers
            named by their table column (``regret_proposed``, ``regret_lqr``,
            ``regret_pjm``, the designed columns' where the row has them, those of
            ``run_table(controllers=…)``, and ``objective_…``). ``f_soc`` is the Proposed
            column's table, already in ``rivals``.
        """
        from agcctl.mpc.run import mpc_table_column  # cvxpy/OSQP only when asked for

        return mpc_table_column(cfg, w_test, soc_weight, rivals=rivals,
                                n_ticks=mpc_ticks(cfg, self.days),
                                progress=progress_enabled(self.progress))
