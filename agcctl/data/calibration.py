"""Calibration of the surrogate ACE generator against PJM's real regulation signals.

The surrogate ACE drives the PJM controller under the RegD law of an era
(:class:`agcctl.data.eras.Era`; 2016: the pre-2017 rule, unconditional neutrality over
15 min, in force for the March 2016 RegD days; 2020: the post-2017 conditional neutrality
of the real July 2020 RegD days), and the statistics of the RegD and RegA it produces are
compared with those of that era's real files (``docs/synthetic-data.md``). A few generator
parameters are fitted by Nelder–Mead on a short simulated record with a fixed seed (common
random numbers, so the objective is a deterministic function of the parameters).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.optimize

from agcctl.atomic import atomic_path, output_set, write_text_atomic
from agcctl.config import Config
from agcctl.controllers import build_controller
from agcctl.data import pjm_files
from agcctl.data.eras import DEFAULT_ERA, ERAS, Era
from agcctl.data.signal_stats import (
    autocorrelation,
    band_powers,
    distribution,
    hourly_mileage,
    power_spectrum,
)
from agcctl.data.synthetic import SyntheticAceParams, generate_ace
from agcctl.errors import ConfigError, os_reason
from agcctl.model.loop import Plant, PlantState
from agcctl.sim.simulate import simulate
from agcctl.timebase import SECONDS_PER_DAY, SECONDS_PER_HOUR, STEP_S

__all__ = ["ACF_LAGS_S", "CalibrationResult", "ERA_STATISTICS", "FIGURES", "FITTED",
           "RealRecord", "Statistic", "SurrogateRecord", "WARM_UP_S", "WITHIN", "calibrate",
           "era_statistics", "format_report", "objective", "params_toml_text", "real_record",
           "rega_statistics", "regd_statistics", "relative_error", "save_figures",
           "surrogate_record", "update_params_toml"]

WARM_UP_S = 3600.0
"""Simulated time discarded before the statistics (the loop starts at rest)."""

ACF_LAGS_S = (10.0, 30.0, 60.0, 120.0)
"""Lags (s) of the RegD autocorrelation statistics."""

WITHIN = 0.15
"""Relative tolerance of the report's "within" flag (the issue's 15 %)."""

FITTED = ("slow_std_mw", "slow_tau_s", "fast_std_mw", "fast_tau_s", "fast_volatility_std",
          "fast_dof", "event_rate_per_day", "event_amplitude_max_mw")
"""Generator parameters the calibration fits (all positive; optimized in log space)."""


@dataclass(frozen=True)
class Statistic:
    """One compared statistic.

    Attributes:
        key: Short name.
        label: What it is and which real record it comes from.
        weight: Weight of its squared relative error in the objective (0 = report only).

    """

    key: str
    label: str
    weight: float


_BAND_NAMES = (">10 min", "10-2 min", "2 min-30 s", "30-4 s")
_REGA_2017 = "2017-08-01/02 16-24 h"


def era_statistics(regd_days: str, omit: Sequence[str] = ()) -> tuple[Statistic, ...]:
    """The statistics of a report whose real RegD covers ``regd_days``, in report order.

    Args:
        regd_days: The real RegD days, for the labels (e.g. ``2016-03-01..07``).
        omit: Keys left out (statistics without a real counterpart in the era).

    Returns:
        RegD mileage, distribution, autocorrelation and spectrum statistics, the hourly
        mileage of PJM's March 2016 file and the RegA statistics of the 2017-08 record,
        less ``omit``.

    """
    every = (
        Statistic("regd_mileage", f"RegD hourly mileage, mean (2-s days {regd_days})", 2.0),
        Statistic("regd_mileage_march", "RegD hourly mileage, mean (hourly file, March 2016)",
                  1.0),
        Statistic("regd_mileage_std", "RegD hourly mileage, std across hours (2-s days)", 0.5),
        Statistic("regd_std", "RegD/C_d standard deviation (2-s days)", 2.0),
        Statistic("regd_kurtosis", "RegD/C_d excess kurtosis (2-s days)", 1.0),
        Statistic("regd_at_limit", "RegD/C_d share of samples at +-1 (2-s days)", 1.0),
        *(Statistic(f"regd_acf_{lag:g}s", f"RegD autocorrelation at {lag:g} s (2-s days)", 1.0)
          for lag in ACF_LAGS_S),
        *(Statistic(f"regd_psd_{i}", f"RegD power in periods {name} (p.u.^2, 2-s days)",
                    0.5 if i < 3 else 0.1)
          for i, name in enumerate(_BAND_NAMES)),
        Statistic("rega_mileage_march", "RegA hourly mileage, mean (hourly file, March 2016)",
                  0.25),
        Statistic("rega_mileage", f"RegA hourly mileage, mean ({_REGA_2017})", 0.0),
        Statistic("rega_std", f"RegA/C_a standard deviation ({_REGA_2017})", 0.25),
        Statistic("rega_kurtosis", f"RegA/C_a excess kurtosis ({_REGA_2017})", 0.0),
        Statistic("rega_at_limit", f"RegA/C_a share of samples at +-1 ({_REGA_2017})", 0.0),
    )
    unknown = set(omit) - {s.key for s in every}
    if unknown:
        raise ValueError(f"unknown statistic(s) {', '.join(sorted(unknown))}")
    return tuple(s for s in every if s.key not in omit)


ERA_STATISTICS: dict[str, tuple[Statistic, ...]] = {
    era.name: era_statistics(era.regd_days, [key for key, _ in era.omitted])
    for era in ERAS.values()}
"""The statistics each era's report compares, in report order, by era name."""


