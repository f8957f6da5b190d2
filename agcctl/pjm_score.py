"""PJM regulation performance score of the BES following RegD.

Each rule below, its source (Manual 12's wording as public scoring code quotes it, public
code, or agcctl's own choice) and how it differs from GMLC's ``perf_score`` and the
University of Michigan scorer are tabled in docs/metrics.md ("Rules and where the scorers
differ"), each difference shown by a case in ``tests/test_pjm_score_peers.py``.

The score compares the normalized RegD signal ``s = regd / C_d`` with the normalized
BES response ``r[k] = pe[k + 1] / C_d`` (``pe[k + 1]`` is the response to ``regd[k]``,
so the last tick, which has no response yet, is dropped). Both are sampled every
``sample_s`` (10 s) and cut into consecutive, non-overlapping windows of ``window_s``
(5 min) of the signal. In each window, for every shift ``δ = 0, sample_s, …,
max_shift_s`` of the response behind the signal:

- correlation ``ρ(δ)`` = Pearson correlation of the signal window with the response
  window that starts ``δ`` later; in a window whose signal has a standard deviation
  below ``low_std_threshold``, ``ρ(δ) = 1 − |slope(s) − slope(r shifted by δ)|`` instead,
  the slopes by linear regression on the sample index (Manual 12);
- correlation score ``A(δ) = clip(ρ(δ), 0, 1)``, delay score
  ``D(δ) = |(δ − window_s) / window_s|`` (1 for no delay, 0 for a whole window);
- the window's shift ``δ*`` is the one with the highest coincident correlation and delay
  score, ``argmax_δ (A(δ) + D(δ))`` (the smallest on ties), as the Manual has it; the
  window's accuracy is ``A(δ*)`` and its delay ``D(δ*)``. (``shift_rule=
  "max_correlation"`` takes ``argmax_δ ρ(δ)`` instead: the reading of some public code.)
- precision = ``1 − mean|r − s| / mean|s|`` on the *unshifted* response (as in the
  Manual: the error is taken at the same instant), clipped to [0, 1];
- window score = mean of the three; the overall figures are means over windows.

Degenerate windows (documented choices, not in the Manual):

- A window is *constant* when its peak-to-peak range is at most ``CONSTANT_TOL``
  (normalized units). A varying signal window against a constant response window has
  correlation 0. (A constant signal window has standard deviation 0 and is scored by
  the slope rule; only with ``low_std_threshold = 0`` are two constant windows given
  correlation 1 at one level, 0 at different levels.)
- If ``mean|s|`` over a window is at most ``CONSTANT_TOL``, precision is 1 when
  ``mean|r − s|`` is also at most ``CONSTANT_TOL`` and 0 otherwise.
- A window whose shifted response would run past the end of the record is dropped. A
  record too short for any window yields NaN scores and empty per-window arrays.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from agcctl.series import finite_series
from agcctl.timebase import STEP_S

__all__ = ["CONSTANT_TOL", "LOW_STD_THRESHOLD", "PerformanceScore", "SHIFT_RULES",
           "performance_score"]

CONSTANT_TOL = 1e-9
"""Tolerance (normalized units, fraction of C_d) under which a window is 'constant'."""

LOW_STD_THRESHOLD = 0.01
"""Signal standard deviation (fraction of C_d) under which the slope rule scores a window.

