"""Gain design for any registered law on the training data (docs/training.md).

A search space names parameters of a law's config section (``[lookup]``, ``[pjm]``, or the
section a registered law declares) with, for each, a grid of values and/or bounds (by
default the range the section declares for it). :func:`design` runs every point of the grid
product, then, with an optimizer, ``scipy.optimize.minimize`` from the best grid point within
the bounds. Each candidate is the law with those values over the **training** series from the
config's initial state, scored as the paper's

    J = mean P_ace² + w_e·mean e²

under the stability rules of the designed columns: its linear loop
(:func:`agcctl.analysis.linearize`) must be stable and its tick-rate poles
(:func:`agcctl.analysis.fast_radius`) must lie within ``max_fast_radius``; a candidate that
fails them is not run. The choice is the usable candidate of least J (``rule = "cost"``) or
the knee of the Pareto front of mean P_ace² and mean e² (``rule = "knee"``, the w_e rule of
:mod:`agcctl.training.tuning`). Ties go to the earlier candidate.

A law with a trained table (the lookup law's f_SoC) gets one trained per candidate and w_e of
:class:`FsocTraining`: every such table is a candidate of its own, and a point whose loop
already fails the rules with the constant ``training.reference_gain`` as f_SoC is not
trained. The proposed controller's designed gains (:func:`agcctl.training.gains.tune_gains`)
are this search over K^D_p × K^D_I with the knee rule.

A space is written as TOML (:func:`load_space`)::

    rule = "cost"              # or "knee"
    soc_weight = 60.0          # w_e of J; default training.soc_weight
    max_fast_radius = 0.9      # default training.max_fast_radius

    [parameters.kp]            # a float key of the law's section
    grid = [0.25, 0.5, 0.75]
    [parameters.ki_per_min]
    bounds = [0.0, 2.0]        # default: the declared range

    [optimizer]                # optional: scipy.optimize.minimize after the grid
    method = "Nelder-Mead"     # or "Powell"
    max_evaluations = 40

    [fsoc]                     # the lookup law only: train f_SoC per candidate
    soc_weights = [10.0, 100.0]
    stride = 60
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agcctl.config import (
    SECTIONS,
    SOC_WEIGHT,
    STRIDE,
    Config,
    Range,
    config_to_dict,
    read_toml,
)
from agcctl.errors import ConfigError, TrainingError
from agcctl.parallel import Executor, LocalExecutor
from agcctl.training.tuning import check_grid, knee_distance, loop_indices, pareto_mask

__all__ = ["METHODS", "RULES", "Candidate", "Design", "FsocTraining", "Optimizer", "Parameter",
           "SearchSpace", "config_text", "declared_parameters", "design", "load_space",
           "loop_radii", "space_from_dict", "with_law_values"]

RULES = ("cost", "knee")
"""Choice rules: least J, or the knee of the Pareto front."""

METHODS = ("Nelder-Mead", "Powell")
"""``scipy.optimize.minimize`` methods of the optimizer stage (bounded, derivative-free)."""

EVALUATIONS = Range(1, 10_000, integer=True)
"""``optimizer.max_evaluations``: candidates the optimizer may run."""

RADIUS = Range(0, 1, low_open=True)
"""``max_fast_radius``: as ``training.max_fast_radius``."""


@dataclass(frozen=True)
class Parameter:
    """One searched key of the law's config section.

    Attributes:
        name: The key, e.g. ``kp`` of ``[lookup]``.
        grid: Values of the grid stage, in order; empty: the config's value.
        bounds: ``(low, high)`` of the optimizer stage.

    """

    name: str
    grid: tuple[float, ...]
    bounds: tuple[float, float]

    @classmethod
    def of(cls, law: str, name: str, grid: Sequence[float] = (),
           bounds: tuple[float, float] | None = None) -> Parameter:
        """A parameter of ``law`` with the bounds its section declares unless given.

        Raises:
            ConfigError: If the law's section has no such float key with a range.

        """
        declared = declared_parameters(law)
        if name not in declared:
            raise ConfigError(f"[{law}] has no float key {name!r} with a range; expected one "
                              f"of {', '.join(declared) or '(none)'}")
        return cls(name, tuple(float(v) for v in grid),
                   bounds or _declared_bounds(declared[name]))


@dataclass(frozen=True)
class Optimizer:
    """The optimizer stage: ``scipy.optimize.minimize(method=…)`` within the bounds."""

    method: str = "Nelder-Mead"
    max_evaluations: int = 40


@dataclass(frozen=True)
class FsocTraining:
    """Train the lookup law's f_SoC per candidate: one table per w_e, at a window stride."""

    soc_weights: tuple[float, ...]
    stride: int


