"""``agcctl replay``, ``agcctl emulator``, ``agcctl vcan up``: the real-time runtime."""

from __future__ import annotations

import argparse

from runtime.commands import add_vcan_commands, build_emulator_parser, build_replay_parser


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``replay``, ``emulator`` and ``vcan`` commands."""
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
