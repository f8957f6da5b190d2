"""Figures of the table run (matplotlib, Agg backend, PNG).

- f_SoC of every size over the SoC fraction (paper Fig. 4);
- ACE (as a 5-minute moving RMS, which keeps the three controllers apart) and SoC of the
  three controllers over one test day (paper Fig. 5);
- the w_e tuning grid in the (mean P_ace², mean e²) plane with its Pareto front, per size;
- the candidates of a gain design (``agcctl tune``) in the same plane;
- with the MPC column, the regret of each controller per size.

Added columns (``agcctl table --controller``) appear in the Pareto plots and the regret
bars under their column names.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from agcctl.atomic import atomic_path  # noqa: E402
from agcctl.config import Config  # noqa: E402
from agcctl.controllers import build_controller  # noqa: E402
from agcctl.errors import AgcctlError  # noqa: E402
from agcctl.model.loop import Plant, PlantState  # noqa: E402
from agcctl.perftable.run import BUILTIN_COLUMNS, SizeResult  # noqa: E402
from agcctl.sim.simulate import simulate_fast  # noqa: E402
from agcctl.timebase import SECONDS_PER_HOUR, STEP_S, day_ticks  # noqa: E402
from agcctl.training.design import Candidate, Design  # noqa: E402
from agcctl.training.tuning import TuningResult  # noqa: E402

__all__ = ["LABELS", "RMS_TICKS", "TICKS_PER_DAY", "check_trace_day", "moving_rms", "plot_fsoc",
           "plot_design", "plot_pareto", "plot_regret", "plot_trace"]

TICKS_PER_DAY = day_ticks(1, STEP_S)
"""Ticks of one day at Δ = 2 s."""

LABELS = {"proposed": "Proposed", "lqr": "LQR", "pjm": "PJM", "lqr_designed": "LQR (designed)",
          "proposed_designed": "Proposed (designed)"}

RMS_TICKS = 150
"""Window of the moving RMS of the trace's ACE panel (150 ticks = 5 min at 2 s)."""


def moving_rms(x: np.ndarray, ticks: int) -> np.ndarray:
    """Centred moving root-mean-square over ``ticks`` ticks (shorter at the ends)."""
    kernel = np.ones(ticks)
    total = np.convolve(np.square(x), kernel, mode="same")
    count = np.convolve(np.ones_like(x), kernel, mode="same")
    return np.sqrt(total / count)


def _save(fig: plt.Figure, path: Path) -> Path:
    with atomic_path(path) as tmp, tmp.open("wb") as handle:
        fig.savefig(handle, format="png", dpi=120)
    plt.close(fig)
    return path


def plot_fsoc(sizes: list[SizeResult], path: Path) -> Path:
    """f_SoC of each size over the SoC fraction S/E (bin centres); thin bins dotted."""
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for size in sizes:
        table = size.table
        n = table.f_soc.size
        x = (np.arange(n) + 0.5) / n
        label = f"{size.cfg.bes.power_mw:g} MW / {size.cfg.bes.duration_min:g} min"
        (line,) = ax.plot(x, table.f_soc, lw=1.2, label=f"{label} (w_e={size.soc_weight:g})")
        if table.counts is not None:
            thin = np.where(table.counts < size.cfg.training.min_bin_windows, table.f_soc,
                            np.nan)
            ax.plot(x, thin, ":", color=line.get_color(), lw=2.5)
    ax.set_xlabel("SoC S/E")
    ax.set_ylabel("f_SoC (MW/MWh)")
    ax.set_title("Recharge gain f_SoC per storage size")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def check_trace_day(test_ticks: int, day: int) -> None:
    """Refuse a trace day the test split does not have (day 0 is always allowed).

    Raises:
        AgcctlError: Naming the day and the number of whole test days.

    """
    days = test_ticks // TICKS_PER_DAY
    if not 0 <= day < max(days, 1):
        raise AgcctlError(f"--trace-day {day}: the test split has {days} whole day(s)")