@dataclass(frozen=True)
class SearchSpace:
    """What :func:`design` searches and how it chooses.

    Attributes:
        law: The registered law.
        parameters: The searched keys of its section.
        rule: ``"cost"`` (least J) or ``"knee"`` (:data:`RULES`).
        soc_weight: w_e of J.
        max_fast_radius: Largest |z| of the loop's tick-rate poles.
        optimizer: The optimizer stage, or None for the grid only.
        fsoc: f_SoC trainings per candidate (lookup only), or None.

    """

    law: str
    parameters: tuple[Parameter, ...]
    rule: str
    soc_weight: float
    max_fast_radius: float
    optimizer: Optimizer | None = None
    fsoc: FsocTraining | None = None

    @property
    def names(self) -> tuple[str, ...]:
        """The searched keys, in order."""
        return tuple(p.name for p in self.parameters)


@dataclass(frozen=True)
class Candidate:
    """One candidate with its loop radii and indices on the training data.

    Attributes:
        values: The searched keys' values, in the space's order.
        soc_weight: w_e its f_SoC was trained at; NaN for a law without training.
        spectral_radius: Largest |z| of the linear loop's poles.
        fast_radius: Largest |z| of its tick-rate poles.
        stable: Whether it meets the stability rules.
        evaluated: Whether it ran on the training data (False: refused before).
        ace2_mean: Mean P_ace² (MW²) on the training data; NaN if not run.
        e2_mean: Mean e² (MWh²); NaN if not run.
        cost: J = mean P_ace² + w_e·mean e² with the space's w_e.
        score: Scaled distance to the utopia point; NaN off the stable Pareto front.
        stage: ``"grid"`` or ``"optimizer"``.

    """

    values: tuple[float, ...]
    soc_weight: float
    spectral_radius: float
    fast_radius: float
    stable: bool
    evaluated: bool
    ace2_mean: float
    e2_mean: float
    cost: float
    score: float
    stage: str

    @property
    def usable(self) -> bool:
        """Stable, run, and with finite indices: a candidate the choice may take."""
        return (self.stable and self.evaluated and math.isfinite(self.ace2_mean)
                and math.isfinite(self.e2_mean))


@dataclass(frozen=True)
class Design:
    """Every candidate, the chosen one, its configuration and (lookup) its f_SoC.

    Attributes:
        space: The space searched.
        candidates: In the order they ran (grid order, then the optimizer's).
        chosen: Index of the chosen candidate.
        config: The configuration with the chosen values in the law's section.
        table: The chosen candidate's trained f_SoC (None for a law without training).

    """

    space: SearchSpace
    candidates: tuple[Candidate, ...]
    chosen: int
    config: Config
    table: np.ndarray | None

    @property
    def best(self) -> Candidate:
        """The chosen candidate."""
        return self.candidates[self.chosen]

    @property
    def values(self) -> dict[str, float]:
        """The chosen values by key."""
        return dict(zip(self.space.names, self.best.values, strict=True))

    def to_dict(self) -> dict:
        """JSON-ready form (NaN becomes null)."""
        def clean(value: Any) -> Any:
            return None if isinstance(value, float) and not math.isfinite(value) else value
        space = self.space
        return {
            "law": space.law, "rule": space.rule, "soc_weight": space.soc_weight,
            "max_fast_radius": space.max_fast_radius,
            "parameters": [{"name": p.name, "grid": list(p.grid), "bounds": list(p.bounds)}
                           for p in space.parameters],
            "optimizer": None if space.optimizer is None else vars(space.optimizer),
            "fsoc": None if space.fsoc is None else {
                "soc_weights": list(space.fsoc.soc_weights), "stride": space.fsoc.stride},
            "chosen": {**self.values, "soc_weight": clean(self.best.soc_weight),
                       "cost": self.best.cost},
            "candidates": [{**dict(zip(space.names, c.values)),
                            **{k: clean(v) for k, v in vars(c).items() if k != "values"}}
                           for c in self.candidates]}


