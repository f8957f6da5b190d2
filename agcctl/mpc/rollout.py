"""The clip pattern of a plan: what the RegA and generator clips take off their linear updates.

The MPC's model keeps RegA and the generator linear and subtracts, at each stage, what the
clips (RegA to ±C_a, the generator's ramp and capacity) remove. Those amounts come from
running the loop's own tick (:mod:`agcctl.model.loop`) along a plan (the previous plan, moved one
tick on): the same equations as the simulator, with the generator deadband left out.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from agcctl.model.agc import rega_step
from agcctl.model.loop import Plant, command, respond
from agcctl.model.plant import JIT, bes_step, generator_step

__all__ = ["ClipPattern"]


@numba.njit(**JIT)
def _clip_pattern(regd: np.ndarray, w: np.ndarray, pg: float, pe: float, soc: float,
                  integral: float, rega: float, seen: float, plant: Plant, linear: Plant,
                  rega_clip: np.ndarray, pg_clip: np.ndarray) -> None:
    """Run ticks k+1 … k+N−1 of a plan; store what the clips take off each linear update.

    ``regd[t]`` is RegD[k+1+t] and ``w[t]`` is w[k+1+t]; the state is that of tick k+1
    (``seen`` is the ACE filter's P̃_ace[k]). ``plant`` is the plant with its deadband set to
    zero; ``linear`` the same without ramp, capacity and RegA limits.
    """
    setpoint = rega
    for t in range(regd.shape[0]):
        rega_prev = rega
        _, seen, p_agc, rega = command(w[t], pg, pe, integral, rega, seen, plant)
        rega_clip[t] = rega_step(rega_prev, p_agc, linear.agc) - rega
        pg_linear, _ = generator_step(pg, setpoint, rega, linear.gen)
        pg, setpoint, pe, soc, integral = respond(pg, setpoint, pe, soc, integral, seen, rega,
                                                  regd[t], plant)
        pg_clip[t] = pg_linear - pg


class ClipPattern:
    """Computes the clip pattern of plans for one plant.

    Args:
        plant: Plant parameters.

    The compiled kernel is loaded (or compiled) here, not in the first call, so that it
    does not count against a tick's solve-time budget.
    """

    def __init__(self, plant: Plant) -> None:
        self._plant = plant._replace(gen=plant.gen._replace(deadband_mw=0.0))
        self._linear = self._plant._replace(
            gen=self._plant.gen._replace(ramp_mw_per_tick=math.inf, capacity_mw=math.inf),
            agc=plant.agc._replace(rega_cap_mw=math.inf))
        self(np.zeros(2), np.zeros(2), 0.0, plant.bes.soc_min_mwh, 0.0, 0.0)

    def __call__(self, regd_mw: np.ndarray, w_mw: np.ndarray, pg1_mw: float, soc0_mwh: float,
                 integral1: float, rega0_mw: float, seen0_mw: float = 0.0,
                 pe0_mw: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Clip pattern of a plan made at tick k.

        Args:
            regd_mw: RegD[k … k+N−1] (MW).
            w_mw: w[k+1 … k+N] (MW).
            pg1_mw: Pg[k+1] (MW).
            soc0_mwh: S[k] (MWh).
            integral1: I[k+1] with RegD[k] − Pe[k+1] = 0, as the model has it (MW·min).
            rega0_mw: RegA[k] (MW).
            seen0_mw: P̃_ace[k] (MW), the ACE filter's output (unused without a filter).
            pe0_mw: Pe[k] (MW), where a BES response lag starts (unused without one).

        Returns:
            ``(rega_clip, pg_clip)`` (MW), N−1 values each: what the clips take off the
            linear updates of RegA[k+1 …] and of Pg[k+2 …].
        """
        regd = np.ascontiguousarray(regd_mw, dtype=np.float64)
        w = np.ascontiguousarray(w_mw, dtype=np.float64)
        bes = self._plant.bes
        pe1, soc1 = bes_step(soc0_mwh, pe0_mw, regd[0], bes)
        if bes.response_alpha != 1.0:  # what the lag keeps from RegD[k] enters I[k+1]
            integral1 += self._plant.agc.integral_step * (regd[0] - pe1)
        n = regd.shape[0] - 1
        rega_clip, pg_clip = np.empty(n), np.empty(n)
        _clip_pattern(regd[1:], w[:n], pg1_mw, pe1, soc1, integral1, rega0_mw, seen0_mw,
                      self._plant, self._linear, rega_clip, pg_clip)
        return rega_clip, pg_clip
