"""``agcctl mpc``: replay the MPC (the hindsight reference, or on a causal forecast).

cvxpy and OSQP are imported when the command runs, not when the CLI starts.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from agcctl.atomic import atomic_path, check_outputs, output_set, write_text_atomic
from agcctl.cli.options import (
    add_ace_input,
    add_config,
    add_law_table,
    add_no_progress,
    comma_list,
    command_line_controller,
    command_line_era,
    law_name,
)
from agcctl.config import load_config, option_type
from agcctl.data.ace import load_ace
from agcctl.errors import AgcctlError
from agcctl.json_text import json_text
from agcctl.timebase import check_day_ticks

__all__ = ["FORECASTS", "add_commands", "cmd_mpc", "compare_names", "command_line_forecast"]

FORECASTS = ("hindsight", "persistence", "ar")
"""What ``agcctl mpc --forecast`` can give the MPC of the future ACE."""


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add the ``mpc`` command."""
    mpc = sub.add_parser(
        "mpc", help="replay the MPC reference (knows the future ACE) or a causal MPC",
        description="Replay the receding-horizon hindsight MPC on the true plant; write the "
        "tick series (parquet) and metrics with solver counters and the regret of the "
        "causal controllers (JSON). See docs/mpc.md.",
    )
    add_config(mpc)
    add_ace_input(mpc)
    mpc.add_argument("--days", type=option_type("--days", "mpc.table_days"), default=1.0,
                     help="days to replay from the start of the data (default 1); the data "
                     "must extend a horizon beyond them")
    mpc.add_argument("--soc-weight", type=option_type("--soc-weight", "mpc.soc_weight"),
                     default=None, metavar="W_E",
                     help="w_e of J = mean P_ace^2 + w_e mean e^2 (default: from the config, "
                     "mpc.soc_weight_source)")
    mpc.add_argument("--compare", default=None, metavar="LIST",
                     help="causal controllers to report regret for, comma-separated "
                     "registered laws, or 'none' (default: every registered law)")
    add_law_table(mpc)
    mpc.add_argument("--forecast", choices=FORECASTS, default="hindsight",
                     help="what the MPC knows of the ACE ahead: hindsight (the reference, "
                     "default), persistence (the last measured value) or ar (an AR model "
                     "fitted on the training split): the last two make it a causal controller "
                     "(docs/mpc.md, 'A deployable MPC')")
    mpc.add_argument("--oracle", action="store_true",
                     help="also solve the full-horizon oracle (one QP over the replayed ticks)")
    mpc.add_argument("--out", metavar="DIR", type=Path, default=None,
                     help="output folder (default out/mpc-<config>)")
    add_no_progress(mpc, "progress bar")
    mpc.set_defaults(func=cmd_mpc)


def compare_names(text: str | None) -> tuple[str, ...]:
    """The controllers of ``--compare``: registered laws (None: all), or none for ``none``.

    Raises:
        OptionError: For an unknown law (:func:`agcctl.cli.options.law_name`).

    """
    from agcctl.controllers.registry import LAWS

    if text is None:
        return tuple(LAWS)
    if text.strip().lower() == "none":
        return ()
    names = comma_list(text, "--compare", f"some of {', '.join(LAWS)} or none")
    return tuple(law_name(name, "--compare") for name in names)


