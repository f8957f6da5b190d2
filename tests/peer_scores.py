"""Independent ports of two public PJM performance scorers, for comparing rules.

Each function restates, in Python and in its own words, what one public scorer computes;
nothing here is used by agcctl itself. ``tests/test_pjm_score_peers.py`` scores small cases
with agcctl and with both ports, and checks that they agree except where docs/metrics.md
("Rules and where the scorers differ") says they differ.

- :func:`gmlc_hour` / :func:`gmlc_record`: ``RegService.perf_score`` and the hour loop of
  ``RegService.request_loop`` in GMLC-1-4-2/battery_interface,
  ``src/services/reg_service/reg_service.py`` (github.com/GMLC-1-4-2/battery_interface).
- :func:`umich_score`: ``pjmScoringPassFailv5.m`` (University of Michigan, 2023, co-simulation
  testbed for compressor-based loads providing grid balancing services), with its default
  ``propagationDelayFlag = true`` and ``STD_THRESHOLD = 0``; MATLAB's ``max``/``min``
  ignore NaN, and ``mean`` does not, which the port keeps.

Inputs are the 10-s samples of the signal and of the response, already normalized and
aligned the way agcctl aligns them (signal s[k] = RegD[k] / C_d, response r[k] = Pe[k+1]
/ C_d), so that only the scoring rules differ.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

GMLC_WINDOW = 30
"""Samples per 5-minute window (10-s samples) in both scorers."""


class PeerScore(NamedTuple):
    """Composite and parts of one peer's score."""

    score: float
    accuracy: float
    delay: float
    precision: float


def _gmlc_slope(x: np.ndarray) -> float:
    """Least-squares slope of ``x`` against 0, 1, … (GMLC: ``np.polyfit(…, 1)[0]``)."""
    return float(np.polyfit(np.arange(float(x.size)), x, 1)[0])


def gmlc_hour(s10: np.ndarray, r10: np.ndarray) -> PeerScore:
    """GMLC's score of one hour: 12 windows of 30 samples, shifts of 0 … 30 samples.

    Args:
        s10: Signal, 10-s samples; at least 390 (the first 360 are scored).
        r10: Response, 10-s samples; at least 390 (a window's shifts reach 30 past it).

    Returns:
        The hour's composite, accuracy ("correlation"), delay and precision scores.
    """
    accuracy, delay, precision = [], [], []
    for i in range(12):
        x = s10[GMLC_WINDOW * i:GMLC_WINDOW * (i + 1)]
        y = r10[GMLC_WINDOW * i:GMLC_WINDOW * (i + 1)]
        if np.std(x) < 0.01:
            # low variance: slopes of the unshifted windows, shift index 0 (delay 1)
            accuracy.append(max(0.0, 1.0 - abs(_gmlc_slope(x) - _gmlc_slope(y))))
            index = 0
        else:
            corr = []
            for j in range(GMLC_WINDOW + 1):
                shifted = r10[GMLC_WINDOW * i + j:GMLC_WINDOW * (i + 1) + j]
                corr.append(0.0 if np.std(shifted) < 1e-5
                            else float(np.corrcoef(x, shifted)[0, 1]))
            # all-zero correlations: the last shift (delay 0); else the first maximum
            index = GMLC_WINDOW if sum(corr) == 0 else int(np.argmax(corr))
            accuracy.append(corr[index])  # not clipped: may be negative
        delay.append(abs((10 * index - 300) / 300))
        with np.errstate(divide="ignore", invalid="ignore"):
            error = np.abs(y - x) / np.abs(x).mean()
        # Python's max(0, nan) is 0: an idle window's precision is 0
        precision.append(max(0.0, 1.0 - float(error.sum()) / GMLC_WINDOW))
    a, d, p = float(np.mean(accuracy)), float(np.mean(delay)), float(np.mean(precision))
    return PeerScore((a + d + p) / 3.0, a, d, p)


def gmlc_record(s2: np.ndarray, r2: np.ndarray, dt_s: float = 2.0) -> list[PeerScore]:
    """GMLC's hour loop over a record of 2-s samples starting at time 0.

    An hour starting at ``t`` is scored only while ``t < end − 65 min`` (``end`` the last
    sample's time), on the samples with ``t ≤ time ≤ t + 65 min``, every fifth of them.

    Returns:
        One score per scored hour (none for a record of 65 minutes or less).
    """
    times = np.arange(s2.size) * dt_s
    end = float(times[-1]) if s2.size else 0.0
    hours, start = [], 0.0
    while start < end - 65 * 60:
        inside = (start <= times) & (times <= start + 65 * 60)
        hours.append(gmlc_hour(s2[inside][::5], r2[inside][::5]))
        start += 3600.0
    return hours