def _days(series: pd.Series) -> list[np.ndarray]:
    """Contiguous per-day arrays of a 2-s series."""
    return [g.to_numpy() for _, g in series.groupby(series.index.normalize())]


def regd_statistics(regd: Sequence[np.ndarray], dt_s: float) -> dict[str, float]:
    """The RegD statistics of :func:`era_statistics` from per-day normalized segments."""
    mileage = hourly_mileage(regd, int(round(SECONDS_PER_HOUR / dt_s)))
    dist = distribution(regd)
    lags = [int(round(lag / dt_s)) for lag in ACF_LAGS_S]
    acf = autocorrelation(regd, lags)
    bands = band_powers(*power_spectrum(regd, dt_s))
    out = {"regd_mileage": float(mileage.mean()), "regd_mileage_std": float(mileage.std()),
           "regd_std": dist["std"], "regd_kurtosis": dist["kurtosis"],
           "regd_at_limit": dist["at_limit"]}
    out.update({f"regd_acf_{lag:g}s": float(a) for lag, a in zip(ACF_LAGS_S, acf)})
    out.update({f"regd_psd_{i}": float(b) for i, b in enumerate(bands)})
    return out


def rega_statistics(rega: Sequence[np.ndarray], dt_s: float = STEP_S) -> dict[str, float]:
    """The RegA statistics (hourly mileage, distribution) from normalized segments."""
    dist = distribution(rega)
    mileage = hourly_mileage(rega, int(round(SECONDS_PER_HOUR / dt_s)))
    return {"rega_mileage": float(mileage.mean()), "rega_std": dist["std"],
            "rega_kurtosis": dist["kurtosis"], "rega_at_limit": dist["at_limit"]}


@dataclass(frozen=True)
class RealRecord:
    """The real signals and statistics the surrogate is calibrated to.

    Attributes:
        regd: Per-day normalized RegD of the era's real file.
        rega: The normalized RegA segments of 2017-08.
        stats: Every statistic of ``ERA_STATISTICS[era.name]``.
        era: The era the record belongs to.

    """

    regd: list[np.ndarray]
    rega: list[np.ndarray]
    stats: dict[str, float]
    era: Era = ERAS[DEFAULT_ERA]


