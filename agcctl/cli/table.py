"""Training, gain design, the performance table and its regression.

The commands ``agcctl train``, ``tune``, ``table`` and ``regress``; see docs/training.md
and docs/regression.md.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import glob
import json
import math
import shlex
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path

from agcctl.atomic import check_output, check_outputs, output_set, write_text_atomic
from agcctl.cli.options import (
    add_config,
    add_controller_columns,
    add_era,
    add_gains,
    add_no_progress,
    add_pjm_dir,
    comma_list,
    command_line_era,
    designed_gains,
    designed_text,
    law_name,
)
from agcctl.config import (
    DAYS,
    DAYS_MAX,
    SIZE_NAMES,
    Config,
    Range,
    load_config,
    option_type,
    resolve_config_path,
)
from agcctl.data.ace import SplitData, load_real_splits, load_training
from agcctl.errors import ConfigError
from agcctl.fsoc_file import check_table_path, save_table
from agcctl.lqr_design import refuse_responses
from agcctl.parallel import (
    Executor,
    check_scheduler_address,
    make_executor,
    progress_enabled,
)
from agcctl.perftable.mpc_column import MpcColumn, mpc_ticks
from agcctl.perftable.profiles import PROFILES, Profile
from agcctl.perftable.regress import (
    DEFAULT_RTOL,
    baseline_document,
    baseline_path,
    check_baseline_mpc,
    compare,
    load_baseline,
    without_mpc,
)
from agcctl.perftable.report import format_text, run_document, to_json, write_reports
from agcctl.perftable.run import ColumnFn, TableRun, default_cache_dir, run_table
from agcctl.training.design import Candidate
from agcctl.training.initial import window_starts
from agcctl.training.train import evaluations_per_window, search_params, train
from agcctl.training.tuning import check_grid, tune_soc_weight

__all__ = ["EXIT_DRIFT", "RTOL", "TABLE_FILES", "TABLE_SET", "TRACE_DAY", "WORKERS", "add_commands",
           "cmd_regress", "cmd_table", "cmd_train", "cmd_tune", "parse_weights", "tune_files"]

EXIT_DRIFT = 1
"""Exit code of ``agcctl regress`` when the run drifted from the baseline."""

TABLE_FILES = ("table.csv", "table.md", "table.json", "trace.png", "fsoc.png")
"""Files of every ``agcctl table`` report folder (beside pareto-*, regret.png, tables/)."""

TABLE_SET = (*TABLE_FILES, "pareto-*.png", "regret.png", "tables/*.npz")
"""Everything an ``agcctl table`` report folder holds: one set, replaced as a unit, so a
new table drops the figures and tables of sizes (or of an MPC column) it does not have."""

WORKERS = Range(1, 4096, integer=True)
"""``--workers``: local threads."""

RTOL = Range(0, 1)
"""``--rtol``: a relative tolerance."""

TRACE_DAY = Range(0, DAYS_MAX, integer=True)
"""``--trace-day``: a test day (0 = the first)."""


def parse_weights(text: str) -> list[float]:
    """Parse ``--soc-weights 1,3,10``: a non-empty comma-separated list of numbers >= 0.

    Raises:
        ConfigError: On an empty list or item, a non-number or a negative value.

    """
    expected = "comma-separated numbers >= 0, e.g. 10,30,100"
    items = comma_list(text, "--soc-weights", expected)
    try:
        values = [float(t) for t in items]
    except ValueError:
        raise ConfigError(f"--soc-weights {text!r}: expected {expected}") from None
    return check_grid(values, "--soc-weights")


def _add_execution(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scheduler", metavar="ADDRESS", default=None,
                        help="run on a Dask cluster, e.g. tcp://10.0.0.5:8786 (default: local "
                        "threads on all cores); same result bit for bit")
    parser.add_argument("--workers", type=option_type("--workers", WORKERS), default=None,
                        help="local threads (default: all cores)")
    add_no_progress(parser, "progress bars (they are off anyway when stderr is not a terminal)")


def _add_data(parser: argparse.ArgumentParser, default_days: str) -> None:
    parser.add_argument("--data", metavar="FILE", default=None,
                        help="ACE data (CSV/parquet with timestamp, ace_mw); default: the "
                        "embedded synthetic dataset")
    parser.add_argument("--train-days", type=option_type("--train-days", DAYS), default=None,
                        help=f"days of the training split, the rest is test ({default_days})")
    add_era(parser)


def _add_sizes(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sizes", metavar="LIST", default=None,
                        help="comma-separated config names or files (default: the six sizes)")


def _add_weights(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--soc-weights", metavar="LIST", type=str, default=None,
                        help="w_e grid for tuning, e.g. 10,30,100 (default: "
                        "training.soc_weight_grid)")


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``train``, ``table`` and ``regress`` to the ``agcctl`` parser."""
    tr = sub.add_parser(
        "train", help="train the lookup controller's f_SoC table for one size",
        description="Best-hindsight training of f_SoC on the training split (paper §III): "
        "solve for the best K_e of every window, average per SoC bin, write the versioned "
        "table file. With --tune, w_e is chosen first by exhaustive search.",
    )
    add_config(tr)
    _add_data(tr, "default: 30 for the default data, the whole file for --data")
    weight = tr.add_mutually_exclusive_group()
    weight.add_argument("--soc-weight", type=option_type("--soc-weight", "training.soc_weight"),
                        default=None,
                        help="w_e (default training.soc_weight)")
    weight.add_argument("--tune", action="store_true",
                        help="choose w_e by exhaustive search on the training split")
    _add_weights(tr)
    tr.add_argument("--stride", type=option_type("--stride", "training.stride"), default=None,
                    help="ticks between window starts (default training.stride)")
    tr.add_argument("--out", metavar="FILE", type=Path, default=None,
                    help="table file, ending in .npz (default out/tables/<config>.npz)")
    add_gains(tr, "(the f_SoC is trained at them), ")
    _add_execution(tr)
    tr.set_defaults(func=cmd_train)

    tn = sub.add_parser(
        "tune", help="design a law's gains on the training split and write them as a config",
        description="Search parameters of a registered law's config section (a grid, then "
        "scipy.optimize if the space asks) on the training split only: J = mean P_ace² + "
        "w_e·mean e², under the stability rules of the designed columns. Write the chosen "
        "values as a config file (the size's config with the law's section), the Pareto "
        "figure and the candidates beside it, and for the lookup law the f_SoC trained at "
        "the chosen gains (docs/training.md, 'Gain design for any law').",
    )
    add_config(tn, "the storage size and the unsearched values")
    tn.add_argument("--controller", metavar="NAME", type=law_name, default="lookup",
                    help="the registered law to tune (default lookup)")
    tn.add_argument("--space", metavar="FILE", type=Path, default=None,
                    help="search space (TOML: parameters, grids, bounds, rule, optimizer); "
                    "default for lookup: the designed gains' grids of the config's training "
                    "section; needed for the other laws")
    _add_data(tn, "default: 30 for the default data, the whole file for --data")
    tn.add_argument("--stride", type=option_type("--stride", "training.stride"), default=None,
                    help="lookup: ticks between window starts of the final f_SoC (default "
                    "training.stride)")
    tn.add_argument("--out", metavar="FILE", type=Path, default=None,
                    help="config file to write, ending in .toml (default "
                    "out/tune/<config>-<law>.toml)")
    _add_execution(tn)
    tn.set_defaults(func=cmd_tune)

    tb = sub.add_parser(
        "table", help="the performance table of paper Table I for the six sizes",
        description="Tune w_e, train f_SoC (or load cached tables) and run PJM, LQR and "
        "Proposed on the test split for every size, and the LQR and Proposed designed for the "
        "2-s loop; print the table beside the paper's, write CSV, Markdown and JSON, and the "
        "figures.",
    )
    _add_profile(tb)
    _add_sizes(tb)
    _add_data(tb, "default: the profile's")
    _add_weights(tb)
    tb.add_argument("--no-tune", action="store_true",
                    help="use each config's training.soc_weight instead of tuning")
    tb.add_argument("--no-designed", action="store_true",
                    help="leave out the columns of the controllers designed for the 2-s loop "
                    "(lqr_designed, proposed_designed; docs/training.md)")
    add_controller_columns(tb)
    tb.add_argument("--cache", metavar="DIR", type=Path, default=None,
                    help=f"cache of tuning results and tables (default {default_cache_dir()})")
    tb.add_argument("--no-cache", action="store_true", help="recompute everything")
    tb.add_argument("--out", metavar="DIR", type=Path, default=None,
                    help="output folder (default out/table-<profile>, or "
                    "out/table-<profile>-<era> with --era)")
    tb.add_argument("--real-data", action="store_true",
                    help="the real-data table: train on the real-RegD ACE of 2016-03-01..05, "
                    "test on 2016-03-06..07 and on the July 2020 days, one report folder "
                    "each (docs/real-data.md); needs the real PJM files (--pjm-dir)")
    add_pjm_dir(tb)
    _add_mpc(tb)
    tb.add_argument("--trace-size", default=None,
                    help="size of the ACE/SoC trace figure (default: the first size)")
    tb.add_argument("--trace-day", type=option_type("--trace-day", TRACE_DAY), default=0,
                    help="test day of the trace figure (default 0, the first)")
    _add_execution(tb)
    tb.set_defaults(func=cmd_table)

    rg = sub.add_parser(
        "regress", help="recompute the table and compare it with the committed baseline",
        description="Recompute the performance table (no cache) and compare it with a "
        "baseline file; print every difference and exit 1 on drift.",
    )
    _add_profile(rg, default="quick")
    _add_sizes(rg)
    _add_data(rg, "default: the profile's")
    _add_weights(rg)
    rg.add_argument("--baseline", metavar="FILE", type=Path, default=None,
                    help="baseline file (default data/baseline/table-<profile>.json)")
    rg.add_argument("--rtol", type=option_type("--rtol", RTOL), default=DEFAULT_RTOL,
                    help=f"relative tolerance on every number (default {DEFAULT_RTOL:g})")
    rg.add_argument("--update-baseline", action="store_true",
                    help="write the recomputed table as the new baseline instead of comparing")
    rg.add_argument("--out", metavar="FILE", type=Path, default=None,
                    help="also write the recomputed document here (for inspection)")
    add_controller_columns(rg)
    _add_mpc(rg)
    _add_execution(rg)
    rg.set_defaults(func=cmd_regress)


