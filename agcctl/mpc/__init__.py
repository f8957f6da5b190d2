"""The MPC: a hindsight reference (the future ACE known), or deployable on a causal forecast.

See ``docs/mpc.md``. :class:`MpcController` runs behind the common controller protocol on a
:class:`HindsightForecast`, a :class:`PersistenceForecast` or an :class:`ArForecast`;
:func:`simulate_mpc` replays it on the true plant; :func:`solve_oracle` solves one QP over
a whole run; :func:`mpc_table_column` gives the performance table its MPC column.
"""

from agcctl.mpc.column import mpc_table_column
from agcctl.mpc.controller import MpcController, MpcStats, soc_weight_of
from agcctl.mpc.forecast import ArForecast, HindsightForecast, PersistenceForecast
from agcctl.mpc.model import MpcModel, Prediction
from agcctl.mpc.oracle import OracleResult, solve_oracle
from agcctl.mpc.run import MpcRun, regrets, simulate_mpc

__all__ = ["ArForecast", "HindsightForecast", "MpcController", "MpcModel", "MpcRun", "MpcStats",
           "OracleResult", "PersistenceForecast", "Prediction", "mpc_table_column", "regrets",
           "simulate_mpc", "soc_weight_of", "solve_oracle"]
