"""Gains of the proposed law designed for the 2-s loop: K^D_p, K^D_I and w_e (docs/training.md).

The paper tunes K^D_p and K^D_I in continuous time; in the sampled loop the BES answers one
tick later, so K^D_p = 1 puts a closed-loop pole near z = −1 (docs/analysis.md). Here every
candidate (K^D_p, K^D_I) of a grid is combined with every w_e of the w_e grid; each
combination trains f_SoC on the training data (at the tuning stride) and runs the lookup
controller over it, as the w_e tuning does (:mod:`agcctl.training.tuning`). A candidate counts
only if its linear loop (:func:`agcctl.analysis.linearize`, f_SoC at half SoC) is stable and
its tick-rate poles (:func:`agcctl.analysis.fast_radius`) lie within the configured radius;
a (K^D_p, K^D_I) whose loop fails that already with the reference gain as f_SoC is not
trained at all. The choice is the knee of the Pareto front of mean P_ace² and mean e² over
the stable candidates (the w_e rule); the test data is never looked at.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from agcctl.config import Config
from agcctl.controllers.lookup import with_lookup_gains
from agcctl.errors import TrainingError
from agcctl.parallel import Executor, LocalExecutor
from agcctl.training.train import train_weights
from agcctl.training.tuning import check_grid, knee_distance, loop_indices, pareto_mask

__all__ = ["GainPoint", "GainTuning", "loop_radii", "tune_gains"]


@dataclass(frozen=True)
class GainPoint:
    """One candidate (K^D_p, K^D_I, w_e) with its loop radii and indices on the training data.

    ``trained`` is False for a candidate refused before training (its indices are NaN);
    ``score`` is the scaled distance to the utopia point (NaN off the stable Pareto front).
    """

    kp: float
    ki_per_min: float
    soc_weight: float
    spectral_radius: float
    fast_radius: float
    stable: bool
    trained: bool
    ace2_mean: float
    e2_mean: float
    score: float


@dataclass(frozen=True)
class GainTuning:
    """The candidates, the chosen gains and the constraint they were chosen under.

    Attributes:
        points: Every candidate, in grid order (K^D_p, then K^D_I, then w_e).
        kp: Chosen K^D_p.
        ki_per_min: Chosen K^D_I (1/min).
        soc_weight: Chosen w_e.
        max_fast_radius: The bound on the tick-rate poles.
        stride: Window-start stride of the trainings.

    """

    points: tuple[GainPoint, ...]
    kp: float
    ki_per_min: float
    soc_weight: float
    max_fast_radius: float
    stride: int

    @property
    def trainings(self) -> int:
        """How many f_SoC trainings the search ran."""
        return sum(p.trained for p in self.points)

    def to_dict(self) -> dict:
        """JSON-ready form: NaN becomes null."""
        def clean(value):
            return None if isinstance(value, float) and not np.isfinite(value) else value
        return {"kp": self.kp, "ki_per_min": self.ki_per_min, "soc_weight": self.soc_weight,
                "max_fast_radius": self.max_fast_radius, "stride": self.stride,
                "trainings": self.trainings,
                "points": [{k: clean(v) for k, v in vars(p).items()} for p in self.points]}

    @classmethod
    def from_dict(cls, data: dict) -> GainTuning:
        """Inverse of :meth:`to_dict`."""
        def number(value) -> float:
            return float("nan") if value is None else float(value)
        points = tuple(GainPoint(**{k: (v if isinstance(v, bool) else number(v))
                                    for k, v in p.items()}) for p in data["points"])
        return cls(points, float(data["kp"]), float(data["ki_per_min"]),
                   float(data["soc_weight"]), float(data["max_fast_radius"]),
                   int(data["stride"]))


def loop_radii(cfg: Config, table: np.ndarray) -> tuple[float, float]:
    """Spectral radius and tick-rate radius of the lookup loop with ``table`` (half SoC)."""
    from agcctl.analysis import fast_radius, linearize
    from agcctl.controllers import build_controller
    from agcctl.model.loop import Plant

    loop = linearize(build_controller(cfg, "lookup", table), Plant.from_config(cfg))
    poles = np.linalg.eigvals(loop.a)
    return float(np.max(np.abs(poles))), fast_radius(poles)


def tune_gains(cfg: Config, w: np.ndarray, *, kp_grid: Sequence[float],
               ki_grid: Sequence[float], soc_weights: Sequence[float], stride: int,
               max_fast_radius: float, executor: Executor | None = None,
               progress: bool = False) -> GainTuning:
    """Choose K^D_p, K^D_I and w_e for a storage size on the training data.

    Args:
        cfg: Configuration of the storage size.
        w: Training ACE (MW).
        kp_grid: K^D_p candidates.
        ki_grid: K^D_I candidates (1/min).
        soc_weights: w_e candidates.
        stride: Window-start stride of the trainings.
        max_fast_radius: Largest |z| allowed for the loop's tick-rate poles.
        executor: Where the windows are solved; None means local threads.
        progress: Show progress bars.

    Returns:
        Every candidate and the chosen one.

    Raises:
        TrainingError: If no candidate is stable within the bound (naming the grids).

    """
    weights = check_grid(soc_weights)
    executor = executor or LocalExecutor()
    points = []
    for kp, ki in itertools.product(kp_grid, ki_grid):
        gains = with_lookup_gains(cfg, float(kp), float(ki))
        pre = loop_radii(gains, np.full(cfg.lookup.bins, cfg.training.reference_gain))
        tables = []
        if pre[0] < 1.0 and pre[1] <= max_fast_radius:
            tables = [t.f_soc for t in train_weights(gains, w, soc_weights=weights,
                                                     stride=stride, executor=executor,
                                                     progress=progress)]
        for i, soc_weight in enumerate(weights):
            radii, trained, indices = pre, False, (float("nan"), float("nan"))
            if tables:
                radii, trained = loop_radii(gains, tables[i]), True
                indices = loop_indices(gains, w, "lookup", tables[i])
            stable = radii[0] < 1.0 and radii[1] <= max_fast_radius
            points.append(GainPoint(float(kp), float(ki), soc_weight, *radii, stable, trained,
                                    *indices, float("nan")))
    usable = np.array([p.stable and p.trained and np.isfinite(p.ace2_mean) for p in points])
    if not usable.any():
        raise TrainingError(
            f"{cfg.name}: no stable gains: K^D_p in {list(kp_grid)}, K^D_I in {list(ki_grid)} "
            f"(1/min), w_e in {weights} all leave a tick-rate pole outside |z| = "
            f"{max_fast_radius:g} or the loop unstable; add smaller gains to the grid")
    indices = np.array([[p.ace2_mean, p.e2_mean] for p in points])
    front = usable.copy()
    front[usable] = pareto_mask(indices[usable, 0], indices[usable, 1])
    scores = np.full(len(points), np.nan)
    scores[usable] = knee_distance(indices[usable], front[usable])
    points = [dataclasses.replace(p, score=float(s)) for p, s in zip(points, scores)]
    best = points[int(np.nanargmin(scores))]
    return GainTuning(tuple(points), best.kp, best.ki_per_min, best.soc_weight,
                      float(max_fast_radius), int(stride))