def _add_mpc(parser: argparse.ArgumentParser) -> None:
    """``--with-mpc`` and ``--mpc-days`` of ``table`` and ``regress``."""
    parser.add_argument("--with-mpc", action="store_true",
                        help="add the MPC reference column and each controller's regret "
                        "(J - J_mpc)/J_mpc on the MPC's ticks, with its error bar "
                        "(docs/mpc.md; minutes per size)")
    parser.add_argument("--mpc-days", type=option_type("--mpc-days", "mpc.table_days"),
                        default=None, help="test days the MPC replays, from the start of the "
                        "test split (default each size's mpc.table_days)")


def _add_profile(parser: argparse.ArgumentParser, default: str = "full") -> None:
    parser.add_argument("--profile", choices=PROFILES, default=default,
                        help="; ".join(f"{p.name}: {p.description}" for p in PROFILES.values())
                        + f" (default {default})")


def _check_scheduler(args: argparse.Namespace) -> None:
    """Refuse a ``--scheduler`` that is no address before anything else (no connection)."""
    if args.scheduler is not None:
        check_scheduler_address(args.scheduler)


@contextlib.contextmanager
def _executing(args: argparse.Namespace) -> Iterator[Executor]:
    """Connect first (a dead scheduler fails before any work), disconnect at the end."""
    executor = make_executor(args.scheduler, args.workers)
    try:
        yield executor
    finally:
        executor.close()


