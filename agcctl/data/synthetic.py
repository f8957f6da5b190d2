"""Seeded synthetic uncorrected ACE: a heavy-tailed surrogate for PJM's 2 s ACE.

The uncorrected ACE ``w[k]`` (MW, one value per tick ``k·Δ``, ``t = 0`` at midnight) is
the sum of four independent parts (see ``docs/synthetic-data.md``):

- **slow**: a stationary Ornstein–Uhlenbeck process sampled exactly at Δ, i.e. an AR(1)
  ``x[k+1] = a·x[k] + σ·√(1−a²)·ε[k]`` with ``a = exp(−Δ/τ)`` and Gaussian ``ε``;
- **fast**: the same AR(1) with a short time constant and Student-t innovations
  (scaled to unit variance), the heavy-tailed "noise" that RegD is meant to absorb,
  multiplied by a slowly varying volatility ``exp(s·z − s²)`` (``z`` a unit OU process),
  so that calm and busy hours alternate as in PJM's hourly RegD mileage;
- **events**: sustained imbalances (e.g. a lost unit, a schedule error) arriving as a
  Poisson process, each a trapezoid of random sign, plateau amplitude, total duration
  and linear ramps in and out — these are what drain (or fill) the storage;
- **daily**: an optional cosine of period 24 h.

Each part draws from its own child stream of ``numpy.random.SeedSequence(seed)`` fed to
PCG64, so the output is bit-for-bit reproducible and changing one part's parameters does
not change the random numbers of the others. The parameters are read from
``data/synthetic-<era>.toml`` (:func:`load_synthetic_params`, :mod:`agcctl.data.eras`); the
dataclass defaults are the default era's numbers (a test keeps them equal).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy.signal import lfilter

from agcctl.config import Range, config_field, field_value
from agcctl.data.cache import cache_key, cached_frame
from agcctl.data.eras import DEFAULT_ERA, ERAS
from agcctl.errors import ConfigError
from agcctl.timebase import SECONDS_PER_DAY, SECONDS_PER_HOUR, day_ticks

__all__ = ["DEFAULT_SEED", "DEFAULT_START", "DEFAULT_TOML", "Events",
           "SyntheticAceParams", "default_dataset", "draw_events", "elementwise", "event_shape",
           "generate_ace", "load_synthetic_params", "nominal_std_mw", "render_events"]

DEFAULT_TOML = ERAS[DEFAULT_ERA].params_path
"""The default era's surrogate, ``data/synthetic-2020.toml`` (:mod:`agcctl.data.eras`)."""

DEFAULT_SEED = 20260101
"""Seed of :func:`default_dataset` when none is given."""

DEFAULT_START = pd.Timestamp("2026-01-01 00:00:00")
"""Timestamp of the first tick of :func:`default_dataset` (t = 0, midnight)."""

_POSITIVE = Range(0.0, math.inf, low_open=True, text="a positive number")
_NON_NEGATIVE = Range(0.0, math.inf, text="a number >= 0")
_DOF = Range(2.0, math.inf, low_open=True,
             text="a number > 2 (the innovations need a finite variance)")


def _hour(value: float) -> bool:
    return 0 <= value < 24


def _param(default: float, key: str, unit: str, check: Any, expected: str = "") -> Any:
    """Declare a parameter: a config field with its key (``section.name``) in the file.

    The field is made by :func:`agcctl.config.config_field`, the config's own machinery.
    """
    declared = config_field(default, unit, key, check, expected)
    return field(default=default, metadata={**declared.metadata, "toml": key})


