"""``agcctl data …``: import and inspect signal files, reconstruct ACE, calibrate, real ACE."""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from agcctl._jit_cache import cache_root
from agcctl.atomic import check_output, check_outputs, output_set, write_text_atomic
from agcctl.cli.options import add_config, add_pjm_dir
from agcctl.config import Range, load_config, option_type
from agcctl.data.eras import DEFAULT_ERA, ERAS, era_span
from agcctl.data.readers import (
    RepairOptions,
    SignalData,
    canonical_format,
    read_signals,
    write_canonical,
)

__all__ = ["CALIBRATION_LOOP", "EVALUATIONS", "FILL_GAP_S", "LOOP_CONFIG",
           "RECORD_DAYS", "SEED", "SPLIT_CHOICES", "add_commands", "cmd_calibrate", "cmd_import",
           "cmd_info", "cmd_real_ace", "cmd_reconstruct"]

SPLIT_CHOICES = ("all", "train", "test_2016", "test_2020")

FILL_GAP_S = Range(0, 86400)
"""``--fill-gaps``: the longest gap filled (s), at most a day."""

RECORD_DAYS = Range(1, 365, integer=True)
"""``--fit-days``, ``--check-days``: days of a synthetic calibration record."""

EVALUATIONS = Range(1, 100_000, integer=True)
"""``--max-evaluations``: records the calibration's optimizer may simulate."""

SEED = Range(0, 2**32 - 1, integer=True)
"""Seeds of the synthetic generator."""


LOOP_CONFIG = "loop configuration: capacities C_a, C_d, AGC, PJM law"
"""What ``data reconstruct`` and ``data real-ace`` read from ``--config``."""

CALIBRATION_LOOP = ("loop the surrogate drives: capacities C_a, C_d, AGC, T_d (the era sets "
                    "the neutrality law)")
"""What ``data calibrate`` reads from ``--config``."""