def cmd_train(args: argparse.Namespace) -> int:
    """Run ``agcctl train``."""
    _check_scheduler(args)
    cfg, era, era_said = command_line_era(load_config(args.config), args.era, args.data)
    if args.gains == "designed":
        cfg = designed_gains(cfg)[0]
    grid = parse_weights(args.soc_weights) if args.soc_weights is not None else None
    out = args.out or Path("out") / "tables" / f"{cfg.name}.npz"
    check_table_path(out)
    pareto = out.with_name(f"{out.stem}-pareto.png")
    check_outputs(out, *([pareto] if args.tune else []),  # fail before the work
                  inputs=(args.data,))
    progress = progress_enabled(not args.no_progress)
    with _executing(args) as executor:
        series = load_training(args.data, args.train_days, era.name)
        w = series.values
        window_starts(w.size, cfg.training.window_ticks, 1)  # fail early on too short data
        soc_weight, tuning = args.soc_weight, None
        if args.tune:
            tuning = tune_soc_weight(cfg, w, grid=grid, executor=executor, progress=progress)
            soc_weight = tuning.chosen
        started = time.perf_counter()
        trained = train(cfg, w, soc_weight=soc_weight, stride=args.stride, executor=executor,
                        progress=progress, data_source=series.source)
        seconds = time.perf_counter() - started
    # the table and its tuning figure are one set; a table trained without --tune drops
    # the figure of an earlier tuning
    with output_set(out.parent, stale=[glob.escape(pareto.name)]) as stage:
        save_table(stage / out.name, trained.table_file())
        if tuning is not None:
            from agcctl.perftable.figures import plot_pareto  # matplotlib: only when plotting

            plot_pareto(cfg, tuning, stage / pareto.name)
    meta = trained.metadata
    search = search_params(cfg, meta["soc_weight"])
    print(f"{cfg.name} · {series.source} [{series.split}, {w.size:,} ticks] · "
          f"w_e = {meta['soc_weight']:g} · T = {cfg.training.window_ticks} ticks")
    print(f"  {era_said}")
    if args.gains == "designed":
        print(f"  {designed_text(cfg)}")
    print(f"  {meta['windows']:,} windows (stride {meta['training']['stride']}), "
          f"{evaluations_per_window(search):g} window simulations each, {seconds:.1f} s "
          f"({meta['windows'] / seconds:,.0f} windows/s on {executor.workers} worker(s))")
    f = trained.f_soc
    print(f"  f_SoC (MW/MWh): min {f.min():.2f}  mean {f.mean():.2f}  max {f.max():.2f}; at "
          "SoC 5/25/50/75/95 %: "
          + " ".join(f"{f[int(q * f.size)]:.2f}" for q in (0.05, 0.25, 0.5, 0.75, 0.95)))
    print(f"  thin bins interpolated: {meta['thin_bins']} of {f.size}")
    if tuning is not None:
        print("  w_e tuning (training data): w_e, mean ACE², mean e², knee distance")
        for p in tuning.points:
            mark = " <- chosen" if p.soc_weight == tuning.chosen else ""
            print(f"    {p.soc_weight:8g} {p.ace2_mean:12.1f} {p.e2_mean:10.2f} "
                  f"{p.score:8.3f}{mark}")
        print(f"  wrote {pareto}")
    print(f"wrote {out}")
    return 0