# ---------------------------------------------------------------------- the law's section
def _section_type(law: str) -> type:
    """The dataclass of the law's config section."""
    from agcctl.controllers.registry import get_law

    config_type = get_law(law).config_type
    if config_type is None:
        raise ConfigError(f"law {law!r} declares no config section: nothing to tune")
    return config_type


def declared_parameters(law: str) -> dict[str, Range]:
    """The keys of the law's section that can be searched, with their declared ranges.

    Those of type float with a numeric range (``kp``, ``ki_per_min``, … of ``[lookup]``).

    Raises:
        AgcctlError: For an unknown law.
        ConfigError: If the law declares no config section.

    """
    return {f.name: f.metadata["range"] for f in dataclasses.fields(_section_type(law))
            if isinstance(f.default, float) and f.metadata.get("range") is not None}


def _declared_bounds(accepted: Range) -> tuple[float, float]:
    """The closed bounds of a declared range (an open low end moved just inside)."""
    low = math.nextafter(accepted.low, math.inf) if accepted.low_open else accepted.low
    return float(low), float(accepted.high)


def with_law_values(cfg: Config, law: str, values: dict[str, float]) -> Config:
    """``cfg`` with ``values`` in the law's section (the other keys as they were)."""
    section = dataclasses.replace(cfg.law_section(law), **values)
    if law in SECTIONS:
        return dataclasses.replace(cfg, **{law: section})
    return dataclasses.replace(cfg, law_sections={**cfg.law_sections, law: section})


# ---------------------------------------------------------------------- the space file
def _number(where: str, value: Any, accepted: Range) -> Any:
    """``value`` (a float unless the range is of integers) if ``accepted`` holds it."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and not accepted.integer:
        value = float(value)
    if not accepted.contains(value):
        raise ConfigError(f"{where} = {value!r}: expected {accepted.expected}")
    return value


def _keys(where: str, table: Any, known: Sequence[str]) -> dict:
    """``table`` if it is a TOML table of ``known`` keys only."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}: expected a table of {', '.join(known)}, got {table!r}")
    for key in table:
        if key not in known:
            raise ConfigError(f"{where}.{key}: unknown key; expected one of {', '.join(known)}")
    return table


def _parameter(source: str, law: str, name: str, spec: Any, cfg: Config) -> Parameter:
    """The ``[parameters.NAME]`` table of a space file, validated."""
    where = f"{source}: parameters.{name}"
    try:
        Parameter.of(law, name)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    accepted = declared_parameters(law)[name]
    spec = _keys(where, spec, ("grid", "bounds"))
    grid = spec.get("grid", [])
    if not isinstance(grid, list):
        raise ConfigError(f"{where}.grid = {grid!r}: expected a list of numbers")
    values = tuple(_number(f"{where}.grid[{i}]", v, accepted) for i, v in enumerate(grid))
    if len(set(values)) != len(values):
        raise ConfigError(f"{where}.grid = {grid!r}: expected distinct values")
    bounds = spec.get("bounds", list(_declared_bounds(accepted)))
    if not (isinstance(bounds, list) and len(bounds) == 2):
        raise ConfigError(f"{where}.bounds = {bounds!r}: expected [low, high]")
    pair = tuple(_number(f"{where}.bounds[{i}]", v, accepted) for i, v in enumerate(bounds))
    if not pair[0] < pair[1]:
        raise ConfigError(f"{where}.bounds = {bounds!r}: expected low < high")
    outside = [v for v in values if not pair[0] <= v <= pair[1]]
    if outside:
        raise ConfigError(f"{where}.grid: {outside[0]!r} lies outside bounds = {bounds!r}")
    start = getattr(cfg.law_section(law), name)
    if not values and not pair[0] <= start <= pair[1]:
        raise ConfigError(f"{where}.bounds = {bounds!r}: the config's {law}.{name} = {start!r} "
                          "(the optimizer's start) lies outside them")
    return Parameter(name, values, pair)  # type: ignore[arg-type]


