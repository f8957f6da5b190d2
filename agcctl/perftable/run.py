"""Tune, train and evaluate every storage size: the numbers behind the performance table.

For each size: w_e is tuned on the training split (:mod:`agcctl.training.tuning`), the
final table is trained at that w_e, and PJM, LQR and the proposed lookup controller run on
the test split from the config's initial state. Tuning results and tables are cached on
disk, keyed on the config values they depend on, the training settings, the training
data's fingerprint and the code version, so a repeated run only evaluates.

With ``design`` (the default of ``agcctl table``) two more columns run controllers designed
for the 2-s loop: ``lqr_designed`` (``lqr.gain_source = "loop"``, ``control.dlqr`` on the
simulator's own loop, :mod:`agcctl.lqr_design`) and ``proposed_designed`` (K^D_p, K^D_I and w_e
chosen together under a bound on the tick-rate poles, :mod:`agcctl.training.gains`, with a
table trained at those gains).

Columns of further registered laws, each with a config of its own, come as ``(name,
config)`` pairs (:mod:`agcctl.perftable.columns`). Further columns (e.g. the MPC reference)
plug in as :data:`ColumnFn` callables; they
run once every size is trained, the sizes side by side (local processes, or the workers of
a Dask cluster). On a cluster the sizes are also trained side by side, so that the windows
of all of them keep the workers busy. Each size's numbers are computed the same way in
either case, so the table is the same bit for bit.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from agcctl._jit_cache import cache_root
from agcctl.atomic import write_text_atomic
from agcctl.cache_entry import (
    STAMP_FIELD,
    StaleEntry,
    check_entry_path,
    check_stamp,
    content_fingerprint,
    make_stamp,
    warn_rebuilt,
)
from agcctl.config import Config
from agcctl.controllers import build_controller
from agcctl.controllers.lookup import with_lookup_gains
from agcctl.data.ace import SplitData
from agcctl.errors import ConfigError
from agcctl.fsoc_file import (
    TableFile,
    check_compatible,
    compatibility_key,
    fingerprint,
    read_table_file,
    save_table,
)
from agcctl.metrics import config_metrics
from agcctl.model.loop import Plant, PlantState
from agcctl.parallel import Executor, LocalExecutor
from agcctl.perftable.columns import (
    ColumnSpec,
    ControllerColumn,
    Rival,
    check_same_plant,
    column_rival,
    controller_columns,
)
from agcctl.perftable.profiles import Profile
from agcctl.sim.simulate import simulate_fast
from agcctl.training.gains import GainTuning, tune_gains
from agcctl.training.train import (
    TrainedTable,
    code_version,
    data_fingerprint,
    train,
    training_settings,
)
from agcctl.training.tuning import TuningResult, check_grid, loop_indices, tune_soc_weight

__all__ = ["BUILTIN_COLUMNS", "ColumnFn", "PiecedColumn", "Rival", "SizeResult", "TableCache",
           "TableRun", "default_cache_dir", "designed_configs", "rivals", "run_column",
           "run_size", "run_table", "test_metrics"]

ColumnFn = Callable[[Config, np.ndarray, float, np.ndarray, Mapping[str, Rival]],
                    Mapping[str, float]]
"""An extra table column: ``fn(cfg, test_ace, soc_weight, f_soc, rivals) -> metrics`` with
at least ``ace2_mean`` (MW²) and ``e2_mean`` (MWh²), run on the test split (its first
contiguous piece) from the config's initial state; ``soc_weight`` is the size's w_e,
``f_soc`` its trained table and ``rivals`` the row's causal columns by name
(:func:`rivals`), for a column that compares them. The sizes run in parallel processes, so
with more than one size and worker ``fn`` must pickle (a module-level function or an
instance of a module-level class)."""



@runtime_checkable
class PiecedColumn(Protocol):
    """An extra column whose work for a size is independent pieces (the MPC column).

    :func:`run_column` runs the pieces of every size side by side on the executor and joins
    each size's results in the parent, so that the column is the same wherever the pieces
    ran. Instances must pickle (see :data:`ColumnFn`).
    """

    def pieces(self, cfg: Config, w_test: np.ndarray, soc_weight: float
               ) -> tuple[Any, list[tuple[tuple, int]]]:
        """``(plan, [(arguments of run_piece, weight on the progress bar), …])`` of a size."""

    def run_piece(self, *args: Any) -> Any:
        """One piece's result (in a worker)."""

    def join(self, cfg: Config, w_test: np.ndarray, soc_weight: float, plan: Any,
             results: list[Any], size_rivals: Mapping[str, Rival]) -> Mapping[str, float]:
        """The size's metrics from its plan and its pieces' results, in order."""


