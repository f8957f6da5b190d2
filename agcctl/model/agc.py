"""The AGC pieces shared by every controller: the RegA PI path and the anti-windup integrator.

All controllers send the same RegA (paper §IV: "all AGC have the same setting of PI control
gains for conventional regulation units"); they differ only in their RegD law.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba

from agcctl.config import AgcConfig, GeneratorConfig
from agcctl.model.plant import JIT, clip, lag_factor, lagged

__all__ = ["AgcParams", "agc_params", "integral_gain", "integrator_step", "measure", "pi_command",
           "rega_step", "regulate"]


class AgcParams(NamedTuple):
    """Derived RegA-path and integrator parameters (see :func:`agc_params`)."""

    kp: float
    ki: float
    integral_step: float
    rega_beta: float
    rega_cap_mw: float
    ace_gamma: float


def integral_gain(ki_per_min: float, integral_time_s: float) -> float:
    """Gain on the integrator state I for a gain given per minute of integrated MW.

    I advances by Δ/τ_I per tick, so I is in MW·(τ_I); the gain on it is K·τ_I/60.
    """
    return ki_per_min * integral_time_s / 60.0


def agc_params(cfg: AgcConfig, gen: GeneratorConfig, dt_s: float) -> AgcParams:
    """Derive per-tick RegA-path parameters.

    Args:
        cfg: AGC section of the configuration.
        gen: Generator section (RegA is clipped to its capacity C_a).
        dt_s: Tick length Δ in seconds.

    Returns:
        K_p, K_i (per integrator unit), the integrator increment factor Δ/τ_I, the exact
        low-pass factor β = 1 − exp(−Δ/T_a), the RegA clip C_a and the ACE filter's factor
        γ = 1 − exp(−Δ/T_f) (1 without a filter).

    """
    return AgcParams(
        kp=cfg.kp,
        ki=integral_gain(cfg.ki_per_min, cfg.integral_time_s),
        integral_step=dt_s / cfg.integral_time_s,
        rega_beta=1.0 - math.exp(-dt_s / cfg.rega_time_constant_s),
        rega_cap_mw=gen.capacity_mw,
        ace_gamma=lag_factor(dt_s, cfg.ace_filter_time_constant_s),
    )


@numba.njit(**JIT)
def measure(p_ace: float, seen_prev: float, p: AgcParams) -> float:
    """The ACE the AGC sees: P̃_ace[k] = P̃_ace[k−1] + γ (P_ace[k] − P̃_ace[k−1]).

    Without the filter (γ = 1) it is P_ace[k] itself.
    """
    return lagged(seen_prev, p_ace, p.ace_gamma)


@numba.njit(**JIT)
def pi_command(p_ace: float, integral: float, p: AgcParams) -> float:
    """Total AGC command P_agc[k] = −K_p·P_ace[k] − K_i·I[k] (MW)."""
    return -p.kp * p_ace - p.ki * integral


@numba.njit(**JIT)
def rega_step(rega_prev: float, p_agc: float, p: AgcParams) -> float:
    """RegA[k] = clip(RegA[k−1] + β (P_agc[k] − RegA[k−1]), ±C_a): a clipped low-pass."""
    return clip(rega_prev + p.rega_beta * (p_agc - rega_prev), p.rega_cap_mw)


@numba.njit(**JIT)
def regulate(p_ace: float, integral: float, rega_prev: float, p: AgcParams
             ) -> tuple[float, float]:
    """The RegA path of one tick: ``(P_agc[k], RegA[k])`` from P_ace[k], I[k] and RegA[k−1]."""
    p_agc = pi_command(p_ace, integral, p)
    return p_agc, rega_step(rega_prev, p_agc, p)


@numba.njit(**JIT)
def integrator_step(
    integral: float,
    p_ace: float,
    rega: float,
    regd: float,
    pg_next: float,
    pe_next: float,
    p: AgcParams,
) -> float:
    """Anti-windup integrator (paper eq. 10), docs/model.md, 'Tick order', step 4.

    ``I[k+1] = I[k] + (Δ/τ_I)·(P_ace[k] + (RegA[k] − Pg[k+1]) + (RegD[k] − Pe[k+1]))``.
    """
    return integral + p.integral_step * (p_ace + (rega - pg_next) + (regd - pe_next))