def real_record(data_dir: str | Path | None = None, dt_s: float = STEP_S,
                era: Era = ERAS[DEFAULT_ERA]) -> RealRecord:
    """Read the real files of an era and compute the target statistics.

    Args:
        data_dir: Folder of the real PJM files; default :func:`agcctl.data.pjm_files.pjm_dir`.
        dt_s: Tick length (s).
        era: Whose RegD days and hourly mileage (default the default era).

    Returns:
        Per-day RegD segments of the era's file, the RegA segments of 2017-08, and every
        statistic of ``ERA_STATISTICS[era.name]``.

    Raises:
        DataError: If a real file is missing or invalid.

    """
    regd = _days(pjm_files.read_regd(era.regd_file, data_dir))
    rega = _days(pjm_files.read_rega(pjm_files.REGA_2017, data_dir))
    stats = {**regd_statistics(regd, dt_s), **rega_statistics(rega, dt_s)}
    if era.hourly_month is not None:
        month = pjm_files.read_hourly_mileage(data_dir).loc[era.hourly_month].dropna()
        stats["regd_mileage_march"] = float(month["regd_mileage"].mean())
        stats["rega_mileage_march"] = float(month["rega_mileage"].mean())
    return RealRecord(regd, rega, {s.key: stats[s.key] for s in ERA_STATISTICS[era.name]}, era)


@dataclass(frozen=True)
class SurrogateRecord:
    """Per-day normalized RegD and RegA of the PJM loop driven by the surrogate, and stats."""

    regd: list[np.ndarray]
    rega: list[np.ndarray]
    stats: dict[str, float]


def surrogate_record(params: SyntheticAceParams, n_days: float, seed: int,
                     cfg: Config | None = None) -> SurrogateRecord:
    """Simulate the PJM loop on surrogate ACE and compute the same statistics.

    Args:
        params: Generator parameters.
        n_days: Days kept after the :data:`WARM_UP_S` warm-up (whole days).
        seed: Generator seed.
        cfg: Loop configuration; default the default sizes under the default era's law
            (:data:`agcctl.data.eras.DEFAULT_ERA`).

    Returns:
        Per-day segments and every statistic of :func:`era_statistics` (the hourly-file
        ones taken from the simulated hours).

    """
    cfg = cfg or ERAS[DEFAULT_ERA].loop_config()
    dt = params.dt_s
    warm = int(round(WARM_UP_S / dt))
    per_day = int(round(SECONDS_PER_DAY / dt))
    days = int(n_days)
    w = generate_ace(params, (warm + days * per_day) * dt / SECONDS_PER_DAY, seed)
    sim = simulate(build_controller(cfg, "pjm"), w, Plant.from_config(cfg),
                   PlantState.from_config(cfg))
    regd = (sim["regd"][warm:] / cfg.bes.power_mw).reshape(days, per_day)
    rega = (sim["rega"][warm:] / cfg.generator.capacity_mw).reshape(days, per_day)
    stats = {**regd_statistics(list(regd), dt), **rega_statistics(list(rega), dt)}
    stats["regd_mileage_march"] = stats["regd_mileage"]
    stats["rega_mileage_march"] = stats["rega_mileage"]
    return SurrogateRecord(list(regd), list(rega), stats)


def relative_error(surrogate: float, real: float) -> float:
    """(surrogate − real) / |real|."""
    return (surrogate - real) / abs(real)


def objective(surrogate: dict[str, float], real: dict[str, float],
              statistics: Sequence[Statistic] = ERA_STATISTICS[DEFAULT_ERA]) -> float:
    """Weighted sum of squared relative errors over ``statistics`` (default the default era's)."""
    return sum(s.weight * relative_error(surrogate[s.key], real[s.key]) ** 2
               for s in statistics)


@dataclass(frozen=True)
class CalibrationResult:
    """Outcome of :func:`calibrate`.

    Attributes:
        params: Fitted parameters.
        objective: Objective at the fit (on the fitting record).
        start_objective: Objective of the starting parameters.
        evaluations: Number of simulated records.

    """

    params: SyntheticAceParams
    objective: float
    start_objective: float
    evaluations: int


def _with(params: SyntheticAceParams, x: np.ndarray) -> SyntheticAceParams:
    return dataclasses.replace(params, **{n: float(math.exp(v)) for n, v in zip(FITTED, x)})