BUILTIN_COLUMNS = {"proposed": "lookup", "lqr": "lqr", "pjm": "pjm"}
"""Table columns of the built-in controllers: column name -> controller name."""


def default_cache_dir() -> Path:
    """``<cache root>/tables`` (``~/.cache/agcctl/tables`` unless ``AGCCTL_CACHE`` is set)."""
    return cache_root() / "tables"


@dataclass
class SizeResult:
    """Everything the table shows for one storage size.

    Attributes:
        cfg: The size's configuration.
        soc_weight: w_e of the final table.
        tuning: The w_e search (None when w_e was not tuned).
        table: The final f_SoC table with its provenance.
        metrics: Test-split metrics per column.
        cached: Whether the table came from the cache.
        seconds: Wall time spent on this size.
        designed: The search of the designed gains (None without the designed columns).
        designed_table: The f_SoC table trained at the designed gains.
        columns: The added columns' controllers (:mod:`agcctl.perftable.columns`) by
            column name.
        column_training: Their mean P_ace² and mean e² on the training data (for the Pareto
            figure), where w_e was tuned.

    """

    cfg: Config
    soc_weight: float
    tuning: TuningResult | None
    table: TableFile
    metrics: dict[str, dict[str, float]]
    cached: bool
    seconds: float
    designed: GainTuning | None = None
    designed_table: TableFile | None = None
    columns: dict[str, Rival] = field(default_factory=dict)
    column_training: dict[str, tuple[float, float]] = field(default_factory=dict)


@dataclass
class TableRun:
    """A complete table run: profile, data, one result per size and the added columns."""

    profile: Profile
    data: SplitData
    sizes: list[SizeResult] = field(default_factory=list)
    controllers: list[ControllerColumn] = field(default_factory=list)

    def data_summary(self) -> dict:
        """Source, start, ticks and fingerprint of both splits (JSON-ready)."""
        return {split.split: {"source": split.source, "start": str(split.start),
                              "ticks": int(split.values.size),
                              "pieces": len(split.breaks) + 1,
                              "fingerprint": data_fingerprint(split.values)}
                for split in (self.data.train, self.data.test)}


def test_metrics(cfg: Config, pieces: Sequence[np.ndarray], controller: str,
                 table: np.ndarray | None = None) -> dict[str, float]:
    """Every metric of :func:`agcctl.metrics.compute_metrics` for one controller.

    Each contiguous piece of the test series is run from the config's initial state (the
    loop state cannot be carried across a gap in time); the metrics are over all ticks of
    all pieces, so a piece counts by its length.

    Args:
        cfg: The size's configuration.
        pieces: Uncorrected ACE (MW) of each contiguous piece.
        controller: Controller name.
        table: f_SoC table of the lookup controller.

    Returns:
        The metrics by name.
    """
    plant, state = Plant.from_config(cfg), PlantState.from_config(cfg)
    runs = [simulate_fast(build_controller(cfg, controller, table), w, plant, state)
            for w in pieces]
    return config_metrics(cfg, {name: np.concatenate([r[name] for r in runs])
                                for name in ("p_ace", "regd", "pe", "soc")})