def plot_trace(cfg: Config, f_soc: np.ndarray, w_test: np.ndarray, day: int,
               path: Path) -> Path:
    """ACE and SoC of PJM, LQR and Proposed over test day ``day`` (0 = first test day).

    The run starts at the start of the test split, as in the table, and the day is cut out
    of it.

    Raises:
        AgcctlError: If the test split has no such day.

    """
    check_trace_day(w_test.size, day)
    start, stop = day * TICKS_PER_DAY, min((day + 1) * TICKS_PER_DAY, w_test.size)
    hours = np.arange(stop - start) * cfg.simulation.dt_s / SECONDS_PER_HOUR
    fig, (ax_ace, ax_soc) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    ax_ace.plot(hours, moving_rms(w_test[start:stop], RMS_TICKS), color="0.6", lw=0.8,
                label="uncorrected ACE")
    plant = Plant.from_config(cfg)
    for column, controller in BUILTIN_COLUMNS.items():
        table = f_soc if controller == "lookup" else None
        result = simulate_fast(build_controller(cfg, controller, table), w_test[:stop], plant,
                               PlantState.from_config(cfg))
        ax_ace.plot(hours, moving_rms(result["p_ace"][start:], RMS_TICKS), lw=0.9,
                    label=LABELS[column])
        ax_soc.plot(hours, result["soc"][start:] / cfg.bes.energy_mwh, lw=0.9,
                    label=LABELS[column])
    ax_ace.set_ylabel(f"ACE, {RMS_TICKS * cfg.simulation.dt_s / 60:g}-min RMS (MW)")
    ax_ace.legend(fontsize=8, ncol=4)
    ax_soc.set_ylabel("SoC S/E")
    ax_soc.set_xlabel(f"hour of test day {day}")
    ax_soc.set_ylim(-0.02, 1.02)
    ax_soc.legend(fontsize=8, ncol=3)
    for ax in (ax_ace, ax_soc):
        ax.grid(alpha=0.3)
    fig.suptitle(f"{cfg.bes.power_mw:g} MW / {cfg.bes.duration_min:g} min")
    return _save(fig, path)


def _pareto_axes(ax: plt.Axes, ace2: np.ndarray, e2: np.ndarray, front: np.ndarray,
                 labels: list[str], chosen: int, chosen_label: str, points_label: str) -> None:
    """Points in the (mean P_ace², mean e²) plane, their Pareto front and the chosen one."""
    ace2 = ace2 * 1e-3
    order = np.argsort(ace2[front])
    ax.plot(ace2[front][order], e2[front][order], "-", color="C0", lw=1, label="Pareto front")
    ax.plot(ace2, e2, "o", color="C0", ms=4, label=points_label)
    for text, x, y in zip(labels, ace2, e2):
        ax.annotate(text, (x, y), textcoords="offset points", xytext=(4, 3), fontsize=7)
    ax.plot(ace2[chosen], e2[chosen], "*", color="C3", ms=12, label=chosen_label)
    ax.set_xlabel("mean ACE² (10³ MW²), training data")
    ax.set_ylabel("mean e² (MWh²), training data")
    ax.grid(alpha=0.3)