def calibrate(real: dict[str, float], start: SyntheticAceParams, n_days: float = 3,
              seed: int = 1, max_evaluations: int = 200, era: Era = ERAS[DEFAULT_ERA],
              cfg: Config | None = None) -> CalibrationResult:
    """Fit :data:`FITTED` by Nelder–Mead in log space on one short record.

    Args:
        real: Target statistics (:func:`real_record` of the same era).
        start: Starting parameters (the others stay as they are).
        n_days: Length of the fitting record (days).
        seed: Seed of the fitting record (the same for every evaluation).
        max_evaluations: Budget of simulated records.
        era: The law the loop runs and the statistics of the objective.
        cfg: Loop configuration the era's law is put into (default sizes and AGC).

    Returns:
        The fitted parameters and the objective before and after.

    """
    count = 0
    loop = era.loop_config(cfg)

    def cost(x: np.ndarray) -> float:
        nonlocal count
        count += 1
        try:
            params = _with(start, x)
        except ValueError:  # a relation between fields is violated: outside the domain
            return 1e6
        return objective(surrogate_record(params, n_days, seed, loop).stats, real,
                         ERA_STATISTICS[era.name])

    for name in FITTED:
        if getattr(start, name) <= 0:
            raise ConfigError(f"{name} = {getattr(start, name)!r}: calibration starts from "
                              "positive values (it fits the logarithm)")
    x0 = np.log([getattr(start, n) for n in FITTED])
    first = cost(x0)
    fit = scipy.optimize.minimize(cost, x0, method="Nelder-Mead",
                                  options={"maxfev": max_evaluations, "xatol": 1e-3,
                                           "fatol": 1e-4})
    best = _with(start, fit.x) if fit.fun < first else start
    return CalibrationResult(_rounded(best), min(fit.fun, first), first, count)


def _rounded(params: SyntheticAceParams) -> SyntheticAceParams:
    """Fitted values rounded to 4 significant digits (what the TOML stores)."""
    return dataclasses.replace(params, **{n: float(f"{getattr(params, n):.4g}") for n in FITTED})


def format_report(real: dict[str, float], surrogate: dict[str, float],
                  era: Era = ERAS[DEFAULT_ERA]) -> str:
    """Side-by-side table: statistic, real, surrogate, relative error, within 15 %, weight.

    Args:
        real: Real statistics of the era.
        surrogate: Surrogate statistics.
        era: Whose statistics are compared; its omitted ones are listed with the reason.

    Returns:
        The table, a line per omitted statistic, and last the count within :data:`WITHIN`.

    """
    statistics = ERA_STATISTICS[era.name]
    lines = [f"{'statistic':58s} {'real':>10s} {'surrogate':>10s} {'rel.err':>8s}  within "
             f"{WITHIN:.0%}  weight"]
    misses = []
    for s in statistics:
        err = relative_error(surrogate[s.key], real[s.key])
        ok = abs(err) <= WITHIN
        if not ok:
            misses.append(s.key)
        lines.append(f"{s.label:58s} {real[s.key]:10.4g} {surrogate[s.key]:10.4g} "
                     f"{err:+8.1%}  {'yes' if ok else 'NO':>9s}  {s.weight:6g}")
    lines += [f"not compared (era {era.name}): {key}: {why}" for key, why in era.omitted]
    lines.append(f"{len(statistics) - len(misses)} of {len(statistics)} within "
                 f"{WITHIN:.0%}" + (f"; not: {', '.join(misses)}" if misses else ""))
    return "\n".join(lines)


FIGURES = ("psd.png", "histogram.png", "autocorrelation.png")
"""The figures of :func:`save_figures`, in the order it returns them."""


