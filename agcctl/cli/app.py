"""The ``agcctl`` command line.

Every user error (bad config, bad data, unknown name) ends in one line on stderr and exit
code 2, with no traceback and no partial output file.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points
from pathlib import Path
from typing import NoReturn

from agcctl import __version__, _startup
from agcctl.atomic import atomic_path, check_outputs, output_set, write_text_atomic
from agcctl.cli import analyze as cli_analyze
from agcctl.cli import data as cli_data
from agcctl.cli import mpc as cli_mpc
from agcctl.cli import table as cli_table
from agcctl.cli.options import (
    add_ace_input,
    add_config,
    add_controller,
    add_plugins,
    command_line_controller,
    command_line_era,
    load_command_line_plugins,
)
from agcctl.config import LAW_SECTIONS, describe_fields, load_config
from agcctl.controllers.registry import LAWS
from agcctl.data.ace import load_ace
from agcctl.errors import (
    EXIT_USAGE,
    ConfigError,
    exit_now_if_interrupted,
    printable,
    require_stdout,
    run_command,
)
from agcctl.json_text import json_text
from agcctl.lqr_design import STATE_NAMES, controller_gain, design_gain
from agcctl.metrics import NULL_REASONS, config_metrics
from agcctl.model.loop import Plant, PlantState
from agcctl.plugins import ENTRY_POINT_GROUP, ENVIRONMENT_VARIABLE, law_origin
from agcctl.sim.simulate import simulate

__all__ = ["COMMAND_GROUP", "COMMAND_MODULES", "build_parser", "cmd_config_keys", "cmd_laws",
           "cmd_lqr", "cmd_simulate", "main", "plugin_commands"]

_startup.done()  # Ctrl-C from here on: run_command (one line, exit 130)

COMMAND_MODULES: tuple = (cli_data.add_commands, cli_table.add_commands, cli_mpc.add_commands,
                          cli_analyze.add_commands)
"""``add_commands(subparsers)`` functions of the command modules (``agcctl/cli_*.py``)."""

COMMAND_GROUP = "agcctl.commands"
"""Entry-point group of further commands: each entry is an ``add_commands(subparsers)``.

