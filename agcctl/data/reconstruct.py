"""Reconstruction of uncorrected ACE from RegA and RegD (paper §IV, ``docs/reconstruction.md``).

The loop of ``docs/model.md`` is run backwards in two stages:

1. **Recover the integrator** ``I[k]`` from RegA by inverting the shared RegA path and the
   PI law: RegA is a clipped low-pass of ``P_agc``, so wherever ``|RegA[k]| < C_a``,
   ``P_agc[k] = RegA[k−1] + (RegA[k] − RegA[k−1])/β``, and with ``K_p = 0`` the PI law
   gives ``I[k] = −P_agc[k]/K_i``. Where RegA is clipped, ``P_agc`` is recovered from
   RegD instead by inverting the PJM RegD law (which holds the fast remainder
   ``P_agc − RegA`` before its own clip); where RegD is clipped too, ``P_agc`` is held
   and the tick is flagged.
2. **Remove the unit responses**: the second half of the loop's tick
   (:func:`agcctl.model.loop.respond`: the generator fleet driven by RegA, the BES by RegD, the
   anti-windup integrator) is solved for the ACE the AGC saw, ``P̃_ace[k]``, from ``I[k]`` and
   ``I[k+1]``; the ACE measurement filter is inverted for ``P_ace[k]`` (they are the same
   without a filter), and ``w[k] = P_ace[k] − Pg[k] − Pe[k]``.

Both stages are compiled kernels that call the plant, AGC and PJM-law functions, so the
reconstruction inverts exactly the equations the simulator runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import pandas as pd

from agcctl.config import Config
from agcctl.controllers.pjm import PjmParams, pjm_law, pjm_params
from agcctl.errors import ConfigError, DataError
from agcctl.model.agc import AgcParams, agc_params
from agcctl.model.loop import Plant, PlantState, respond
from agcctl.model.plant import JIT
from agcctl.series import finite_series

__all__ = ["LoopStart", "Reconstruction", "reconstruct", "reconstruct_frame", "recover_integral",
           "remove_responses"]


@dataclass(frozen=True)
class LoopStart:
    """States of the loop before the first reconstructed tick (the documented assumptions).

    Attributes:
        rega_prev: RegA filter state RegA[−1] (MW).
        regd_fast: PJM law's low-passed remainder F[−1] (MW).
        regd_energy: PJM law's energy integral N[0] (MW·s).
        plant: Generator output, deadband setpoint, BES power, SoC and the ACE filter at
            tick 0 (``integral`` is not used: I comes from the signals).

    """

    rega_prev: float
    regd_fast: float
    regd_energy: float
    plant: PlantState

    @classmethod
    def at_rest(cls, cfg: Config) -> LoopStart:
        """The simulator's initial state: zero filters, Pg = initial_mw, initial SoC."""
        return cls(0.0, 0.0, 0.0, PlantState.from_config(cfg))


@dataclass(frozen=True)
class Reconstruction:
    """Reconstructed loop series, one value per tick ``k = 0 … m−1``.

    Attributes:
        w: Uncorrected ACE (MW).
        p_ace: Corrected ACE (MW).
        integral: Integrator I[k] (MW·min with the default τ_I).
        pg: Modelled generator response Pg[k] (MW).
        pe: Modelled BES response Pe[k] (MW).
        soc: Modelled SoC S[k] (MWh).
        recovered: False where P_agc could not be recovered (RegA and RegD both clipped)
            and was held from the previous tick.

    """

    w: np.ndarray
    p_ace: np.ndarray
    integral: np.ndarray
    pg: np.ndarray
    pe: np.ndarray
    soc: np.ndarray
    recovered: np.ndarray


@numba.njit(**JIT)
def _recover_kernel(rega: np.ndarray, regd: np.ndarray, agc: AgcParams, pjm: PjmParams,
                    rega_prev: float, fast: float, energy: float,
                    integral: np.ndarray, recovered: np.ndarray) -> None:
    """Stage 1: fill ``integral[k]`` and ``recovered[k]`` for every tick."""
    table = np.zeros(1)
    p_agc = rega_prev
    fast_known = True  # F[k−1] is exact (the loop starts from the given states)
    for k in range(rega.shape[0]):
        active = (not pjm.conditional) or abs(rega[k]) < pjm.rega_saturation_mw
        correction = pjm.neutrality_gain * energy if active else 0.0
        regd_free = abs(regd[k]) < pjm.regd_cap_mw
        if abs(rega[k]) < agc.rega_cap_mw:  # RegA path unclipped: invert the low-pass
            p_agc = rega_prev + (rega[k] - rega_prev) / agc.rega_beta
            recovered[k] = True
        elif regd_free and fast_known:  # invert the PJM law: F[k] = RegD[k] + a·N[k]/τ_N
            p_agc = rega[k] + fast + (regd[k] + correction - fast) / pjm.regd_beta
            recovered[k] = True
        else:  # P_agc is only bounded here: hold it (interpolated afterwards)
            recovered[k] = False
        integral[k] = -p_agc / agc.ki  # PI law with K_p = 0
        if regd_free:  # unclipped RegD shows the law's state F[k] directly
            fast = regd[k] + correction
            fast_known = True
        else:
            _, fast, _ = pjm_law(0.0, 0.0, 0.0, rega[k], p_agc, fast, energy, pjm, table)
            fast_known = fast_known and recovered[k]
        energy += pjm.tick_s * regd[k]  # N from the observed RegD, exact even when held
        rega_prev = rega[k]