class TableCache:
    """Tuning results (JSON) and tables (.npz) on disk; None as folder disables it.

    Every entry carries a stamp (:mod:`agcctl.cache_entry`): its kind, the key its file is
    named by, the settings and a fingerprint of its content. An entry that cannot be read
    (e.g. truncated by a full disk), has no stamp or a stamp that does not match, or holds
    a defect (a tuning result whose chosen w_e is not on its grid, a table of another
    plant) is recomputed and overwritten, with one warning line naming the file. A folder
    where an entry belongs is refused before the work.

    Args:
        folder: Cache folder, or None for no caching.

    """

    def __init__(self, folder: str | Path | None) -> None:
        self.folder = None if folder is None else Path(folder)

    @staticmethod
    def key(kind: str, cfg: Config, settings: dict, w: np.ndarray) -> str:
        """Cache key: what the result depends on (config, settings, data bits, code)."""
        return fingerprint(kind, compatibility_key(cfg), settings,
                           np.ascontiguousarray(w, dtype=np.float64), code_version())

    def _entry(self, kind: str, cfg: Config, settings: dict, w: np.ndarray, suffix: str
               ) -> tuple[Path | None, str, dict]:
        """The entry's path (None without a cache; a folder refused), key and stamp settings."""
        key = self.key(kind, cfg, settings, w)
        if self.folder is None:
            return None, key, {}
        path = self.folder / f"{kind}-{cfg.name}-{key}{suffix}"
        check_entry_path(path)
        return path, key, {"config": cfg.name, "settings": settings}

    def tuning(self, cfg: Config, settings: dict, w: np.ndarray,
               compute: Callable[[], TuningResult]) -> TuningResult:
        """The cached tuning result, or ``compute()`` (then stored)."""
        return self.search("tuning", TuningResult, cfg, settings, w, compute)

    def search(self, kind: str, result_type: type, cfg: Config, settings: dict,
               w: np.ndarray, compute: Callable[[], Any]) -> Any:
        """A cached search result of ``kind`` (``to_dict``/``from_dict``), or ``compute()``."""
        path, key, stamped = self._entry(kind, cfg, settings, w, ".json")
        if path is not None and path.is_file():
            try:
                return _read_search(path, result_type, kind, key, stamped)
            except StaleEntry as exc:
                warn_rebuilt(path, exc)
        result = compute()
        if path is not None:
            document = result.to_dict()
            entry = {STAMP_FIELD: make_stamp(kind, key, stamped, content_fingerprint(document)),
                     "result": document}
            write_text_atomic(path, json.dumps(entry, indent=1, allow_nan=False) + "\n")
        return result

    def table(self, cfg: Config, settings: dict, w: np.ndarray,
              compute: Callable[[], TrainedTable]) -> tuple[TableFile, bool]:
        """The cached table, or ``compute()`` (then stored); returns (table, was cached)."""
        path, key, stamped = self._entry("table", cfg, settings, w, ".npz")
        if path is not None and path.is_file():
            try:
                return _read_table(path, cfg, key, stamped), True
            except StaleEntry as exc:
                warn_rebuilt(path, exc)
        made = compute().table_file()
        if path is not None:
            stamp = make_stamp("table", key, stamped, _table_fingerprint(made))
            save_table(path, dataclasses.replace(
                made, metadata={**made.metadata, STAMP_FIELD: stamp}))
        return made, False


def _read_search(path: Path, result_type: type, kind: str, key: str, stamped: dict) -> Any:
    """A search result from its cache entry, its stamp and content checked."""
    try:
        entry = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise StaleEntry(f"unreadable ({type(exc).__name__}: {exc})") from None
    document = entry.get("result") if isinstance(entry, dict) else None
    check_stamp(entry.get(STAMP_FIELD) if isinstance(entry, dict) else None, kind, key,
                stamped, content_fingerprint(document))
    try:
        return result_type.from_dict(document)
    except Exception as exc:  # noqa: BLE001 - any defect of the content is rebuilt
        raise StaleEntry(f"its content is defective ({type(exc).__name__}: {exc})") from None


