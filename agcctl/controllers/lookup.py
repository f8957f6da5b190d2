"""Proposed lookup RegD law: PI plus a SoC-dependent recharge gain (paper eq. 11)."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import NamedTuple

import numba
import numpy as np

from agcctl.config import Config
from agcctl.controllers.base import AgcController
from agcctl.controllers.registry import register_law
from agcctl.errors import ConfigError
from agcctl.fsoc_file import check_compatible, check_gains, read_table_file
from agcctl.model.agc import AgcParams, integral_gain
from agcctl.model.plant import JIT, clip
from agcctl.resources import data_dir
from agcctl.timebase import SECONDS_PER_DAY

__all__ = ["LookupController", "LookupParams", "SHIPPED_FOLDER", "command_line_table",
           "designed_gains", "load_table", "with_lookup_gains",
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


def designed_gains(cfg: Config) -> tuple[Config, np.ndarray, str]:
    """The gains designed for the 2-s loop that ship for ``cfg``'s size, with their f_SoC.

    ``data/fsoc/<size>-designed.npz`` is the table ``agcctl table --profile full`` trained at
    the K^D_p and K^D_I it designed (docs/training.md); its compatibility record holds them.

    Returns:
        ``(config with those gains, f_SoC, description)``.

    Raises:
        ConfigError: If none ships for the size, or it was trained for another plant.

    """
    path = data_dir() / SHIPPED_FOLDER / f"{cfg.name}-designed.npz"
    if not path.is_file():
        raise ConfigError(f"--gains designed: no designed gains ship for {cfg.name!r}; "
                          "agcctl table writes them (tables/<size>-designed.npz): pass that "
                          "file with --fsoc and its lookup.kp, lookup.ki_per_min in a config")
    stored = read_table_file(path)
    trained = stored.metadata.get("compatibility", {})
    kp, ki = trained.get("lookup.kp"), trained.get("lookup.ki_per_min")
    if not all(isinstance(v, (int, float)) for v in (kp, ki)):
        raise ConfigError(f"{path}: no lookup.kp and lookup.ki_per_min in its metadata")
    designed = with_lookup_gains(cfg, float(kp), float(ki))
    check_compatible(stored, designed, path)
    return designed, stored.f_soc, (
        f"gains designed for the 2-s loop, K^D_p = {kp:g}, K^D_I = {ki:g}/min, with their "
        f"trained f_SoC shipped with agcctl ({path.name}, w_e = "
        f"{stored.metadata.get('soc_weight', float('nan')):g})")


def command_line_table(cfg: Config, fsoc: str | Path | None) -> tuple[np.ndarray | None, str]:
    """The f_SoC the command line's lookup controller runs, and what it is, in words.

    ``--fsoc FILE`` first, then ``lookup.fsoc_file``; without either, the trained table that
    ships for the config's size (trained by ``agcctl table --profile full``), if it was
    trained for this very plant and law; else the constant ``lookup.constant_gain``. The
    library's :func:`agcctl.controllers.build_controller` keeps the config's own rule
    (``lookup.fsoc_file`` or the constant).

    Args:
        cfg: Configuration.
        fsoc: The ``--fsoc`` file, or None.

    Returns:
        ``(table, description)``; table None means the config's own rule.

    Raises:
        ConfigError: If ``fsoc`` cannot be used (see :func:`load_table`).

    """
    if fsoc is not None:
        return load_table(fsoc, cfg.lookup.bins, cfg), f"f_SoC from {fsoc}"
    if cfg.lookup.fsoc_file:
        return None, f"f_SoC from lookup.fsoc_file = {cfg.lookup.fsoc_file}"
    constant = f"constant f_SoC = lookup.constant_gain = {cfg.lookup.constant_gain:g} MW/MWh"
    path = shipped_table_path(cfg)
    if not path.is_file():
        return None, f"{constant} (no trained table ships for {cfg.name!r})"
    stored = read_table_file(path)
    try:
        check_compatible(stored, cfg, path)
    except ConfigError:
        return None, (f"{constant} (the table shipped for {cfg.name!r} was trained for "
                      "another plant or law)")
    meta = stored.metadata or {}
    days = meta.get("data", {}).get("ticks", 0) * cfg.simulation.dt_s / SECONDS_PER_DAY
    return stored.f_soc, (f"trained f_SoC shipped with agcctl ({path.name}: "
                          f"{days:g} training days of {meta.get('data', {}).get('source', '?')},"
                          f" w_e = {meta.get('soc_weight', float('nan')):g})")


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
