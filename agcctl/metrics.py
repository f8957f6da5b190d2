"""Performance metrics of one closed-loop simulation result.

A result is a set of equal-length float arrays per tick ``k`` (see ``docs/metrics.md``):
``p_ace`` (corrected ACE, MW), ``regd`` (RegD command, MW), ``pe`` (BES response at the
start of tick ``k``, MW, positive = discharge) and ``soc`` (state of charge at the start
of tick ``k``, MWh). Other columns (``w``, ``rega``, ``pg``, ``integral``) may be present
and are ignored. Each metric is a small function of plain arrays; :func:`compute_metrics`
validates the inputs once and composes them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from agcctl.config import Config
from agcctl.pjm_score import performance_score
from agcctl.series import finite_series
from agcctl.timebase import SECONDS_PER_HOUR, STEP_S

__all__ = ["MAX_FALLBACK_SHARE", "NULL_REASONS", "REQUIRED_SERIES", "SOC_LIMIT_TOL",
           "ace2_mean", "ace_p99_abs", "ace_rms", "compute_metrics", "config_metrics", "e2_mean",
           "equivalent_full_cycles", "fallback_validity", "invalid_reason", "pjm_metrics",
           "share_at_soc_limits", "soc_deviation",
           "throughput_mwh"]

REQUIRED_SERIES = ("p_ace", "regd", "pe", "soc")
"""Columns that :func:`compute_metrics` needs."""

SOC_LIMIT_TOL = 1e-9
"""A tick is 'at a SoC limit' when soc is within ``SOC_LIMIT_TOL · E`` of a bound."""

_SHORT_RUN = ("undefined: the run is shorter than one 5-min PJM scoring window plus the "
              "5-min largest response delay (297 ticks of 2 s)")
NULL_REASONS = {name: _SHORT_RUN
                for name in ("pjm_score", "pjm_accuracy", "pjm_delay", "pjm_precision")}
"""Why a metric can be NaN, by name: what a metrics file says beside its ``null``
(:func:`agcctl.json_text.json_text`). The other metrics are finite for every valid run."""


MAX_FALLBACK_SHARE = 0.01
"""Largest share of an MPC run's moves that may be fallbacks for it to count as the reference.