def _table_fingerprint(table: TableFile) -> str:
    """Fingerprint of a table file's content: its arrays and its metadata."""
    return content_fingerprint(table.f_soc, table.counts, table.raw_mean,
                       {k: v for k, v in table.metadata.items() if k != STAMP_FIELD})


def _read_table(path: Path, cfg: Config, key: str, stamped: dict) -> TableFile:
    """A table from its cache entry, its stamp, content and plant checked."""
    try:
        stored = read_table_file(path)
        check_compatible(stored, cfg, path)
    except ConfigError as exc:
        raise StaleEntry(str(exc).removeprefix(f"{path}: ")) from None
    check_stamp(stored.metadata.get(STAMP_FIELD), "table", key, stamped,
                _table_fingerprint(stored))
    return dataclasses.replace(stored, metadata={k: v for k, v in stored.metadata.items()
                                                 if k != STAMP_FIELD})


def designed_configs(cfg: Config, gains: GainTuning) -> tuple[Config, Config]:
    """The configurations of the designed columns: ``(lqr_designed, proposed_designed)``."""
    return (dataclasses.replace(cfg, lqr=dataclasses.replace(cfg.lqr, gain_source="loop")),
            with_lookup_gains(cfg, gains.kp, gains.ki_per_min))


def rivals(size: SizeResult) -> dict[str, Rival]:
    """The causal columns of a size by table column name, as :data:`Rival` entries.

    The built-in columns, the designed ones where the size has them, and the added ones.
    """
    out: dict[str, Rival] = {
        column: (size.cfg, controller, size.table.f_soc if controller == "lookup" else None)
        for column, controller in BUILTIN_COLUMNS.items()}
    if size.designed is not None and size.designed_table is not None:
        lqr, designed = designed_configs(size.cfg, size.designed)
        out["lqr_designed"] = (lqr, "lqr", None)
        out["proposed_designed"] = (designed, "lookup", size.designed_table.f_soc)
    out.update(size.columns)
    return out


def _designed(cfg: Config, data: SplitData, profile: Profile, cache: TableCache,
              executor: Executor, grid: Sequence[float] | None, progress: bool
              ) -> tuple[GainTuning, TableFile, dict[str, dict[str, float]]]:
    """The designed gains, their table and the two designed columns' test metrics."""
    w_train, test_pieces = data.train.values, data.test.pieces()
    train_cfg = cfg.training
    weights = check_grid(train_cfg.soc_weight_grid if grid is None else grid)
    stride = train_cfg.tune_stride if profile.tune_stride is None else profile.tune_stride
    settings = {**training_settings(cfg, None, stride), "soc_weight_grid": weights}
    gains = cache.search("gains", GainTuning, cfg, settings, w_train, lambda: tune_gains(
        cfg, w_train, kp_grid=train_cfg.gain_kp_grid, ki_grid=train_cfg.gain_ki_grid,
        soc_weights=weights, stride=stride, max_fast_radius=train_cfg.max_fast_radius,
        executor=executor, progress=progress))
    _, designed = designed_configs(cfg, gains)
    table, _ = cache.table(designed, training_settings(designed, gains.soc_weight,
                                                       profile.stride), w_train,
                           lambda: train(designed, w_train, soc_weight=gains.soc_weight,
                                         stride=profile.stride, executor=executor,
                                         progress=progress, data_source=data.train.source))
    lqr, designed = designed_configs(cfg, gains)
    metrics = {"lqr_designed": test_metrics(lqr, test_pieces, "lqr"),
               "proposed_designed": test_metrics(designed, test_pieces, "lookup",
                                                 table.f_soc)}
    return gains, table, metrics