def space_from_dict(data: dict, cfg: Config, law: str, source: str = "<space>") -> SearchSpace:
    """Build and validate a search space (the TOML form of the module doc).

    Args:
        data: The parsed TOML.
        cfg: The configuration searched from (defaults: its ``training`` section).
        law: The registered law.
        source: The file, for the messages.

    Returns:
        The space.

    Raises:
        ConfigError: ``SOURCE: KEY = VALUE: expected WHAT`` for an unknown key, a wrong
            type, a value out of range, a parameter the law does not declare, an optimizer
            with the knee rule, or an ``[fsoc]`` section for a law other than lookup.

    """
    top = ("rule", "soc_weight", "max_fast_radius", "parameters", "optimizer", "fsoc")
    for key in data:
        if key not in top:
            raise ConfigError(f"{source}: {key}: unknown key; expected one of {', '.join(top)}")
    rule = data.get("rule", "cost")
    if rule not in RULES:
        raise ConfigError(f"{source}: rule = {rule!r}: expected one of {', '.join(RULES)}")
    tr = cfg.training
    soc_weight = _number(f"{source}: soc_weight", data.get("soc_weight", tr.soc_weight),
                         SOC_WEIGHT)
    radius = _number(f"{source}: max_fast_radius",
                     data.get("max_fast_radius", tr.max_fast_radius), RADIUS)
    declared = declared_parameters(law)
    specs = data.get("parameters")
    if not isinstance(specs, dict) or not specs:
        raise ConfigError(f"{source}: [parameters]: expected at least one [parameters.KEY] "
                          f"table, KEY one of {', '.join(declared) or '(none)'} of [{law}]")
    parameters = tuple(_parameter(source, law, name, spec, cfg) for name, spec in specs.items())
    optimizer = None
    if "optimizer" in data:
        spec = _keys(f"{source}: optimizer", data["optimizer"], ("method", "max_evaluations"))
        method = spec.get("method", Optimizer.method)
        if method not in METHODS:
            raise ConfigError(f"{source}: optimizer.method = {method!r}: expected one of "
                              + ", ".join(METHODS))
        optimizer = Optimizer(method, _number(
            f"{source}: optimizer.max_evaluations",
            spec.get("max_evaluations", Optimizer.max_evaluations), EVALUATIONS))
        if rule != "cost":
            raise ConfigError(f"{source}: optimizer: expected rule = \"cost\" (the optimizer "
                              f"minimizes J), got rule = {rule!r}")
    elif not all(p.grid for p in parameters):
        bare = next(p.name for p in parameters if not p.grid)
        raise ConfigError(f"{source}: parameters.{bare}: expected a grid, or an [optimizer] "
                          "section to search its bounds")
    fsoc = None
    if "fsoc" in data:
        if law != "lookup":
            raise ConfigError(f"{source}: [fsoc]: only the lookup law trains an f_SoC, "
                              f"not {law!r}")
        spec = _keys(f"{source}: fsoc", data["fsoc"], ("soc_weights", "stride"))
        weights = spec.get("soc_weights", list(tr.soc_weight_grid))
        if not isinstance(weights, list):
            raise ConfigError(f"{source}: fsoc.soc_weights = {weights!r}: expected a list of "
                              "numbers >= 0")
        weights = [_number(f"{source}: fsoc.soc_weights[{i}]", v, SOC_WEIGHT)
                   for i, v in enumerate(weights)]
        fsoc = FsocTraining(tuple(check_grid(weights, f"{source}: fsoc.soc_weights")),
                            _number(f"{source}: fsoc.stride", spec.get("stride", tr.tune_stride),
                                    STRIDE))
    return SearchSpace(law, parameters, rule, soc_weight, radius, optimizer, fsoc)


