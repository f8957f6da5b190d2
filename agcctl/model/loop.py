"""The tick, written once: the loop's parameters, its state layout and its two halves.

Every path that runs the closed loop (the compiled simulator, the reference simulator, the
training's window search, the MPC's rollout and prediction, the real-time replay and the
reconstruction's inverse) is put together from the two compiled halves of a tick
(docs/model.md, 'Tick order'), with the RegD law in between:

- :func:`command` observes P_ace[k] = w[k] + Pg[k] + Pe[k], passes it through the ACE
  measurement filter (P̃_ace[k]; P_ace[k] itself without a filter) and runs the shared RegA
  path: P_agc[k] = −K_p·P̃_ace[k] − K_i·I[k], RegA[k] the clipped low-pass of P_agc;
- the law gives RegD[k] from P̃_ace, I, S, RegA and P_agc (and its own states);
- :func:`respond` advances the plant and the integrator: Pg[k+1] from RegA[k], Pe[k+1] and
  S[k+1] from RegD[k] (through the BES's response lag, if any), then I[k+1] (paper eq. 10,
  on P̃_ace). :func:`settle` is the same without the
  BES, for loops whose BES answers from elsewhere (a CAN frame, a quantized reading, the
  MPC's model of a delivered RegD).

The state of a tick has one layout, :data:`LOOP_STATE`: the plant's part
(:class:`PlantState`, whose fields are :data:`PLANT_STATE`) followed by the RegA filter.
The compiled simulator appends the law's states, the window search uses it as it is and the
runtime's log records the plant's part after each tick.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import NamedTuple

import numba
import numpy as np

from agcctl.config import Config
from agcctl.errors import AgcctlError
from agcctl.model.agc import AgcParams, agc_params, integrator_step, measure, regulate
from agcctl.model.plant import (
    JIT,
    BesParams,
    GeneratorParams,
    bes_params,
    bes_step,
    generator_params,
    generator_step,
)

__all__ = ["LOOP_STATE", "PLANT_STATE", "Plant", "PlantState", "check_rega_path", "command",
           "lag_free", "respond", "settle"]


class Plant(NamedTuple):
    """Per-tick parameters of everything outside the controller's RegD law.

    One nested structure, passed whole to the compiled tick functions. ``agc`` is the one
    definition of the RegA path: built-in controllers are built with it and every loop
    refuses a controller whose RegA path is another (:func:`check_rega_path`).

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
        return cls(generator_params(cfg.generator, dt), bes_params(cfg.bes, dt),
                   agc_params(cfg.agc, cfg.generator, dt), dt)


@dataclass(frozen=True)
class PlantState:
    """State of the loop outside the controller at the start of a tick.

    Attributes:
        pg: Generator output Pg (MW).
        setpoint: Generator deadband setpoint s of the previous tick (MW).
        pe: BES delivered power Pe (MW).
        soc: BES state of charge S (MWh).
        integral: Anti-windup integrator I (MW·min).
        ace_seen: The ACE measurement filter's output of the previous tick P̃_ace[k−1]
            (MW); unused without a filter.

    """

    pg: float
    setpoint: float
    pe: float
    soc: float
    integral: float
    ace_seen: float

    def as_array(self) -> np.ndarray:
        """Return the state in :data:`PLANT_STATE` order as float64."""
        return np.array([getattr(self, name) for name in PLANT_STATE])

    @classmethod
    def from_config(cls, cfg: Config) -> PlantState:
        """Initial state: Pg = s = generator.initial_mw, Pe = 0, S = S[0], I = 0, P̃_ace = 0."""
        pg = cfg.generator.initial_mw
        return cls(pg=pg, setpoint=pg, pe=0.0,
                   soc=cfg.bes.initial_soc_fraction * cfg.bes.energy_mwh, integral=0.0,
                   ace_seen=0.0)


PLANT_STATE: tuple[str, ...] = tuple(f.name for f in fields(PlantState))
"""The plant's part of the loop state: ``pg, setpoint, pe, soc, integral, ace_seen``."""

LOOP_STATE: tuple[str, ...] = (*PLANT_STATE, "rega")
"""The loop state at the start of a tick: the plant's part, then the RegA filter RegA[k−1]."""