def run_size(cfg: Config, data: SplitData, profile: Profile, cache: TableCache,
             executor: Executor, *, tune: bool = True, grid: Sequence[float] | None = None,
             progress: bool = False, design: bool = False,
             controllers: Sequence[ControllerColumn] = ()) -> SizeResult:
    """Tune w_e, train the table and evaluate the controllers' columns for one storage size.

    Args:
        cfg: The size's configuration.
        data: Training and test series.
        profile: Strides of the run.
        cache: Where tuning results and tables are cached.
        executor: Where windows are solved.
        tune: Tune w_e; otherwise use ``training.soc_weight``.
        grid: w_e grid; None means ``training.soc_weight_grid``.
        progress: Show progress bars.
        design: Add the columns of the controllers designed for the 2-s loop
            (``lqr_designed``, ``proposed_designed``).
        controllers: Added columns (:func:`agcctl.perftable.columns.column_rival`).

    Returns:
        The size's row of the table (without the extra columns of :func:`run_table`).

    """
    started = time.perf_counter()
    w_train, test_pieces = data.train.values, data.test.pieces()
    tuning = None
    soc_weight = cfg.training.soc_weight
    if tune:
        values = check_grid(cfg.training.soc_weight_grid if grid is None else grid)
        tune_settings = training_settings(cfg, None, profile.tune_stride)
        tune_settings["soc_weight_grid"] = values
        tuning = cache.tuning(cfg, tune_settings, w_train, lambda: tune_soc_weight(
            cfg, w_train, grid=values, stride=profile.tune_stride, executor=executor,
            progress=progress))
        soc_weight = tuning.chosen
    settings = training_settings(cfg, soc_weight, profile.stride)
    table, cached = cache.table(cfg, settings, w_train, lambda: train(
        cfg, w_train, soc_weight=soc_weight, stride=profile.stride, executor=executor,
        progress=progress, data_source=data.train.source))
    metrics = {column: test_metrics(cfg, test_pieces, controller,
                                    table.f_soc if controller == "lookup" else None)
               for column, controller in BUILTIN_COLUMNS.items()}
    gains = designed_table = None
    if design:
        gains, designed_table, designed_metrics = _designed(cfg, data, profile, cache,
                                                            executor, grid, progress)
        metrics.update(designed_metrics)
    columns = {c.column: column_rival(c, cfg, table) for c in controllers}
    for column, (column_cfg, law, column_table) in columns.items():
        metrics[column] = test_metrics(column_cfg, test_pieces, law, column_table)
    training = {} if tuning is None else {
        column: loop_indices(column_cfg, w_train, law, column_table)
        for column, (column_cfg, law, column_table) in columns.items()}
    return SizeResult(cfg, float(soc_weight), tuning, table, metrics, cached,
                      time.perf_counter() - started, gains, designed_table, columns, training)


def run_table(configs: Sequence[Config], data: SplitData, profile: Profile, *,
              cache_dir: str | Path | None = None, executor: Executor | None = None,
              tune: bool = True, grid: Sequence[float] | None = None,
              extra_columns: Mapping[str, ColumnFn | PiecedColumn] | None = None,
              progress: bool = False, design: bool = False,
              controllers: Sequence[ColumnSpec] = ()) -> TableRun:
    """Run :func:`run_size` for every configuration, then the extra columns of all sizes.

    Args:
        configs: One configuration per row.
        data: Training and test series.
        profile: Strides of the run.
        cache_dir: Cache folder; None disables caching.
        executor: Where windows (and extra columns) run; None means local threads (and
            processes) on all cores. On a Dask cluster the sizes run side by side.
        tune: Tune w_e per size.
        grid: w_e grid for every size; None means each config's.
        extra_columns: Further columns by name (see :data:`ColumnFn` and
            :class:`PiecedColumn`).
        progress: Show progress bars.
        design: Add the designed columns (``lqr_designed``, ``proposed_designed``).
        controllers: Further controllers as columns, ``(law name, config)`` pairs
            (:mod:`agcctl.perftable.columns`): each a causal column with its test metrics,
            its point in the Pareto figure and, with an MPC column, its regret.

    Returns:
        The run with one :class:`SizeResult` per configuration.

    Raises:
        AgcctlError: Before any work, for an unknown law, a config that cannot be loaded,
            a column name taken twice, or a column's config for another plant than a row's.

    """
    added = controller_columns(controllers)
    for cfg in configs:
        for column in added:
            check_same_plant(cfg, column)
    executor = executor or LocalExecutor()
    cache = TableCache(cache_dir)

    def size(cfg: Config) -> SizeResult:
        return run_size(cfg, data, profile, cache, executor, tune=tune, grid=grid,
                        progress=progress, design=design, controllers=added)

    run = TableRun(profile, data, _side_by_side(size, configs) if executor.remote
                   else [size(cfg) for cfg in configs], added)
    for column, fn in (extra_columns or {}).items():
        results = run_column(fn, run.sizes, data.test.pieces()[0], executor, progress, column)
        for size_result, metrics in zip(run.sizes, results, strict=True):
            size_result.metrics[column] = metrics
    return run


