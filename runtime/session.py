"""One replay session: output folder, resume, bus, optional in-process emulator, the loop.

:func:`run_replay` is what ``agcctl replay`` runs after parsing its options; the tests and
the benchmark call it directly.

The output folder holds ``ticks.csv`` (one line per tick, see
:func:`runtime.replay.log_columns`), ``events.jsonl`` (faults, recoveries, rejected
frames, log repairs), ``run.json`` (what is replayed: a resume must match it; and the
initial state and the BES's session and last sequence before tick 0) and
``summary.json`` (timing and counters of the last session that ran ticks).

One run owns the folder at a time (:class:`runtime.outdir.FolderLock`). Everything a run
may refuse (another owner, a mismatched or damaged ``run.json``, a damaged log) is checked
before it changes anything in the folder. Start-up writes ``run.json`` (atomically, with
the initial state) before it creates ``ticks.csv``, so a run killed at any point of its
start-up leaves a folder that both a fresh run and ``--resume`` take up: a folder in which
no tick was logged counts as not started.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from agcctl.atomic import atomic_path, write_text_atomic
from agcctl.config import Config, RuntimeConfig
from agcctl.controllers import build_controller
from agcctl.errors import AgcctlError, Terminated
from agcctl.json_text import finite_document, finite_json_text, json_text
from agcctl.model.loop import Plant, PlantState
from runtime.bus import FrameLink, open_link
from runtime.emulator import BesEmulator, EmulatorThread
from runtime.messages import BesMessages, Freshness
from runtime.outdir import FolderLock
from runtime.replay import BES_COLUMN, NAN_COLUMNS, Replay, log_columns, state_from_row
from runtime.ticklog import EventLog, LogTail, TickLog, scan_log

__all__ = ["EVENTS_FILE", "KILL_ENV", "LOG_FILE", "PAUSE_ENV", "RUN_FILE", "RUN_IDENTITY",
           "SUMMARY_FILE", "SUMMARY_NULL_REASONS", "run_identity", "run_replay"]

LOG_FILE = "ticks.csv"
EVENTS_FILE = "events.jsonl"
RUN_FILE = "run.json"
SUMMARY_FILE = "summary.json"

RUN_IDENTITY = ("config", "controller", "fsoc", "data", "ticks", "ace_sha256", "dt_s", "dbc")
"""Keys of ``run.json`` that a resumed replay must match."""

_NOT_DUE = "not measured: in lock-step no tick is due"
_NO_STATUS = "not measured: no status frame answered a setpoint"
SUMMARY_NULL_REASONS = {
    "late_median_ms": _NOT_DUE, "late_p99_ms": _NOT_DUE, "late_max_ms": _NOT_DUE,
    "rtt_median_ms": _NO_STATUS, "rtt_p99_ms": _NO_STATUS, "rtt_max_ms": _NO_STATUS,
    "period_s": "lock-step: the ticks have no period",
    "ticks_per_s": "the session took no measurable time",
}
"""Why a number of ``summary.json`` can be undefined: it is written as null, with this
reason under ``null_values`` (:func:`agcctl.json_text.json_text`)."""

KILL_ENV = "AGCCTL_REPLAY_KILL_AT"
PAUSE_ENV = "AGCCTL_REPLAY_PAUSE_AT"
"""Test hooks: at the named point (``run-file``, ``log-created``, ``tick:N``, ``summary``,
``end``; see docs/runtime.md) the replay SIGKILLs itself, or says ``paused at POINT`` on
stderr and sleeps until it is killed."""


def run_identity(cfg: Config, controller: str, w: np.ndarray, source: str, dbc: Path,
                 fsoc: str = "") -> dict:
    """What a replay replays: a resumed one must have the same.

    Args:
        cfg: Configuration.
        controller: Controller name.
        w: ACE series.
        source: Where the ACE comes from.
        dbc: The message-set file.
        fsoc: Which f_SoC and gains the controller runs, in words (empty: none).

    Returns:
        The :data:`RUN_IDENTITY` mapping (the ACE by its SHA-256).

    """
    data = np.ascontiguousarray(w, dtype=np.float64)
    return {"config": cfg.name, "controller": controller, "fsoc": fsoc, "data": source,
            "ticks": len(data),
            "ace_sha256": hashlib.sha256(data.tobytes()).hexdigest(),
            "dt_s": cfg.simulation.dt_s, "dbc": str(dbc)}


# ---------------------------------------------------------------------- run.json
def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _read_run_file(path: Path, identity: dict, messages: BesMessages) -> dict | None:
    """The checked ``run.json`` of a replay to resume (None if there is none).

    Every field is checked for presence, type and finiteness before it is compared, so a
    hand-edited file is refused with one line naming the file and the field.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        raise AgcctlError(f"{path}: cannot read the replay's run file: {exc}") from None
    try:
        logged = json.loads(text)
    except ValueError as exc:
        raise AgcctlError(f"{path}: not valid JSON ({exc}); cannot resume") from None
    if not isinstance(logged, dict):
        raise AgcctlError(f"{path}: expected a JSON object; cannot resume")

    def bad(key: str, what: str) -> AgcctlError:
        return AgcctlError(f"{path}: field {key!r} {what}; cannot resume this replay")

    for key in RUN_IDENTITY:
        if key not in logged:
            raise bad(key, "is missing")
        value, want = logged[key], identity[key]
        if isinstance(want, str) and not isinstance(value, str):
            raise bad(key, f"= {value!r} is not a string")
        if isinstance(want, int) and not (isinstance(value, int)
                                          and not isinstance(value, bool)):
            raise bad(key, f"= {value!r} is not an integer")
        if isinstance(want, float) and not (_is_number(value) and math.isfinite(value)):
            raise bad(key, f"= {value!r} is not a finite number")
        if value != want:
            raise AgcctlError(f"{path}: the logged replay has {key} = {value!r}, this one "
                              f"{want!r}; resume with the same options")
    if "initial_state" not in logged and "last_sequence" not in logged:
        return logged  # written before the BES answered: nothing was sent (old layout)
    for key, top in (("session", messages.session_modulus - 1),
                     ("last_sequence", messages.sequence_max - 1), ("initial_state", None)):
        if key not in logged:
            raise bad(key, "is missing")
        value = logged[key]
        if top is not None and not (isinstance(value, int) and not isinstance(value, bool)
                                    and 0 <= value <= top):
            raise bad(key, f"= {value!r} is not an integer in 0 … {top}")
    initial = logged["initial_state"]
    fields = [f.name for f in dataclasses.fields(PlantState)]
    if not isinstance(initial, dict):
        raise bad("initial_state", f"= {initial!r} is not an object")
    for name in fields:
        if name not in initial:
            raise bad(f"initial_state.{name}", "is missing")
        if not (_is_number(initial[name]) and math.isfinite(initial[name])):
            raise bad(f"initial_state.{name}", f"= {initial[name]!r} is not a finite number")
    extra = sorted(set(initial) - set(fields))
    if extra:
        raise bad(f"initial_state.{extra[0]}", "is not a field of the state")
    return logged


