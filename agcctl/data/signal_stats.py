"""Statistics of normalized regulation signals: mileage, distribution, autocorrelation, spectrum.

Every function takes a list of contiguous segments (1-D arrays at the 2-s tick), so that
nothing is computed across a break between days.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.signal
import scipy.stats

__all__ = ["AT_LIMIT", "PSD_BANDS_S", "PSD_SEGMENT_TICKS", "autocorrelation", "band_powers",
           "distribution", "hourly_mileage", "normality_tests", "power_spectrum"]

AT_LIMIT = 0.999
"""|signal| at or above which a normalized sample counts as "at ±1"."""

PSD_SEGMENT_TICKS = 4096
"""Welch segment length (ticks): 8,192 s at 2 s, resolving periods up to ~1 h."""

PSD_BANDS_S = ((8192.0, 600.0), (600.0, 120.0), (120.0, 30.0), (30.0, 4.0))
"""Period bands (longest, shortest period in s) whose power the spectrum statistics sum."""


def hourly_mileage(segments: Sequence[np.ndarray], ticks_per_hour: int) -> np.ndarray:
    """Mileage Σ|x[k] − x[k−1]| of every whole hour (PJM's definition, per unit).

    Each segment is cut into consecutive hours from its first tick; the difference into an
    hour's first tick belongs to that hour; a partial last hour is dropped.
    """
    hours = []
    for x in segments:
        steps = np.abs(np.diff(np.asarray(x, dtype=float), prepend=x[0]))
        whole = steps.size // ticks_per_hour
        hours.append(steps[: whole * ticks_per_hour].reshape(whole, ticks_per_hour).sum(axis=1))
    return np.concatenate(hours)


def distribution(segments: Sequence[np.ndarray]) -> dict[str, float]:
    """Standard deviation, excess kurtosis and share at ±1 (:data:`AT_LIMIT`) of all samples."""
    x = np.concatenate(segments)
    return {"std": float(np.std(x)), "kurtosis": float(scipy.stats.kurtosis(x)),
            "at_limit": float(np.mean(np.abs(x) >= AT_LIMIT))}


def autocorrelation(segments: Sequence[np.ndarray], lags: Sequence[int]) -> np.ndarray:
    """Autocorrelation at each lag (ticks), pooling the pairs within every segment."""
    x = [np.asarray(s, dtype=float) - np.mean(np.concatenate(segments)) for s in segments]
    var = np.mean(np.concatenate(x) ** 2)
    out = []
    for lag in lags:
        pairs = [(s[:-lag] * s[lag:]) if lag else s * s for s in x if s.size > lag]
        out.append(np.mean(np.concatenate(pairs)) / var)
    return np.array(out)


def power_spectrum(segments: Sequence[np.ndarray], dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Welch one-sided PSD (p.u.²/Hz) averaged over segments, weighted by their length."""
    total, weight, freq = None, 0, None
    for s in segments:
        if s.size < PSD_SEGMENT_TICKS:
            continue
        freq, p = scipy.signal.welch(s, fs=1.0 / dt_s, nperseg=PSD_SEGMENT_TICKS)
        total = p * s.size if total is None else total + p * s.size
        weight += s.size
    if total is None:
        raise ValueError(f"no segment has {PSD_SEGMENT_TICKS} ticks for the spectrum")
    return freq, total / weight


def band_powers(freq: np.ndarray, psd: np.ndarray) -> np.ndarray:
    """Power (p.u.²) in each period band of :data:`PSD_BANDS_S`."""
    df = freq[1] - freq[0]
    return np.array([psd[(freq >= 1.0 / long) & (freq < 1.0 / short)].sum() * df
                     for long, short in PSD_BANDS_S])


def normality_tests(x: np.ndarray, lilliefors_sample: int = 100_000,
                    seed: int = 0) -> dict[str, float]:
    """Jarque–Bera and Lilliefors p-values (the paper: both reject, p < 0.001).

    Lilliefors (statsmodels, normal with estimated mean and variance, p-value from the
    Dallal–Wilkinson approximation, which unlike the table is not floored at 0.001) runs
    on an evenly spaced subsample of at most ``lilliefors_sample`` values with a seeded
    random offset; Jarque–Bera uses every value.
    """
    from statsmodels.stats.diagnostic import lilliefors

    x = np.asarray(x, dtype=float)
    stride = max(1, x.size // lilliefors_sample)
    offset = int(np.random.default_rng(seed).integers(stride))
    _, p_lf = lilliefors(x[offset::stride], dist="norm", pvalmethod="approx")
    return {"jarque_bera_p": float(scipy.stats.jarque_bera(x).pvalue),
            "lilliefors_p": float(p_lf)}
