"""The compiled closed loop: the fast simulation path.

It is the tick of :mod:`agcctl.model.loop` (:func:`~agcctl.model.loop.command`, the law,
:func:`~agcctl.model.loop.respond`) in a compiled loop over the ticks, so it and the reference
path (:mod:`agcctl.sim.simulate`) compute the same numbers. The law is chosen by the type of its
parameters (:func:`agcctl.controllers.registry.apply_law`).
"""

from __future__ import annotations

import numba
import numpy as np

import agcctl.controllers  # noqa: F401  (registers the built-in laws)
from agcctl.controllers.registry import LAW_SLOTS, apply_law
from agcctl.model.loop import LOOP_STATE, Plant, command, lag_free, respond
from agcctl.model.plant import JIT

__all__ = ["COLUMNS", "STATE", "closed_loop", "closed_loop_uncached"]

COLUMNS = ("w", "p_ace", "rega", "regd", "pg", "pe", "soc", "integral")
"""Output series per tick k, in row order of the output array."""

STATE = (*LOOP_STATE, *(f"s{i}" for i in range(LAW_SLOTS)))
"""Layout of the state vector the kernel reads at start and writes at the end: the loop
state (:data:`agcctl.model.loop.LOOP_STATE`), then the law's states."""


def _closed_loop(w: np.ndarray, plant: Plant, params: tuple, table: np.ndarray,
                 state: np.ndarray, out: np.ndarray) -> float:
    """Simulate ``len(w)`` ticks in place.

    A loop without an ACE filter and a BES response lag (the default) runs the same loop
    compiled with both lag factors known to be 1 (:func:`agcctl.model.loop.lag_free`): the
    lags' arithmetic drops out of the tick's critical path, the numbers are the same.

    Args:
        w: Uncorrected ACE per tick (MW).
        plant: Plant parameters.
        params: The law's parameters (their type selects the law).
        table: The law's table (a placeholder for laws without one).
        state: Loop state in :data:`STATE` layout; updated to the final state.
        out: Array of shape (8, len(w)) receiving the :data:`COLUMNS` series; every tick
            writes its whole column.

    Returns:
        A probe of the series' finiteness, ``0.0 * (sum of the values a tick computed)``
        summed over the ticks: ±0.0 when every value it wrote is finite; NaN where one is
        not (or, rarely, where the sum of a tick's finite values overflows): the caller then
        checks the series value by value. ``w`` is not part of it (checked before).

    """
    if lag_free(plant):  # the same loop inlined, here compiled with both lag factors 1
        return _ticks(w, plant, params, table, state, out)
    return _ticks(w, plant, params, table, state, out)


@numba.njit(inline="always", **JIT)
def _ticks(w: np.ndarray, plant: Plant, params: tuple, table: np.ndarray,
           state: np.ndarray, out: np.ndarray) -> float:
    """The loop of :func:`_closed_loop`, inlined into each of its branches."""
    pg, setpoint, pe, soc, integral, seen, rega, s0, s1 = (
        state[0], state[1], state[2], state[3], state[4], state[5], state[6], state[7],
        state[8])
    probe = 0.0
    for k in range(w.shape[0]):
        p_ace, seen, p_agc, rega = command(w[k], pg, pe, integral, rega, seen, plant)
        regd, s0, s1 = apply_law(params, seen, integral, soc, rega, p_agc, s0, s1, table)
        out[0, k] = w[k]
        out[1, k] = p_ace
        out[2, k] = rega
        out[3, k] = regd
        out[4, k] = pg
        out[5, k] = pe
        out[6, k] = soc
        out[7, k] = integral
        probe += 0.0 * (p_ace + rega + regd + pg + pe + soc + integral)  # off the loop's path
        pg, setpoint, pe, soc, integral = respond(pg, setpoint, pe, soc, integral, seen,
                                                  rega, regd, plant)
    state[0], state[1], state[2], state[3], state[4] = pg, setpoint, pe, soc, integral
    state[5], state[6], state[7], state[8] = seen, rega, s0, s1
    return probe


closed_loop = numba.njit(**JIT)(_closed_loop)
"""The compiled loop for the built-in laws, cached on disk (see :func:`_closed_loop`)."""

closed_loop_uncached = numba.njit(**{**JIT, "cache": False})(_closed_loop)
"""The same loop for laws registered from outside this package, compiled per process."""
