"""Assembly of a closed loop from a configuration: plant parameters, initial state, controller."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agcctl.agc import AgcParams, agc_params
from agcctl.config import Config
from agcctl.controllers import AgcController, LookupController, LqrController, PjmController
from agcctl.errors import AgcctlError
from agcctl.plant import BesParams, GeneratorParams, bes_params, generator_params

CONTROLLERS: dict[str, type[AgcController]] = {
    "pjm": PjmController,
    "lqr": LqrController,
    "lookup": LookupController,
}
"""The built-in controllers by CLI name."""


@dataclass(frozen=True)
class Plant:
    """Per-tick parameters of everything outside the controller's RegD law.

    Attributes:
        gen: Generator fleet.
        bes: Battery energy storage.
        agc: RegA path and anti-windup integrator.
        dt_s: Tick length Δ (s).

    """

    gen: GeneratorParams
    bes: BesParams
    agc: AgcParams
    dt_s: float

    @classmethod
    def from_config(cls, cfg: Config) -> Plant:
        """Derive the plant parameters of a configuration."""
        dt = cfg.simulation.dt_s
        return cls(
            gen=generator_params(cfg.generator, dt),
            bes=bes_params(cfg.bes, dt),
            agc=agc_params(cfg.agc, cfg.generator, dt),
            dt_s=dt,
        )


@dataclass(frozen=True)
class PlantState:
    """State of the loop outside the controller at the start of a tick.

    Attributes:
        pg: Generator output Pg (MW).
        setpoint: Generator deadband setpoint s of the previous tick (MW).
        pe: BES delivered power Pe (MW).
        soc: BES state of charge S (MWh).
        integral: Anti-windup integrator I (MW·min).

    """

    pg: float
    setpoint: float
    pe: float
    soc: float
    integral: float

    @classmethod
    def from_config(cls, cfg: Config) -> PlantState:
        """Initial state: Pg = s = generator.initial_mw, Pe = 0, S = initial SoC, I = 0."""
        pg = cfg.generator.initial_mw
        return cls(pg=pg, setpoint=pg, pe=0.0,
                   soc=cfg.bes.initial_soc_fraction * cfg.bes.energy_mwh, integral=0.0)

    def as_array(self) -> np.ndarray:
        """Return ``[pg, setpoint, pe, soc, integral]`` as float64."""
        return np.array([self.pg, self.setpoint, self.pe, self.soc, self.integral])


def build_controller(cfg: Config, name: str, table: np.ndarray | None = None) -> AgcController:
    """Build a built-in controller by name.

    Args:
        cfg: Configuration.
        name: One of ``pjm``, ``lqr``, ``lookup``.
        table: Optional f_SoC table for ``lookup`` (overrides ``lookup.table``).

    Returns:
        The controller, reset to zero internal state.

    Raises:
        AgcctlError: If the name is unknown.

    """
    if name not in CONTROLLERS:
        raise AgcctlError(
            f"unknown controller {name!r}; expected one of {', '.join(CONTROLLERS)}"
        )
    agc = agc_params(cfg.agc, cfg.generator, cfg.simulation.dt_s)
    if name == "lookup":
        return LookupController.from_config(cfg, agc, table)
    return CONTROLLERS[name].from_config(cfg, agc)
