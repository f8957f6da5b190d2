"""LQR RegD law: a linear state feedback u = −K x (paper §II-D)."""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from agcctl.config import Config, LqrConfig
from agcctl.controllers.base import AgcController
from agcctl.controllers.registry import register_law
from agcctl.lqr_design import controller_gain
from agcctl.model.agc import AgcParams
from agcctl.model.plant import JIT, clip

__all__ = ["LqrController", "LqrParams", "lqr_law", "lqr_params"]


class LqrParams(NamedTuple):
    """Gain of the LQR law on x = [P_ace, RegA, K_i·I, e] and the quantities it needs.

    ``k_delay`` is the gain on the last RegD, non-zero only for a design with the one-tick
    delay.
    """

    k_ace: float
    k_rega: float
    k_integral: float
    k_soc: float
    k_delay: float
    ki: float
    soc_mid_mwh: float
    regd_cap_mw: float


def lqr_params(gain, agc: AgcParams, energy_mwh: float, power_mw: float) -> LqrParams:
    """Pack a gain of 4 entries (5 with the delay term) with K_i, E/2 and the RegD clip C_d."""
    k = [float(v) for v in gain]
    if len(k) not in (4, 5):
        raise ValueError(f"LQR gain must have 4 or 5 entries, got {len(k)}")
    delay = k[4] if len(k) == 5 else 0.0
    return LqrParams(k[0], k[1], k[2], k[3], delay, agc.ki, energy_mwh / 2.0, power_mw)


@numba.njit(**JIT)
def lqr_law(p_ace: float, integral: float, soc: float, rega: float, p_agc: float,
            s0: float, s1: float, p: LqrParams, table: np.ndarray
            ) -> tuple[float, float, float]:
    """RegD[k] = clip(−(K1·P_ace + K2·RegA + K3·K_i·I + K4·e + K5·RegD[k−1]), ±C_d).

    e = S − E/2; ``s0`` is RegD[k−1], the law's own last command (K5 = 0 but for a gain
    designed with the one-tick delay, ``lqr.gain_source = "sampled"``; the term is then
    skipped, so the other designs compute what they computed without it). ``s1`` passes
    through; ``p_agc`` and ``table`` are unused.
    """
    u = -(p.k_ace * p_ace + p.k_rega * rega + p.k_integral * (p.ki * integral)
          + p.k_soc * (soc - p.soc_mid_mwh))
    if p.k_delay != 0.0:
        u -= p.k_delay * s0
    regd = clip(u, p.regd_cap_mw)
    return regd, regd, s1


@register_law
class LqrController(AgcController):
    """RegD from a linear state feedback on x = [P_ace, RegA, K_i·I, e]."""

    name = "lqr"
    law = lqr_law
    params_type = LqrParams
    config_type = LqrConfig
    state_names = ("regd_prev",)

    @classmethod
    def from_config(cls, cfg: Config, agc: AgcParams,
                    table: np.ndarray | None = None) -> LqrController:
        """Build the controller with the gain chosen by ``lqr.gain_source`` (no table)."""
        cls.refuse_table(table)
        return cls(agc, lqr_params(controller_gain(cfg), agc, cfg.bes.energy_mwh,
                                   cfg.bes.power_mw))
