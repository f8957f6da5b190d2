"""Controllers behind one protocol: ``reset(state)`` and ``step(observation) -> (RegA, RegD)``.

The RegD laws (PJM conditional neutrality, LQR, the proposed lookup law of paper eq. 11 —
``lookup`` on the command line, ``proposed`` in the paper's table) are registered in
:mod:`agcctl.controllers.registry`, which also builds them by name.
"""

from agcctl.controllers.base import AgcController, Controller, Observation
from agcctl.controllers.lookup import LookupController
from agcctl.controllers.lqr import LqrController
from agcctl.controllers.pjm import PjmController
from agcctl.controllers.registry import LAWS, build_controller, get_law, register_law

__all__ = ["LAWS", "AgcController", "Controller", "LookupController", "LqrController",
           "Observation", "PjmController", "build_controller", "get_law", "register_law"]