@numba.njit(**JIT)
def _responses_kernel(integral: np.ndarray, rega: np.ndarray, regd: np.ndarray,
                      plant: Plant, pg: float, setpoint: float, pe: float, soc: float,
                      seen_prev: float, out: np.ndarray) -> None:
    """Stage 2: rows of ``out`` are w, P_ace, Pg, Pe, S for ticks 0 … m−1.

    The loop's own second half (:func:`agcctl.model.loop.respond`) run at P̃_ace = 0: I[k+1]
    is affine in P̃_ace[k] with slope Δ/τ_I, so P̃_ace[k] follows from the observed I[k+1],
    and P_ace[k] = P̃_ace[k−1] + (P̃_ace[k] − P̃_ace[k−1])/γ from the filter's update.
    """
    gamma = plant.agc.ace_gamma
    for k in range(out.shape[1]):
        pg_next, setpoint, pe_next, soc_next, base = respond(
            pg, setpoint, pe, soc, integral[k], 0.0, rega[k], regd[k], plant)
        seen = (integral[k + 1] - base) / plant.agc.integral_step
        p_ace = seen if gamma == 1.0 else seen_prev + (seen - seen_prev) / gamma
        seen_prev = seen
        out[0, k] = p_ace - pg - pe
        out[1, k] = p_ace
        out[2, k] = pg
        out[3, k] = pe
        out[4, k] = soc
        pg, pe, soc = pg_next, pe_next, soc_next


def _check_invertible(cfg: Config) -> None:
    if cfg.agc.kp != 0.0:
        raise ConfigError(
            f"agc.kp = {cfg.agc.kp!r}: reconstruction needs agc.kp = 0 (with K_p > 0 the PI "
            "law does not separate P_ace from I without the integrator's initial value)"
        )
    if cfg.agc.ki_per_min <= 0.0:
        raise ConfigError(f"agc.ki_per_min = {cfg.agc.ki_per_min!r}: reconstruction needs "
                          "K_i > 0 (I is recovered as −P_agc/K_i)")


