"""A RegD law of your own: PI on the ACE plus a state-of-charge term (``pisoc``).

RegD = clip(−K_p·P_ace − K_i·I + K_e·(S − E/2), ±C_d); the gains are the ``[pisoc]`` section
of a config file. Load it with ``agcctl -p pisoc_law …`` (this folder on PYTHONPATH), with
``AGCCTL_PLUGINS=pisoc_law``, or from a package that names it in an ``agcctl.laws`` entry
point (docs/controllers.md, "Adding a RegD law").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from agcctl.config import GAIN, Config, config_field
from agcctl.controllers.base import AgcController
from agcctl.controllers.registry import register_law
from agcctl.model.agc import AgcParams, integral_gain
from agcctl.model.plant import clip


@dataclass(frozen=True)
class PisocConfig:
    """The ``[pisoc]`` section of a config file: the law's gains."""

    kp: float = config_field(0.5, "1", "proportional gain K_p on P_ace", GAIN)
    ki_per_min: float = config_field(0.4, "1/min", "integral gain K_i on I", GAIN)
    soc_gain: float = config_field(8.0, "MW/MWh", "recharge gain K_e on e = S - E/2", GAIN)


class PisocParams(NamedTuple):
    """What the compiled law reads each tick (its type selects the law in the loop)."""

    kp: float
    ki: float
    soc_gain: float
    soc_mid_mwh: float
    regd_cap_mw: float


@numba.njit
def pisoc_law(p_ace: float, integral: float, soc: float, rega: float, p_agc: float,
              s0: float, s1: float, p: PisocParams, table: np.ndarray
              ) -> tuple[float, float, float]:
    """RegD[k] from P_ace, I and e = S − E/2; the two states pass through unused."""
    u = -p.kp * p_ace - p.ki * integral + p.soc_gain * (soc - p.soc_mid_mwh)
    return clip(u, p.regd_cap_mw), s0, s1


@register_law
class PisocController(AgcController):
    """PI on the ACE with a state-of-charge term; gains from the config's [pisoc] section."""

    name = "pisoc"
    law = pisoc_law
    params_type = PisocParams
    config_type = PisocConfig
    state_names = ()

    @classmethod
    def from_config(cls, cfg: Config, agc: AgcParams,
                    table: np.ndarray | None = None) -> PisocController:
        """Build the law with the gains of ``cfg`` (the law has no f_SoC table)."""
        cls.refuse_table(table)
        gains: PisocConfig = cfg.law_section(cls.name)
        ki = integral_gain(gains.ki_per_min, cfg.agc.integral_time_s)  # per I's unit
        return cls(agc, PisocParams(gains.kp, ki, gains.soc_gain, cfg.bes.energy_mwh / 2.0,
                                    cfg.bes.power_mw))
