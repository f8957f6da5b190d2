"""The model core: plant (generators, BES), the shared AGC path, and the tick that joins them.

- :mod:`agcctl.model.plant`: generator fleet and BES step functions;
- :mod:`agcctl.model.agc`: the RegA path and the anti-windup integrator (paper eq. 10);
- :mod:`agcctl.model.loop`: ``Plant``, ``PlantState``, the loop-state layout and the tick's
  two halves, ``command`` and ``respond``.

The RegD laws that sit between the two halves are in :mod:`agcctl.controllers`.
"""
