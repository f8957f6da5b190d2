"""Command lines of the runtime: ``replay``, ``emulator`` and ``vcan up``.

They are ``agcctl replay|emulator|vcan``: :func:`add_commands` is registered in the
``agcctl.commands`` entry-point group (``pyproject.toml``), where the ``agcctl`` command
finds it, so agcctl itself never imports the runtime. They are also ``python -m runtime
replay|emulator`` (:func:`main`), which start without the rest of agcctl's command line
(pandas, scipy): that matters on slow hosts such as the QEMU guest of the CAN tests. Heavy
modules are imported inside the commands.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import signal
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

from agcctl.cli.options import (
    add_ace_input,
    add_config,
    add_controller,
    add_no_progress,
    add_plugins,
    command_line_controller,
    command_line_era,
    load_command_line_plugins,
)
from agcctl.config import DAYS_MAX, Config, Range, load_config, option_type
from agcctl.errors import AgcctlError, run_command
from agcctl.timebase import SECONDS_PER_DAY, STEP_S, day_ticks

__all__ = ["EMULATOR_DURATION", "REPLAY_TICKS", "RUNTIME_CONFIG", "STATUS_LINE_INTERVAL_S",
           "add_bus_options", "add_commands", "add_vcan_commands", "build_emulator_parser",
           "build_replay_parser", "bus_settings", "cmd_emulator", "cmd_replay", "cmd_vcan_up",
           "main", "rate_text"]

STATUS_LINE_INTERVAL_S = 0.5
"""Refresh interval of the live status line (s)."""


RUNTIME_CONFIG = "BES, bus ([can]), runtime and emulator settings"
"""What the runtime's commands read from ``--config``."""

REPLAY_TICKS = Range(1, day_ticks(DAYS_MAX, STEP_S), integer=True)
"""``replay --ticks``: up to the ticks of the longest series a command reads (DAYS_MAX days;
the length of the series itself is checked once it is read)."""

EMULATOR_DURATION = Range(0, DAYS_MAX * SECONDS_PER_DAY, low_open=True)
"""``emulator --duration`` (s): up to the real-time length of the longest replay."""


