"""Hindsight MPC reference: the best a controller that knew the future ACE could do.

See ``docs/mpc.md``. :class:`MpcController` runs behind the common controller protocol;
:func:`simulate_mpc` replays it on the true plant; :func:`solve_oracle` solves one QP over
a whole run; :func:`mpc_table_column` gives the performance table its MPC column.
"""

from agcctl.mpc.controller import MpcController, MpcStats, soc_weight_of
from agcctl.mpc.forecast import HindsightForecast
from agcctl.mpc.model import MpcModel, Prediction

__all__ = [
    "HindsightForecast",
    "MpcController",
    "MpcModel",
    "MpcStats",
    "Prediction",
    "soc_weight_of",
]