@dataclass(frozen=True)
class SyntheticAceParams:
    """Parameters of the synthetic uncorrected-ACE model (defaults: ``data/synthetic-2020.toml``).

    Attributes:
        dt_s: Tick length Δ (s). TOML ``sampling.dt_s``.
        slow_tau_s: Time constant of the slow OU component (s). TOML ``slow.tau_s``.
        slow_std_mw: Stationary standard deviation of the slow component (MW).
            TOML ``slow.std_mw``.
        fast_tau_s: Time constant of the fast AR(1) component (s). TOML ``fast.tau_s``.
        fast_std_mw: Stationary standard deviation of the fast component (MW).
            TOML ``fast.std_mw``.
        fast_dof: Degrees of freedom of the Student-t innovations of the fast
            component (-, > 2). TOML ``fast.dof``.
        fast_volatility_std: Standard deviation s of the fast component's log-volatility
            (-, 0 = constant volatility). TOML ``fast.volatility_std``.
        fast_volatility_tau_s: Time constant of the log-volatility OU process (s).
            TOML ``fast.volatility_tau_s``.
        event_rate_per_day: Mean number of sustained events per day (1/day).
            TOML ``events.rate_per_day``.
        event_duration_min_s: Shortest total event duration, ramps included (s).
            TOML ``events.duration_min_s``.
        event_duration_max_s: Longest total event duration, ramps included (s).
            TOML ``events.duration_max_s``.
        event_amplitude_min_mw: Smallest plateau amplitude of an event (MW).
            TOML ``events.amplitude_min_mw``.
        event_amplitude_max_mw: Largest plateau amplitude of an event (MW).
            TOML ``events.amplitude_max_mw``.
        event_ramp_s: Duration of the ramp in and of the ramp out (s).
            TOML ``events.ramp_s``.
        daily_amplitude_mw: Amplitude of the 24 h cosine (MW, 0 = off).
            TOML ``daily.amplitude_mw``.
        daily_peak_hour: Hour of day (h, 0 = midnight) of the cosine's maximum.
            TOML ``daily.peak_hour``.

    """

    dt_s: float = _param(2.0, "sampling.dt_s", "s", _POSITIVE)
    slow_tau_s: float = _param(406.7, "slow.tau_s", "s", _POSITIVE)
    slow_std_mw: float = _param(264.0, "slow.std_mw", "MW", _NON_NEGATIVE)
    fast_tau_s: float = _param(33.02, "fast.tau_s", "s", _POSITIVE)
    fast_std_mw: float = _param(357.3, "fast.std_mw", "MW", _NON_NEGATIVE)
    fast_dof: float = _param(4.164, "fast.dof", "", _DOF)
    fast_volatility_std: float = _param(0.2486, "fast.volatility_std", "", _NON_NEGATIVE)
    fast_volatility_tau_s: float = _param(3600.0, "fast.volatility_tau_s", "s", _POSITIVE)
    event_rate_per_day: float = _param(5.127, "events.rate_per_day", "1/day", _NON_NEGATIVE)
    event_duration_min_s: float = _param(600.0, "events.duration_min_s", "s", _POSITIVE)
    event_duration_max_s: float = _param(3600.0, "events.duration_max_s", "s", _POSITIVE)
    event_amplitude_min_mw: float = _param(200.0, "events.amplitude_min_mw", "MW",
                                           _NON_NEGATIVE)
    event_amplitude_max_mw: float = _param(307.4, "events.amplitude_max_mw", "MW",
                                           _NON_NEGATIVE)
    event_ramp_s: float = _param(300.0, "events.ramp_s", "s", _NON_NEGATIVE)
    daily_amplitude_mw: float = _param(25.0, "daily.amplitude_mw", "MW", _NON_NEGATIVE)
    daily_peak_hour: float = _param(18.0, "daily.peak_hour", "h", _hour, "a number in [0, 24)")

    def __post_init__(self) -> None:
        """Check every field's range and the relations between fields."""
        for f in dataclasses.fields(self):
            field_value(f.metadata["toml"], getattr(self, f.name), f)
        for low, high in _ORDERED_PAIRS:
            if getattr(self, low) > getattr(self, high):
                raise ConfigError(
                    f"{_toml_key(low)} = {getattr(self, low):g}: expected at most "
                    f"{_toml_key(high)} = {getattr(self, high):g}"
                )
        if self.event_duration_min_s < 2 * self.event_ramp_s:
            raise ConfigError(
                f"events.duration_min_s = {self.event_duration_min_s:g}: expected at "
                f"least 2 × events.ramp_s = {2 * self.event_ramp_s:g}"
            )