def add_bus_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--interface``, ``--channel`` and ``--dbc`` (overrides of the ``[can]`` section)."""
    parser.add_argument("--interface", default=None,
                        help="python-can interface (default can.interface: socketcan)")
    parser.add_argument("--channel", default=None, help="CAN channel (default can.channel: vcan0)")
    parser.add_argument("--dbc", default=None, metavar="FILE",
                        help="message-set DBC file (default can.dbc: configs/bes.dbc)")


def bus_settings(cfg: Config, args: argparse.Namespace) -> tuple[str, str, Path]:
    """``(interface, channel, dbc path)`` from the ``[can]`` section and the options.

    Args:
        cfg: The configuration.
        args: Parsed options of :func:`add_bus_options`.

    Returns:
        The bus interface, channel and DBC file.

    """
    from runtime.messages import DEFAULT_DBC

    for option in ("interface", "channel", "dbc"):
        if getattr(args, option) == "":  # as in the [can] section, a name cannot be empty
            raise AgcctlError(f"--{option} '': expected a {option} name, or leave the option "
                              f"out for can.{option}")
    dbc = args.dbc or cfg.can.dbc
    return (args.interface or cfg.can.interface, args.channel or cfg.can.channel,
            Path(dbc) if dbc else DEFAULT_DBC)


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``replay``, ``emulator`` and ``vcan`` commands (entry point ``agcctl.commands``)."""
    build_replay_parser(subparsers.add_parser(
        "replay", help="replay ACE in real time, RegD to a BES over CAN",
        description="Replay uncorrected ACE at 2-s ticks (real time, N times faster, or "
        "lock-step): run a controller and send RegD setpoints to a BES (agcctl emulator) "
        "over CAN; log every tick (resumable), report jitter and faults. See docs/runtime.md."))
    build_emulator_parser(subparsers.add_parser(
        "emulator", help="BES emulator process on the CAN bus",
        description="Run the BES model of the config behind the CAN message set "
        "(configs/bes.dbc): answer each RegD setpoint with a status frame, send heartbeats."))
    add_vcan_commands(subparsers.add_parser(
        "vcan", help="virtual CAN interface helper",
        description="Manage the virtual SocketCAN interface used by replay and emulator."))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m runtime replay|emulator|vcan`` (the same as ``agcctl …``).

    It loads the plug-ins as ``agcctl`` does (``-p MODULE`` before the command,
    ``AGCCTL_PLUGINS``, the ``agcctl.laws`` entry points) before it builds the parser, so
    ``replay --controller`` takes their laws.

    Args:
        argv: Arguments (None: ``sys.argv[1:]``).

    Returns:
        The exit code (2 with a one-line message on a user error).

    """
    def parse_and_run(_: argparse.Namespace) -> int:
        load_command_line_plugins(argv)
        parser = argparse.ArgumentParser(
            prog="python -m runtime", description="The real-time runtime's commands without "
            "the rest of agcctl's command line (the same as agcctl replay|emulator|vcan).")
        add_plugins(parser)
        add_commands(parser.add_subparsers(dest="command", required=True, metavar="COMMAND"))
        # a numeric option's validator (agcctl.config.option_type) raises OptionError while
        # parsing: the same one line and exit code as any other user error
        args = parser.parse_args(argv)
        return args.func(args)

    return run_command(parse_and_run, argparse.Namespace())


# ---------------------------------------------------------------------- replay
def build_replay_parser(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the replay options to ``parser``; returns it."""
    add_config(parser, RUNTIME_CONFIG)
    add_controller(parser)
    add_ace_input(parser, npy=True)
    parser.add_argument("--ticks", type=option_type("--ticks", REPLAY_TICKS), default=None,
                        metavar="N",
                        help="replay only the first N ticks of the series")
    pace = parser.add_mutually_exclusive_group()
    pace.add_argument("--speed", type=option_type("--speed", "runtime.speed"), default=None,
                      metavar="X",
                      help="X times real time (default runtime.speed: 1)")
    pace.add_argument("--lockstep", action="store_true", default=None,
                      help="start each tick when the previous status arrived (no clock)")
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="output folder (default out/replay-<config>-<controller>)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the replay logged in --out after its last complete tick")
    add_bus_options(parser)
    parser.add_argument("--local-emulator", action="store_true",
                        help="run the BES emulator in a thread of this process (same config); "
                        "with --interface virtual this needs no CAN kernel")
    add_no_progress(parser, "live status line")
    parser.set_defaults(func=cmd_replay)
    return parser


class _StatusLine:
    """Live one-line status on stderr (tqdm), refreshed every STATUS_LINE_INTERVAL_S."""

    def __init__(self, first: int, total: int) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, initial=first, unit="tick", file=sys.stderr,
                        mininterval=STATUS_LINE_INTERVAL_S, dynamic_ncols=True)
        self._next = 0.0

    def __call__(self, replay) -> None:
        self.bar.update(1)
        now = time.monotonic()
        if now >= self._next:
            self._next = now + STATUS_LINE_INTERVAL_S
            c = replay.counters
            late = replay.times.late_s[max(replay.times.count - 100, 0):replay.times.count]
            late_max = "-" if not late.size or math.isnan(late[0]) else f"{1e3 * late.max():.2f} ms"
            self.bar.set_postfix_str(
                f"BES {'ok' if replay.bes_ok else 'STANDBY'} RegD {replay.regd:8.2f} MW "
                f"SoC {replay.soc:7.3f} MWh late {late_max} misses {replay.times.misses} "
                f"faults {c['faults']} rejected "
                f"{sum(v for k, v in c.items() if k.startswith('rejected_'))}", refresh=False)

    def close(self) -> None:
        self.bar.close()


