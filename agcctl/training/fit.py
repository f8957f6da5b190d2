"""f_SoC from the window solutions: mean K_e per SoC bin (paper eq. 13), thin-bin rule."""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from agcctl.controllers.lookup import LookupParams, soc_bin
from agcctl.errors import TrainingError
from agcctl.model.plant import JIT

__all__ = ["FittedTable", "fit_table", "soc_bins"]


@dataclass(frozen=True)
class FittedTable:
    """f_SoC and the per-bin statistics it was made from.

    Attributes:
        f_soc: Gain per bin (MW/MWh): the bin mean where the bin holds at least
            ``min_windows`` windows, else linearly interpolated between the nearest such
            bins on either side, and constant beyond the outermost ones.
        counts: Windows per bin.
        raw_mean: Plain mean of K_e per bin (NaN where empty).
        thin: Bins that were interpolated (fewer than ``min_windows`` windows).

    """

    f_soc: np.ndarray
    counts: np.ndarray
    raw_mean: np.ndarray
    thin: np.ndarray


@numba.njit(**JIT)
def soc_bins(soc: np.ndarray, law: LookupParams) -> np.ndarray:
    """Bin index of each SoC, with the lookup law's own binning (:func:`soc_bin`)."""
    out = np.empty(soc.shape[0], dtype=np.int64)
    for i in range(soc.shape[0]):
        out[i] = soc_bin(soc[i], law)
    return out


def fit_table(soc0: np.ndarray, gains: np.ndarray, law: LookupParams,
              min_windows: int) -> FittedTable:
    """Average the window gains per SoC bin of their initial SoC (paper eq. 13).

    Args:
        soc0: SoC at each window start (MWh).
        gains: Optimal K_e of each window (MW/MWh).
        law: Lookup law parameters (number of bins, bin width).
        min_windows: Bins with fewer windows are filled by interpolation.

    Returns:
        The table and its statistics. Sums run in window order, so the table is the same
        for the same windows whatever the parallelism that produced them.

    Raises:
        TrainingError: If no bin holds ``min_windows`` windows, or a window's SoC or gain
            is not a finite number.

    """
    for name, values in (("SoC", soc0), ("K_e", gains)):
        bad = ~np.isfinite(np.asarray(values, dtype=float))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise TrainingError(f"training window {i}: its {name} is {values[i]}, expected a "
                                "finite number")
    bins = soc_bins(np.ascontiguousarray(soc0, dtype=float), law)
    counts = np.bincount(bins, minlength=law.bins)
    sums = np.bincount(bins, weights=gains, minlength=law.bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        raw_mean = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    thin = counts < min_windows
    if thin.all():
        raise TrainingError(
            f"no SoC bin holds training.min_bin_windows = {min_windows} windows "
            f"({int(counts.sum())} windows over {law.bins} bins); use more training data, "
            "a smaller stride or a smaller min_bin_windows")
    index = np.arange(law.bins)
    f_soc = np.interp(index, index[~thin], raw_mean[~thin])
    if not np.all(np.isfinite(f_soc)):  # cannot happen for finite gains; never write one
        k = int(np.flatnonzero(~np.isfinite(f_soc))[0])
        raise TrainingError(f"f_SoC bin {k} is {f_soc[k]} after averaging the window gains")
    return FittedTable(f_soc, counts, raw_mean, thin)