# ---------------------------------------------------------------------- the plan
@dataclasses.dataclass
class _Plan:
    """Where a session starts: decided, and every refusal made, before anything changes."""

    fresh: bool                 # start at tick 0 from the BES's heartbeat (write run.json)
    logged: dict                # run.json of a continued replay (identity for a fresh one)
    tail: LogTail | None = None  # the log to continue
    heard: int = -1             # last logged tick whose status reported a SoC
    notice: str | None = None


def _has_ticks(path: Path) -> bool:
    """Whether a log holds a complete line after its header (at least one tick)."""
    try:
        with path.open("rb") as f:
            f.readline()
            return f.readline().endswith(b"\n")
    except FileNotFoundError:
        return False
    except OSError as exc:
        raise AgcctlError(f"{path}: cannot read the replay log: {exc.strerror}") from None


def _plan(out: Path, identity: dict, columns: tuple[str, ...], resume: bool, ticks: int,
          local_emulator: bool, plant: Plant, messages: BesMessages) -> _Plan:
    log_path, run_path = out / LOG_FILE, out / RUN_FILE
    leftovers = any((out / name).exists() for name in (LOG_FILE, EVENTS_FILE, RUN_FILE))
    if not resume:
        if _has_ticks(log_path):
            raise AgcctlError(f"{log_path}: a replay log is already there; continue it with "
                              "--resume or choose another --out")
        return _Plan(True, identity, notice=f"{out}: no tick was logged there: starting the "
                     "replay afresh" if leftovers else None)
    logged = _read_run_file(run_path, identity, messages)
    heard = [-1]

    def on_row(row: dict) -> None:
        if row["status"] != "missing":
            heard[0] = row["tick"]

    tail = scan_log(log_path, columns, nan_ok=NAN_COLUMNS, on_row=on_row)
    rows = 0 if tail is None else tail.rows
    if rows == 0 and (logged is None or "initial_state" not in logged):
        return _Plan(True, identity, notice=f"{out}: no tick was logged yet: starting the "
                     "replay from tick 0")
    if logged is None:
        raise AgcctlError(f"{run_path}: missing: the log in {out} cannot be resumed without "
                          "its run file")
    if "initial_state" not in logged:
        raise AgcctlError(f"{run_path}: no initial_state and last_sequence; cannot resume "
                          "this log")
    last = tail.last if rows else None
    if last is not None:
        if last["tick"] >= ticks:
            raise AgcctlError(f"{log_path}: line {tail.last_line}: tick {last['tick']} is "
                              f"beyond this replay's {ticks} ticks; cannot resume")
        if local_emulator:
            soc, bes = last[BES_COLUMN], plant.bes
            if not math.isfinite(soc):
                raise AgcctlError(
                    f"{log_path}: line {tail.last_line}: {BES_COLUMN} = {soc}: the log was "
                    "made with a BES on the bus, whose state --local-emulator cannot restore; "
                    "resume without --local-emulator, against that BES")
            if not bes.soc_min_mwh <= soc <= bes.soc_max_mwh:
                raise AgcctlError(
                    f"{log_path}: line {tail.last_line}: {BES_COLUMN} = {soc!r} is outside "
                    f"[{bes.soc_min_mwh:g}, {bes.soc_max_mwh:g}] MWh; cannot resume")
    notice = None
    if tail is not None and tail.torn_line is not None:
        notice = (f"{log_path}: dropping the torn last line {tail.torn_line} "
                  f"({tail.torn_bytes} bytes, a crash mid-write); resuming after tick "
                  + (f"{last['tick']}" if last else "-1 (none logged)"))
    return _Plan(False, logged, tail, heard[0] if rows else -1, notice)


