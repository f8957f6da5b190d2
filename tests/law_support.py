"""A toy RegD law from outside the package, for the tests that register one.

``RegD = clip(−k·P_ace, ±C_d)``: the proportional law of docs/controllers.md, with the gain
``k`` taken from the config by :meth:`ProportionalController.gain` (a subclass registered
under another name, with a parameter type of its own, may take it from elsewhere).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import NamedTuple

import numba

from agcctl.config import Config
from agcctl.controllers.base import AgcController
from agcctl.model.plant import clip

GAIN = 0.8
"""The gain of :class:`ProportionalController`."""


class ProportionalParams(NamedTuple):
    gain: float
    regd_cap_mw: float


@numba.njit
def proportional_law(p_ace, integral, soc, rega, p_agc, s0, s1, p, table):
    return clip(-p.gain * p_ace, p.regd_cap_mw), s0, s1


class ProportionalController(AgcController):
    name = "proportional"
    law = proportional_law
    params_type = ProportionalParams

    @classmethod
    def gain(cls, cfg: Config) -> float:
        """The law's gain k (MW/MW): :data:`GAIN`."""
        return GAIN

    @classmethod
    def from_config(cls, cfg, agc, table=None):
        cls.refuse_table(table)
        return cls(agc, cls.params_type(cls.gain(cfg), cfg.bes.power_mw))


def registered(cls: type[AgcController]) -> Iterator[type[AgcController]]:
    """Register ``cls`` for the time of a fixture; unregister it after."""
    from agcctl.controllers import registry

    with registered_meanwhile():
        registry.register_law(cls)
        yield cls


@contextlib.contextmanager
def registered_meanwhile() -> Iterator[None]:
    """Unregister, on leaving, every law registered inside (other tests list the laws)."""
    from agcctl.controllers import registry

    before = set(registry.LAWS)
    try:
        yield
    finally:
        for name in [n for n in registry.LAWS if n not in before]:
            del registry._BY_PARAMS[registry.LAWS.pop(name).params_type]
