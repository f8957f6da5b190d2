"""Proposed lookup RegD law: PI plus a SoC-dependent recharge gain (paper eq. 11)."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import NamedTuple

import numba
import numpy as np

from agcctl.config import Config, LookupConfig
from agcctl.controllers.base import AgcController
from agcctl.controllers.registry import register_law
from agcctl.errors import ConfigError
from agcctl.fsoc_file import check_compatible, check_gains, read_table_file
from agcctl.model.agc import AgcParams, integral_gain
from agcctl.model.plant import JIT, clip
from agcctl.resources import data_dir

__all__ = ["LookupController", "LookupParams", "SHIPPED_FOLDER", "load_table", "with_lookup_gains",
           "lookup_law", "lookup_params", "lookup_regd", "shipped_table_path", "soc_bin"]


class LookupParams(NamedTuple):
    """Per-tick parameters of the lookup law (the table itself is a separate array)."""

    kp: float
    ki: float
    bins_per_mwh: float
    soc_mid_mwh: float
    bins: int
    regd_cap_mw: float


def lookup_params(cfg: Config) -> LookupParams:
    """Derive the lookup law's parameters; K^D_I is scaled to the integrator's unit."""
    lk = cfg.lookup
    energy = cfg.bes.energy_mwh
    ki = integral_gain(lk.ki_per_min, cfg.agc.integral_time_s)
    return LookupParams(lk.kp, ki, lk.bins / energy, energy / 2.0, lk.bins, cfg.bes.power_mw)


def load_table(path: str | Path, bins: int, cfg: Config | None = None) -> np.ndarray:
    """Load an f_SoC table: ``.npz`` with array ``f_soc``, or ``.csv`` with one gain per row.

    A trained table (``agcctl train``) also carries its provenance; with ``cfg`` given it
    must have been trained for the same plant and lookup law (see
    :func:`agcctl.fsoc_file.check_compatible`).

    Args:
        path: Table file.
        bins: Expected number of SoC bins N.
        cfg: Configuration the table is for; None skips the provenance check.

    Returns:
        Float64 array of length N, gains in MW/MWh over SoC fraction bins [n/N, (n+1)/N).

    Raises:
        ConfigError: If the file is missing, unreadable or corrupted, was trained for
            another config, has the wrong length, or holds a gain that is not a real number
            in [0, 1e6] (:func:`agcctl.fsoc_file.check_gains`).

    """
    path = Path(path)
    if path.suffix == ".npz":
        stored = read_table_file(path)
        if cfg is not None:
            check_compatible(stored, cfg, path)
        table = stored.f_soc
    else:
        try:
            with warnings.catch_warnings():  # an empty file: the shape check below says it
                warnings.filterwarnings("ignore", "loadtxt: input contained no data")
                table = np.loadtxt(path, delimiter=",", comments="#", ndmin=1, dtype=float)
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{path}: cannot read f_SoC table: {exc}") from None
    if table.ndim != 1 or table.size != bins:
        raise ConfigError(f"{path}: f_SoC table has shape {table.shape}, expected ({bins},)")
    check_gains(table, path, "f_SoC table")
    return table


SHIPPED_FOLDER = "fsoc"
"""Folder of ``data/`` with the trained f_SoC of each shipped size (``<config name>.npz``)."""


def shipped_table_path(cfg: Config) -> Path:
    """Where the trained f_SoC of ``cfg``'s size ships (it may not exist)."""
    return data_dir() / SHIPPED_FOLDER / f"{cfg.name}.npz"


def with_lookup_gains(cfg: Config, kp: float, ki_per_min: float) -> Config:
    """``cfg`` with the lookup law's K^D_p and K^D_I replaced."""
    import dataclasses

    return dataclasses.replace(cfg, lookup=dataclasses.replace(cfg.lookup, kp=kp,
                                                                ki_per_min=ki_per_min))


@numba.njit(**JIT)
def soc_bin(soc: float, p: LookupParams) -> int:
    """Index n of the SoC bin [n/N, (n+1)/N) of S/E, clamped to [0, N−1]."""
    n = int(soc * p.bins_per_mwh)
    return min(max(n, 0), p.bins - 1)


@numba.njit(**JIT)
def lookup_regd(p_ace: float, integral: float, soc: float, gain: float,
                p: LookupParams) -> float:
    """RegD = clip(−K^D_p·P_ace − K^D_I·I + gain·(S − E/2), ±C_d) for one recharge gain.

    The lookup law with ``gain`` = f_SoC(S); the training evaluates it with a constant
    gain K_e per window (paper eq. 12).
    """
    return clip(-p.kp * p_ace - p.ki * integral + gain * (soc - p.soc_mid_mwh), p.regd_cap_mw)


@numba.njit(**JIT)
def lookup_law(p_ace: float, integral: float, soc: float, rega: float, p_agc: float,
               s0: float, s1: float, p: LookupParams, table: np.ndarray
               ) -> tuple[float, float, float]:
    """RegD[k] = clip(−K^D_p·P_ace − K^D_I·I + f_SoC(S)·e, ±C_d) with e = S − E/2.

    The paper writes −f_SoC·e with e the energy drawn from the BES (its B matrix has
    de/dt = +RegD); on e = S − E/2 the restoring feedback is +f_SoC·e: a full battery
    (e > 0) discharges, an empty one recharges. ``s0``, ``s1`` pass through; ``rega`` and
    ``p_agc`` are unused.
    """
    return lookup_regd(p_ace, integral, soc, table[soc_bin(soc, p)], p), s0, s1


@register_law
class LookupController(AgcController):
    """The proposed controller: PI RegD plus the nonlinear recharge gain f_SoC(S).

    Args:
        agc: Shared RegA-path parameters.
        params: Law parameters (see :func:`lookup_params`).
        table: f_SoC gains (MW/MWh), one per SoC bin.

    """

    name = "lookup"
    law = lookup_law
    params_type = LookupParams
    config_type = LookupConfig

    def __init__(self, agc: AgcParams, params: LookupParams, table: np.ndarray) -> None:
        if np.shape(table) != (params.bins,):
            raise ValueError(f"table has shape {np.shape(table)}, expected ({params.bins},)")
        super().__init__(agc, params, table)

    @classmethod
    def from_config(cls, cfg: Config, agc: AgcParams,
                    table: np.ndarray | None = None) -> LookupController:
        """Build the controller: f_SoC is ``table``, else ``lookup.fsoc_file``, else constant."""
        lk = cfg.lookup
        if table is None:
            table = (load_table(lk.fsoc_file, lk.bins, cfg) if lk.fsoc_file
                     else np.full(lk.bins, lk.constant_gain))
        return cls(agc, lookup_params(cfg), table)
