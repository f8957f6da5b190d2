"""The 2-s plant as a python-control ``StateSpace``, with named signals, to design on.

:func:`plant_statespace` is the loop's tick without its limits
(:func:`agcctl.model.linear.tick_matrices`, the simulator's own equations) as a discrete
``control.StateSpace`` with ``dt`` = Δ, in deviations from an operating point:

- inputs ``w`` (the uncorrected ACE, the disturbance) and ``regd`` (the RegD the BES
  receives);
- outputs ``p_ace``, ``p_ace_seen`` (the filtered ACE every law sees; ``p_ace`` itself
  without a filter), ``p_agc``, ``rega``, ``integral``, ``soc``, ``pg``, ``pe``;
- states named as :data:`agcctl.model.linear.LINEAR_STATE` (the ACE filter's state only
  where there is a filter).

A controller whose inputs are named like the outputs a law sees (:data:`LAW_INPUTS`) and
whose output is ``regd`` closes the loop by name with ``control.interconnect``, and
:mod:`agcctl.controllers.adapters` turns it into a registered law.
"""

from __future__ import annotations

import numpy as np

from agcctl.model.linear import (
    LINEAR_STATE,
    PLANT_INPUTS,
    PLANT_OUTPUTS,
    live_states,
    tick_matrices,
)
from agcctl.model.loop import Plant

__all__ = ["LAW_INPUTS", "plant_statespace"]

LAW_INPUTS = ("p_ace_seen", "integral", "soc", "rega", "p_agc")
"""The plant outputs a RegD law reads, in the order of its arguments (``p_ace`` of a law is
the filtered ``p_ace_seen``)."""


def plant_statespace(plant: Plant, soc_fraction: float = 0.5):
    """The linear 2-s plant as a named discrete ``control.StateSpace`` (see the module doc).

    Args:
        plant: Plant parameters (their limits are removed).
        soc_fraction: Operating SoC as a fraction of E; ``soc`` is the deviation from it.

    Returns:
        ``control.StateSpace`` with inputs :data:`~agcctl.model.linear.PLANT_INPUTS`, outputs
        :data:`~agcctl.model.linear.PLANT_OUTPUTS` and ``dt`` = Δ.

    """
    import control

    a, b, c, d = tick_matrices(plant, soc_fraction * plant.bes.energy_mwh)
    keep = live_states(plant)
    return control.ss(a[np.ix_(keep, keep)], b[keep], c[:, keep], d, plant.dt_s,
                      inputs=list(PLANT_INPUTS), outputs=list(PLANT_OUTPUTS),
                      states=[LINEAR_STATE[i] for i in keep], name="agcctl_plant")