def check_rega_path(controller: object, plant: Plant) -> None:
    """Refuse a controller that computes RegA with other parameters than the plant's.

    A controller without an ``agc`` attribute (the MPC, a user's own) is not checked.

    Raises:
        AgcctlError: If ``controller.agc`` differs from ``plant.agc``.

    """
    agc = getattr(controller, "agc", None)
    if agc is not None and agc != plant.agc:
        diff = ", ".join(f"{n} {a!r} vs {b!r}" for n, a, b in
                         zip(AgcParams._fields, agc, plant.agc) if a != b)
        raise AgcctlError(f"{getattr(controller, 'name', 'controller')}: its RegA path is not "
                          f"the plant's ({diff}); build it from the same config")


@numba.njit(**JIT)
def lag_free(plant: Plant) -> bool:
    """Whether the loop has neither an ACE measurement filter nor a BES response lag.

    Both lags then have the factor 1 (:func:`agcctl.model.plant.lagged` returns its
    target). A compiled loop that branches on this and runs the same code on both sides is
    compiled, on the true side, knowing both factors are 1, so the lags' arithmetic drops
    out; its numbers are the same on both sides.
    """
    return plant.agc.ace_gamma == 1.0 and plant.bes.response_alpha == 1.0


@numba.njit(**JIT)
def command(w_k: float, pg: float, pe: float, integral: float, rega: float, seen: float,
            plant: Plant) -> tuple[float, float, float, float]:
    """First half of tick k: observe P_ace, filter it and run the shared RegA path.

    Args:
        w_k: Uncorrected ACE w[k] (MW).
        pg: Generator output Pg[k] (MW).
        pe: BES power Pe[k] as the controller sees it (MW).
        integral: Integrator I[k].
        rega: RegA[k−1] (MW).
        seen: The ACE filter's P̃_ace[k−1] (MW).
        plant: Plant parameters.

    Returns:
        ``(P_ace[k], P̃_ace[k], P_agc[k], RegA[k])``: the ACE, the ACE every controller
        sees (P_ace[k] without a filter), the PI command and RegA.

    """
    p_ace = w_k + pg + pe
    seen = measure(p_ace, seen, plant.agc)
    p_agc, rega = regulate(seen, integral, rega, plant.agc)
    return p_ace, seen, p_agc, rega


@numba.njit(**JIT)
def settle(pg: float, setpoint: float, integral: float, seen: float, rega: float,
           regd: float, pe_next: float, plant: Plant) -> tuple[float, float, float]:
    """Second half of tick k for a BES that answers from elsewhere: generators, integrator.

    Args:
        pg: Pg[k] (MW).
        setpoint: Deadband setpoint s[k−1] (MW).
        integral: I[k].
        seen: P̃_ace[k], the ACE the AGC sees (MW).
        rega: RegA[k] (MW).
        regd: RegD[k] as the BES received it (MW).
        pe_next: Pe[k+1] as the loop sees it (MW).
        plant: Plant parameters.

    Returns:
        ``(Pg[k+1], s[k], I[k+1])``.

    """
    pg_next, setpoint = generator_step(pg, setpoint, rega, plant.gen)
    integral = integrator_step(integral, seen, rega, regd, pg_next, pe_next, plant.agc)
    return pg_next, setpoint, integral


@numba.njit(**JIT)
def respond(pg: float, setpoint: float, pe: float, soc: float, integral: float, seen: float,
            rega: float, regd: float, plant: Plant
            ) -> tuple[float, float, float, float, float]:
    """Second half of tick k: the BES, the generators and the integrator.

    Args:
        pg: Pg[k] (MW).
        setpoint: Deadband setpoint s[k−1] (MW).
        pe: Pe[k] (MW), where the BES's response lag starts.
        soc: S[k] (MWh).
        integral: I[k].
        seen: P̃_ace[k], the ACE the AGC sees (MW).
        rega: RegA[k] (MW).
        regd: RegD[k], the BES's command (MW).
        plant: Plant parameters.

    Returns:
        ``(Pg[k+1], s[k], Pe[k+1], S[k+1], I[k+1])``.

    """
    pe_next, soc_next = bes_step(soc, pe, regd, plant.bes)
    pg_next, setpoint, integral = settle(pg, setpoint, integral, seen, rega, regd, pe_next,
                                         plant)
    return pg_next, setpoint, pe_next, soc_next, integral