_ORDERED_PAIRS = (
    ("event_duration_min_s", "event_duration_max_s"),
    ("event_amplitude_min_mw", "event_amplitude_max_mw"),
)
"""Field pairs (low, high) that must satisfy low <= high."""


def _toml_key(field_name: str) -> str:
    """TOML key (``section.name``) of a :class:`SyntheticAceParams` field."""
    return _FIELDS_BY_NAME[field_name].metadata["toml"]


_FIELDS_BY_NAME = {f.name: f for f in dataclasses.fields(SyntheticAceParams)}
_FIELDS_BY_KEY = {f.metadata["toml"]: f for f in dataclasses.fields(SyntheticAceParams)}


def load_synthetic_params(path: str | Path | None = None) -> SyntheticAceParams:
    """Read and validate synthetic-ACE parameters from a TOML file.

    Keys left out of the file keep their dataclass defaults.

    Args:
        path: TOML file; default :data:`DEFAULT_TOML`, the default era's surrogate.

    Returns:
        The validated parameters.

    Raises:
        ConfigError: If the file cannot be read or parsed, has an unknown section or
            key, or a value of the wrong type or out of range; the message names the
            file, the key, the value and what was expected.

    """
    path = DEFAULT_TOML if path is None else Path(path)
    document = _read_toml(path)
    values: dict[str, float] = {}
    for section, table in document.items():
        if not isinstance(table, dict):
            raise ConfigError(f"{path}: {section} = {table!r}: expected a [{section}] table")
        for name, value in table.items():
            key = f"{section}.{name}"
            if key not in _FIELDS_BY_KEY:
                raise ConfigError(f"{path}: {key}: unknown key (known: {_known_keys()})")
            declared = _FIELDS_BY_KEY[key]
            values[declared.name] = field_value(f"{path}: {key}", value, declared)
    try:
        return SyntheticAceParams(**values)
    except ValueError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def _read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file, turning I/O and syntax errors into ConfigError."""
    try:
        with path.open("rb") as handle:
            return tomllib.load(handle)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    except UnicodeDecodeError as exc:  # a binary file: tomllib decodes it as UTF-8 text
        raise ConfigError(f"{path}: not a TOML file (byte {exc.start} is not UTF-8 text)"
                          ) from None


def _known_keys() -> str:
    """Comma-separated list of the accepted TOML keys."""
    return ", ".join(_FIELDS_BY_KEY)


def generate_ace(params: SyntheticAceParams, n_days: float, seed: int) -> np.ndarray:
    """Generate synthetic uncorrected ACE (MW), one value per tick ``k·Δ`` from midnight.

    Args:
        params: Model parameters.
        n_days: Length of the record (days); ``round(n_days·86400/Δ)`` ticks.
        seed: Seed of the random streams; the same seed gives identical output.

    Returns:
        float64 array of ACE values (MW).

    """
    if not (math.isfinite(n_days) and n_days > 0):
        raise ValueError(f"n_days = {n_days!r}: expected a positive number")
    n = day_ticks(n_days, params.dt_s)
    slow_rng, fast_rng, event_rng, volatility_rng = (
        np.random.Generator(np.random.PCG64(child))
        for child in np.random.SeedSequence(seed).spawn(4)
    )
    ace = _slow_component(params, n, slow_rng)
    ace += _fast_component(params, n, fast_rng) * _volatility(params, n, volatility_rng)
    ace += render_events(draw_events(params, n, event_rng), n, params.dt_s, params.event_ramp_s)
    ace += _daily_component(params, n)
    return ace


def elementwise(fn: Callable[[float], float], x: np.ndarray) -> np.ndarray:
    """Apply a scalar ``math`` function to every element of ``x``, one C-library call each.

    numpy's ``exp``, ``cos`` and the like run SIMD kernels chosen by the CPU (AVX2, AVX-512)
    whose last bits differ from one kernel to the other; the scalar C library is the same
    on every x86-64 CPU, so the dataset is too (docs/synthetic-data.md, "Reproducibility").
    """
    return np.fromiter(map(fn, x.tolist()), dtype=np.float64, count=x.size)


def _stationary_ar1(draws: np.ndarray, tau_s: float, dt_s: float, std: float) -> np.ndarray:
    """Stationary AR(1) of time constant ``tau_s`` driven by unit-variance ``draws``.

    ``x[0] = std·draws[0]`` (so x starts with the stationary variance) and
    ``x[k] = a·x[k−1] + std·√(1−a²)·draws[k]`` for ``k ≥ 1``, ``a = exp(−Δ/τ)``: the
    exact sampling of an Ornstein–Uhlenbeck process when the draws are Gaussian.
    """
    a = math.exp(-dt_s / tau_s)
    drive = (std * math.sqrt(1.0 - a * a)) * draws
    drive[0] = std * draws[0]
    return lfilter([1.0], [1.0, -a], drive)


def _slow_component(params: SyntheticAceParams, n: int, rng: np.random.Generator) -> np.ndarray:
    """Slow Ornstein–Uhlenbeck component (MW)."""
    draws = rng.standard_normal(n)
    return _stationary_ar1(draws, params.slow_tau_s, params.dt_s, params.slow_std_mw)


def _fast_component(params: SyntheticAceParams, n: int, rng: np.random.Generator) -> np.ndarray:
    """Fast AR(1) component with Student-t innovations scaled to unit variance (MW)."""
    dof = params.fast_dof
    draws = rng.standard_t(dof, n) * math.sqrt((dof - 2.0) / dof)
    return _stationary_ar1(draws, params.fast_tau_s, params.dt_s, params.fast_std_mw)


def _volatility(params: SyntheticAceParams, n: int, rng: np.random.Generator) -> np.ndarray:
    """Volatility ``exp(s·z − s²)`` of the fast part, ``z`` a unit-variance OU process.

    ``E[exp(2(s·z − s²))] = 1``, so the fast part keeps its configured variance while its
    kurtosis grows (by the factor ``exp(4s²)`` for a Gaussian fast part).
    """
    s = params.fast_volatility_std
    if s == 0:
        return np.ones(n)
    z = _stationary_ar1(rng.standard_normal(n), params.fast_volatility_tau_s, params.dt_s, 1.0)
    return elementwise(math.exp, s * z - s * s)


@dataclass(frozen=True)
class Events:
    """Sustained events of one record (arrays of equal length, one entry per event).

    Attributes:
        start_s: Start of the ramp in (s from t = 0; may be negative for an event
            already running at t = 0).
        duration_s: Total duration, ramps included (s).
        amplitude_mw: Signed plateau amplitude (MW).

    """

    start_s: np.ndarray
    duration_s: np.ndarray
    amplitude_mw: np.ndarray


def draw_events(params: SyntheticAceParams, n: int, rng: np.random.Generator) -> Events:
    """Draw the events that overlap ticks ``0 … n−1``.

    Arrivals are Poisson with rate ``event_rate_per_day`` over ``[−duration_max, n·Δ)``,
    so the record starts with the stationary share of events already in progress;
    durations and plateau amplitudes are uniform on their ranges, signs ±1 with equal
    probability.
    """
    horizon_s = n * params.dt_s + params.event_duration_max_s
    count = rng.poisson(params.event_rate_per_day * horizon_s / SECONDS_PER_DAY)
    start = rng.uniform(-params.event_duration_max_s, n * params.dt_s, count)
    duration = rng.uniform(params.event_duration_min_s, params.event_duration_max_s, count)
    magnitude = rng.uniform(params.event_amplitude_min_mw, params.event_amplitude_max_mw, count)
    sign = rng.choice(np.array([-1.0, 1.0]), count)
    order = np.argsort(start, kind="stable")
    return Events(start[order], duration[order], (sign * magnitude)[order])


def event_shape(t_s: np.ndarray, start_s: float, duration_s: float, ramp_s: float) -> np.ndarray:
    """Evaluate the unit trapezoid: 0 outside, linear ramps of ``ramp_s``, 1 on the plateau."""
    inside = np.minimum(t_s - start_s, start_s + duration_s - t_s)
    if ramp_s == 0:
        return (inside >= 0).astype(float)
    return np.clip(inside / ramp_s, 0.0, 1.0)


def render_events(events: Events, n: int, dt_s: float, ramp_s: float) -> np.ndarray:
    """Sum of the event trapezoids sampled at ticks ``0 … n−1`` (MW).

    Args:
        events: Events to render.
        n: Number of ticks.
        dt_s: Tick length (s).
        ramp_s: Ramp-in and ramp-out duration of every event (s).

    Returns:
        float64 array of length ``n``.

    """
    out = np.zeros(n)
    for start, duration, amplitude in zip(
        events.start_s, events.duration_s, events.amplitude_mw, strict=True
    ):
        first = max(math.ceil(start / dt_s), 0)
        last = min(math.floor((start + duration) / dt_s), n - 1)
        if last < first:
            continue
        t_s = np.arange(first, last + 1) * dt_s
        out[first : last + 1] += amplitude * event_shape(t_s, start, duration, ramp_s)
    return out


def _daily_component(params: SyntheticAceParams, n: int) -> np.ndarray:
    """Cosine of period 24 h peaking at ``daily_peak_hour`` (MW)."""
    if params.daily_amplitude_mw == 0:
        return np.zeros(n)
    hours = np.arange(n) * (params.dt_s / SECONDS_PER_HOUR)
    phase = 2.0 * np.pi * (hours - params.daily_peak_hour) / 24.0
    return params.daily_amplitude_mw * elementwise(math.cos, phase)


def nominal_std_mw(params: SyntheticAceParams) -> float:
    """Stationary standard deviation (MW) that the parameters imply.

    Sum of the part variances: ``σ_slow² + σ_fast²`` plus the events' shot-noise
    variance by Campbell's theorem, ``λ·E[A²]·E[∫g²]`` with ``∫g² = D − 4R/3`` for a
    trapezoid of total duration D and ramps R, plus ``a_daily²/2`` (the events' mean
    is zero because their sign is symmetric). This is the configured target that the
    sample standard deviation of a long record scatters around.
    """
    rate_per_s = params.event_rate_per_day / SECONDS_PER_DAY
    a_lo, a_hi = params.event_amplitude_min_mw, params.event_amplitude_max_mw
    mean_a2 = (a_lo * a_lo + a_lo * a_hi + a_hi * a_hi) / 3.0
    mean_duration = 0.5 * (params.event_duration_min_s + params.event_duration_max_s)
    event_var = rate_per_s * mean_a2 * (mean_duration - 4.0 * params.event_ramp_s / 3.0)
    variance = (
        params.slow_std_mw**2
        + params.fast_std_mw**2
        + event_var
        + 0.5 * params.daily_amplitude_mw**2
    )
    return math.sqrt(variance)


def default_dataset(
    n_days: float = 45,
    seed: int = DEFAULT_SEED,
    params: SyntheticAceParams | None = None,
    cache: bool = True,
    era: str = DEFAULT_ERA,
) -> pd.DataFrame:
    """Synthetic ACE as a frame indexed by timestamp, starting at :data:`DEFAULT_START`.

    The frame is generated on first use and cached as parquet (:mod:`agcctl.data.cache`)
    under a hash of the parameters, length, seed and this module's source.

    Args:
        n_days: Length of the record (days); 45 = the paper's 30 training + 15 test days.
        seed: Seed of the generator.
        params: Model parameters; default the surrogate of ``era``.
        cache: Read and write the on-disk cache (False: always generate).
        era: Whose surrogate (``data/synthetic-<era>.toml``) when ``params`` is None.

    Returns:
        DataFrame with a DatetimeIndex named ``timestamp`` at Δ and one column ``ace_mw``.

    """
    params = load_synthetic_params(ERAS[era].params_path) if params is None else params

    def build() -> pd.DataFrame:
        ace = generate_ace(params, n_days, seed)
        index = pd.date_range(DEFAULT_START, periods=ace.size,
                              freq=pd.Timedelta(seconds=params.dt_s), name="timestamp")
        return pd.DataFrame({"ace_mw": ace}, index=index)

    if not cache:
        return build()
    settings = {"params": dataclasses.asdict(params), "days": float(n_days), "seed": int(seed),
                "start": str(DEFAULT_START)}
    key = cache_key(settings, sources=(Path(__file__),))
    return cached_frame("data", key, build, settings)
