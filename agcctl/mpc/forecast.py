"""What the MPC knows of the future uncorrected ACE: exactly (hindsight) or a causal forecast.

Every forecast answers the controller's two questions at tick k:

- :meth:`observe` ``(k, w_k)``: the uncorrected ACE the loop measured at tick k
  (``P_ace − Pg − Pe``). The hindsight forecast checks it against its series (a forecast
  not aligned with the loop is an error); a causal one records it.
- :meth:`window` ``(k, N)``: ``w[k+1 … k+N]`` as the forecast has it.

A causal forecast reads nothing beyond tick k, so the MPC that uses it is a controller that
can be deployed (it runs in ``agcctl simulate``, the table and the CAN replay): the
persistence forecast holds the last measured value; the autoregressive forecast is a
least-squares AR(p) model of the ACE fitted on a training series and iterated over the
horizon.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from agcctl.errors import AgcctlError, DataError
from agcctl.series import finite_series

__all__ = ["ALIGNMENT_TOL_MW", "AR_ORDER", "ArForecast", "Forecast", "HindsightForecast",
           "PersistenceForecast"]

ALIGNMENT_TOL_MW = 1e-6
"""Largest |w[k] − (P_ace − Pg − Pe)| (MW, plus 1e-12 relative) accepted as the same tick."""

AR_ORDER = 8
"""Default order p of :class:`ArForecast` (2-s lags: the last 16 s of ACE)."""


@runtime_checkable
class Forecast(Protocol):
    """The future uncorrected ACE as a controller at tick k may know it."""

    causal: bool
    """Whether :meth:`window` at tick k depends on nothing after tick k."""

    def reset(self) -> None:
        """Forget what was observed (a new run starts at any tick)."""

    def observe(self, tick: int, w: float) -> None:
        """Take the uncorrected ACE ``w`` (MW) measured at ``tick``."""

    def window(self, tick: int, horizon: int) -> np.ndarray:
        """Return the forecast of ``w[tick+1 … tick+horizon]`` (MW)."""


class HindsightForecast:
    """The whole uncorrected-ACE series, read ahead of the tick that the loop is at.

    Tick k of the loop is ``w[k]``; a plan made at tick k reads ``w[k+1 … k+N]``.

    Args:
        w: Uncorrected ACE per tick (MW), one-dimensional and finite.

    Raises:
        DataError: If ``w`` is not one-dimensional or holds a NaN or infinity.
    """

    causal = False

    def __init__(self, w: np.ndarray) -> None:
        w = np.array(finite_series(w, "MPC forecast: uncorrected ACE"))
        w.setflags(write=False)
        self.w = w

    def __len__(self) -> int:
        return self.w.shape[0]

    def reset(self) -> None:
        """Nothing to forget: the series is the whole run."""

    def observe(self, tick: int, w: float) -> None:
        """Check that the loop's measured ``w`` at ``tick`` is the series' ``w[tick]``.

        Raises:
            AgcctlError: If ``tick`` is past the series, or the values differ by more than
                :data:`ALIGNMENT_TOL_MW`.
        """
        if not 0 <= tick < len(self):
            raise AgcctlError(f"mpc: tick {tick} is past the forecast's last tick "
                              f"{len(self) - 1}")
        expected = float(self.w[tick])
        if abs(w - expected) > ALIGNMENT_TOL_MW + 1e-12 * abs(expected):
            raise AgcctlError(
                f"mpc: observation does not match the forecast at tick {tick}: P_ace − Pg − "
                f"Pe = {w!r} MW but w[{tick}] = {expected!r} MW (is the forecast aligned "
                "with the loop, and does the observation carry pg and pe?)")

    def window(self, tick: int, horizon: int) -> np.ndarray:
        """Return ``w[tick+1 … tick+horizon]``.

        Raises:
            DataError: If the series ends before ``tick + horizon``.
        """
        if tick < 0 or tick + horizon >= len(self):
            raise DataError(
                f"MPC forecast: a {horizon}-tick horizon at tick {tick} needs ACE up to tick "
                f"{tick + horizon}, but the series has ticks 0 … {len(self) - 1}")
        return self.w[tick + 1: tick + 1 + horizon]

    def at(self, tick: int) -> float:
        """Return ``w[tick]``."""
        return float(self.w[tick])


class _CausalForecast:
    """What the causal forecasts share: the measured values, checked and in tick order."""

    causal = True

    def __init__(self, lags: int) -> None:
        self._history = np.zeros(lags)  # the last ``lags`` measured values, newest last
        self._next = 0  # the tick the next observation must be for; 0: any

    def reset(self) -> None:
        """Forget the measured values: the next observation may be for any tick."""
        self._history[:] = 0.0
        self._next = 0

    def observe(self, tick: int, w: float) -> None:
        """Record the ACE measured at ``tick``; ticks come in order from any start.

        Raises:
            AgcctlError: If ``w`` is not finite, or ``tick`` repeats or skips one.
        """
        if not np.isfinite(w):
            raise AgcctlError(f"mpc forecast: measured ACE at tick {tick} is {w!r}")
        if self._next and tick != self._next:
            raise AgcctlError(f"mpc forecast: tick {tick} observed after tick "
                              f"{self._next - 1}; expected tick {self._next}")
        if not self._next:
            self._history[:] = w  # before any measurement the past is taken to be this one
        self._history = np.roll(self._history, -1)
        self._history[-1] = w
        self._next = tick + 1

    def _check_window(self, tick: int) -> None:
        if tick != self._next - 1:
            raise AgcctlError(f"mpc forecast: a window at tick {tick} needs the measurement "
                              f"of tick {tick} first (last measured: {self._next - 1})")


class PersistenceForecast(_CausalForecast):
    """Tomorrow's ACE is today's: every tick of the horizon is the last measured value."""

    def __init__(self) -> None:
        super().__init__(1)

    def window(self, tick: int, horizon: int) -> np.ndarray:
        """Return ``horizon`` copies of ``w[tick]``.

        Raises:
            AgcctlError: If ``tick`` was not the last one observed.
        """
        self._check_window(tick)
        return np.full(horizon, self._history[-1])


class ArForecast(_CausalForecast):
    """An AR(p) model of the ACE about its mean, iterated over the horizon.

    ``w[k+1] − μ = Σ_i a_i (w[k+1−i] − μ)``; the j-step prediction is the model applied to
    its own predictions, computed at once as ``μ + G (history − μ)`` with ``G`` the first
    rows of the powers of the model's companion matrix.

    Args:
        coefficients: ``a_1 … a_p`` (a_1 multiplies the newest value).
        mean: μ (MW).
    """

    def __init__(self, coefficients: Sequence[float], mean: float) -> None:
        a = np.asarray(coefficients, dtype=float)
        if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)) or not np.isfinite(mean):
            raise AgcctlError("mpc forecast: AR coefficients must be one or more finite "
                              "numbers and the mean finite")
        super().__init__(a.size)
        self.coefficients = a
        self.mean = float(mean)
        self._gains: dict[int, np.ndarray] = {}

    @classmethod
    def fit(cls, w: np.ndarray, order: int = AR_ORDER) -> ArForecast:
        """Fit the AR(``order``) model to a training series by least squares.

        Args:
            w: Uncorrected ACE of the training split (MW), per tick.
            order: p, the number of lags.

        Raises:
            DataError: If the series is not finite or too short for the order.
        """
        w = finite_series(w, "mpc forecast: training ACE")
        if order < 1 or w.size < 10 * order:
            raise DataError(f"mpc forecast: an AR({order}) fit needs at least {10 * order} "
                            f"ticks of training ACE, got {w.size}")
        mean = float(w.mean())
        x = w - mean
        lags = np.column_stack([x[order - i - 1: x.size - i - 1] for i in range(order)])
        coefficients, *_ = np.linalg.lstsq(lags, x[order:], rcond=None)
        return cls(coefficients, mean)

    def _gain(self, horizon: int) -> np.ndarray:
        """``G`` of shape (horizon, p): prediction j from the history, oldest value first."""
        if horizon not in self._gains:
            p = self.coefficients.size
            companion = np.zeros((p, p))
            companion[0] = self.coefficients  # state: newest first
            companion[1:, :-1] = np.eye(p - 1)
            rows, power = [], np.eye(p)
            for _ in range(horizon):
                power = companion @ power
                rows.append(power[0, ::-1])  # on the history stored oldest first
            self._gains[horizon] = np.array(rows)
        return self._gains[horizon]

    def window(self, tick: int, horizon: int) -> np.ndarray:
        """Return the model's predictions of ``w[tick+1 … tick+horizon]``.

        Raises:
            AgcctlError: If ``tick`` was not the last one observed.
        """
        self._check_window(tick)
        return self.mean + self._gain(horizon) @ (self._history - self.mean)