# ---------------------------------------------------------------------- test hooks
def _checkpoint(point: str) -> None:
    """Die or stop here if the environment asks for it (tests of crash recovery)."""
    if os.environ.get(KILL_ENV) == point:
        os.kill(os.getpid(), signal.SIGKILL)
    if os.environ.get(PAUSE_ENV) == point:
        print(f"paused at {point}", file=sys.stderr, flush=True)
        while True:
            time.sleep(3600)


def _tick_hooks(on_tick: Callable[[Replay], None] | None) -> Callable[[Replay], None] | None:
    points = (os.environ.get(KILL_ENV, ""), os.environ.get(PAUSE_ENV, ""))
    ticks = {int(p[5:]) for p in points if p.startswith("tick:") and p[5:].isdigit()}
    if not ticks:
        return on_tick

    def hooked(replay: Replay) -> None:
        if on_tick is not None:
            on_tick(replay)
        if replay.tick in ticks:
            _checkpoint(f"tick:{replay.tick}")
    return hooked


def _remove_temporaries(out: Path) -> None:
    """Temporary files of atomic writes that a killed run left (we own the folder now)."""
    for name in (RUN_FILE, SUMMARY_FILE):
        for tmp in out.glob(f".{name}.*.tmp"):
            tmp.unlink(missing_ok=True)