def _matlab_nanmax_index(values: np.ndarray) -> int:
    """Index of MATLAB's ``[~, i] = max(v)``: NaN ignored, first maximum; 0 if all NaN."""
    if np.all(np.isnan(values)):
        return 0
    return int(np.nanargmax(values))


def _umich_correlation(ref: np.ndarray, resp: np.ndarray) -> float:
    """The scorer's correlation of two equal-length windows, with its special cases.

    ``corrcoef`` written out (its off-diagonal element); NaN for a constant response.
    """
    if np.all(ref == resp):
        return 1.0
    if np.all(np.diff(ref) == 0):
        return 0.0
    a = ref - ref.mean()
    b = resp - resp.mean()
    with np.errstate(divide="ignore", invalid="ignore"):
        return float((a @ b) / np.sqrt((a @ a) * (b @ b)))


def _matlab_clip(values: np.ndarray) -> np.ndarray:
    """``max(min(v, 1), 0)`` in MATLAB, where ``min(NaN, 1)`` is 1."""
    return np.where(np.isnan(values), 1.0, np.clip(values, 0.0, 1.0))


def umich_score(s10: np.ndarray, r10: np.ndarray) -> PeerScore:
    """The University of Michigan scorer on 10-s samples (one hour: 361 samples).

    A window of 31 samples starts at every sample from the second on; 30 shifts (0 … 290 s)
    with delay score ``|(k − 30) / 30|`` for k = 1 … 30 (the propagation flag: 29/30 at no
    shift); precision per sample ``1 − |r[t+1] − s[t]| / mean(s)`` (the signed mean of the
    whole record's signal); near the end the windows shrink.

    Returns:
        ``score`` is the scorer's ``pjmScore`` (mean of the unclipped per-sample scores),
        the parts its clipped means.
    """
    n = s10.size
    window = GMLC_WINDOW
    average = float(np.mean(s10))
    acc, dly, prec, inst = (np.zeros(n) for _ in range(4))
    full_delay = np.abs((np.arange(1, window + 1) - window) / window)
    for t in range(1, n):
        ref = s10[t:t + window + 1] if t + window + 1 <= n else s10[t:]
        if t + 2 * window <= n:  # every shift has its whole window: all 30 at once
            corr = _umich_correlations(ref, sliding_window_view(r10[t:t + 2 * window],
                                                                window + 1))
            delay = full_delay
        else:
            corr, delay = _umich_tail(ref, r10, t, window)
        best = _matlab_nanmax_index(corr + delay)
        acc[t], dly[t] = corr[best], delay[best]
        later = t + 1 if t + 2 < n else t
        with np.errstate(divide="ignore", invalid="ignore"):
            prec[t] = 1.0 - abs((r10[later] - s10[t]) / average)
        inst[t] = (acc[t] + dly[t] + prec[t]) / 3.0
    return PeerScore(float(np.mean(inst[1:])), float(np.mean(_matlab_clip(acc[1:]))),
                     float(np.mean(_matlab_clip(dly[1:]))),
                     float(np.mean(_matlab_clip(prec[1:]))))


def _umich_correlations(ref: np.ndarray, resp: np.ndarray) -> np.ndarray:
    """:func:`_umich_correlation` of ``ref`` with each row of ``resp``."""
    if np.all(np.diff(ref) == 0):
        out = np.zeros(resp.shape[0])
    else:
        a = ref - ref.mean()
        b = resp - resp.mean(axis=1, keepdims=True)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = (b @ a) / np.sqrt((a @ a) * np.einsum("ij,ij->i", b, b))
    out[np.all(resp == ref, axis=1)] = 1.0
    return out


def _umich_tail(ref: np.ndarray, r10: np.ndarray, t: int,
                window: int) -> tuple[np.ndarray, np.ndarray]:
    """Correlations and delay scores where the shifted windows run past the record."""
    n = r10.size
    corr = np.zeros(window)
    delay = np.zeros(window)
    for k in range(1, window + 1):
        first = t + k - 1
        if t + window + k <= n:
            resp = r10[first:first + window + 1]
        elif first < n:
            resp = r10[first:]
            ref = ref[:resp.size]
        else:
            continue  # correlation and delay 0
        corr[k - 1] = _umich_correlation(ref, resp)
        delay[k - 1] = abs((k - window) / window)
    return corr, delay