def load_space(path: str | Path, cfg: Config, law: str) -> SearchSpace:
    """Read a search space from a TOML file (:func:`space_from_dict`).

    Raises:
        ConfigError: If the file cannot be read, is not TOML, or fails validation; the
            message names the file and the key.

    """
    path = Path(path)
    return space_from_dict(read_toml(path), cfg, law, str(path))


# ---------------------------------------------------------------------- the search
def loop_radii(cfg: Config, law: str, table: np.ndarray | None = None) -> tuple[float, float]:
    """Spectral radius and tick-rate radius of the law's linear loop (f_SoC at half SoC)."""
    from agcctl.analysis import fast_radius, linearize
    from agcctl.controllers import build_controller
    from agcctl.model.loop import Plant

    loop = linearize(build_controller(cfg, law, table), Plant.from_config(cfg))
    poles = np.linalg.eigvals(loop.a)
    return float(np.max(np.abs(poles))), fast_radius(poles)


class _Search:
    """Runs candidates of one space on one training series and keeps them in order."""

    def __init__(self, cfg: Config, w: np.ndarray, space: SearchSpace, executor: Executor,
                 progress: bool, report: Callable[[Candidate], None] | None) -> None:
        self.cfg, self.w, self.space = cfg, w, space
        self.executor, self.progress, self.report = executor, progress, report
        self.candidates: list[Candidate] = []
        self.tables: list[np.ndarray | None] = []
        self.points: dict[tuple[float, ...], list[Candidate]] = {}

    def ok(self, radii: tuple[float, float]) -> bool:
        """The stability rules of the designed columns."""
        return radii[0] < 1.0 and radii[1] <= self.space.max_fast_radius

    def run(self, values: Sequence[float], stage: str) -> list[Candidate]:
        """Run the candidates of one point (one per trained f_SoC); return them."""
        from agcctl.training.train import train_weights

        key = tuple(float(v) for v in values)
        space = self.space
        cfg = with_law_values(self.cfg, space.law, dict(zip(space.names, key)))
        fsoc = space.fsoc
        probe = None if fsoc is None else np.full(cfg.lookup.bins, cfg.training.reference_gain)
        pre = loop_radii(cfg, space.law, probe)
        runs: list[np.ndarray | None] = []
        if self.ok(pre):
            runs = [None] if fsoc is None else [
                t.f_soc for t in train_weights(cfg, self.w, soc_weights=fsoc.soc_weights,
                                               stride=fsoc.stride, executor=self.executor,
                                               progress=self.progress)]
        out = []
        for i, soc_weight in enumerate((math.nan,) if fsoc is None else fsoc.soc_weights):
            radii, evaluated, indices, table = pre, False, (math.nan, math.nan), None
            if runs:
                table, evaluated = runs[i], True
                radii = pre if fsoc is None else loop_radii(cfg, space.law, table)
                indices = loop_indices(cfg, self.w, space.law, table)
            cost = indices[0] + space.soc_weight * indices[1]
            out.append(Candidate(key, float(soc_weight), *radii,
                                 self.ok(radii), evaluated, *indices, float(cost), math.nan,
                                 stage))
            self.tables.append(table)
        self.candidates += out
        self.points[key] = out
        for candidate in out:
            if self.report is not None:
                self.report(candidate)
        return out

    def cost(self, values: np.ndarray) -> float:
        """J of the best usable candidate of a point; inf where none is usable.

        A point that already ran (the optimizer starts from the best grid point, and may
        come back to a point) is not run or recorded again.
        """
        key = tuple(float(v) for v in values)
        ran = self.points.get(key) or self.run(key, "optimizer")
        costs = [c.cost for c in ran if c.usable]
        return min(costs) if costs else math.inf


