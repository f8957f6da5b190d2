"""Hindsight MPC reference: the best a controller that knew the future ACE could do.

See ``docs/mpc.md``. :class:`MpcController` runs behind the common controller protocol;
:func:`simulate_mpc` replays it on the true plant; :func:`solve_oracle` solves one QP over
a whole run; :func:`mpc_table_column` gives the performance table its MPC column.
"""

from agcctl.mpc.controller import MpcController, MpcStats, soc_weight_of
from agcctl.mpc.forecast import HindsightForecast
from agcctl.mpc.model import MpcModel, Prediction
from agcctl.mpc.oracle import OracleResult, solve_oracle
from agcctl.mpc.run import MpcRun, mpc_table_column, regrets, simulate_mpc

__all__ = ["HindsightForecast", "MpcController", "MpcModel", "MpcRun", "MpcStats", "OracleResult",
           "Prediction", "mpc_table_column", "regrets", "simulate_mpc", "soc_weight_of",
           "solve_oracle"]
