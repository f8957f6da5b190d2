"""Exhaustive search of the SoC weight w_e on the training data (docs/training.md).

For each w_e of the grid a table is trained (at the tuning stride) and the lookup controller
with that table is run over the training data, giving the two indices of the paper's
Table I, mean P_ace² and mean e². The chosen w_e is the knee of their Pareto front: among the
Pareto-optimal grid values, the one closest (Euclidean) to the utopia point (the smallest
mean P_ace² and the smallest mean e² of the front) after each index is scaled to [0, 1] over
the front. The rule needs no preference between the two indices and no benchmark; ties go to
the smaller w_e. The test data is never looked at.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from agcctl.config import SOC_WEIGHT, Config
from agcctl.controllers import build_controller
from agcctl.errors import ConfigError, TrainingError
from agcctl.metrics import ace2_mean, e2_mean
from agcctl.model.loop import Plant, PlantState
from agcctl.parallel import Executor, LocalExecutor
from agcctl.sim.simulate import simulate_fast
from agcctl.training.train import train_weights

__all__ = ["BENCHMARKS", "TuningPoint", "TuningResult", "check_grid", "knee_distance",
           "loop_indices", "pareto_mask", "tune_soc_weight"]

BENCHMARKS = ("pjm", "lqr")
"""Controllers whose indices on the training data are recorded beside the grid."""


@dataclass(frozen=True)
class TuningPoint:
    """One w_e of the grid with its closed-loop indices on the training data.

    ``score`` is the scaled distance to the utopia point (NaN off the Pareto front).
    """

    soc_weight: float
    ace2_mean: float
    e2_mean: float
    score: float
    pareto: bool


@dataclass(frozen=True)
class TuningResult:
    """The grid, the chosen w_e and the benchmark controllers' indices on the same data.

    The chosen w_e is one of the grid's (else ``ValueError``).

    Attributes:
        points: One entry per grid value, in increasing w_e.
        chosen: The knee of the Pareto front.
        references: ``{"pjm": (ace2, e2), "lqr": (ace2, e2)}`` on the training data.
        stride: Window-start stride of the tuning trainings.

    """

    points: tuple[TuningPoint, ...]
    chosen: float
    references: dict[str, tuple[float, float]]
    stride: int

    def __post_init__(self) -> None:
        grid = [p.soc_weight for p in self.points]
        if self.chosen not in grid:
            raise ValueError(f"chosen w_e = {self.chosen!r} is not on its grid {grid}")

    def to_dict(self) -> dict:
        """JSON-ready form: every number finite; a dominated point's score is null."""
        points = [{**vars(p), "score": p.score if np.isfinite(p.score) else None}
                  for p in self.points]
        return {"chosen": self.chosen, "stride": self.stride,
                "references": {k: list(v) for k, v in self.references.items()},
                "points": points}

    @classmethod
    def from_dict(cls, data: dict) -> TuningResult:
        """Inverse of :meth:`to_dict`."""
        points = tuple(TuningPoint(**{**p, "score": float("nan") if p["score"] is None
                                      else float(p["score"])}) for p in data["points"])
        return cls(points, float(data["chosen"]),
                   {k: (float(v[0]), float(v[1])) for k, v in data["references"].items()},
                   int(data["stride"]))


def check_grid(grid: Sequence[float], source: str = "training.soc_weight_grid") -> list[float]:
    """Validate a w_e grid: non-empty, each w_e in :data:`~agcctl.config.SOC_WEIGHT`.

    Returns:
        The grid sorted, without duplicates.

    Raises:
        ConfigError: Naming ``source`` and the bad value.

    """
    values = [float(v) for v in grid]
    if not values:
        raise ConfigError(f"{source}: empty w_e grid; expected at least one number >= 0")
    for v in values:
        if not SOC_WEIGHT.contains(v):
            raise ConfigError(f"{source}: w_e = {v!r}: expected {SOC_WEIGHT.expected}")
    return sorted(set(values))


def loop_indices(cfg: Config, w: np.ndarray, controller: str,
                 table: np.ndarray | None = None) -> tuple[float, float]:
    """Mean P_ace² (MW²) and mean e² (MWh²) of one controller over ``w`` from the initial state."""
    result = simulate_fast(build_controller(cfg, controller, table), w, Plant.from_config(cfg),
                           PlantState.from_config(cfg))
    return ace2_mean(result["p_ace"]), e2_mean(result["soc"], cfg.bes.energy_mwh)


def pareto_mask(ace2: np.ndarray, e2: np.ndarray) -> np.ndarray:
    """True for points that no other point beats in both indices (weakly) and one strictly."""
    n = ace2.size
    mask = np.ones(n, dtype=bool)
    for i in range(n):
        dominated = (ace2 <= ace2[i]) & (e2 <= e2[i]) & ((ace2 < ace2[i]) | (e2 < e2[i]))
        mask[i] = not dominated.any()
    return mask


def knee_distance(indices: np.ndarray, pareto: np.ndarray) -> np.ndarray:
    """Distance of each Pareto point to the utopia point, indices scaled to [0, 1] on the front.

    Args:
        indices: Array of shape (n, 2): mean P_ace² and mean e² per grid value.
        pareto: Which points are Pareto-optimal.

    Returns:
        The distance per point; NaN for dominated points.

    """
    front = indices[pareto]
    low = front.min(axis=0)
    span = front.max(axis=0) - low
    scaled = (indices - low) / np.where(span > 0, span, 1.0)
    return np.where(pareto, np.hypot(scaled[:, 0], scaled[:, 1]), np.nan)


def tune_soc_weight(cfg: Config, w: np.ndarray, *, grid: Sequence[float] | None = None,
                    stride: int | None = None, executor: Executor | None = None,
                    progress: bool = False) -> TuningResult:
    """Choose w_e for a storage size by exhaustive search on the training data.

    Args:
        cfg: Configuration of the storage size.
        w: Training ACE (MW).
        grid: w_e values; None means ``training.soc_weight_grid``.
        stride: Window-start stride of the trainings; None means ``training.tune_stride``.
        executor: Where the windows are solved; None means local threads.
        progress: Show progress bars.

    Returns:
        The indices of every grid value and the chosen w_e.

    Raises:
        ConfigError: If the grid is empty or holds a negative or non-finite value.
        TrainingError: If the data is shorter than one window.

    """
    values = check_grid(cfg.training.soc_weight_grid if grid is None else grid)
    stride = cfg.training.tune_stride if stride is None else stride
    executor = executor or LocalExecutor()
    tables = train_weights(cfg, w, soc_weights=values, stride=stride, executor=executor,
                           progress=progress)
    indices = np.array([loop_indices(cfg, w, "lookup", t.f_soc) for t in tables])
    references = {name: loop_indices(cfg, w, name) for name in BENCHMARKS}
    bad = ~np.isfinite(indices)
    if bad.any():  # cannot happen for data and a config within their ranges; never pick one
        i, j = (int(k[0]) for k in np.nonzero(bad))
        raise TrainingError(f"{cfg.name}: tuning w_e = {values[i]:g}: the lookup controller's "
                            f"mean {('P_ace²', 'e²')[j]} on the training data is "
                            f"{indices[i, j]}, expected a finite number")
    pareto = pareto_mask(indices[:, 0], indices[:, 1])
    scores = knee_distance(indices, pareto)
    points = tuple(TuningPoint(v, float(a), float(e), float(d), bool(p))
                   for v, (a, e), d, p in zip(values, indices, scores, pareto))
    chosen = values[int(np.nanargmin(scores))]  # first minimum: the smaller w_e on a tie
    return TuningResult(points, chosen, references, stride)