def tune_files(out: Path) -> dict[str, Path]:
    """The files ``agcctl tune --out OUT.toml`` writes, by role, all beside ``OUT``.

    ``config`` (``OUT``), ``pareto`` (``OUT-pareto.png``), ``candidates``
    (``OUT-candidates.json``) and, for the lookup law, ``fsoc`` (``OUT-fsoc.npz``).
    """
    return {"config": out, "pareto": out.with_name(f"{out.stem}-pareto.png"),
            "candidates": out.with_name(f"{out.stem}-candidates.json"),
            "fsoc": out.with_name(f"{out.stem}-fsoc.npz")}


def cmd_tune(args: argparse.Namespace) -> int:
    """Run ``agcctl tune``."""
    from agcctl.training.design import config_text, design, load_space
    from agcctl.training.gains import designed_space

    _check_scheduler(args)
    law = args.controller
    cfg, era, era_said = command_line_era(load_config(args.config), args.era, args.data)
    if args.space is not None:
        space = load_space(args.space, cfg, law)
    elif law == "lookup":
        space = designed_space(cfg)
    else:
        raise ConfigError(f"agcctl tune --controller {law}: --space FILE is needed (which keys "
                          f"of [{law}] to search, their grids or bounds; docs/training.md)")
    out = args.out or Path("out") / "tune" / f"{cfg.name}-{law}.toml"
    if out.suffix != ".toml":
        raise ConfigError(f"--out {out}: expected a file ending in .toml (a config file)")
    files = tune_files(out)
    stale = [glob.escape(files["fsoc"].name)]  # a set without f_SoC drops an earlier one
    if space.fsoc is None:
        del files["fsoc"]
    check_outputs(*files.values(), inputs=(args.data, args.space, args.config))
    progress = progress_enabled(not args.no_progress)
    total = math.prod(len(p.grid) or 1 for p in space.parameters) * (
        1 if space.fsoc is None else len(space.fsoc.soc_weights))
    seen = []

    def report(candidate: Candidate) -> None:
        seen.append(candidate)
        if args.no_progress:
            return
        values = ", ".join(f"{n} = {v:.6g}" for n, v in zip(space.names, candidate.values))
        state = (f"J = {candidate.cost:.6g}" if candidate.evaluated else "not run")
        if not candidate.stable:
            state += f", refused: |z| {candidate.spectral_radius:.4f}, tick-rate |z| " \
                     f"{candidate.fast_radius:.4f}"
        count = f"{len(seen)}/{total}" if candidate.stage == "grid" else f"{len(seen)}"
        print(f"tune {count} ({candidate.stage}): {values}"
              + (f", w_e {candidate.soc_weight:g}" if math.isfinite(candidate.soc_weight)
                 else "") + f": {state}", file=sys.stderr, flush=True)

    with _executing(args) as executor:
        series = load_training(args.data, args.train_days, era.name)
        w = series.values
        if space.fsoc is not None:
            window_starts(w.size, cfg.training.window_ticks, 1)  # fail early on too short data
        result = design(cfg, w, space, executor=executor, progress=progress, report=report)
        best, chosen = result.best, result.config
        trained = None
        if space.fsoc is not None:  # the f_SoC of the chosen gains, at the final stride
            trained = train(chosen, w, soc_weight=best.soc_weight, stride=args.stride,
                            executor=executor, progress=progress, data_source=series.source)
            chosen = dataclasses.replace(chosen, lookup=dataclasses.replace(
                chosen.lookup, fsoc_file=str(files["fsoc"].resolve())))
    header = [f"{law} gains chosen by agcctl tune ({space.rule} rule) on the training split "
              f"of {series.source} ({w.size:,} ticks), from config {cfg.name}",
              ", ".join(f"{law}.{k} = {v:.6g}" for k, v in result.values.items())
              + f"; J = mean P_ace² + {space.soc_weight:g}·mean e² = {best.cost:.6g}"]
    with output_set(out.parent, stale=stale) as stage:
        from agcctl.perftable.figures import plot_design  # matplotlib: only when plotting

        if trained is not None:
            save_table(stage / files["fsoc"].name, trained.table_file())
        write_text_atomic(stage / out.name, config_text(chosen, header))
        write_text_atomic(stage / files["candidates"].name,
                          json.dumps(result.to_dict(), indent=1, allow_nan=False) + "\n")
        plot_design(result, stage / files["pareto"].name)
    usable = sum(c.usable for c in result.candidates)
    print(f"{cfg.name} · {law} · {series.source} [{series.split}, {w.size:,} ticks]")
    print(f"  {era_said}")
    print(f"  {len(result.candidates)} candidates, {usable} stable within tick-rate |z| <= "
          f"{space.max_fast_radius:g}; {space.rule} rule")
    print("  chosen: " + ", ".join(f"{law}.{k} = {v:.6g}" for k, v in result.values.items())
          + (f", f_SoC trained at w_e = {best.soc_weight:g}" if trained is not None else "")
          + f"; mean ACE² {best.ace2_mean:.1f} MW², mean e² {best.e2_mean:.2f} MWh², "
          f"J {best.cost:.6g}")
    print("wrote " + ", ".join(str(p) for p in files.values()))
    return 0


