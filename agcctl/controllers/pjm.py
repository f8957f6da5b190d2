"""PJM conditional-neutrality RegD law (paper §II-C, docs/controllers.md)."""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from agcctl.config import Config, PjmConfig
from agcctl.controllers.base import AgcController
from agcctl.controllers.registry import register_law
from agcctl.model.agc import AgcParams
from agcctl.model.plant import JIT, clip

__all__ = ["PjmController", "PjmParams", "pjm_law", "pjm_params"]


class PjmParams(NamedTuple):
    """Derived per-tick parameters of the PJM RegD law."""

    regd_beta: float
    neutrality_gain: float
    tick_s: float
    conditional: bool
    rega_saturation_mw: float
    regd_cap_mw: float


def pjm_params(cfg: PjmConfig, power_mw: float, rega_cap_mw: float, dt_s: float) -> PjmParams:
    """Derive the PJM law's per-tick parameters.

    Args:
        cfg: PJM section of the configuration.
        power_mw: RegD clip C_d (MW).
        rega_cap_mw: RegA capacity C_a (MW); saturation is judged against it.
        dt_s: Tick length Δ in seconds.

    Returns:
        Low-pass factor β_d = 1 − exp(−Δ/T_d), neutrality gain 1/τ_N (1/s), Δ, the
        conditional flag, the saturation threshold and C_d.

    """
    return PjmParams(
        regd_beta=1.0 - math.exp(-dt_s / cfg.regd_time_constant_s),
        neutrality_gain=1.0 / cfg.neutrality_horizon_s,
        tick_s=dt_s,
        conditional=cfg.conditional,
        rega_saturation_mw=cfg.rega_saturation_fraction * rega_cap_mw,
        regd_cap_mw=power_mw,
    )


@numba.njit(**JIT)
def pjm_law(p_ace: float, integral: float, soc: float, rega: float, p_agc: float,
            fast: float, energy: float, p: PjmParams, table: np.ndarray
            ) -> tuple[float, float, float]:
    """One tick of the PJM RegD law.

    Args:
        p_ace: Corrected ACE (unused by this law).
        integral: Integrator (unused by this law).
        soc: SoC (unused: the neutrality acts on the signal, not on the battery).
        rega: RegA[k] (MW).
        p_agc: Total AGC command P_agc[k] (MW).
        fast: Low-passed fast remainder F[k−1] (MW).
        energy: RegD's own energy integral N[k] = Σ RegD·Δ (MW·s).
        p: Law parameters.
        table: Unused.

    Returns:
        ``(RegD[k], F[k], N[k+1])`` with F[k] = F[k−1] + β_d (P_agc − RegA − F[k−1]),
        RegD = clip(F[k] − a·N[k]/τ_N, ±C_d) where a = 0 while RegA is saturated in
        conditional mode and 1 otherwise, and N[k+1] = N[k] + Δ·RegD[k].

    """
    fast = fast + p.regd_beta * ((p_agc - rega) - fast)
    active = (not p.conditional) or abs(rega) < p.rega_saturation_mw
    correction = p.neutrality_gain * energy if active else 0.0
    regd = clip(fast - correction, p.regd_cap_mw)
    return regd, fast, energy + p.tick_s * regd


@register_law
class PjmController(AgcController):
    """PJM conditional neutrality: RegD is the fast remainder of the AGC, kept energy neutral.

    States: ``regd_fast`` (low-passed remainder F, MW) and ``regd_energy`` (N, MW·s).
    """

    name = "pjm"
    law = pjm_law
    params_type = PjmParams
    config_type = PjmConfig
    state_names = ("regd_fast", "regd_energy")

    @classmethod
    def from_config(cls, cfg: Config, agc: AgcParams,
                    table: np.ndarray | None = None) -> PjmController:
        """Build the controller from a configuration (the law has no table)."""
        cls.refuse_table(table)
        return cls(agc, pjm_params(cfg.pjm, cfg.bes.power_mw, cfg.generator.capacity_mw,
                                   cfg.simulation.dt_s))
