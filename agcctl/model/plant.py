"""Plant models: the generator fleet that follows RegA and the BES that follows RegD.

Each model is a compiled scalar step function (numba) over a small parameter tuple, so the
reference simulator, the fast simulator, the training, the MPC's true plant and the
runtime's emulator all execute the very same equations (docs/model.md).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba

from agcctl.config import BesConfig, GeneratorConfig
from agcctl.timebase import SECONDS_PER_HOUR

__all__ = ["BesParams", "GeneratorParams", "JIT", "bes_params", "bes_step", "clip",
           "generator_params", "generator_step", "lag_factor", "lagged"]

JIT = {"cache": True, "nogil": True}
"""Options for every compiled function: cached on disk, releases the GIL."""


class GeneratorParams(NamedTuple):
    """Derived generator-fleet parameters for one tick (see :func:`generator_params`)."""

    capacity_mw: float
    deadband_mw: float
    lag_alpha: float
    ramp_mw_per_tick: float


class BesParams(NamedTuple):
    """Derived BES parameters for one tick (see :func:`bes_params`)."""

    power_mw: float
    energy_mwh: float
    soc_min_mwh: float
    soc_max_mwh: float
    eta_c: float
    eta_d: float
    tick_h: float
    ticks_per_h: float
    inv_eta_d: float
    inv_eta_c: float
    response_alpha: float


def lag_factor(dt_s: float, time_constant_s: float) -> float:
    """Factor of the exact first-order lag over one tick: 1 − exp(−Δ/T), 1.0 for T = 0 (none).

    Args:
        dt_s: Tick length Δ (s).
        time_constant_s: Time constant T (s); 0 means no lag.

    Returns:
        The share of the gap to its input a lagged value closes per tick.

    """
    return 1.0 if time_constant_s == 0.0 else 1.0 - math.exp(-dt_s / time_constant_s)


def generator_params(cfg: GeneratorConfig, dt_s: float) -> GeneratorParams:
    """Derive per-tick generator parameters from the configuration.

    Args:
        cfg: Generator section of the configuration.
        dt_s: Tick length Δ in seconds.

    Returns:
        Deadband db = share × C_a, exact lag discretization α = 1 − exp(−Δ/T_g), and the
        ramp limit per tick r·Δ with r = C_a / full_ramp_time_s.

    """
    cap = cfg.capacity_mw
    return GeneratorParams(
        capacity_mw=cap,
        deadband_mw=cfg.deadband_fraction * cap,
        lag_alpha=1.0 - math.exp(-dt_s / cfg.governor_time_constant_s),
        ramp_mw_per_tick=cap / cfg.full_ramp_time_s * dt_s,
    )


def bes_params(cfg: BesConfig, dt_s: float) -> BesParams:
    """Derive per-tick BES parameters from the configuration.

    Args:
        cfg: BES section of the configuration.
        dt_s: Tick length Δ in seconds.

    Returns:
        Power and energy ratings, SoC bounds in MWh, efficiencies, Δ in hours, the
        reciprocals the step multiplies by (ticks per hour, 1/η_d, 1/η_c) and the response
        lag's factor α_b = 1 − exp(−Δ/T_b) (1 without a lag).

    """
    energy = cfg.energy_mwh
    return BesParams(
        power_mw=cfg.power_mw,
        energy_mwh=energy,
        soc_min_mwh=cfg.soc_min_fraction * energy,
        soc_max_mwh=cfg.soc_max_fraction * energy,
        eta_c=cfg.charge_efficiency,
        eta_d=cfg.discharge_efficiency,
        tick_h=dt_s / SECONDS_PER_HOUR,
        ticks_per_h=SECONDS_PER_HOUR / dt_s,
        inv_eta_d=1.0 / cfg.discharge_efficiency,
        inv_eta_c=1.0 / cfg.charge_efficiency,
        response_alpha=lag_factor(dt_s, cfg.response_time_constant_s),
    )


@numba.njit(**JIT)
def clip(x: float, bound: float) -> float:
    """Clip ``x`` to ``[-bound, bound]``."""
    return min(max(x, -bound), bound)


@numba.njit(**JIT)
def lagged(previous: float, target: float, factor: float) -> float:
    """One tick of a first-order lag: ``previous + factor·(target − previous)``.

    A factor of exactly 1 (no lag) returns ``target`` itself, so a loop without the lag
    computes the very numbers it computed before the lag existed.
    """
    if factor == 1.0:
        return target
    return previous + factor * (target - previous)


@numba.njit(**JIT)
def generator_step(
    pg: float, setpoint_prev: float, rega: float, p: GeneratorParams
) -> tuple[float, float]:
    """Advance the generator fleet one tick.

    Args:
        pg: Output Pg[k] (MW).
        setpoint_prev: Deadband setpoint s[k−1] (MW).
        rega: Command RegA[k] (MW).
        p: Generator parameters.

    Returns:
        ``(Pg[k+1], s[k])``: s[k] = RegA[k] if |RegA[k] − s[k−1]| ≥ db else s[k−1];
        Pg[k+1] = clip(Pg[k] + clip(α(s[k] − Pg[k]), ±rΔ), ±C_a).

    """
    setpoint = rega if abs(rega - setpoint_prev) >= p.deadband_mw else setpoint_prev
    move = clip(p.lag_alpha * (setpoint - pg), p.ramp_mw_per_tick)
    return clip(pg + move, p.capacity_mw), setpoint


@numba.njit(**JIT)
def bes_step(soc: float, pe: float, regd: float, p: BesParams) -> tuple[float, float]:
    """Advance the BES one tick.

    Args:
        soc: State of charge S[k] (MWh).
        pe: Power Pe[k] it delivered over the last tick (MW); the response lag starts there.
        regd: Command RegD[k] (MW, positive = discharge).
        p: BES parameters.

    Returns:
        ``(Pe[k+1], S[k+1])``. Delivered power P = clip(RegD, ±C_d) through the first-order
        response lag (P = Pe[k] + α_b (clip(RegD, ±C_d) − Pe[k]); P = clip(RegD, ±C_d)
        without it), limited so that SoC stays within [S_min, S_max] during the tick;
        S[k+1] = S[k] − Δ_h (max(P, 0)/η_d − η_c max(−P, 0)). S[k+1] is clamped to its
        bounds to absorb floating-point rounding of the limited case (the clamp moves it by
        at most a few ulp).

    """
    power = lagged(pe, clip(regd, p.power_mw), p.response_alpha)
    if power > 0.0:
        power = min(power, p.eta_d * (soc - p.soc_min_mwh) * p.ticks_per_h)
        soc_next = soc - p.tick_h * power * p.inv_eta_d
    else:
        power = max(power, -(p.soc_max_mwh - soc) * p.ticks_per_h * p.inv_eta_c)
        soc_next = soc + p.tick_h * p.eta_c * (-power)
    return power, min(max(soc_next, p.soc_min_mwh), p.soc_max_mwh)
