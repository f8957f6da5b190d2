"""Gains of the proposed law designed for the 2-s loop: K^D_p, K^D_I and w_e (docs/training.md).

The paper tunes K^D_p and K^D_I in continuous time; in the sampled loop the BES answers one
tick later, so K^D_p = 1 puts a closed-loop pole near z = −1 (docs/analysis.md). The design is
one use of the gain design for any law (:mod:`agcctl.training.design`): every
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

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from agcctl.config import Config
from agcctl.parallel import Executor
from agcctl.training.design import FsocTraining, Parameter, SearchSpace, design
from agcctl.training.tuning import check_grid

__all__ = ["GainPoint", "GainTuning", "designed_space", "tune_gains"]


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

    The chosen gains are one of the candidates (else ``ValueError``).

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

    def __post_init__(self) -> None:
        chosen = (self.kp, self.ki_per_min, self.soc_weight)
        if chosen not in [(p.kp, p.ki_per_min, p.soc_weight) for p in self.points]:
            raise ValueError(f"chosen (K^D_p, K^D_I, w_e) = {chosen} is not a candidate")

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


def designed_space(cfg: Config, *, kp_grid: Sequence[float] | None = None,
                   ki_grid: Sequence[float] | None = None,
                   soc_weights: Sequence[float] | None = None, stride: int | None = None,
                   max_fast_radius: float | None = None) -> SearchSpace:
    """The search space of the designed gains (:mod:`agcctl.training.design`).

    K^D_p × K^D_I of ``[lookup]`` on their grids, an f_SoC trained per candidate and w_e,
    the knee rule; None takes each setting from ``cfg.training`` (``gain_kp_grid``,
    ``gain_ki_grid``, ``soc_weight_grid``, ``tune_stride``, ``max_fast_radius``).

    Raises:
        ConfigError: If the w_e grid is empty or holds a bad value.

    """
    tr = cfg.training
    weights = check_grid(tr.soc_weight_grid if soc_weights is None else soc_weights)
    return SearchSpace(
        "lookup", (Parameter.of("lookup", "kp", tr.gain_kp_grid if kp_grid is None else kp_grid),
                   Parameter.of("lookup", "ki_per_min",
                                tr.gain_ki_grid if ki_grid is None else ki_grid)),
        "knee", tr.soc_weight,
        float(tr.max_fast_radius if max_fast_radius is None else max_fast_radius),
        fsoc=FsocTraining(tuple(weights), int(tr.tune_stride if stride is None else stride)))


def tune_gains(cfg: Config, w: np.ndarray, *, kp_grid: Sequence[float],
               ki_grid: Sequence[float], soc_weights: Sequence[float], stride: int,
               max_fast_radius: float, executor: Executor | None = None,
               progress: bool = False) -> GainTuning:
    """Choose K^D_p, K^D_I and w_e for a storage size on the training data.

    :func:`agcctl.training.design.design` over :func:`designed_space`.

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
    space = designed_space(cfg, kp_grid=kp_grid, ki_grid=ki_grid, soc_weights=soc_weights,
                           stride=stride, max_fast_radius=max_fast_radius)
    result = design(cfg, w, space, executor=executor, progress=progress)
    points = tuple(GainPoint(*c.values, c.soc_weight, c.spectral_radius, c.fast_radius,
                             c.stable, c.evaluated, c.ace2_mean, c.e2_mean, c.score)
                   for c in result.candidates)
    best = result.best
    return GainTuning(points, *best.values, best.soc_weight, space.max_fast_radius,
                      int(stride))