def run_column(fn: ColumnFn | PiecedColumn, sizes: Sequence[SizeResult], w_test: np.ndarray,
               executor: Executor, progress: bool = False, desc: str = "column"
               ) -> list[dict[str, float]]:
    """An extra column's metrics for every trained size, the sizes (or pieces) side by side.

    Args:
        fn: The column; a :class:`PiecedColumn` runs as its pieces, all sizes' at once.
        sizes: The trained sizes (their config, w_e and table).
        w_test: The test ACE the column runs on (MW).
        executor: Where the sizes run: local worker processes, or the cluster's workers.
        progress: Show a bar that counts the sizes (the pieces' weights) as they finish.
        desc: Label of the bar.

    Returns:
        Per size, in order, the column's metrics as floats.
    """
    if isinstance(fn, PiecedColumn):
        return _run_pieces(fn, sizes, w_test, executor, progress, desc)
    chunks = [(s.cfg, w_test, s.soc_weight, s.table.f_soc, rivals(s)) for s in sizes]
    return executor.map(_column_metrics, (fn,), chunks, [1] * len(chunks), desc=desc,
                        progress=progress, processes=True, unit="size")


def _run_pieces(fn: PiecedColumn, sizes: Sequence[SizeResult], w_test: np.ndarray,
                executor: Executor, progress: bool, desc: str) -> list[dict[str, float]]:
    """:func:`run_column` of a :class:`PiecedColumn`: every size's pieces, then the joins."""
    plans, chunks, weights, owners = [], [], [], []
    for i, size in enumerate(sizes):
        plan, pieces = fn.pieces(size.cfg, w_test, size.soc_weight)
        plans.append(plan)
        for args, weight in pieces:
            chunks.append(args)
            weights.append(weight)
            owners.append(i)
    results = executor.map(_piece, (fn,), chunks, weights, desc=desc, progress=progress,
                           processes=True, unit="tick")
    return [{k: float(v) for k, v in fn.join(
                size.cfg, w_test, size.soc_weight, plan,
                [r for r, owner in zip(results, owners, strict=True) if owner == i],
                rivals(size)).items()}
            for i, (size, plan) in enumerate(zip(sizes, plans, strict=True))]


def _piece(fn: PiecedColumn, *args: Any) -> Any:
    """One piece of a :class:`PiecedColumn` (one chunk of :func:`run_column`)."""
    return fn.run_piece(*args)


def _column_metrics(fn: ColumnFn, cfg: Config, w_test: np.ndarray, soc_weight: float,
                    f_soc: np.ndarray, size_rivals: Mapping[str, Rival]) -> dict[str, float]:
    """One size's metrics of a column, as floats (one chunk of :func:`run_column`)."""
    return {k: float(v) for k, v in fn(cfg, w_test, soc_weight, f_soc, size_rivals).items()}


def _side_by_side(size: Callable[[Config], SizeResult], configs: Sequence[Config]
                  ) -> list[SizeResult]:
    """``[size(cfg) for cfg in configs]`` on one thread per size, results in order.

    On an error or Ctrl-C the sizes not yet started are dropped; the running ones end when
    the executor's connection closes.
    """
    pool = ThreadPoolExecutor(max(1, len(configs)))
    try:
        futures = [pool.submit(size, cfg) for cfg in configs]
        return [future.result() for future in futures]
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