Manual 12 names the rule but not the threshold; 0.01 is the value GMLC-1-4-2's
battery_interface uses (there on its own signal units, here on the normalized signal).
"""

SHIFT_RULES = ("coincident", "max_correlation")
"""How a window's shift is chosen: the Manual's ``argmax (A + D)``, or ``argmax ρ``."""


@dataclass(frozen=True)
class PerformanceScore:
    """PJM performance score and its parts, overall and per 5-minute window.

    Attributes:
        accuracy: Mean over windows of the accuracy (max correlation) score, in [0, 1].
        delay: Mean over windows of the delay score, in [0, 1].
        precision: Mean over windows of the precision score, in [0, 1].
        score: Mean of accuracy, delay and precision (= mean of the window scores).
        window_start_tick: Tick index (at ``dt_s``) where each signal window starts.
        window_accuracy: Accuracy score of each window.
        window_delay: Delay score of each window.
        window_precision: Precision score of each window.
        window_score: Mean of the three scores of each window.
        window_shift_s: Shift ``δ*`` (s) chosen in each window.
        window_slope_rule: Whether each window was scored by the slope rule (its signal's
            standard deviation below the threshold).

    """

    accuracy: float
    delay: float
    precision: float
    score: float
    window_start_tick: np.ndarray
    window_accuracy: np.ndarray
    window_delay: np.ndarray
    window_precision: np.ndarray
    window_score: np.ndarray
    window_shift_s: np.ndarray
    window_slope_rule: np.ndarray

    @property
    def n_windows(self) -> int:
        """Number of scored windows."""
        return int(self.window_score.size)


def performance_score(
    regd: np.ndarray,
    pe: np.ndarray,
    power_mw: float,
    *,
    dt_s: float = STEP_S,
    sample_s: float = 10.0,
    window_s: float = 300.0,
    max_shift_s: float = 300.0,
    low_std_threshold: float = LOW_STD_THRESHOLD,
    shift_rule: Literal["coincident", "max_correlation"] = "coincident",
) -> PerformanceScore:
    """Score how well the BES response ``pe`` follows the RegD command ``regd``.

    Args:
        regd: RegD command per tick (MW).
        pe: BES response measured at the start of each tick (MW); ``pe[k + 1]`` is the
            response to ``regd[k]``. Same length as ``regd``.
        power_mw: BES power rating ``C_d`` (MW) used to normalize both signals.
        dt_s: Tick length (s).
        sample_s: Scoring sample interval (s); a whole multiple of ``dt_s``.
        window_s: Window length (s); a whole multiple of ``sample_s``.
        max_shift_s: Largest response shift tried (s); a whole multiple of
            ``sample_s``.
        low_std_threshold: A signal window whose standard deviation (fraction of C_d)
            is below this is scored by the slope rule; 0 turns the rule off.
        shift_rule: ``"coincident"`` (the Manual: the shift maximizing correlation
            score plus delay score) or ``"max_correlation"`` (the shift maximizing ρ).

    Returns:
        The overall and per-window scores (see the module docstring for definitions).

    Raises:
        ValueError: If the inputs have different lengths, are not finite, or the
            rating or timing arguments are not positive and commensurate, or the
            threshold or shift rule is not valid.

    """
    decimation, window, n_shifts = _sampling_plan(dt_s, sample_s, window_s, max_shift_s)
    if not (np.isfinite(low_std_threshold) and low_std_threshold >= 0):
        raise ValueError(f"low_std_threshold = {low_std_threshold!r}: expected a number >= 0")
    if shift_rule not in SHIFT_RULES:
        raise ValueError(f"shift_rule = {shift_rule!r}: expected one of {SHIFT_RULES}")
    signal, response = _normalized_pair(regd, pe, power_mw)
    s = signal[::decimation]
    r = response[::decimation]
    n_windows = _count_windows(s.size, window, n_shifts)
    if n_windows == 0:
        return _empty_score()
    s_win = s[: n_windows * window].reshape(n_windows, window)
    r_shifted = _shifted_response_windows(r, n_windows, window, n_shifts)
    corr = _window_correlations(s_win, r_shifted)
    slope_rule = s_win.std(axis=1) < low_std_threshold
    if slope_rule.any():
        corr[slope_rule] = _slope_scores(s_win[slope_rule], r_shifted[slope_rule])
    accuracy_by_shift = np.clip(corr, 0.0, 1.0)
    shift_s = np.arange(n_shifts) * sample_s
    delay_by_shift = np.abs((shift_s - window_s) / window_s)
    if shift_rule == "coincident":
        best = np.argmax(accuracy_by_shift + delay_by_shift, axis=1)
    else:
        best = np.argmax(corr, axis=1)
    rows = np.arange(n_windows)
    accuracy = accuracy_by_shift[rows, best]
    delay = delay_by_shift[best]
    precision = _window_precision(s_win, r_shifted[:, 0, :])
    per_window = (accuracy + delay + precision) / 3.0
    return PerformanceScore(
        accuracy=float(accuracy.mean()),
        delay=float(delay.mean()),
        precision=float(precision.mean()),
        score=float(per_window.mean()),
        window_start_tick=np.arange(n_windows) * window * decimation,
        window_accuracy=accuracy,
        window_delay=delay,
        window_precision=precision,
        window_score=per_window,
        window_shift_s=shift_s[best],
        window_slope_rule=slope_rule,
    )


def _whole_ratio(numerator: float, denominator: float, what: str) -> int:
    """Return ``numerator / denominator`` as an int, or raise if it is not whole."""
    ratio = numerator / denominator
    count = round(ratio)
    if count < 1 or abs(ratio - count) > 1e-9 * max(1.0, ratio):
        raise ValueError(f"{what}: expected a positive whole multiple, got ratio {ratio:g}")
    return count


def _sampling_plan(
    dt_s: float, sample_s: float, window_s: float, max_shift_s: float
) -> tuple[int, int, int]:
    """Return (ticks per sample, samples per window, number of shifts incl. zero)."""
    for name, value in (("dt_s", dt_s), ("sample_s", sample_s), ("window_s", window_s)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} = {value!r}: expected a positive number")
    if not (np.isfinite(max_shift_s) and max_shift_s >= 0):
        raise ValueError(f"max_shift_s = {max_shift_s!r}: expected a non-negative number")
    decimation = _whole_ratio(sample_s, dt_s, "sample_s / dt_s")
    window = _whole_ratio(window_s, sample_s, "window_s / sample_s")
    if window < 2:
        raise ValueError("window_s / sample_s: a window needs at least 2 samples")
    n_shifts = (
        1 if max_shift_s == 0 else _whole_ratio(max_shift_s, sample_s, "max_shift_s / sample_s") + 1
    )
    return decimation, window, n_shifts


def _normalized_pair(
    regd: np.ndarray, pe: np.ndarray, power_mw: float
) -> tuple[np.ndarray, np.ndarray]:
    """Return the signal ``regd[:-1]/C_d`` and the aligned response ``pe[1:]/C_d``."""
    if not (np.isfinite(power_mw) and power_mw > 0):
        raise ValueError(f"power_mw = {power_mw!r}: expected a positive number")
    regd = finite_series(regd, "regd")
    pe = finite_series(pe, "pe")
    if regd.shape != pe.shape:
        raise ValueError(f"regd and pe differ in length: {regd.size} != {pe.size}")
    return regd[:-1] / power_mw, pe[1:] / power_mw


def _count_windows(n_samples: int, window: int, n_shifts: int) -> int:
    """Count the signal windows whose response, shifted up to the maximum, fits."""
    usable = n_samples - (n_shifts - 1)
    return max(usable // window, 0)


def _shifted_response_windows(
    r: np.ndarray, n_windows: int, window: int, n_shifts: int
) -> np.ndarray:
    """Return a read-only view ``out[i, j, m] = r[i·window + j + m]``."""
    rows = sliding_window_view(r, window)  # rows[t, m] = r[t + m]
    stacked = sliding_window_view(rows, n_shifts, axis=0)  # [t, m, j] = r[t + j + m]
    return stacked[: (n_windows - 1) * window + 1 : window].transpose(0, 2, 1)


def _is_constant(x: np.ndarray) -> np.ndarray:
    """Flag where the last axis of ``x`` has a range of at most ``CONSTANT_TOL``."""
    return np.ptp(x, axis=-1) <= CONSTANT_TOL


def _window_correlations(s_win: np.ndarray, r_shifted: np.ndarray) -> np.ndarray:
    """Pearson correlation of each signal window with each shifted response window.

    Args:
        s_win: Signal windows, shape (windows, samples).
        r_shifted: Response windows, shape (windows, shifts, samples).

    Returns:
        Correlations, shape (windows, shifts), with the degenerate cases of the module
        docstring applied.

    """
    s_c = s_win - s_win.mean(axis=1, keepdims=True)
    r_mean = r_shifted.mean(axis=2)
    r_c = r_shifted - r_mean[:, :, None]
    cov = np.einsum("im,ijm->ij", s_c, r_c)
    var_s = np.einsum("im,im->i", s_c, s_c)
    var_r = np.einsum("ijm,ijm->ij", r_c, r_c)
    s_const = _is_constant(s_win)[:, None]
    r_const = _is_constant(r_shifted)
    regular = ~(s_const | r_const)
    denom = np.sqrt(var_s[:, None] * var_r)
    corr = np.divide(cov, denom, out=np.zeros_like(cov), where=regular & (denom > 0))
    same_level = np.abs(s_win.mean(axis=1)[:, None] - r_mean) <= CONSTANT_TOL
    corr[s_const & r_const & same_level] = 1.0
    return np.clip(corr, -1.0, 1.0)


def _slope_scores(s_win: np.ndarray, r_shifted: np.ndarray) -> np.ndarray:
    """``1 − |slope(s) − slope(r)|`` per window and shift (slopes per sample, least squares).

    Args:
        s_win: Signal windows, shape (windows, samples).
        r_shifted: Response windows, shape (windows, shifts, samples).

    Returns:
        Scores, shape (windows, shifts); not clipped.
    """
    t = np.arange(s_win.shape[-1], dtype=float)
    t -= t.mean()
    tt = float(t @ t)
    slope_s = (s_win @ t) / tt
    slope_r = (r_shifted @ t) / tt
    return 1.0 - np.abs(slope_s[:, None] - slope_r)


def _window_precision(s_win: np.ndarray, r_win: np.ndarray) -> np.ndarray:
    """Precision ``1 − mean|r − s| / mean|s|`` per window, clipped to [0, 1]."""
    error = np.abs(r_win - s_win).mean(axis=1)
    scale = np.abs(s_win).mean(axis=1)
    flat = scale <= CONSTANT_TOL
    ratio = np.divide(error, scale, out=np.zeros_like(error), where=~flat)
    precision = np.clip(1.0 - ratio, 0.0, 1.0)
    precision[flat] = np.where(error[flat] <= CONSTANT_TOL, 1.0, 0.0)
    return precision


def _empty_score() -> PerformanceScore:
    """Score of a record too short for a single window: NaN means, empty arrays."""
    empty = np.empty(0)
    return PerformanceScore(
        accuracy=float("nan"),
        delay=float("nan"),
        precision=float("nan"),
        score=float("nan"),
        window_start_tick=np.empty(0, dtype=int),
        window_accuracy=empty,
        window_delay=empty,
        window_precision=empty,
        window_score=empty,
        window_shift_s=empty,
        window_slope_rule=np.empty(0, dtype=bool),
    )