def _configs(args: argparse.Namespace) -> tuple[list[Config], str, str]:
    """The sizes of ``--sizes`` under ``--era``, the era's name, and the run's era in words."""
    sizes = args.sizes
    names = (SIZE_NAMES if sizes is None
             else comma_list(sizes, "--sizes", "comma-separated config names"))
    data = args.data if not getattr(args, "real_data", False) else "real"
    files = [resolve_config_path(name).resolve() for name in names]
    for i, file in enumerate(files):
        if file in files[:i]:
            raise ConfigError(f"--sizes {sizes!r}: {names[i]} is the size "
                              f"{names[files.index(file)]} again; expected each size once")
    runs = [command_line_era(load_config(name), args.era, data) for name in names]
    return [cfg for cfg, _, _ in runs], runs[0][1].name, runs[0][2]


def _table_run(args: argparse.Namespace, profile: Profile, configs: list[Config],
               cache_dir: Path | None, tune: bool, grid: list[float] | None,
               data: SplitData, extra_columns: Mapping[str, ColumnFn] | None = None,
               design: bool = True) -> TableRun:
    """Check that every size fits its window (and the designed LQR), connect, then run."""
    for cfg in configs:
        if design:
            try:
                refuse_responses(cfg, "loop")  # the lqr_designed column's design
            except ConfigError as exc:
                raise ConfigError(f"{exc}; the table's lqr_designed column is that design: "
                                  "leave the designed columns out with --no-designed") from None
    with _executing(args) as executor:
        for cfg in configs:
            window_starts(data.train.values.size, cfg.training.window_ticks, 1)
        return run_table(configs, data, profile, cache_dir=cache_dir, executor=executor,
                         tune=tune, grid=grid, extra_columns=extra_columns,
                         progress=progress_enabled(not args.no_progress), design=design,
                         controllers=args.controllers)


