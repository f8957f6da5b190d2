"""Best-hindsight training of f_SoC for one configuration (paper §III, docs/training.md)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agcctl import __version__
from agcctl._jit_cache import source_fingerprint
from agcctl.config import Config, check_value, config_to_dict, field_range
from agcctl.controllers.lookup import LookupParams, lookup_params
from agcctl.errors import TrainingError
from agcctl.fsoc_file import (
    TableFile,
    compatibility_key,
    fingerprint,
    make_table_file,
    save_table,
)
from agcctl.model.loop import Plant
from agcctl.parallel import Executor, LocalExecutor
from agcctl.training.fit import FittedTable, fit_table
from agcctl.training.initial import initial_states, window_starts
from agcctl.training.search import WINDOW_STATE, SearchParams, solve_weighted_windows

__all__ = ["CHUNK_WINDOWS", "FINGERPRINT_QUANTUM_MW", "TrainedTable", "code_version",
           "data_fingerprint", "evaluations_per_window", "search_params", "solve", "solve_chunk",
           "solve_weights", "train", "train_weights", "training_settings"]

CHUNK_WINDOWS = 1024
"""Windows per unit of parallel work (fixed, so results never depend on the worker count)."""


def search_params(cfg: Config, soc_weight: float | None = None) -> SearchParams:
    """The K_e search settings of ``cfg.training``, with w_e overridden when given."""
    tr = cfg.training
    return SearchParams(
        soc_weight=float(tr.soc_weight if soc_weight is None else soc_weight),
        gain_max=tr.gain_max, coarse_points=tr.coarse_points, fine_points=tr.fine_points,
        fine_levels=tr.fine_levels, golden_iterations=tr.golden_iterations)


def evaluations_per_window(search: SearchParams, soc_weights: int = 1) -> float:
    """Closed-loop window simulations the search runs per window and w_e.

    Args:
        search: Search settings.
        soc_weights: How many values of w_e are searched together; they share the coarse
            grid's simulations (:func:`~agcctl.training.search.solve_weighted_windows`).
    """
    refine = search.fine_levels * search.fine_points + 2 + search.golden_iterations
    return search.coarse_points / soc_weights + refine


def solve_chunk(w: np.ndarray, window_ticks: int, search: SearchParams,
                soc_weights: np.ndarray, plant: Plant, law: LookupParams, t0: np.ndarray,
                states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve one chunk of windows; ``(K_e, J)`` of shape (w_e, window) (runs on any worker)."""
    gains = np.full((soc_weights.shape[0], t0.shape[0]), np.nan)
    costs = np.full((soc_weights.shape[0], t0.shape[0]), np.nan)
    solve_weighted_windows(w, t0, states, window_ticks, search, soc_weights, plant, law, gains,
                           costs)
    return gains, costs


def solve(w: np.ndarray, t0: np.ndarray, states: np.ndarray, cfg: Config, search: SearchParams,
          executor: Executor, progress: bool = False, desc: str = "windows"
          ) -> tuple[np.ndarray, np.ndarray]:
    """Solve paper eq. 12 for every window start with w_e = ``search.soc_weight``.

    :func:`solve_weights` with one w_e; ``(K_e, J)`` per window, in window order.

    Raises:
        TrainingError: As :func:`solve_weights`.
    """
    gains, costs = solve_weights(w, t0, states, cfg, search, (search.soc_weight,), executor,
                                 progress, desc)
    return gains[0], costs[0]