def cmd_replay(args: argparse.Namespace) -> int:
    """Run ``agcctl replay``."""
    from runtime.session import EVENTS_FILE, LOG_FILE, SUMMARY_FILE, run_replay

    cfg, era, era_said = command_line_era(load_config(args.config), args.era, args.data)
    choice = command_line_controller(cfg, args.controller, args.fsoc, args.gains)
    overrides = {k: v for k, v in (("speed", args.speed), ("lockstep", args.lockstep))
                 if v is not None}
    settings = dataclasses.replace(cfg.runtime, **overrides)
    interface, channel, dbc = bus_settings(cfg, args)
    from agcctl.data.ace import load_ace_values

    w, source = load_ace_values(args.data, args.split, era.name)
    if args.ticks is not None:
        if args.ticks > len(w):
            raise AgcctlError(f"--ticks {args.ticks}: expected 1 … {len(w)} (the series length)")
        w = w[:args.ticks]
    out = args.out or Path("out") / f"replay-{cfg.name}-{args.controller}"
    status_line: list[_StatusLine] = []

    def on_start(replay, first: int) -> None:
        mode = "lock-step" if settings.lockstep else f"{settings.speed:g}x real time"
        if first >= len(w):
            print(f"replay {cfg.name} · {args.controller}: all {len(w):,} ticks are already "
                  f"logged in {out}", flush=True)
            return
        print(f"replay {cfg.name} · {args.controller} · {source} · ticks {first}–{len(w) - 1} "
              f"· {mode} · {interface}:{channel}", flush=True)
        print(f"  {era_said}", flush=True)
        if choice.said:
            print(f"  {choice.said}", flush=True)
        if not args.no_progress and sys.stderr.isatty():
            status_line.append(_StatusLine(first, len(w)))

    try:
        summary = run_replay(choice.cfg, args.controller, w, source, out, table=choice.table,
                             fsoc=choice.said, interface=interface,
                             channel=channel, dbc=dbc, settings=settings, resume=args.resume,
                             local_emulator=args.local_emulator, on_start=on_start,
                             on_notice=lambda text: print(text, flush=True),
                             on_tick=lambda replay: status_line and status_line[0](replay))
    finally:
        for line in status_line:
            line.close()
    if summary["ticks"]:
        _print_summary(summary)
        print(f"wrote {out / LOG_FILE}, {out / EVENTS_FILE} and {out / SUMMARY_FILE}")
    elif not (out / SUMMARY_FILE).is_file():
        print(f"no {SUMMARY_FILE} in {out}: the session that ran the last ticks ended before "
              "writing it")
    if summary["interrupted"]:
        sig = signal.Signals[summary["signal"]]
        print(f"agcctl: error: interrupted ({sig.name}) after tick {summary['last_tick']}; "
              "the log keeps every complete tick: continue with --resume", file=sys.stderr)
        return 128 + sig
    return 0


def _print_summary(s: dict) -> None:
    if s.get("ticks_per_s") is not None:
        print(f"  ticks {s['ticks']:,} in {s['elapsed_s']:.1f} s ({rate_text(s['ticks_per_s'])} "
              "ticks/s)")
    if s["late_median_ms"] is not None:
        print(f"  tick start lateness: median {s['late_median_ms']:.3f} ms, p99 "
              f"{s['late_p99_ms']:.3f} ms, max {s['late_max_ms']:.3f} ms; deadline misses "
              f"{s['deadline_misses']}")
    if s["rtt_median_ms"] is not None:
        print(f"  status round trip: median {s['rtt_median_ms']:.3f} ms, p99 "
              f"{s['rtt_p99_ms']:.3f} ms, max {s['rtt_max_ms']:.3f} ms")
    rejected = {k.removeprefix("rejected_"): v for k, v in s.items() if k.startswith("rejected_")}
    print(f"  BES faults {s['faults']} (SoC jumps {s['soc_jumps']}, unexplained SoC "
          f"{s['soc_unexplained']}, freshness resyncs {s['resyncs']}, recovered "
          f"{s['recoveries']}, standby ticks "
          f"{s['standby_ticks']}, missing statuses {s['missing']}, late statuses "
          f"{s['late_statuses']}); rejected frames "
          + ", ".join(f"{k} {v}" for k, v in rejected.items())
          + f"; other ids {s['ignored']}, own ids {s['own_ids']}, error frames "
          f"{s['not_data']}, not CAN {s['undecodable']}")