def _table_data(args: argparse.Namespace, profile: Profile, era: str
                ) -> dict[str, SplitData]:
    """The data of ``agcctl table``: one split, or the real-data track's two test splits."""
    if not args.real_data:
        if args.pjm_dir is not None:
            raise ConfigError("--pjm-dir: only with --real-data")
        return {"": profile.split(args.data, args.train_days, era)}
    if args.data is not None or args.train_days is not None or args.era is not None:
        raise ConfigError("--real-data: its splits are fixed and each day runs its own era's "
                          "law; drop --data, --train-days and --era")
    return load_real_splits(args.pjm_dir)


def _mpc_columns(args: argparse.Namespace, configs: list[Config]
                 ) -> tuple[dict[str, ColumnFn], Callable[[SplitData], None]]:
    """The MPC column of ``--with-mpc`` and a check that the test split can hold it."""
    if not args.with_mpc:
        if args.mpc_days is not None:
            raise ConfigError("--mpc-days: only with --with-mpc")
        return {}, lambda data: None

    replayed = {cfg.name: mpc_ticks(cfg, args.mpc_days) for cfg in configs}  # before the data

    def check(data: SplitData) -> None:
        size = data.test.pieces()[0].size
        for cfg in configs:
            ticks = replayed[cfg.name]
            if ticks > size:
                raise ConfigError(
                    f"--with-mpc: {cfg.name} replays {ticks:,} ticks, but {data.test.split} "
                    f"has {size:,} contiguous ticks; lower --mpc-days")

    column = MpcColumn(args.mpc_days)
    return {"mpc": column}, check