def plot_pareto(cfg: Config, tuning: TuningResult, path: Path,
                columns: dict[str, tuple[float, float]] | None = None) -> Path:
    """The tuning grid in the (mean P_ace², mean e²) plane, its Pareto front and the choice.

    Args:
        cfg: The size's configuration.
        tuning: The w_e search (its points and the PJM and LQR references).
        path: The PNG file.
        columns: Further controllers' (mean P_ace², mean e²) on the same training data,
            by table column (``agcctl table --controller``).

    Returns:
        ``path``.

    """
    fig, ax = plt.subplots(figsize=(6, 4.5))
    weights = [p.soc_weight for p in tuning.points]
    _pareto_axes(ax, np.array([p.ace2_mean for p in tuning.points]),
                 np.array([p.e2_mean for p in tuning.points]),
                 np.array([p.pareto for p in tuning.points]), [f"{v:g}" for v in weights],
                 weights.index(tuning.chosen), f"chosen w_e = {tuning.chosen:g}", "w_e grid")
    others = {**tuning.references, **(columns or {})}
    for i, (name, (a, e)) in enumerate(others.items()):
        ax.plot(a * 1e-3, e, "s" if name in LABELS else "D", color=f"C{i + 1}", ms=6,
                label=f"{LABELS.get(name, name)} (training)")
    ax.set_title(f"w_e tuning, {cfg.bes.power_mw:g} MW / {cfg.bes.duration_min:g} min")
    ax.legend(fontsize=7)
    return _save(fig, path)


def plot_design(design: Design, path: Path) -> Path:
    """The candidates of a gain design that ran and are stable, their front and the choice.

    Each point is labelled with its values (and the w_e of its f_SoC); the title counts the
    candidates the stability rules refused.

    Args:
        design: The search (:func:`agcctl.training.design.design`).
        path: The PNG file.

    Returns:
        ``path``.

    """
    space = design.space
    shown = [i for i, c in enumerate(design.candidates) if c.usable]
    points = [design.candidates[i] for i in shown]

    def label(c: Candidate) -> str:
        text = ", ".join(f"{v:.3g}" for v in c.values)
        return text + (f"; w_e {c.soc_weight:g}" if np.isfinite(c.soc_weight) else "")

    fig, ax = plt.subplots(figsize=(6.5, 4.8))
    best = design.best
    chosen = ", ".join(f"{k} = {v:.4g}" for k, v in design.values.items())
    _pareto_axes(ax, np.array([c.ace2_mean for c in points]),
                 np.array([c.e2_mean for c in points]),
                 np.array([np.isfinite(c.score) for c in points]), [label(c) for c in points],
                 shown.index(design.chosen), f"chosen: {chosen}"
                 + (f", w_e {best.soc_weight:g}" if np.isfinite(best.soc_weight) else ""),
                 f"stable candidates ({', '.join(space.names)})")
    refused = len(design.candidates) - len(points)
    cfg = design.config
    ax.set_title(f"{space.law} gain design ({space.rule} rule), {cfg.bes.power_mw:g} MW / "
                 f"{cfg.bes.duration_min:g} min; {refused} of {len(design.candidates)} "
                 "refused", fontsize=9)
    ax.legend(fontsize=7)
    return _save(fig, path)


def plot_regret(sizes: list[SizeResult], path: Path) -> Path:
    """Regret (J − J_mpc)/J_mpc of each controller per size, on the MPC's ticks (bars)."""
    fig, ax = plt.subplots(figsize=(8, 4.2))
    x = np.arange(len(sizes))
    compared = [c for c in sizes[0].metrics
                if all(f"regret_{c}" in s.metrics["mpc"] for s in sizes)]
    width = 0.8 / len(compared)
    for i, column in enumerate(compared):
        values = [100.0 * s.metrics["mpc"][f"regret_{column}"] for s in sizes]
        ax.bar(x + (i - (len(compared) - 1) / 2) * width, values, width,
               label=LABELS.get(column, column))
    ax.set_xticks(x, [f"{s.cfg.bes.power_mw:g} MW/{s.cfg.bes.duration_min:g} min"
                      for s in sizes], fontsize=8)
    ax.set_ylabel("regret (J − J_mpc)/J_mpc, %")
    ticks = sorted({int(s.metrics["mpc"]["ticks"]) for s in sizes})
    ax.set_title("Distance from the MPC reference, J = mean P_ace² + w_e·mean e² "
                 f"({', '.join(f'{t:,}' for t in ticks)} ticks)", fontsize=9)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)