def cmd_mpc(args: argparse.Namespace) -> int:
    """Run ``agcctl mpc``."""
    from agcctl.data.eras import law_text
    from agcctl.metrics import NULL_REASONS, config_metrics, fallback_validity, invalid_reason
    from agcctl.mpc.oracle import solve_oracle
    from agcctl.mpc.run import (
        REGRET_UNDEFINED,
        reference_warning,
        regret,
        rival_regrets,
        simulate_mpc,
    )

    cfg, era, era_said = command_line_era(load_config(args.config), args.era, args.data)
    out = args.out or Path("out") / f"mpc-{cfg.name}"
    compare = compare_names(args.compare)
    if "lookup" not in compare and (args.fsoc is not None or args.gains != "paper"):
        raise AgcctlError("--fsoc, --gains: for the lookup controller, which --compare leaves "
                          "out")
    choices = {name: command_line_controller(cfg, name, args.fsoc if name == "lookup" else None,
                                             args.gains if name == "lookup" else "paper")
               for name in compare}
    n = check_day_ticks("--days", args.days, cfg.simulation.dt_s)
    check_outputs(out / "series.parquet", out / "metrics.json", inputs=(args.data, args.fsoc))
    ace = load_ace(args.data, args.split, era=era.name)
    forecast = command_line_forecast(args.forecast, args.data, ace.split, era.name)
    progress = not args.no_progress and sys.stderr.isatty()
    run = simulate_mpc(cfg, ace.values, n, soc_weight=args.soc_weight, progress=progress,
                       forecast=forecast)
    metrics = {**config_metrics(cfg, run.result.frame()), "objective": run.objective}
    summary = {"config": cfg.name, "data": ace.source, "split": ace.split, "law": law_text(cfg.pjm),
               "ticks": n, "forecast": args.forecast,
               "horizon_ticks": cfg.mpc.horizon_ticks, "replan_ticks": cfg.mpc.replan_ticks,
               "soc_weight": run.soc_weight, "metrics": metrics, "mpc": run.stats.summary(),
               "regret": rival_regrets(ace.values, run, {name: choice.rival for name, choice
                                                         in choices.items()}),
               **_fsoc(choices)}
    validity = fallback_validity(run.stats.counts, n)
    summary.update(fallback_share=validity["fallback_share"], valid=bool(validity["valid"]))
    if not summary["valid"]:
        summary["invalid"] = invalid_reason(validity, n)
    if args.oracle:
        oracle = solve_oracle(cfg, ace.values[:n + 1], soc_weight=run.soc_weight,
                              state=run.state)
        summary["oracle"] = {"objective": oracle.objective, "ace2_mean": oracle.ace2_mean,
                             "e2_mean": oracle.e2_mean,
                             "replay_objective": oracle.replay_objective,
                             "gap_to_mpc": regret(oracle.replay_objective, run.objective),
                             "build_s": oracle.build_s, "solve_s": oracle.solve_s,
                             **oracle.stats.summary()}
    with output_set(out) as stage:  # series and metrics: both new or both old
        with atomic_path(stage / "series.parquet") as tmp:
            run.result.frame(start=ace.start).to_parquet(tmp)
        write_text_atomic(stage / "metrics.json",
                          json_text(summary, {**NULL_REASONS, "regret": REGRET_UNDEFINED}))
    _print_summary(cfg.name, ace.source, ace.split, summary, era_said)
    if "fsoc" in summary:
        print(f"  lookup: {summary['fsoc']}")
    print(f"wrote {out / 'series.parquet'} and {out / 'metrics.json'}")
    rivals = {name: row["objective"] for name, row in summary["regret"].items()}
    # said last and on stderr, so that it is not lost among the figures; a causal MPC is no
    # reference to warn about (its fallbacks are in the summary line)
    warning = forecast is None and reference_warning(cfg, run.objective, rivals,
                                                     summary["mpc"], n)
    if warning:
        print(f"agcctl: warning: {warning}", file=sys.stderr)
    return 0


def command_line_forecast(name: str, data: str | None, split: str, era: str):
    """The causal forecast of ``--forecast NAME``; None for ``hindsight``.

    The AR model is fitted on the training split of the data the run reads, which must then
    be the test split (so that it is not fitted on the days it forecasts).

    Raises:
        AgcctlError: For ``ar`` on a split other than ``test``.

    """
    from agcctl.mpc.forecast import ArForecast, PersistenceForecast

    if name == "hindsight":
        return None
    if name == "persistence":
        return PersistenceForecast()
    if split != "test":
        raise AgcctlError(f"--forecast ar: fitted on the training split, so it runs on the "
                          f"test split (--split test), not {split}")
    return ArForecast.fit(load_ace(data, "train", era=era).values)


def _fsoc(choices: dict) -> dict[str, str]:
    """``{"fsoc": …}``: which f_SoC the compared lookup controller runs (none without it)."""
    lookup = choices.get("lookup")
    return {"fsoc": lookup.said} if lookup is not None and lookup.said else {}


def _print_summary(name: str, source: str, split: str, summary: dict, era_said: str) -> None:
    m, s = summary["metrics"], summary["mpc"]
    print(f"{name} · mpc on {summary['forecast']} (N = {summary['horizon_ticks']}, "
          f"w_e = {summary['soc_weight']:g}) · "
          f"{source} [{split}] · {summary['ticks']:,} ticks")
    print(f"  {era_said}")
    print(f"  J = {m['objective']:.6g} MW²   ace2_mean = {m['ace2_mean']:.6g} MW²   "
          f"e2_mean = {m['e2_mean']:.6g} MWh²")
    print(f"  solves {s.get('solves', 0):.0f}, failures {s.get('solve_failures', 0):.0f} "
          f"(time limit {s.get('time_limit', 0):.0f}), fallback moves: plan "
          f"{s.get('fallback_plan_moves', 0):.0f}, pjm {s.get('fallback_pjm_moves', 0):.0f}; "
          f"tick median {s.get('tick_median_ms', float('nan')):.2f} ms, "
          f"p99 {s.get('tick_p99_ms', float('nan')):.2f} ms")
    for ctl, row in summary["regret"].items():
        print(f"  {ctl:8s} J = {row['objective']:12.6g}   regret = {row['regret']:+.3f}")
    if not summary["valid"]:
        print(f"  INVALID: {summary['invalid']}")
    if "oracle" in summary:
        o = summary["oracle"]
        print(f"  oracle   J = {o['objective']:12.6g} (model), {o['replay_objective']:.6g} "
              f"(its plan on the true plant, {100 * o['gap_to_mpc']:+.2f} % from the MPC's J); "
              f"solved in {o['solve_s']:.1f} s")