def design(cfg: Config, w: np.ndarray, space: SearchSpace, *, executor: Executor | None = None,
           progress: bool = False, report: Callable[[Candidate], None] | None = None) -> Design:
    """Search a law's parameters on the training data and choose (see the module doc).

    Args:
        cfg: Configuration of the storage size (the unsearched keys keep their values).
        w: Training ACE (MW), one contiguous series; the test data is never passed here.
        space: What to search (:func:`load_space`).
        executor: Where f_SoC trainings run; None means local threads.
        progress: Show the trainings' progress bars.
        report: Called with each candidate once it has run (for progress lines).

    Returns:
        The candidates and the choice.

    Raises:
        TrainingError: If no candidate is usable (naming the grids).

    """
    search = _Search(cfg, np.ascontiguousarray(w, dtype=np.float64), space,
                     executor or LocalExecutor(), progress, report)
    section = cfg.law_section(space.law)
    grids = [p.grid or (getattr(section, p.name),) for p in space.parameters]
    for values in itertools.product(*grids):
        search.run(values, "grid")
    if space.optimizer is not None:
        from scipy.optimize import minimize

        usable = [c for c in search.candidates if c.usable]
        start = min(usable, key=lambda c: c.cost).values if usable else tuple(
            g[0] for g in grids)
        # a refused point costs inf: Powell's bounded line search then meets inf − inf in
        # its parabolic step, which it drops for a golden-section step (no warning wanted)
        with np.errstate(invalid="ignore"):
            minimize(search.cost, np.array(start), method=space.optimizer.method,
                     bounds=[p.bounds for p in space.parameters],
                     options={"maxfev": space.optimizer.max_evaluations})
    return _choose(cfg, space, search.candidates, search.tables)


def _choose(cfg: Config, space: SearchSpace, candidates: list[Candidate],
            tables: list[np.ndarray | None]) -> Design:
    """Score the stable Pareto front and take the rule's choice."""
    usable = np.array([c.usable for c in candidates])
    if not usable.any():
        grids = ", ".join(f"{space.law}.{p.name} in {list(p.grid) or list(p.bounds)}"
                          for p in space.parameters)
        weights = "" if space.fsoc is None else f", w_e in {list(space.fsoc.soc_weights)}"
        closest = min(candidates, key=lambda c: (c.spectral_radius, c.fast_radius))
        raise TrainingError(
            f"{cfg.name}: no stable gains: {grids}{weights} all leave a tick-rate pole outside "
            f"|z| = {space.max_fast_radius:g} or the loop unstable (at best spectral radius "
            f"{closest.spectral_radius:.6g}, tick-rate radius {closest.fast_radius:.4g}); "
            "change the grid or the bounds")
    indices = np.array([[c.ace2_mean, c.e2_mean] for c in candidates])
    front = usable.copy()
    front[usable] = pareto_mask(indices[usable, 0], indices[usable, 1])
    scores = np.full(len(candidates), np.nan)
    scores[usable] = knee_distance(indices[usable], front[usable])
    candidates = [dataclasses.replace(c, score=float(s)) for c, s in zip(candidates, scores)]
    if space.rule == "knee":
        chosen = int(np.nanargmin(scores))
    else:
        costs = np.where(usable, [c.cost for c in candidates], np.inf)
        chosen = int(np.argmin(costs))
    best = candidates[chosen]
    config = with_law_values(cfg, space.law, dict(zip(space.names, best.values)))
    return Design(space, tuple(candidates), chosen, config, tables[chosen])


# ---------------------------------------------------------------------- the config file
def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False, allow_nan=False)  # JSON escapes = TOML
    return "[" + ", ".join(_toml_value(v) for v in value) + "]"


def config_text(cfg: Config, header: Sequence[str] = ()) -> str:
    """The whole configuration as TOML text, every section and key, comments first.

    Args:
        cfg: The configuration (with a law's section where it sets one).
        header: Comment lines (without ``#``) put at the top.

    Returns:
        Text that :func:`agcctl.config.load_config` reads back into ``cfg``.

    """
    lines = [f"# {line}" for line in header]
    for section, values in config_to_dict(cfg).items():
        lines += ["", f"[{section}]"]
        lines += [f"{key} = {_toml_value(value)}" for key, value in values.items()]
    return "\n".join(lines).lstrip("\n") + "\n"