def rate_text(per_s: float) -> str:
    """A rate with three significant digits below 1,000 (``0.508``, ``25``), else whole.

    Args:
        per_s: The rate.

    Returns:
        The text.

    """
    return f"{per_s:,.0f}" if per_s >= 1000 else f"{per_s:.3g}"


# ---------------------------------------------------------------------- emulator
def build_emulator_parser(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the emulator options to ``parser``; returns it."""
    add_config(parser, RUNTIME_CONFIG)
    add_bus_options(parser)
    parser.add_argument("--duration", type=option_type("--duration", EMULATOR_DURATION),
                        default=None, metavar="S",
                        help="stop after S seconds (default: run until SIGINT or SIGTERM)")
    parser.add_argument("--stats", type=Path, default=None, metavar="FILE",
                        help="write the final SoC and the frame counters to FILE (JSON)")
    parser.set_defaults(func=cmd_emulator)
    return parser


def cmd_emulator(args: argparse.Namespace) -> int:
    """Run ``agcctl emulator`` until SIGINT/SIGTERM (or ``--duration``)."""
    from agcctl.atomic import check_output, write_text_atomic
    from agcctl.json_text import json_text
    from runtime.bus import open_link
    from runtime.emulator import BesEmulator, serve
    from runtime.messages import BesMessages

    cfg = load_config(args.config)
    if args.stats:  # fail before serving, not when it stops
        check_output(args.stats)
    interface, channel, dbc = bus_settings(cfg, args)
    messages = BesMessages(dbc)
    emulator = BesEmulator.from_config(cfg, messages)
    link = open_link(interface, channel)
    stop = threading.Event()
    stopped_by: list[signal.Signals] = []

    def on_signal(signum: int, frame: object) -> None:
        stopped_by.append(signal.Signals(signum))
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    end = math.inf if args.duration is None else time.monotonic() + args.duration
    print(f"emulator: ready on {interface}:{channel} · {cfg.name}: C_d "
          f"{emulator.bes.power_mw:g} MW, E {emulator.bes.energy_mwh:g} MWh, SoC "
          f"{emulator.soc:g} MWh", flush=True)
    try:
        serve(link, emulator, cfg.emulator.heartbeat_interval_s,
              lambda: stop.is_set() or time.monotonic() >= end)
    finally:
        link.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    report = {"soc_mwh": emulator.soc, **emulator.counters}
    if args.stats:
        write_text_atomic(args.stats, json_text(report))
    print("emulator: stopped · " + json_text(report, indent=None), end="", flush=True)
    if stopped_by:  # stopped by a signal: 130 or 143, like every other command
        print(file=sys.stdout, flush=True)
        print(f"agcctl: error: interrupted ({stopped_by[0].name}); the emulator stopped "
              "serving" + (f" and wrote {args.stats}" if args.stats else ""), file=sys.stderr)
        return 128 + stopped_by[0]
    return 0


# ---------------------------------------------------------------------- vcan
def add_vcan_commands(parser: argparse.ArgumentParser) -> None:
    """Add ``vcan up`` to ``parser``."""
    sub = parser.add_subparsers(dest="vcan_command", required=True, metavar="SUBCOMMAND")
    up = sub.add_parser("up", help="create and raise a vcan interface (needs root)",
                        description="Create the virtual CAN interface (ip link add … type "
                        "vcan) and set it up. Needs root and a kernel with vcan.")
    up.add_argument("--channel", default="vcan0", help="interface name (default vcan0)")
    up.set_defaults(func=cmd_vcan_up)


def cmd_vcan_up(args: argparse.Namespace) -> int:
    """Run ``agcctl vcan up``."""
    from runtime.vcan import vcan_up

    print(vcan_up(args.channel))
    return 0