Above it (more than 1 move in 100 a stale plan's or PJM's, after failed solves) the run is
marked invalid in every output: its J holds too much of the fallbacks' to be the MPC's, and
the regrets measured against it mean nothing. At or below it, and above 0, the run stays
valid, with the warning of :func:`agcctl.mpc.run.reference_warning` (docs/mpc.md, 'Fallback and
counters')."""


def fallback_validity(counts: Mapping[str, float], ticks: int) -> dict[str, float]:
    """Whether an MPC run counts as the reference, by its share of fallback moves.

    Args:
        counts: The MPC controller's counters (``fallback_plan_moves``,
            ``fallback_pjm_moves``).
        ticks: Ticks replayed.

    Returns:
        ``fallback_share`` (fallback moves / ticks) and ``valid``: 1.0 where the share is at
        most :data:`MAX_FALLBACK_SHARE`, else 0.0.
    """
    moves = counts.get("fallback_plan_moves", 0) + counts.get("fallback_pjm_moves", 0)
    share = float(moves) / max(ticks, 1)
    return {"fallback_share": share, "valid": float(share <= MAX_FALLBACK_SHARE)}


def invalid_reason(values: Mapping[str, float], ticks: int) -> str | None:
    """Why an MPC run marked invalid by :func:`fallback_validity` is, in one line; else None.

    Args:
        values: Its ``fallback_share`` and ``valid`` (an MPC column or run summary).
        ticks: Ticks replayed.
    """
    if values.get("valid", 1.0):
        return None
    share = values["fallback_share"]
    return (f"{share * ticks:,.0f} of {ticks:,} moves ({100 * share:.3g} %) were fallbacks "
            f"after failed solves, more than the {100 * MAX_FALLBACK_SHARE:g} % allowed: J is "
            "not the MPC reference's and the regrets mean nothing (docs/mpc.md, 'Fallback and "
            "counters')")


def ace2_mean(p_ace: np.ndarray) -> float:
    """Mean squared corrected ACE (MW²), the paper's first index."""
    return float(np.mean(np.square(p_ace)))


def ace_rms(p_ace: np.ndarray) -> float:
    """Root-mean-square corrected ACE (MW)."""
    return float(np.sqrt(ace2_mean(p_ace)))


def ace_p99_abs(p_ace: np.ndarray) -> float:
    """99th percentile of ``|P_ace|`` (MW), linear interpolation between order statistics."""
    return float(np.percentile(np.abs(p_ace), 99.0))


def soc_deviation(soc: np.ndarray, energy_mwh: float) -> np.ndarray:
    """SoC deviation ``e = soc − E/2`` (MWh)."""
    return soc - 0.5 * energy_mwh


def e2_mean(soc: np.ndarray, energy_mwh: float) -> float:
    """Mean squared SoC deviation ``mean(e²)`` (MWh²), the paper's second index."""
    return float(np.mean(np.square(soc_deviation(soc, energy_mwh))))


def throughput_mwh(pe: np.ndarray, dt_s: float = STEP_S) -> float:
    """Energy moved at the BES terminals, discharged plus charged: ``Σ|pe|·Δ/3600`` (MWh)."""
    return float(np.sum(np.abs(pe)) * dt_s / SECONDS_PER_HOUR)


def equivalent_full_cycles(pe: np.ndarray, energy_mwh: float, dt_s: float = STEP_S) -> float:
    """Equivalent full cycles ``throughput / (2·E)`` (one cycle = E out and E in)."""
    return throughput_mwh(pe, dt_s) / (2.0 * energy_mwh)


def share_at_soc_limits(
    soc: np.ndarray, energy_mwh: float, soc_min_mwh: float, soc_max_mwh: float
) -> float:
    """Share of ticks (0–1) with soc within ``SOC_LIMIT_TOL · E`` of ``S_min`` or ``S_max``."""
    tol = SOC_LIMIT_TOL * energy_mwh
    at_limit = (np.abs(soc - soc_min_mwh) <= tol) | (np.abs(soc - soc_max_mwh) <= tol)
    return float(np.mean(at_limit))


def pjm_metrics(regd: np.ndarray, pe: np.ndarray, power_mw: float, dt_s: float) -> dict[str, float]:
    """Return the PJM score fields: pjm_score, pjm_accuracy, pjm_delay, pjm_precision."""
    score = performance_score(regd, pe, power_mw, dt_s=dt_s)
    return {
        "pjm_score": score.score,
        "pjm_accuracy": score.accuracy,
        "pjm_delay": score.delay,
        "pjm_precision": score.precision,
    }


def compute_metrics(
    series: Mapping[str, Any] | pd.DataFrame,
    *,
    energy_mwh: float,
    power_mw: float,
    soc_min_mwh: float,
    soc_max_mwh: float,
    dt_s: float = STEP_S,
) -> dict[str, float]:
    """Compute every metric of one simulation result.

    Args:
        series: Mapping or DataFrame with at least the columns ``p_ace``, ``regd``,
            ``pe`` and ``soc`` (equal length, finite, one value per tick).
        energy_mwh: BES energy rating ``E`` (MWh).
        power_mw: BES power rating ``C_d`` (MW).
        soc_min_mwh: Lower SoC bound ``S_min`` (MWh).
        soc_max_mwh: Upper SoC bound ``S_max`` (MWh).
        dt_s: Tick length ``Δ`` (s).

    Returns:
        ``ace2_mean`` (MW²), ``e2_mean`` (MWh²), ``ace_rms`` (MW), ``ace_p99_abs`` (MW),
        ``throughput_mwh`` (MWh), ``equivalent_full_cycles`` (-),
        ``share_at_soc_limits`` (-), and ``pjm_score``, ``pjm_accuracy``,
        ``pjm_delay``, ``pjm_precision`` (-, NaN if the run is shorter than one
        scoring window plus the maximum shift).

    Raises:
        ValueError: If a column is missing, not one-dimensional, empty, of a different
            length than the others or not finite, if a rating or bound is invalid, or
            if ``dt_s`` does not divide the PJM scoring sample of 10 s.

    """
    _check_ratings(energy_mwh, power_mw, soc_min_mwh, soc_max_mwh, dt_s)
    arrays = _required_arrays(series)
    p_ace, regd, pe, soc = (arrays[name] for name in REQUIRED_SERIES)
    metrics = {
        "ace2_mean": ace2_mean(p_ace),
        "e2_mean": e2_mean(soc, energy_mwh),
        "ace_rms": ace_rms(p_ace),
        "ace_p99_abs": ace_p99_abs(p_ace),
        "throughput_mwh": throughput_mwh(pe, dt_s),
        "equivalent_full_cycles": equivalent_full_cycles(pe, energy_mwh, dt_s),
        "share_at_soc_limits": share_at_soc_limits(soc, energy_mwh, soc_min_mwh, soc_max_mwh),
    }
    metrics.update(pjm_metrics(regd, pe, power_mw, dt_s))
    return metrics


def config_metrics(cfg: Config, series: Mapping[str, Any] | pd.DataFrame) -> dict[str, float]:
    """:func:`compute_metrics` with the storage size and tick length of ``cfg``.

    Args:
        cfg: Configuration (``bes`` ratings and SoC bounds, ``simulation.dt_s``).
        series: As for :func:`compute_metrics`.

    Returns:
        The metrics of :func:`compute_metrics`.
    """
    bes = cfg.bes
    return compute_metrics(
        series, energy_mwh=bes.energy_mwh, power_mw=bes.power_mw,
        soc_min_mwh=bes.soc_min_fraction * bes.energy_mwh,
        soc_max_mwh=bes.soc_max_fraction * bes.energy_mwh, dt_s=cfg.simulation.dt_s)


def _check_positive(name: str, value: float) -> None:
    """Raise ValueError unless ``value`` is a finite positive number."""
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {value!r}: expected a finite positive number")


def _check_ratings(
    energy_mwh: float, power_mw: float, soc_min_mwh: float, soc_max_mwh: float, dt_s: float
) -> None:
    """Validate the BES ratings, SoC bounds and tick length."""
    _check_positive("energy_mwh", energy_mwh)
    _check_positive("power_mw", power_mw)
    _check_positive("dt_s", dt_s)
    if not (np.isfinite(soc_min_mwh) and np.isfinite(soc_max_mwh) and soc_min_mwh < soc_max_mwh):
        raise ValueError(
            f"soc bounds [{soc_min_mwh!r}, {soc_max_mwh!r}]: "
            "expected finite soc_min_mwh < soc_max_mwh"
        )


def _required_arrays(series: Mapping[str, Any] | pd.DataFrame) -> dict[str, np.ndarray]:
    """Extract the required columns as float arrays and check shape and finiteness."""
    missing = [name for name in REQUIRED_SERIES if name not in series]
    if missing:
        raise ValueError(f"missing series: {', '.join(missing)}")
    arrays = {name: np.asarray(series[name], dtype=float) for name in REQUIRED_SERIES}
    lengths = {name: values.shape for name, values in arrays.items()}
    for name, values in arrays.items():
        finite_series(values, f"series {name!r}", allow_empty=False)
    if len(set(lengths.values())) > 1:
        detail = ", ".join(f"{name}={shape[0]}" for name, shape in lengths.items())
        raise ValueError(f"series differ in length: {detail}")
    return arrays