def cmd_table(args: argparse.Namespace) -> int:
    """Run ``agcctl table``."""
    from agcctl.perftable.figures import check_trace_day  # matplotlib: only when plotting

    _check_scheduler(args)
    profile = PROFILES[args.profile]
    configs, era, era_said = _configs(args)
    grid = parse_weights(args.soc_weights) if args.soc_weights is not None else None
    if grid is not None and args.no_tune and args.no_designed:
        raise ConfigError(f"--soc-weights {args.soc_weights}: no w_e grid is searched under "
                          "--no-tune --no-designed (every size runs at training.soc_weight); "
                          "leave one of them out")
    trace_cfg = configs[0] if args.trace_size is None else load_config(args.trace_size)
    if trace_cfg.name not in [c.name for c in configs]:
        raise ConfigError(f"--trace-size {args.trace_size}: not one of the table's sizes")
    mpc, check_mpc = _mpc_columns(args, configs)
    datasets = _table_data(args, profile, era)
    for data in datasets.values():
        check_trace_day(data.test.pieces()[0].size, args.trace_day)
        check_mpc(data)
    named = f"table-{profile.name}" + ("" if args.era is None else f"-{era}")
    out = args.out or Path("out") / ("table-real" if args.real_data else named)
    check_outputs(*(out / name / file for name in datasets for file in TABLE_FILES))
    if not args.no_cache:  # fail before the work, not when the first result is cached
        check_output(args.cache or default_cache_dir(), folder=True)
    with contextlib.ExitStack() as stack:
        cache_dir = None if args.no_cache else (args.cache or default_cache_dir())
        if cache_dir is None and len(datasets) > 1:  # train once for all test splits
            cache_dir = Path(stack.enter_context(tempfile.TemporaryDirectory()))
        for name, data in datasets.items():
            started = time.perf_counter()
            run = _table_run(args, profile, configs, cache_dir, not args.no_tune, grid, data,
                             mpc, not args.no_designed)
            _report_table(args, run, trace_cfg, out / name, time.perf_counter() - started,
                          None if args.real_data else era_said,
                          None if args.no_cache else cache_dir)
    return 0


def _report_table(args: argparse.Namespace, run: TableRun, trace_cfg: Config, out: Path,
                  seconds: float, era_said: str | None, cache_dir: Path | None) -> None:
    """Write the tables, reports and figures of one table run (one set) and print the table."""
    from agcctl.perftable.figures import plot_fsoc, plot_pareto, plot_regret, plot_trace

    trace_size = next(s for s in run.sizes if s.cfg.name == trace_cfg.name)
    document = run_document(run)
    with output_set(out, stale=TABLE_SET) as stage:  # old folder or new, never a mix
        figures = [plot_trace(trace_size.cfg, trace_size.table.f_soc,
                              run.data.test.pieces()[0], args.trace_day, stage / "trace.png"),
                   plot_fsoc(run.sizes, stage / "fsoc.png")]
        figures += [plot_pareto(s.cfg, s.tuning, stage / f"pareto-{s.cfg.name}.png",
                                s.column_training)
                    for s in run.sizes if s.tuning is not None]
        if "mpc" in run.sizes[0].metrics:
            figures.append(plot_regret(run.sizes, stage / "regret.png"))
        for size in run.sizes:
            save_table(stage / "tables" / f"{size.cfg.name}.npz", size.table)
            if size.designed_table is not None:  # trained at the designed K^D_p, K^D_I
                save_table(stage / "tables" / f"{size.cfg.name}-designed.npz",
                           size.designed_table)
        paths = write_reports(document, stage)
    figures = [out / p.relative_to(stage) for p in figures]
    paths = [out / p.relative_to(stage) for p in paths]
    train_split, test_split = run.data.train, run.data.test
    pieces = len(test_split.breaks) + 1
    print(f"profile {run.profile.name} · {train_split.source} · train "
          f"{train_split.values.size:,} ticks from {train_split.start} · {test_split.split} "
          f"{test_split.values.size:,} ticks from {test_split.start}"
          + (f" in {pieces} pieces" if pieces > 1 else "") + f" · {seconds:.0f} s")
    print(era_said or "each real day under the PJM law of its era (docs/real-data.md)")
    print(format_text(document["rows"]), end="")
    cached = [s.cfg.name for s in run.sizes if s.cached]
    if cached and cache_dir is not None:
        print(f"tables from the cache ({cache_dir}): {', '.join(cached)}")
    print("wrote " + ", ".join(str(p) for p in paths + figures))
    _warn_no_bound(run)


