"""Controllers behind one protocol: ``reset(state)`` and ``step(observation) -> (RegA, RegD)``."""

from agcctl.controllers.base import AgcController, Controller, Observation
from agcctl.controllers.lookup import LookupController
from agcctl.controllers.lqr import LqrController
from agcctl.controllers.pjm import PjmController

__all__ = [
    "AgcController",
    "Controller",
    "LookupController",
    "LqrController",
    "Observation",
    "PjmController",
]