def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``data`` command group."""
    data = subparsers.add_parser(
        "data", help="import, inspect, reconstruct and calibrate regulation data",
        description="Regulation-signal data: import PJM files, inspect a file, reconstruct "
        "uncorrected ACE, calibrate the surrogate, build ACE from the real RegD days.")
    sub = data.add_subparsers(dest="data_command", required=True, metavar="SUBCOMMAND")

    imp = sub.add_parser(
        "import", help="validate PJM files and write one canonical file with a report",
        description="Read PJM monthly workbooks (.xlsx, sheets Traditional/Dynamic) or "
        "CSVs (wide or long), validate them, and write the canonical long file (parquet or "
        "CSV) plus OUT.report.txt listing every repair and check.")
    imp.add_argument("files", nargs="+", type=Path, metavar="FILE")
    imp.add_argument("--out", type=Path, required=True, help=".parquet, .csv or .csv.gz")
    _add_read_options(imp)
    imp.add_argument("--sort", action="store_true", help="sort rows that are out of order")
    imp.add_argument("--drop-duplicates", action="store_true",
                     help="keep the first row of duplicate timestamps")
    imp.add_argument("--fill-gaps", type=option_type("--fill-gaps", FILL_GAP_S), default=0.0,
                     metavar="S",
                     help="interpolate gaps spanning at most S seconds (default 0: none)")
    imp.add_argument("--fill-nan", action="store_true", help="interpolate short NaN runs")
    imp.add_argument("--clip", action="store_true",
                     help="clip RegA/RegD within +-1.05 to [-1, 1] (beyond stays an error)")
    imp.add_argument("--dst", choices=("error", "drop-repeat"), default="error",
                     help="drop-repeat: drop the repeated fall-back hour, accept the "
                     "spring-forward gap (default: error)")
    imp.set_defaults(func=cmd_import)

    info = sub.add_parser("info", help="summarize a signal file",
                          description="Validate a file and print its span, segments and "
                          "per-signal statistics (no repairs).")
    info.add_argument("file", type=Path, metavar="FILE")
    _add_read_options(info)
    info.set_defaults(func=cmd_info)

    rec = sub.add_parser(
        "reconstruct", help="uncorrected ACE from a file with RegA and RegD",
        description="Invert the RegA path and PI law, remove the modelled unit responses "
        "(docs/reconstruction.md) and write ace_mw in the canonical format.")
    rec.add_argument("file", type=Path, metavar="FILE")
    rec.add_argument("--out", type=Path, required=True)
    add_config(rec, LOOP_CONFIG)
    rec.set_defaults(func=cmd_reconstruct)

    cal = sub.add_parser(
        "calibrate", help="fit the surrogate to the real PJM files and report",
        description="Fit the surrogate generator so that the PJM loop it drives, under the "
        "RegD law of the era, gives RegD/RegA statistics like the era's real files (2016: "
        "pre-2017 law, RegD 2016-03-01..07; 2020: post-2017 conditional neutrality, RegD "
        "2020-07-16/17/22); print real vs surrogate, the normality tests, and save PSD, "
        "histogram and autocorrelation figures.")
    cal.add_argument("--era", choices=tuple(ERAS), default=DEFAULT_ERA,
                     help=f"PJM RegD law and real RegD days to match (default {DEFAULT_ERA})")
    cal.add_argument("--params", type=Path, default=None,
                     help="starting parameters (default the era's data/synthetic-<era>.toml)")
    cal.add_argument("--no-fit", action="store_true", help="only report the given parameters")
    cal.add_argument("--fit-days", type=option_type("--fit-days", RECORD_DAYS), default=14,
                     help="fitting record (days)")
    cal.add_argument("--fit-seed", type=option_type("--fit-seed", SEED), default=1)
    cal.add_argument("--max-evaluations", type=option_type("--max-evaluations", EVALUATIONS),
                     default=300)
    cal.add_argument("--check-days", type=option_type("--check-days", RECORD_DAYS), default=14,
                     help="independent record the report is computed on (days)")
    cal.add_argument("--check-seed", type=option_type("--check-seed", SEED), default=2)
    cal.add_argument("--figures", type=Path, default=Path("out/calibration"),
                     help="folder for psd.png, histogram.png, autocorrelation.png")
    cal.add_argument("--write-params", type=Path, default=None, metavar="TOML",
                     help="write the fitted values into this parameter file (keeps comments)")
    add_config(cal, CALIBRATION_LOOP)
    add_pjm_dir(cal)
    cal.set_defaults(func=cmd_calibrate)

    real = sub.add_parser(
        "real-ace", help="ACE for evaluation from the real RegD days",
        description="Build uncorrected ACE from the real PJM RegD days with a modelled RegA "
        "(docs/real-data.md) and write it in the canonical format.")
    real.add_argument("--split", choices=SPLIT_CHOICES, default="all")
    real.add_argument("--out", type=Path, default=None,
                      help="output file (default <cache>/real/real-ace-<split>.parquet)")
    add_config(real, LOOP_CONFIG)
    real.add_argument("--seed", type=option_type("--seed", SEED), default=None,
                      help="base seed of the surrogate part")
    add_pjm_dir(real)
    real.set_defaults(func=cmd_real_ace)


def _add_read_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--signal", choices=("rega", "regd"), default=None,
                        help="signal of wide CSVs whose headers and name do not say it")


def cmd_import(args: argparse.Namespace) -> int:
    """Run ``agcctl data import``."""
    from agcctl.data.importer import describe, import_signals

    repair = RepairOptions(sort=args.sort, drop_duplicates=args.drop_duplicates,
                           fill_gaps_max_s=args.fill_gaps, fill_nan=args.fill_nan,
                           clip=args.clip, dst=args.dst)
    report = Path(f"{args.out}.report.txt")
    canonical_format(args.out)  # fail before reading the files
    check_outputs(args.out, report, inputs=args.files)
    data = import_signals(args.files, repair, args.signal)
    repairs = data.report or ["no notes: every file passed without repairs"]
    lines = ["validation report", *describe(data), "notes and repairs:",
             *(f"  {line}" for line in repairs)]
    with output_set(args.out.parent) as stage:  # the data and its report: both or neither
        write_canonical(data, stage / args.out.name)
        write_text_atomic(stage / report.name, "\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"wrote {args.out} and {report}")
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    """Run ``agcctl data info``."""
    from agcctl.data.importer import describe

    data = read_signals(args.file, signal=args.signal)
    print(f"{args.file}")
    print("\n".join(describe(data)))
    print(f"era       {era_span(data.frame.index[0], data.frame.index[-1])}")
    for note in data.report:
        print(f"note      {note}")
    return 0


def cmd_reconstruct(args: argparse.Namespace) -> int:
    """Run ``agcctl data reconstruct``."""
    from agcctl.data.reconstruct import reconstruct_frame

    cfg = load_config(args.config)
    canonical_format(args.out)
    check_output(args.out, inputs=(args.file, args.config))
    data = read_signals(args.file)
    out = reconstruct_frame(data.frame, cfg, source=str(args.file))
    held = int((~out["recovered"]).sum())
    write_canonical(SignalData(out[["ace_mw"]], str(args.file)), args.out)
    print(f"{args.file}: {len(out):,} ticks of ace_mw (C_a {cfg.generator.capacity_mw:g} MW, "
          f"C_d {cfg.bes.power_mw:g} MW); {held:,} ticks interpolated where RegA and RegD "
          "were both clipped")
    print(f"wrote {args.out}")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Run ``agcctl data calibrate``."""
    from agcctl.data import calibration as cal
    from agcctl.data.signal_stats import normality_tests
    from agcctl.data.synthetic import default_dataset, load_synthetic_params

    era = ERAS[args.era]
    loop = era.loop_config(load_config(args.config) if args.config else None)
    check_outputs(*(args.figures / name for name in cal.FIGURES))  # fail before the fit
    params = load_synthetic_params(args.params or era.params_path)
    if args.write_params:  # a file that exists, holds every key and can be written
        check_output(args.write_params)
        cal.params_toml_text(args.write_params, params)
    real = cal.real_record(args.pjm_dir, era=era)
    if not args.no_fit:
        fit = cal.calibrate(real.stats, params, args.fit_days, args.fit_seed,
                            args.max_evaluations, era, loop)
        params = fit.params
        print(f"fit: {fit.evaluations} records of {args.fit_days} days (seed {args.fit_seed}), "
              f"objective {fit.start_objective:.4g} -> {fit.objective:.4g}")
        print("fitted: " + ", ".join(f"{name} = {getattr(params, name):g}"
                                     for name in cal.FITTED))
    check = cal.surrogate_record(params, args.check_days, args.check_seed, loop)
    print(f"\nreal vs surrogate (era {era.name}: PJM {era.law} loop, {args.check_days} days, "
          f"seed {args.check_seed}; objective "
          f"{cal.objective(check.stats, real.stats, cal.ERA_STATISTICS[era.name]):.4g})")
    print(cal.format_report(real.stats, check.stats, era))
    tests = normality_tests(default_dataset(params=params)["ace_mw"].to_numpy())
    print(f"\nnormality of the 45-day surrogate ACE: Jarque-Bera p = {tests['jarque_bera_p']:.3g}, "
          f"Lilliefors p = {tests['lilliefors_p']:.3g} (reject at p < 0.001: "
          f"{'yes' if max(tests.values()) < 0.001 else 'NO'})")
    figures = cal.save_figures(real, check, args.figures)
    print("figures: " + ", ".join(str(p) for p in figures))
    if args.write_params:
        cal.update_params_toml(args.write_params, params)
        print(f"wrote {args.write_params}")
    return 0


def cmd_real_ace(args: argparse.Namespace) -> int:
    """Run ``agcctl data real-ace``."""
    from agcctl.data.real_ace import DEFAULT_REAL_SEED, real_data_splits

    cfg = load_config(args.config)
    seed = DEFAULT_REAL_SEED if args.seed is None else args.seed
    out = args.out or cache_root() / "real" / f"real-ace-{args.split}.parquet"
    canonical_format(out)
    check_output(out)
    splits = real_data_splits(cfg, seed=seed, data_dir=args.pjm_dir)
    for name, frame in splits.items():
        days = frame.index.normalize().unique()
        print(f"{name:10s} {len(days)} days ({days[0].date()} .. {days[-1].date()}), "
              f"{len(frame):,} ticks, ACE std {frame['ace_mw'].std():.1f} MW, "
              f"mean {frame['ace_mw'].mean():+.1f} MW")
    chosen = list(splits) if args.split == "all" else [args.split]
    frame = pd.concat([splits[s] for s in chosen]).sort_index()
    write_canonical(SignalData(frame, "real RegD + modelled RegA"), out)
    print(f"wrote {out}")
    return 0