def recover_integral(rega_mw: np.ndarray, regd_mw: np.ndarray, cfg: Config,
                     start: LoopStart | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Stage 1: the integrator I[k] behind a RegA (and RegD) record.

    Args:
        rega_mw: RegA per tick (MW, i.e. the normalized signal × C_a).
        regd_mw: RegD per tick (MW, normalized × C_d); used only where RegA is clipped.
        cfg: Configuration of the loop that produced the signals (AGC, PJM law, capacities).
        start: Filter states before tick 0; default :meth:`LoopStart.at_rest`.

    Returns:
        ``(integral, recovered)``: I[k] for every tick, and False where it was held.

    Raises:
        ConfigError: If ``agc.kp`` is not 0 or ``agc.ki_per_min`` is not positive.
        DataError: If the series differ in length or hold a non-finite value.

    """
    _check_invertible(cfg)
    rega, regd = finite_series(rega_mw, "rega"), finite_series(regd_mw, "regd")
    if rega.shape != regd.shape:
        raise DataError(f"rega has {rega.size} ticks, regd {regd.size}: expected equal lengths")
    start = start or LoopStart.at_rest(cfg)
    dt = cfg.simulation.dt_s
    integral = np.empty(rega.size)
    recovered = np.empty(rega.size, dtype=np.bool_)
    _recover_kernel(rega, regd, agc_params(cfg.agc, cfg.generator, dt),
                    pjm_params(cfg.pjm, cfg.bes.power_mw, cfg.generator.capacity_mw, dt),
                    start.rega_prev, start.regd_fast, start.regd_energy, integral, recovered)
    if not recovered.all() and recovered.any():
        # linear in I over a run of held ticks: P_ace constant there, its integral kept
        ticks = np.arange(integral.size)
        integral[~recovered] = np.interp(ticks[~recovered], ticks[recovered],
                                         integral[recovered])
    return integral, recovered


def remove_responses(integral: np.ndarray, rega_mw: np.ndarray, regd_mw: np.ndarray,
                     cfg: Config, start: LoopStart | None = None,
                     recovered: np.ndarray | None = None) -> Reconstruction:
    """Stage 2: uncorrected ACE from the integrator and the unit responses.

    Args:
        integral: I[0 … m] (one value more than the ticks reconstructed).
        rega_mw: RegA (MW), at least m ticks; drives the modelled generator fleet.
        regd_mw: RegD (MW), at least m ticks; drives the modelled BES.
        cfg: Configuration (generator, BES, AGC).
        start: Pg, setpoint, Pe, SoC and the ACE filter at tick 0; default
            :meth:`LoopStart.at_rest`.
        recovered: Stage 1's flags (length ≥ m); default all True.

    Returns:
        The series of ticks 0 … m−1.

    Raises:
        DataError: If a series is shorter than m ticks or holds a non-finite value.

    """
    integral = finite_series(integral, "integral")
    m = integral.size - 1
    rega, regd = finite_series(rega_mw, "rega"), finite_series(regd_mw, "regd")
    if m < 1 or rega.size < m or regd.size < m:
        raise DataError(f"need at least {max(m, 1)} ticks of rega and regd and one more of "
                        f"the integral; got {rega.size}, {regd.size} and {integral.size}")
    start = start or LoopStart.at_rest(cfg)
    plant = Plant.from_config(cfg)
    out = np.empty((5, m))
    _responses_kernel(integral, rega[:m], regd[:m], plant, start.plant.pg,
                      start.plant.setpoint, start.plant.pe, start.plant.soc,
                      start.plant.ace_seen, out)
    flags = np.ones(m, dtype=bool) if recovered is None else np.asarray(recovered[:m], bool)
    return Reconstruction(out[0], out[1], integral[:m].copy(), out[2], out[3], out[4], flags)


def reconstruct(rega_mw: np.ndarray, regd_mw: np.ndarray, cfg: Config,
                start: LoopStart | None = None) -> Reconstruction:
    """Reconstruct uncorrected ACE from RegA and RegD records (both stages).

    The last tick is lost: ``P_ace[k]`` needs ``I[k+1]``. So n ticks of signals give
    ``w[0 … n−2]``.

    Args:
        rega_mw: RegA per tick (MW).
        regd_mw: RegD per tick (MW).
        cfg: Configuration of the loop that produced the signals.
        start: Loop states before tick 0; default :meth:`LoopStart.at_rest`.

    Returns:
        The reconstructed series (n − 1 ticks).

    """
    integral, recovered = recover_integral(rega_mw, regd_mw, cfg, start)
    return remove_responses(integral, rega_mw, regd_mw, cfg, start, recovered)


def reconstruct_frame(frame: pd.DataFrame, cfg: Config, source: str = "data") -> pd.DataFrame:
    """Reconstruct ``ace_mw`` from a canonical frame holding normalized ``rega`` and ``regd``.

    Each contiguous 2-s segment is reconstructed on its own from the loop at rest
    (:meth:`LoopStart.at_rest`) and loses its last tick.

    Args:
        frame: DatetimeIndex, columns ``rega`` and ``regd`` in p.u.
        cfg: Configuration; RegA × ``generator.capacity_mw``, RegD × ``bes.power_mw``.
        source: Name used in error messages.

    Returns:
        Frame with column ``ace_mw`` and a boolean column ``recovered``.

    Raises:
        DataError: If a column is missing or a segment is shorter than two ticks.

    """
    missing = [c for c in ("rega", "regd") if c not in frame.columns]
    if missing:
        raise DataError(f"{source}: no {' or '.join(missing)} column; reconstruction needs both "
                        "rega and regd on the same timestamps")
    step = pd.Timedelta(seconds=cfg.simulation.dt_s)
    cuts = np.flatnonzero(np.diff(frame.index.to_numpy()) != step.to_timedelta64()) + 1
    pieces = []
    for seg in np.split(np.arange(len(frame)), cuts):
        part = frame.iloc[seg]
        if len(part) < 2:
            raise DataError(f"{source}: segment at {part.index[0]} has one tick; need two")
        rec = reconstruct(part["rega"].to_numpy() * cfg.generator.capacity_mw,
                          part["regd"].to_numpy() * cfg.bes.power_mw, cfg)
        pieces.append(pd.DataFrame({"ace_mw": rec.w, "recovered": rec.recovered},
                                   index=part.index[:-1]))
    return pd.concat(pieces)
