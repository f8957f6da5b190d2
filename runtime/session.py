"""One replay session: output folder, resume, bus, optional in-process emulator, the loop.

:func:`run_replay` is what ``agcctl replay`` runs after parsing its options; the tests and
the benchmark call it directly.

The output folder holds ``ticks.csv`` (one line per tick, see
:func:`runtime.replay.log_columns`), ``events.jsonl`` (faults, recoveries, rejected
frames), ``run.json`` (what is replayed: a resume must match it; and the initial state
and the first sequence number) and ``summary.json``
(timing and counters of the last session that ran ticks).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import signal
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from agcctl.atomic import write_text_atomic
from agcctl.config import Config, RuntimeConfig
from agcctl.errors import AgcctlError
from agcctl.system import Plant, PlantState, build_controller
from runtime.bus import FrameLink, open_link
from runtime.emulator import BesEmulator, EmulatorThread
from runtime.messages import BesMessages
from runtime.replay import Replay, log_columns, state_from_row
from runtime.ticklog import EventLog, open_log

LOG_FILE = "ticks.csv"
EVENTS_FILE = "events.jsonl"
RUN_FILE = "run.json"
SUMMARY_FILE = "summary.json"

RUN_IDENTITY = ("config", "controller", "data", "ticks", "ace_sha256", "dt_s", "dbc")
"""Keys of ``run.json`` that a resumed replay must match."""


def run_identity(cfg: Config, controller: str, w: np.ndarray, source: str, dbc: Path) -> dict:
    """What a replay replays: a resumed one must have the same.

    Args:
        cfg: Configuration.
        controller: Controller name.
        w: ACE series.
        source: Where the ACE comes from.
        dbc: The message-set file.

    Returns:
        The :data:`RUN_IDENTITY` mapping (the ACE by its SHA-256).

    """
    data = np.ascontiguousarray(w, dtype=np.float64)
    return {"config": cfg.name, "controller": controller, "data": source, "ticks": len(data),
            "ace_sha256": hashlib.sha256(data.tobytes()).hexdigest(),
            "dt_s": cfg.simulation.dt_s, "dbc": str(dbc)}


def _check_resume(path: Path, identity: dict) -> dict:
    try:
        logged = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise AgcctlError(f"{path}: cannot read the replay's run file: {exc}") from None
    for key in RUN_IDENTITY:
        if logged.get(key) != identity[key]:
            raise AgcctlError(f"{path}: the logged replay has {key} = {logged.get(key)!r}, "
                              f"this one {identity[key]!r}; resume with the same options")
    return logged


def _json_safe(value):
    return None if isinstance(value, float) and math.isnan(value) else value


def run_replay(cfg: Config, controller_name: str, w: np.ndarray, source: str, out: Path, *,
               interface: str, channel: str, dbc: Path, settings: RuntimeConfig | None = None,
               resume: bool = False, local_emulator: bool = False,
               on_tick: Callable[[Replay], None] | None = None,
               on_start: Callable[[Replay, int], None] | None = None,
               link: FrameLink | None = None, clock: Callable[[], float] = time.monotonic,
               sleep: Callable[[float], None] = time.sleep) -> dict:
    """Run (or resume) a replay session to the end of ``w`` or until SIGINT/SIGTERM.

    Args:
        cfg: Configuration (plant, controller, emulator for ``local_emulator``).
        controller_name: Built-in controller name.
        w: Uncorrected ACE per tick (MW).
        source: Where the ACE comes from (recorded in ``run.json``).
        out: Output folder.
        interface: python-can interface.
        channel: CAN channel.
        dbc: Message-set DBC file.
        settings: Runtime settings (default ``cfg.runtime``).
        resume: Continue the replay logged in ``out`` after its last complete tick.
        local_emulator: Serve a BES emulator from a thread of this process.
        on_tick: Called after every tick (live status line, tests).
        on_start: Called with the replay and its first tick, just before the loop.
        link: An open frame link to use instead of opening ``interface:channel``.
        clock: Monotonic clock (s).
        sleep: Sleep function (s).

    Returns:
        The session summary (also written to ``summary.json``); ``interrupted`` is true
        when SIGINT or SIGTERM ended it early.

    Raises:
        AgcctlError: On a bad message set, a mismatched resume, a bus that cannot be
            opened, or no BES heartbeat.

    """
    settings = settings or cfg.runtime
    messages = BesMessages(dbc)
    plant = Plant.from_config(cfg)
    messages.check_covers(plant.bes)
    controller = build_controller(cfg, controller_name)
    identity = run_identity(cfg, controller_name, w, source, dbc)
    logged = _check_resume(out / RUN_FILE, identity) if resume else identity
    link = link or open_link(interface, channel,
                             [messages.status.frame_id, messages.heartbeat.frame_id])
    local = log = events = None
    started = False
    try:
        if local_emulator:
            local = EmulatorThread(BesEmulator.from_config(cfg, messages),
                                   open_link(interface, channel, [messages.setpoint.frame_id]),
                                   cfg.emulator.heartbeat_interval_s)
        log, last = open_log(out / LOG_FILE, log_columns(controller), resume)
        events = EventLog(out / EVENTS_FILE)
        replay = Replay(controller, plant, w, messages, link, settings, log, events,
                        clock=clock, sleep=sleep, on_tick=on_tick)
        first = 0 if last is None else last["tick"] + 1
        logged, state = _start(replay, cfg, out, logged, last)
        started = True
        if on_start is not None:
            on_start(replay, first)
        summary = _run(replay, first, state, logged["sequence_base"])
    except BaseException:
        if not started and not resume:  # a fresh replay that never started leaves nothing
            for handle in (log, events):
                if handle is not None:
                    handle.close()
            for name in (LOG_FILE, EVENTS_FILE, RUN_FILE):
                (out / name).unlink(missing_ok=True)
        raise
    finally:
        for handle in (log, events):
            if handle is not None:
                handle.close()
        if local is not None:
            local.stop()
        link.close()
    summary.update(first_tick=first, last_tick=first + summary["ticks"] - 1,
                   mode="lock-step" if settings.lockstep else f"{settings.speed:g}x",
                   emulator=None if local is None else dict(local.emulator.counters))
    summary = {k: _json_safe(v) for k, v in summary.items()}
    if summary["ticks"]:  # a session with nothing left to run keeps the last summary
        write_text_atomic(out / SUMMARY_FILE, json.dumps(summary, indent=2) + "\n")
    return summary


def _start(replay: Replay, cfg: Config, out: Path, logged: dict, last: dict | None
           ) -> tuple[dict, PlantState]:
    """Warm up, wait for the BES, and find the state the first tick starts from.

    A fresh replay takes S[0] from the BES's heartbeat and numbers its setpoints on from
    the BES's last sequence; both go into ``run.json`` before the first setpoint is sent,
    so a replay that dies in its first tick resumes exactly too.
    """
    if last is None or last["tick"] + 1 < len(replay.w):
        replay.warm_up()
        beat = replay.connect()
    if last is not None:
        if "initial_state" not in logged:
            raise AgcctlError(f"{out / RUN_FILE}: no initial_state and sequence_base; cannot "
                              "resume this log")
        return logged, state_from_row(last, replay.controller)
    if "initial_state" not in logged:
        initial = dataclasses.replace(PlantState.from_config(cfg), soc=beat.soc)
        logged = {**logged, "sequence_base": replay.messages.sequence(beat.last_sequence + 1),
                  "initial_state": dataclasses.asdict(initial)}
        write_text_atomic(out / RUN_FILE, json.dumps(logged, indent=2) + "\n")
    return logged, PlantState(**logged["initial_state"])


def _run(replay: Replay, first: int, state: PlantState, sequence_base: int) -> dict:
    """Run the loop; SIGINT or SIGTERM end it early (the log keeps every complete tick)."""
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        return {**replay.run(first, state, sequence_base), "interrupted": False}
    except KeyboardInterrupt:
        return {**replay.times.summary(), **replay.counters, "interrupted": True}
    finally:
        signal.signal(signal.SIGTERM, previous)


def _interrupt(*_) -> None:
    raise KeyboardInterrupt
