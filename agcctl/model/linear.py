"""The loop's plant without its limits, as a linear system at the tick Δ.

Both the loop analysis (:mod:`agcctl.analysis`) and the LQR design on the sampled loop
(``lqr.gain_source = "loop"``, :mod:`agcctl.lqr_design`) use it. The matrices are the tick's
own differences: :func:`agcctl.model.loop.command` and :func:`agcctl.model.loop.respond`
run on :func:`linear_plant`, which is affine, for unit steps of each state and input.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from agcctl.model.loop import PLANT_STATE, Plant, command, respond

__all__ = ["LINEAR_STATE", "PLANT_INPUTS", "PLANT_OUTPUTS", "differences", "linear_plant",
           "live_states", "plant_matrices", "tick_matrices"]

LINEAR_STATE = tuple(n for n in PLANT_STATE if n != "setpoint") + ("rega",)
"""State of the linear plant: ``pg, pe, soc, integral, ace_seen, rega`` (P̃_ace[k−1] and
RegA[k−1]); without a deadband the generator's setpoint is RegA itself."""

PLANT_INPUTS = ("w", "regd")
"""Inputs of the linear plant: the uncorrected ACE w[k] and the RegD[k] the BES receives."""

PLANT_OUTPUTS = ("p_ace", "p_ace_seen", "p_agc", "rega", "integral", "soc", "pg", "pe")
"""Outputs of the linear plant at tick k: P_ace, the filtered P̃_ace a law sees, P_agc,
RegA[k], I, S, Pg and Pe (deviations from the operating point; MW, MW·min, MWh)."""


def linear_plant(plant: Plant) -> Plant:
    """The plant with its limits removed and its SoC update made linear.

    No generator deadband, ramp or capacity limit, no RegA clip, no BES power limit or SoC
    bounds; the BES's two efficiencies (η_d on discharge, η_c on charge: a kink at zero
    power) are replaced by the mean slope (1/η_d + η_c)/2 of the SoC update.
    """
    inf = math.inf
    slope = 0.5 * (plant.bes.inv_eta_d + plant.bes.eta_c)
    return plant._replace(
        gen=plant.gen._replace(deadband_mw=0.0, ramp_mw_per_tick=inf, capacity_mw=inf),
        bes=plant.bes._replace(power_mw=inf, soc_min_mwh=-inf, soc_max_mwh=inf, eta_c=slope,
                               eta_d=1.0 / slope, inv_eta_d=slope, inv_eta_c=1.0 / slope),
        agc=plant.agc._replace(rega_cap_mw=inf))


def live_states(plant: Plant) -> list[int]:
    """Indices of the :data:`LINEAR_STATE` entries that are states of ``plant``'s loop.

    Without an ACE filter P̃_ace[k] = P_ace[k], so its state is dead (nothing reads it):
    it is left out, and the loop's order is what it was before the filter existed.
    """
    return [i for i, name in enumerate(LINEAR_STATE)
            if name != "ace_seen" or plant.agc.ace_gamma != 1.0]


def differences(f: Callable[[np.ndarray], np.ndarray], x0: np.ndarray) -> np.ndarray:
    """The matrix of an affine map: column j is f(x0 + e_j) − f(x0).

    Exact for an affine f (up to rounding), which the tick without its limits is.

    Args:
        f: The map, from a vector like ``x0`` to a vector.
        x0: The point the differences are taken at.

    Returns:
        Array of shape (len(f(x0)), len(x0)).

    """
    base = f(x0)
    return np.column_stack([f(x0 + unit) - base for unit in np.eye(x0.size)])


def tick_matrices(plant: Plant, soc_mwh: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The linear plant's tick: x[k+1] = A x[k] + B v[k], y[k] = C x[k] + D v[k].

    x is :data:`LINEAR_STATE`, v = [w, RegD] (:data:`PLANT_INPUTS`), y
    :data:`PLANT_OUTPUTS`; RegD reaches the BES and the integrator's RegD term.

    Args:
        plant: Plant parameters (their limits are removed here).
        soc_mwh: Operating SoC (the point the differences are taken at).

    Returns:
        ``(A, B, C, D)``.

    """
    lin = linear_plant(plant)
    n = len(LINEAR_STATE)
    x0 = np.zeros(n + len(PLANT_INPUTS))
    x0[LINEAR_STATE.index("soc")] = soc_mwh

    def tick(xv: np.ndarray) -> np.ndarray:
        """[x[k+1], y[k]] from [x[k], w[k], RegD[k]]."""
        pg, pe, soc, integral, seen, rega, w, regd = xv
        p_ace, seen, p_agc, rega = command(w, pg, pe, integral, rega, seen, lin)
        outputs = [p_ace, seen, p_agc, rega, integral, soc, pg, pe]
        pg, _, pe, soc, integral = respond(pg, rega, pe, soc, integral, seen, rega, regd, lin)
        return np.array([pg, pe, soc, integral, seen, rega, *outputs])

    m = differences(tick, x0)
    return m[:n, :n], m[:n, n:], m[n:, :n], m[n:, n:]


def plant_matrices(plant: Plant, soc_mwh: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The linear plant driven by the BES command u, and what the LQR law observes.

    Args:
        plant: Plant parameters (their limits are removed here).
        soc_mwh: Operating SoC (the point the differences are taken at).

    Returns:
        ``(A, B, F)``: x[k+1] = A x[k] + B u[k] on x = :data:`LINEAR_STATE` (u reaches the
        BES and the integrator's RegD term), and the features the LQR law multiplies by its
        gain at tick k with w = 0: [P_ace, RegA[k], K_i·I, e] = F x[k] (e about ``soc_mwh``).

    """
    a, b, c, _ = tick_matrices(plant, soc_mwh)
    row = {name: c[i] for i, name in enumerate(PLANT_OUTPUTS)}
    features = np.vstack([row["p_ace_seen"], row["rega"], plant.agc.ki * row["integral"],
                          row["soc"]])
    return a, b[:, 1:], features