The runtime registers ``replay``, ``emulator`` and ``vcan`` here (``pyproject.toml``), so
agcctl never imports it; another installed package can add its commands the same way."""


def plugin_commands() -> list:
    """The ``add_commands`` functions of the :data:`COMMAND_GROUP` entry points, by name."""
    return [entry.load() for entry in sorted(entry_points(group=COMMAND_GROUP),
                                             key=lambda entry: entry.name)]


class _Parser(argparse.ArgumentParser):
    """The agcctl parser and its subcommands' (argparse gives subparsers the parent's class).

    A usage error (an unknown option, a missing value) is one line on stderr and exit code
    2, like every other user error, instead of argparse's usage block and message.
    """

    def error(self, message: str) -> NoReturn:
        """Print ``agcctl: error: MESSAGE (see PROG --help)`` and exit with code 2."""
        self.exit(EXIT_USAGE, f"agcctl: error: {printable(message)} (see {self.prog} --help)\n")


def _laws_line() -> str:
    """The registered laws and where each came from, for ``agcctl --help``."""
    by_origin: dict[str, list[str]] = {}
    for name in LAWS:
        by_origin.setdefault(law_origin(name), []).append(name)
    return "; ".join(f"{', '.join(names)} ({origin})" for origin, names in by_origin.items())


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the ``agcctl`` command.

    The laws of the plug-ins (:mod:`agcctl.plugins`) are those registered when it is built:
    :func:`main` loads the plug-ins first.
    """
    parser = _Parser(
        prog="agcctl",
        description="Battery-storage AGC controllers: simulate PJM, LQR and the data-driven "
        "lookup controller on uncorrected-ACE data.",
        epilog=f"RegD laws: {_laws_line()}. agcctl laws lists them with their config keys; "
        f"a law of your own loads with -p MODULE, {ENVIRONMENT_VARIABLE}=mod1,mod2 or an "
        f"{ENTRY_POINT_GROUP} entry point (docs/controllers.md).",
    )
    parser.add_argument("--version", action="version", version=f"agcctl {__version__}")
    add_plugins(parser)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser(
        "simulate", help="run one controller in closed loop and write its tick series",
        description="Run one controller in closed loop on uncorrected ACE; write the tick "
        "series (parquet) and a metrics summary (JSON), and print the metrics.",
    )
    add_config(sim)
    add_controller(sim)
    add_ace_input(sim)
    sim.add_argument("--out", metavar="DIR", type=Path, default=None,
                     help="output folder (default out/simulate-<config>-<controller>)")
    sim.add_argument("--reference", action="store_true",
                     help="use the tick-by-tick reference path instead of the compiled one")
    sim.set_defaults(func=cmd_simulate)

    lqr = sub.add_parser(
        "lqr", help="print the LQR gain of every design (preset, lqr, dlqr, sampled, loop)",
        description="Print the LQR RegD gain K on x = [P_ace, RegA, K_i*I, e] (and the last "
        "RegD): the paper's preset, control.lqr and control.dlqr on the paper's design "
        "model, dlqr with the one-tick BES delay, and dlqr on the simulator's own 2-s loop "
        "(docs/lqr.md).",
    )
    add_config(lqr)
    lqr.set_defaults(func=cmd_lqr)

    keys = sub.add_parser("config-keys", help="list every config key, unit and default")
    keys.set_defaults(func=cmd_config_keys)

    laws = sub.add_parser(
        "laws", help="list the registered RegD laws, their config keys and where each came from",
        description="List every registered RegD law (the names --controller takes): where it "
        f"came from (built-in, an {ENTRY_POINT_GROUP} entry point, -p MODULE or "
        f"{ENVIRONMENT_VARIABLE}), its internal states and the keys of its config section.")
    laws.set_defaults(func=cmd_laws)

    # commands defined in their own modules: each adds its subparsers
    for add_commands in COMMAND_MODULES + tuple(plugin_commands()):
        add_commands(sub)
    return parser


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run ``agcctl simulate``."""
    from agcctl.data.eras import law_text

    cfg, era, era_said = command_line_era(load_config(args.config), args.era, args.data)
    choice = command_line_controller(cfg, args.controller, args.fsoc, args.gains)
    fsoc = choice.said
    ace = load_ace(args.data, args.split, era=era.name)
    out = args.out or Path("out") / f"simulate-{cfg.name}-{args.controller}"
    check_outputs(out / "series.parquet", out / "metrics.json",  # fail before the work
                  inputs=(args.data, args.fsoc))
    plant = Plant.from_config(cfg)
    result = simulate(choice.build(), ace.values, plant, PlantState.from_config(cfg),
                      fast=not args.reference)
    metrics = config_metrics(cfg, result.frame())
    summary = {"config": cfg.name, "controller": args.controller, "data": ace.source,
               "split": ace.split, "ticks": len(result), "metrics": metrics,
               **({"era": era.name} if args.data is None or args.era else {}),
               "law": law_text(cfg.pjm),
               **({"fsoc": fsoc} if fsoc else {})}
    with output_set(out) as stage:  # series and metrics: both new or both old
        with atomic_path(stage / "series.parquet") as tmp:
            result.frame(start=ace.start).to_parquet(tmp)
        write_text_atomic(stage / "metrics.json", json_text(summary, NULL_REASONS))
    print(f"{cfg.name} · {args.controller} · {ace.source} [{ace.split}] · "
          f"{len(result):,} ticks")
    print(f"  {era_said}")
    if fsoc:
        print(f"  {fsoc}")
    for key, value in metrics.items():
        print(f"  {key:24s} {value:14.6g}")
    print(f"wrote {out / 'series.parquet'} and {out / 'metrics.json'}")
    return 0


def cmd_lqr(args: argparse.Namespace) -> int:
    """Run ``agcctl lqr``."""
    cfg = load_config(args.config)
    in_use = controller_gain(cfg)  # the config's own gain: its failure ends the command

    def row(method: str) -> str:  # a design the config does not use: said where it has none
        try:
            return "  ".join(f"{v:10.4f}" for v in design_gain(cfg, method))
        except ConfigError as exc:
            return "none: " + str(exc).removeprefix(f"{cfg.name}: ")

    rows = {"preset (paper)": "  ".join(f"{float(v):10.4f}" for v in cfg.lqr.preset_gain),
            "control.lqr": row("lqr"), "control.dlqr (ZOH)": row("dlqr"),
            "sampled (ZOH+delay)": row("sampled"), "loop (2-s loop)": row("loop")}
    print(f"{cfg.name}: RegD = -K x, x = [{', '.join(STATE_NAMES)}, regd_prev] "
          "(regd_prev: the last RegD, for the designs with the one-tick delay)")
    for label, text in rows.items():
        print(f"  {label:20s} {text}")
    print(f"in use (lqr.gain_source = {cfg.lqr.gain_source}): "
          + "  ".join(f"{v:.4f}" for v in in_use))
    return 0


def _key_line(key: str, unit: str, default: object, doc: str, expected: str) -> str:
    """One config key as ``config-keys`` and ``laws`` print it."""
    return (f"{key:38s} {str(default):28s} {unit:10s} {doc}"
            + (f" ({expected})" if expected else ""))


def cmd_config_keys(args: argparse.Namespace) -> int:
    """Run ``agcctl config-keys``: the built-in sections, then those of the registered laws."""
    require_stdout("config-keys")
    for row in describe_fields():
        law = row[0].split(".")[0]
        print(_key_line(*row)
              + (f" [law {law}: {law_origin(law)}]" if law in LAW_SECTIONS else ""))
    return 0


def cmd_laws(args: argparse.Namespace) -> int:
    """Run ``agcctl laws``: every registered law, where it came from, its states and keys."""
    require_stdout("laws")
    rows = describe_fields()
    for name, cls in LAWS.items():
        doc = (cls.__doc__ or "").strip().splitlines()
        print(f"{name}: {law_origin(name)}" + (f" - {doc[0]}" if doc else ""))
        print(f"  states: {', '.join(cls.state_names) or 'none'}")
        keys = [row for row in rows if row[0].split(".")[0] == name]
        if not keys:
            print("  no config section (its parameters are not configuration)")
        for row in keys:
            print("  " + _key_line(*row))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``agcctl`` command; returns the exit code.

    The plug-ins (:func:`agcctl.plugins.load_plugins`: the ``agcctl.laws`` entry points,
    ``AGCCTL_PLUGINS``, the ``-p`` options) are loaded before the parser is built, so that
    every command's ``--controller`` knows their laws; one that cannot be imported ends the
    command in one line and exit code 2.
    """

    def parse_and_run(_: argparse.Namespace) -> int:
        load_command_line_plugins(argv)
        parser = build_parser()
        # a numeric option's validator (agcctl.config.option_type) raises OptionError while
        # parsing, so a bad value ends in the same one line as any other user error
        args = parser.parse_args(argv)
        return args.func(args)

    code = run_command(parse_and_run, argparse.Namespace())
    if argv is None:  # the command line itself: after Ctrl-C, end now
        exit_now_if_interrupted(code)
    return code


if __name__ == "__main__":
    sys.exit(main())