def save_figures(real: RealRecord, surrogate: SurrogateRecord, out_dir: str | Path,
                 dt_s: float = STEP_S) -> list[Path]:
    """Save ``psd.png``, ``histogram.png`` and ``autocorrelation.png`` (real vs surrogate).

    The three are written as one set (:func:`agcctl.atomic.output_set`): after a failure
    or a signal the folder holds the previous three or the new three.

    Args:
        real: Real record (its era names the real RegD days).
        surrogate: Surrogate record.
        out_dir: Output folder (created).
        dt_s: Tick length (s).

    Returns:
        The paths written.

    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    figures = {}
    real_regd = f"real RegD {real.era.regd_days}"

    def save(fig, name: str) -> None:
        figures[name] = fig

    fig, ax = plt.subplots(figsize=(7, 4))
    for label, rec in ((real_regd, real), ("surrogate RegD", surrogate)):
        f, p = power_spectrum(rec.regd, dt_s)
        ax.loglog(f[1:], p[1:], label=label)
    ax.set(xlabel="frequency (Hz)", ylabel="PSD (p.u.$^2$/Hz)", title="RegD power spectrum")
    ax.legend()
    save(fig, "psd.png")

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    bins = np.linspace(-1.0, 1.0, 81)
    for ax, name in zip(axes, ("regd", "rega")):
        for label, rec in (("real", real), ("surrogate", surrogate)):
            ax.hist(np.concatenate(getattr(rec, name)), bins=bins, density=True,
                    histtype="step", label=label)
        ax.set(yscale="log", xlabel=f"{'RegD/C_d' if name == 'regd' else 'RegA/C_a'}",
               ylabel="density")
        ax.legend()
    axes[0].set_title(f"RegD (real: {real.era.regd_days})")
    axes[1].set_title(f"RegA (real: {_REGA_2017})")
    save(fig, "histogram.png")

    fig, ax = plt.subplots(figsize=(7, 4))
    lags = np.arange(0, 451, 5)
    for label, rec in ((real_regd, real), ("surrogate RegD", surrogate)):
        ax.plot(lags * dt_s, autocorrelation(rec.regd, lags), label=label)
    ax.set(xlabel="lag (s)", ylabel="autocorrelation", title="RegD autocorrelation")
    ax.axhline(0.0, color="0.7", lw=0.8)
    ax.legend()
    save(fig, "autocorrelation.png")
    try:
        with output_set(out_dir) as stage:
            for name, fig in figures.items():
                with atomic_path(stage / name) as tmp:
                    fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    finally:
        for fig in figures.values():
            plt.close(fig)
    return [out_dir / name for name in figures]


_NUMBER_LINE = re.compile(r"^(\s*)([A-Za-z_][A-Za-z0-9_]*)(\s*=\s*)([^#\s]+)(.*)$")


def update_params_toml(path: str | Path, params: SyntheticAceParams) -> None:
    """Rewrite the values of a synthetic-parameter TOML file in place, keeping its comments.

    Every key of :class:`SyntheticAceParams` must already be in the file.

    Raises:
        ConfigError: If the file cannot be read or a key is missing from it
            (:func:`params_toml_text`; call that before the work to fail early).

    """
    write_text_atomic(path, params_toml_text(path, params))


def params_toml_text(path: str | Path, params: SyntheticAceParams) -> str:
    """The text of the parameter file ``path`` with the values of ``params``, comments kept.

    Raises:
        ConfigError: If the file cannot be read as text or a key is missing from it.

    """
    path = Path(path)
    fields = {f.metadata["toml"]: f.name for f in dataclasses.fields(SyntheticAceParams)}
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = os_reason(exc) if isinstance(exc, OSError) else "not UTF-8 text"
        raise ConfigError(f"{path}: cannot read the parameter file to update ({reason}); "
                          "--write-params rewrites the values of an existing one, e.g. a "
                          "copy of data/synthetic-2020.toml") from None
    section, seen, out = "", set(), []
    for line in text.splitlines():
        header = re.match(r"^\s*\[([^\]]+)\]", line)
        if header:
            section = header.group(1).strip()
        match = _NUMBER_LINE.match(line)
        key = f"{section}.{match.group(2)}" if match and not header else None
        if key in fields:
            seen.add(key)
            value = repr(float(getattr(params, fields[key])))
            rest = match.group(5)
            comment = rest.lstrip()
            column = match.end(4) + len(rest) - len(comment)
            head = f"{match.group(1)}{match.group(2)}{match.group(3)}{value}"
            line = head + (" " * max(1, column - len(head)) + comment if comment else "")
        out.append(line)
    missing = set(fields) - seen
    if missing:
        raise ConfigError(f"{path}: missing key(s) {', '.join(sorted(missing))}")
    return "\n".join(out) + "\n"