# ---------------------------------------------------------------------- the session
def run_replay(cfg: Config, controller_name: str, w: np.ndarray, source: str, out: Path, *,
               table: np.ndarray | None = None, fsoc: str = "", interface: str,
               channel: str, dbc: Path, settings: RuntimeConfig | None = None,
               resume: bool = False, local_emulator: bool = False,
               on_tick: Callable[[Replay], None] | None = None,
               on_start: Callable[[Replay, int], None] | None = None,
               on_notice: Callable[[str], None] | None = None,
               link: FrameLink | None = None, clock: Callable[[], float] = time.monotonic,
               sleep: Callable[[float], None] = time.sleep) -> dict:
    """Run (or resume) a replay session to the end of ``w`` or until SIGINT/SIGTERM.

    Args:
        cfg: Configuration (plant, controller, emulator for ``local_emulator``).
        controller_name: A registered law.
        w: Uncorrected ACE per tick (MW).
        source: Where the ACE comes from (recorded in ``run.json``).
        out: Output folder.
        table: The law's f_SoC; None means the config's own rule
            (:func:`agcctl.controllers.build_controller`).
        fsoc: Which f_SoC and gains it runs, in words (``agcctl replay``: the same as
            ``agcctl simulate``); recorded in ``run.json`` (a resume must match it) and
            ``summary.json``.
        interface: python-can interface.
        channel: CAN channel.
        dbc: Message-set DBC file.
        settings: Runtime settings (default ``cfg.runtime``).
        resume: Continue the replay logged in ``out`` after its last complete tick.
        local_emulator: Serve a BES emulator from a thread of this process; a resumed one
            continues from the BES state in the log's last line.
        on_tick: Called after every tick (live status line, tests).
        on_start: Called with the replay and its first tick, just before the loop.
        on_notice: Called with a line about what the session found and did to the folder
            (a dropped torn line, a start over a folder without ticks).
        link: An open frame link to use instead of opening ``interface:channel``.
        clock: Monotonic clock (s).
        sleep: Sleep function (s).

    Returns:
        The session summary (also written to ``summary.json`` when the session ran ticks),
        with None for a number that was not measured (:data:`SUMMARY_NULL_REASONS`);
        ``interrupted`` is true when SIGINT or SIGTERM ended it early, and then ``signal``
        names which (``SIGINT``, ``SIGTERM``).

    Raises:
        AgcctlError: On a bad message set, an output folder owned by another run, a
            mismatched or damaged resume, a bus that cannot be opened, no BES heartbeat,
            or an initial state that is not finite (``run.json`` is then not written).

    """
    settings = settings or cfg.runtime
    messages = BesMessages(dbc)
    plant = Plant.from_config(cfg)
    messages.check_covers(plant.bes)
    controller = build_controller(cfg, controller_name, table)
    identity = run_identity(cfg, controller_name, w, source, dbc, fsoc)
    columns = log_columns(controller)
    lock = FolderLock.acquire(out, create=not resume)
    try:
        plan = _plan(out, identity, columns, resume, len(w), local_emulator, plant, messages)
        _remove_temporaries(out)
        if plan.notice and on_notice is not None:
            on_notice(plan.notice)
        summary = _session(cfg, controller, w, out, plan, columns, messages, plant, settings,
                           interface=interface, channel=channel, local_emulator=local_emulator,
                           on_tick=_tick_hooks(on_tick), on_start=on_start, link=link,
                           clock=clock, sleep=sleep)
        if fsoc:
            summary["fsoc"] = fsoc
        if summary["ticks"]:  # a session with nothing left to run keeps the last summary
            with atomic_path(out / SUMMARY_FILE) as tmp:
                tmp.write_text(json_text(summary, SUMMARY_NULL_REASONS), encoding="utf-8")
                _checkpoint("summary")
        _checkpoint("end")
        return finite_document(summary)[0]
    finally:
        lock.release()