def _warn_no_bound(run: TableRun) -> None:
    """One stderr line per size whose MPC reference is not what is left to gain (last, not lost)."""
    for size in run.sizes:
        mpc = size.metrics.get("mpc")
        if not mpc:
            continue
        from agcctl.mpc.run import reference_warning  # cvxpy is loaded once the column ran

        rivals = {key.removeprefix("objective_"): value for key, value in mpc.items()
                  if key.startswith("objective_")}
        warning = reference_warning(size.cfg, mpc["objective"], rivals, mpc, int(mpc["ticks"]))
        if warning:
            print(f"agcctl: warning: {size.cfg.name}: {warning}", file=sys.stderr)


def cmd_regress(args: argparse.Namespace) -> int:
    """Run ``agcctl regress``."""
    _check_scheduler(args)
    profile = PROFILES[args.profile]
    configs, era, era_said = _configs(args)
    path = args.baseline or baseline_path(profile.name, era)
    baseline = None if args.update_baseline else load_baseline(path)
    if args.out is not None:  # fail before the work
        check_output(args.out, inputs=(path,))
    if args.update_baseline:
        check_output(path)
    mpc, check_mpc = _mpc_columns(args, configs)
    if baseline is not None and args.with_mpc:
        check_baseline_mpc(baseline, path)
    started = time.perf_counter()
    grid = parse_weights(args.soc_weights) if args.soc_weights is not None else None
    data = profile.split(args.data, args.train_days, era)
    check_mpc(data)
    run = _table_run(args, profile, configs, None, True, grid, data, mpc)
    current = baseline_document(run_document(run))
    if baseline is not None and not args.with_mpc:  # the MPC column is --with-mpc's to check
        baseline = without_mpc(baseline)
    seconds = time.perf_counter() - started
    if args.out is not None:
        write_text_atomic(args.out, to_json(current))
    if args.update_baseline:
        write_text_atomic(path, to_json(current))
        print(f"wrote baseline {path} (profile {profile.name}, {era_said}, {seconds:.0f} s)")
        return 0
    drifts = compare(json.loads(to_json(baseline)), json.loads(to_json(current)), args.rtol)
    if not drifts:
        print(f"regress {profile.name}: no drift from {path} (rtol {args.rtol:g}, "
              f"{len(current['rows'])} sizes, {era_said}, {seconds:.0f} s)")
        return 0
    print(f"regress {profile.name}: {len(drifts)} difference(s) from {path} "
          f"(rtol {args.rtol:g}):")
    for drift in drifts:
        print(f"  {drift}")
    print(f"if the change is intended, regenerate the baseline with: {_regress_again(args)}")
    return EXIT_DRIFT


def _regress_again(args: argparse.Namespace) -> str:
    """The ``agcctl regress`` line that rewrites this run's baseline: every option it had."""
    words = ["agcctl", "regress", "--profile", args.profile]
    for option, value in (("--sizes", args.sizes), ("--era", args.era), ("--data", args.data),
                          ("--train-days", args.train_days),
                          ("--soc-weights", args.soc_weights), ("--baseline", args.baseline),
                          ("--mpc-days", args.mpc_days)):
        if value is not None:
            words += [option, f"{value:g}" if isinstance(value, float) else str(value)]
    if args.with_mpc:
        words.append("--with-mpc")
    for name, config in args.controllers:
        words += ["--controller", name if config is None else f"{name}={config}"]
    return shlex.join([*words, "--update-baseline"])