def solve_weights(w: np.ndarray, t0: np.ndarray, states: np.ndarray, cfg: Config,
                  search: SearchParams, soc_weights: Sequence[float], executor: Executor,
                  progress: bool = False, desc: str = "windows"
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Solve paper eq. 12 for every window start and every w_e, in parallel chunks.

    The values of w_e share the coarse grid's window simulations; each one's result is the
    one a search with that w_e alone finds, bit for bit.

    Args:
        w: Training ACE (MW).
        t0: Window starts.
        states: Initial states of shape (7, len(t0)).
        cfg: Configuration (plant, law, window length).
        search: Search settings; its ``soc_weight`` is not used.
        soc_weights: The values of w_e.
        executor: Where the chunks run.
        progress: Show a progress bar.
        desc: Label of the progress bar.

    Returns:
        ``(K_e, J)`` of shape (len(soc_weights), len(t0)), in w_e and window order.

    Raises:
        TrainingError: If the cost of a window was not finite at some K_e (an overflow),
            naming the window, its start, the gain and w_e.

    """
    weights = np.array(soc_weights, dtype=float)
    plant = Plant.from_config(cfg)
    law = lookup_params(cfg)
    bounds = range(0, t0.size, CHUNK_WINDOWS)
    chunks = [(np.ascontiguousarray(t0[i:i + CHUNK_WINDOWS]),
               np.ascontiguousarray(states[:, i:i + CHUNK_WINDOWS])) for i in bounds]
    shared = (np.ascontiguousarray(w, dtype=float), cfg.training.window_ticks, search,
              weights, plant, law)
    results = executor.map(solve_chunk, shared, chunks, [c[0].size for c in chunks], desc,
                           progress)
    if not results:
        return np.zeros((weights.size, 0)), np.zeros((weights.size, 0))
    gains = np.concatenate([r[0] for r in results], axis=1)
    costs = np.concatenate([r[1] for r in results], axis=1)
    for i, weight in enumerate(weights):
        _check_solutions(cfg, t0, search._replace(soc_weight=float(weight)), gains[i],
                         costs[i])
    return gains, costs


def _check_solutions(cfg: Config, t0: np.ndarray, search: SearchParams, gains: np.ndarray,
                     costs: np.ndarray) -> None:
    """Refuse window solutions that are not finite numbers (see :mod:`.kernel`).

    Raises:
        TrainingError: Naming the first such window, its start t0, the gain and w_e.
    """
    bad = ~(np.isfinite(costs) & np.isfinite(gains))
    if not bad.any():
        return
    i = int(np.flatnonzero(bad)[0])
    raise TrainingError(
        f"{cfg.name}: training window {i} (t0 = tick {int(t0[i])} of the training data): the "
        f"window cost J = Σ P_ace² + w_e·e² over training.window_ticks + 1 = "
        f"{cfg.training.window_ticks + 1} ticks is {costs[i]} at K_e = {gains[i]:g} MW/MWh "
        f"with w_e = {search.soc_weight:g}; {int(bad.sum())} of {bad.size} windows are not "
        "finite: lower w_e (training.soc_weight, --soc-weight or the tuning grid)")


@dataclass(frozen=True)
class TrainedTable:
    """A trained f_SoC and everything it came from.

    Attributes:
        fitted: The table and its per-bin statistics.
        t0: Window starts.
        soc0: SoC at each window start (MWh).
        gains: Optimal K_e per window (MW/MWh).
        costs: J at that K_e per window.
        metadata: Provenance written into the table file.

    """

    fitted: FittedTable
    t0: np.ndarray
    soc0: np.ndarray
    gains: np.ndarray
    costs: np.ndarray
    metadata: dict[str, Any]

    @property
    def f_soc(self) -> np.ndarray:
        """Gain per SoC bin (MW/MWh)."""
        return self.fitted.f_soc

    def table_file(self) -> TableFile:
        """The table with its provenance, as a table file holds it."""
        return make_table_file(self.fitted.f_soc, self.fitted.counts, self.fitted.raw_mean,
                               self.metadata)

    def save(self, path: str | Path) -> None:
        """Write the versioned table file (atomically)."""
        save_table(path, self.table_file())


def code_version() -> dict[str, str]:
    """Package version and a hash of its source (any code change changes it)."""
    return {"agcctl": __version__, "source": source_fingerprint()}


FINGERPRINT_QUANTUM_MW = 1e-3
"""Resolution of :func:`data_fingerprint` (MW): 1 kW, far below any meaningful change."""


def data_fingerprint(w: np.ndarray) -> str:
    """Fingerprint of an ACE series: its values rounded to 1 kW, then hashed.

    Not a hash of the raw float bits, which another CPU's or library's arithmetic can change
    in the last place without changing the data: two series get the same fingerprint when
    every sample rounds to the same multiple of :data:`FINGERPRINT_QUANTUM_MW`
    (docs/regression.md, "Tolerance").
    """
    return fingerprint(np.rint(np.asarray(w, dtype=np.float64) / FINGERPRINT_QUANTUM_MW))


def training_settings(cfg: Config, soc_weight: float | None, stride: int | None
                      ) -> dict[str, Any]:
    """The effective training section: ``cfg.training`` with w_e and stride overridden.

    Raises:
        ConfigError: If an override is outside the range of its config key.
    """
    settings = dataclasses.asdict(cfg.training)
    settings["soc_weight_grid"] = list(settings["soc_weight_grid"])
    if soc_weight is not None:
        settings["soc_weight"] = float(check_value(
            "soc_weight", float(soc_weight), field_range("training.soc_weight")))
    if stride is not None:
        settings["stride"] = check_value("stride", int(stride), field_range("training.stride"))
    return settings


def train(cfg: Config, w: np.ndarray, *, soc_weight: float | None = None,
          stride: int | None = None, executor: Executor | None = None,
          progress: bool = False, data_source: str = "") -> TrainedTable:
    """Train f_SoC on an uncorrected-ACE series (the training split only).

    Args:
        cfg: Configuration of the storage size.
        w: Training ACE (MW), one contiguous series.
        soc_weight: w_e; None means ``training.soc_weight``.
        stride: Window-start stride; None means ``training.stride``.
        executor: Where the windows are solved; None means local threads on all cores.
        progress: Show a progress bar.
        data_source: Name of the data, recorded in the metadata.

    Returns:
        The trained table with its windows and provenance.

    Raises:
        ConfigError: If ``soc_weight`` or ``stride`` is outside its config key's range.
        TrainingError: If the series is shorter than one window, a window's cost is not
            finite, or no SoC bin gets enough windows.

    """
    return train_weights(cfg, w, soc_weights=[soc_weight], stride=stride, executor=executor,
                         progress=progress, data_source=data_source)[0]


def train_weights(cfg: Config, w: np.ndarray, *, soc_weights: Sequence[float | None],
                  stride: int | None = None, executor: Executor | None = None,
                  progress: bool = False, data_source: str = "") -> list[TrainedTable]:
    """Train one f_SoC per w_e on the same windows, the window searches run together.

    Each table is the one :func:`train` gives for its w_e, bit for bit; the searches share
    the reference run, the initial states and the coarse grid's window simulations.

    Args:
        cfg: Configuration of the storage size.
        w: Training ACE (MW), one contiguous series.
        soc_weights: The values of w_e; None in it means ``training.soc_weight``.
        stride: Window-start stride; None means ``training.stride``.
        executor: Where the windows are solved; None means local threads on all cores.
        progress: Show a progress bar.
        data_source: Name of the data, recorded in the metadata.

    Returns:
        The trained tables, in the order of ``soc_weights``.

    Raises:
        ConfigError: If a w_e or ``stride`` is outside its config key's range.
        TrainingError: As :func:`train` (the first w_e in order that fails is named).
        ValueError: If ``soc_weights`` is empty.

    """
    if not soc_weights:
        raise ValueError("train_weights needs at least one w_e")
    settings = [training_settings(cfg, v, stride) for v in soc_weights]
    w = np.ascontiguousarray(w, dtype=np.float64)
    plant = Plant.from_config(cfg)
    law = lookup_params(cfg)
    t0 = window_starts(w.size, cfg.training.window_ticks, settings[0]["stride"])
    states = initial_states(w, t0, cfg, plant, law)
    search = search_params(cfg, settings[0]["soc_weight"])
    weights = [s["soc_weight"] for s in settings]
    gains, costs = solve_weights(
        w, t0, states, cfg, search, weights, executor or LocalExecutor(), progress,
        desc=f"{cfg.name} w_e={','.join(f'{v:g}' for v in weights)}")
    soc0 = states[WINDOW_STATE.index("soc")]
    data_fp, code = data_fingerprint(w), code_version()
    tables = []
    for i, setting in enumerate(settings):
        fitted = fit_table(soc0, gains[i], law, cfg.training.min_bin_windows)
        metadata = {
            "config_name": cfg.name,
            "config": config_to_dict(cfg),
            "compatibility": compatibility_key(cfg),
            "training": setting,
            "soc_weight": setting["soc_weight"],
            "window_ticks": cfg.training.window_ticks,
            "windows": int(t0.size),
            "thin_bins": int(fitted.thin.sum()),
            "data": {"fingerprint": data_fp, "ticks": int(w.size), "source": data_source},
            "code": dict(code),
        }
        tables.append(TrainedTable(fitted, t0, soc0, gains[i], costs[i], metadata))
    return tables
