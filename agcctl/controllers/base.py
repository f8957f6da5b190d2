"""The controller protocol and the base class that supplies the shared RegA path."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar, NamedTuple, Protocol, runtime_checkable

import numpy as np

from agcctl.errors import AgcctlError
from agcctl.model.agc import AgcParams, regulate

__all__ = ["AgcController", "Controller", "NO_TABLE", "Observation"]


class Observation(NamedTuple):
    """What a controller observes at the start of tick k (docs/model.md, 'Tick order', step 1).

    Attributes:
        p_ace: Corrected ACE P_ace[k] (MW).
        integral: Anti-windup integrator I[k] (MW·min with the default τ_I = 60 s).
        soc: BES state of charge S[k] (MWh).
        pg: Measured generator response Pg[k] (MW).
        pe: Measured BES response Pe[k] (MW).

    """

    p_ace: float
    integral: float
    soc: float
    pg: float = 0.0
    pe: float = 0.0


@runtime_checkable
class Controller(Protocol):
    """Anything that turns an observation into RegA and RegD commands, one tick at a time."""

    name: str

    def reset(self, state: Mapping[str, float] | None = None) -> None:
        """Set the internal states (filters, integrals); None means all zero."""

    def step(self, obs: Observation) -> tuple[float, float]:
        """Compute ``(RegA[k], RegD[k])`` in MW from the observation of tick k."""

    def state(self) -> dict[str, float]:
        """Return the internal states, in the form :meth:`reset` accepts."""


NO_TABLE = np.zeros(1)
"""Placeholder table passed to RegD laws that have none."""


class AgcController:
    """Base of the built-in controllers: the shared RegA path plus a compiled RegD law.

    A RegD law is a compiled function
    ``law(p_ace, integral, soc, rega, p_agc, s0, s1, params, table) -> (regd, s0, s1)``
    with up to two internal states ``s0, s1`` (named by ``state_names``) and parameters of
    its own NamedTuple type ``params_type``. A subclass registered with
    :func:`agcctl.controllers.registry.register_law` is run by every loop; the compiled
    one calls the same function, chosen by the parameters' type.

    ``config_type`` declares the law's parameters as a config section ``[name]``: a frozen
    dataclass of :func:`agcctl.config.config_field` fields, validated and listed like the
    built-in sections. ``from_config`` reads the values with ``cfg.law_section(cls.name)``
    (:meth:`agcctl.config.Config.law_section`), so each config file is one gain set of the
    same class. None: the law has no parameters in the config.

    Args:
        agc: Shared RegA-path parameters.
        params: The law's parameter tuple.
        table: The law's table (lookup only).

    """

    name: ClassVar[str] = "agc"
    law: ClassVar[Any] = None
    params_type: ClassVar[type] = tuple
    state_names: ClassVar[tuple[str, ...]] = ()
    config_type: ClassVar[type | None] = None

    def __init__(self, agc: AgcParams, params: NamedTuple, table: np.ndarray = NO_TABLE) -> None:
        self.agc = agc
        self.params = params
        self.table = np.ascontiguousarray(table, dtype=float)
        self._rega = 0.0
        self._s = [0.0, 0.0]

    @classmethod
    def refuse_table(cls, table: np.ndarray | None) -> None:
        """For laws without a table: refuse one given to ``from_config``.

        Raises:
            AgcctlError: If ``table`` is not None.

        """
        if table is not None:
            raise AgcctlError(f"{cls.name}: this law takes no f_SoC table")

    def reset(self, state: Mapping[str, float] | None = None) -> None:
        """Set the RegA filter and the law's states; absent keys are set to zero.

        Raises:
            ValueError: If ``state`` has a key this controller does not know.

        """
        values = dict(state or {})
        known = ("rega", *self.state_names)
        unknown = set(values) - set(known)
        if unknown:
            raise ValueError(
                f"{self.name}: unknown state key(s) {sorted(unknown)}; expected {list(known)}"
            )
        self._rega = float(values.get("rega", 0.0))
        padding = [0.0] * (2 - len(self.state_names))
        self._s = [float(values.get(n, 0.0)) for n in self.state_names] + padding

    def state(self) -> dict[str, float]:
        """Return ``{"rega": RegA filter, **law states}``."""
        return {"rega": self._rega, **dict(zip(self.state_names, self._s))}

    def step(self, obs: Observation) -> tuple[float, float]:
        """Compute ``(RegA[k], RegD[k])``: the shared RegA path, then this law's RegD."""
        p_agc, self._rega = regulate(obs.p_ace, obs.integral, self._rega, self.agc)
        regd, s0, s1 = type(self).law(obs.p_ace, obs.integral, obs.soc, self._rega, p_agc,
                                      self._s[0], self._s[1], self.params, self.table)
        self._s = [s0, s1]
        return self._rega, regd