def _session(cfg: Config, controller, w: np.ndarray, out: Path, plan: _Plan,
             columns: tuple[str, ...], messages: BesMessages, plant: Plant,
             settings: RuntimeConfig, *, interface: str,
             channel: str, local_emulator: bool, on_tick, on_start, link: FrameLink | None,
             clock, sleep) -> dict:
    link = link or open_link(interface, channel)
    local = log = events = None
    written: list[str] = []  # files this session created or replaced (a fresh start)
    started = False
    last = plan.tail.last if plan.tail is not None else None
    try:
        if local_emulator:
            emulator = BesEmulator.from_config(cfg, messages)
            if last is not None:
                emulator.restore(last[BES_COLUMN], last["next_pe"],
                                 Freshness(last["session"], last["sequence"]))
            elif not plan.fresh:  # run.json written, no tick logged: the BES it recorded
                emulator.state = Freshness(plan.logged["session"], plan.logged["last_sequence"])
            local = EmulatorThread(emulator, open_link(interface, channel),
                                   cfg.emulator.heartbeat_interval_s)
        if plan.fresh:
            written.append(EVENTS_FILE)
        events = EventLog(out / EVENTS_FILE, truncate=plan.fresh)
        replay = Replay(controller, plant, w, messages, link, settings, None, events,
                        clock=clock, sleep=sleep, on_tick=on_tick,
                        bes_soc=None if local is None else (lambda: local.emulator.soc))
        first = 0 if last is None else last["tick"] + 1
        if first < len(w):
            replay.warm_up()
            beat = replay.connect()
        logged = plan.logged
        if plan.fresh:  # run.json before ticks.csv: a start-up killed anywhere is resumable
            initial = dataclasses.replace(PlantState.from_config(cfg), soc=beat.soc)
            logged = {**logged, "session": beat.session, "last_sequence": beat.last_sequence,
                      "initial_state": dataclasses.asdict(initial)}
            written.append(RUN_FILE)
            write_text_atomic(out / RUN_FILE, finite_json_text(logged, str(out / RUN_FILE)))
            _checkpoint("run-file")
            written.append(LOG_FILE)
            log = TickLog.create(out / LOG_FILE, columns)
            _checkpoint("log-created")
            state = initial
        else:
            log = TickLog.resume(out / LOG_FILE, columns, plan.tail)
            if plan.tail is not None and plan.tail.torn_line is not None:
                events.write(event="log_repaired", file=LOG_FILE, tick=first,
                             dropped_line=plan.tail.torn_line, bytes=plan.tail.torn_bytes,
                             time=time.time())
            state = (PlantState(**logged["initial_state"]) if last is None
                     else state_from_row(last, controller))
        replay.log = log
        started = True
        if on_start is not None:
            on_start(replay, first)
        before = (Freshness(logged["session"], logged["last_sequence"]) if last is None
                  else Freshness(last["session"], last["sequence"]))
        summary = _run(replay, first, state, before, plan.heard)
    except BaseException:
        if not started:  # a fresh replay that never started leaves nothing
            for handle in (log, events):
                if handle is not None:
                    handle.close()
            for name in written:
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
    return summary


def _run(replay: Replay, first: int, state: PlantState, before: Freshness, heard: int) -> dict:
    """Run the loop; SIGINT or SIGTERM end it early (the log keeps every complete tick)."""
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        return {**replay.run(first, state, before, heard=heard), "interrupted": False}
    except KeyboardInterrupt as exc:
        by = signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT
        return {**replay.times.summary(), **replay.counters, "interrupted": True,
                "signal": by.name}
    finally:
        signal.signal(signal.SIGTERM, previous)


def _interrupt(*_) -> None:
    raise Terminated  # a KeyboardInterrupt that says it was SIGTERM (exit code 143)
