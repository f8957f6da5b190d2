"""agcctl: controller suite for battery energy storage in AGC frequency regulation.

The short way in (each name is imported on first use, so ``import agcctl`` stays light)::

    from agcctl import load_config, Plant, PlantState, build_controller, simulate

and ``agcctl.load_plugins()`` loads the RegD laws of the plug-ins the command line loads
(``agcctl.laws`` entry points, ``AGCCTL_PLUGINS``; docs/controllers.md).

Module map (the equation each holds is in docs/model.md unless said otherwise):

- ``agcctl.model.plant``: generator fleet (deadband, lag, ramp) and BES (power, SoC, efficiency)
  step functions;
- ``agcctl.model.agc``: the shared RegA path (PI law, RegA low-pass) and the anti-windup
  integrator, paper eq. 10;
- ``agcctl.model.loop``: the tick, once: ``Plant``, ``PlantState``, the loop-state layout and the
  two halves ``command`` / ``respond`` (and ``settle``);
- ``agcctl.controllers``: the controller protocol, the RegD laws (``pjm``, ``lqr``, the
  proposed ``lookup``, paper eq. 11) and their registry;
- ``agcctl.sim.compiled``, ``agcctl.sim.simulate``: the compiled and the reference closed loop;
- ``agcctl.training``: best-hindsight training of f_SoC, paper eq. 12 (docs/training.md);
- ``agcctl.mpc``: the MPC reference, a hindsight MPC (docs/mpc.md);
- ``agcctl.lqr_design``: the LQR gain from the paper's A/B matrices (docs/lqr.md);
- ``agcctl.metrics``, ``agcctl.pjm_score``: performance measures (docs/metrics.md);
- ``agcctl.data``: readers, importers, reconstruction of ACE, the calibrated surrogate;
- ``agcctl.perftable``: the performance table and its regression (docs/regression.md);
- ``agcctl.config``, ``agcctl.errors``, ``agcctl.atomic``: configuration, errors, output sets;
- ``agcctl.plugins``: the laws of other packages and modules (entry points, ``-p``);
- ``agcctl.cli``: the command line; the ``runtime`` package adds its commands through the
  ``agcctl.commands`` entry-point group.
"""

from agcctl import _startup  # noqa: F401 - first: Ctrl-C while the command starts is one line
from agcctl._jit_cache import configure_jit_cache

__version__ = "0.1.0"

__all__ = ["Plant", "PlantState", "build_controller", "load_config", "load_plugins", "simulate"]

_FACADE = {
    "Plant": "agcctl.model.loop",
    "PlantState": "agcctl.model.loop",
    "build_controller": "agcctl.controllers",
    "load_config": "agcctl.config",
    "load_plugins": "agcctl.plugins",
    "simulate": "agcctl.sim.simulate",
}

configure_jit_cache()


def __getattr__(name: str):
    """Import a name of the short way in (:data:`__all__`) on first use."""
    if name in _FACADE:
        import importlib
        return getattr(importlib.import_module(_FACADE[name]), name)
    raise AttributeError(f"module 'agcctl' has no attribute {name!r}")
