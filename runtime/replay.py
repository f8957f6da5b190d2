"""The real-time replay loop: ACE at 2-s ticks, a controller, RegD to the BES over CAN.

Per tick k (the order of docs/model.md, 'Tick order', as in
:func:`agcctl.sim.simulate.simulate_reference`):

1. wait until the tick is due (paced modes) while handling heartbeats;
2. observe P_ace[k] = w[k] + Pg[k] + Pe[k], I[k] and S[k] (Pe and S from the last status);
3. the controller gives RegA[k], RegD[k]; RegD goes out in a setpoint frame (sequence
   (base + k) mod 256, the base continuing the BES's last sequence);
4. wait for the status answering the setpoint: it gives Pe[k+1] and S[k+1];
5. the generators and the integrator advance in this process (:func:`agcctl.model.loop.settle`,
   the second half of the simulator's tick without its BES, called through its compiled
   entry point, see :mod:`runtime.fastcall`) and the tick is logged and flushed.

Without a status by the deadline, with a status that reports a fault, or with no
heartbeat for ``runtime.heartbeat_timeout_s``, the BES counts as lost: RegD is taken as 0
for that tick (Pe[k+1] = 0, S[k+1] = S[k]), a fault event is logged, and the following
setpoints go out in standby until a valid status (with a fresh heartbeat) arrives.

A status whose SoC moved further than the BES can move in the ticks since the last status
(C_d · Δ / η_d per tick, plus one SoC quantization step) is a ``SoC jump`` fault: a BES
that was restarted or re-initialised behind the runtime's back. It is logged and counted
every time, the tick is logged with status ``jump`` (the runtime follows the reported
SoC), and the BES is treated as lost until the next status without a jump.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable

import numpy as np

from agcctl.config import RuntimeConfig
from agcctl.controllers import Observation
from agcctl.controllers.base import AgcController
from agcctl.errors import AgcctlError
from agcctl.model.agc import measure
from agcctl.model.loop import PLANT_STATE, Plant, PlantState, check_rega_path, settle
from agcctl.model.plant import bes_step
from agcctl.sim.compiled import COLUMNS
from runtime.bus import UNHANDLED_COUNTERS, FrameLink, unhandled_counter
from runtime.fastcall import entry_point
from runtime.messages import (
    MODE_REGULATE,
    MODE_STANDBY,
    BesMessages,
    FrameError,
    FrameQuantization,
    Freshness,
    Heartbeat,
    Status,
)
from runtime.ticklog import EventLog, TickLog
from runtime.timing import TickTimes, wait_until

__all__ = ["BES_COLUMN", "MODE_NAMES", "NAN_COLUMNS", "REJECT_REASONS", "Replay", "STATE_COLUMNS",
           "log_columns", "state_from_row"]

STATE_COLUMNS = tuple(f"next_{name}" for name in PLANT_STATE)
"""Log columns holding the plant's state after the tick (what a resume starts from):
``next_pg, next_setpoint, next_pe, next_soc, next_integral, next_ace_seen``."""

BES_COLUMN = "bes_soc"
"""Log column of the BES's own (unrounded) SoC after the tick, as the local emulator holds
it (what a resumed ``--local-emulator`` continues from); ``nan`` for a BES on the bus."""

NAN_COLUMNS = frozenset({"late_ms", "rtt_ms", BES_COLUMN})
"""Float log columns that may hold ``nan`` (every other float column is finite)."""

MODE_NAMES = {MODE_REGULATE: "regulate", MODE_STANDBY: "standby"}

REJECT_REASONS = ("length", "checksum", "range", "stale")

PENDING_MAX = 64
"""Setpoints without a status whose late status is still taken (the newest ones)."""


def log_columns(controller: AgcController) -> tuple[str, ...]:
    """The tick log's columns for this controller.

    ``tick, wall_time``, the simulator's series (:data:`agcctl.sim.compiled.COLUMNS`),
    ``regd_law`` (the law's RegD before quantization and fault handling), ``mode``,
    ``session`` and ``sequence`` (the setpoint's freshness), ``status`` (``ok``,
    ``missing``, ``fault`` or ``jump``), ``late_ms``, ``rtt_ms``, the
    loop state after the tick (:data:`STATE_COLUMNS`), the BES's own SoC
    (:data:`BES_COLUMN`) and the controller's state after the tick (``ctl_<name>``).

    Args:
        controller: The controller.

    Returns:
        The column names.

    """
    return ("tick", "wall_time", *COLUMNS, "regd_law", "mode", "session", "sequence", "status",
            "late_ms", "rtt_ms",
            *STATE_COLUMNS, BES_COLUMN, *(f"ctl_{name}" for name in controller.state()))


def state_from_row(row: dict, controller: AgcController) -> PlantState:
    """Restore the loop after a logged tick: reset the controller and return the plant state.

    Args:
        row: A complete row of the tick log.
        controller: The controller to reset to the row's state.

    Returns:
        The loop state at the start of the next tick.

    """
    controller.reset({name: row[f"ctl_{name}"] for name in controller.state()})
    return PlantState(*(row[c] for c in STATE_COLUMNS))


class Replay:
    """The soft-real-time loop over a frame link to a BES.

    Args:
        controller: The controller (at the state the first tick starts from).
        plant: Plant parameters (the generators run here; ``plant.bes`` bounds the
            plausible status values).
        w: Uncorrected ACE per tick (MW).
        messages: The message set.
        link: The bus.
        settings: Speed, lock-step and timeouts.
        log: The tick log (may be set later, before :meth:`run`).
        events: The event log.
        clock: Monotonic clock (s).
        sleep: Sleep function (s).
        wall: Wall clock for the log (s since the epoch).
        on_tick: Called after every tick with the replay (for a live status line).
        bes_soc: The BES's own SoC, read when a tick is logged (the local emulator's;
            None for a BES on the bus: logged as ``nan``).

    """

    def __init__(self, controller: AgcController, plant: Plant, w: np.ndarray,
                 messages: BesMessages, link: FrameLink, settings: RuntimeConfig,
                 log: TickLog | None, events: EventLog, *,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep,
                 wall: Callable[[], float] = time.time,
                 on_tick: Callable[[Replay], None] | None = None,
                 bes_soc: Callable[[], float] | None = None) -> None:
        self.controller = controller
        self.plant = plant
        self.w = np.ascontiguousarray(w, dtype=np.float64).tolist()
        self.messages = messages
        self.link = link
        self.settings = settings
        self.log = log
        self.events = events
        self.clock, self.sleep, self.wall = clock, sleep, wall
        self.on_tick = on_tick
        self.bes_soc = bes_soc
        self.quantize = FrameQuantization(messages)
        self.counters = {"statuses": 0, "missing": 0, "late_statuses": 0, "faults": 0,
                         "soc_jumps": 0, "soc_unexplained": 0, "resyncs": 0, "recoveries": 0,
                         "standby_ticks": 0, "heartbeats": 0,
                         **dict.fromkeys(UNHANDLED_COUNTERS, 0), "send_errors": 0,
                         **{f"rejected_{r}": 0 for r in REJECT_REASONS}}
        self.bes_ok = True
        self.heartbeat: Heartbeat | None = None
        self.last_heartbeat = -math.inf
        self.tick = -1
        self.soc = math.nan
        self.regd = 0.0
        self.times = TickTimes(0)
        q = self.quantize
        bes = plant.bes
        self._pe_limit = q.pe(bes.power_mw)
        self._soc_range = (q.soc(bes.soc_min_mwh), q.soc(bes.soc_max_mwh))
        # the most SoC a tick can move (full power, the worse efficiency), and the slack of
        # two roundings of the reported SoC (half a step each) plus float rounding
        self.soc_step_mwh = bes.power_mw * bes.tick_h * max(bes.inv_eta_d, bes.eta_c)
        self.soc_slack_mwh = messages.status.signal("SoC").scale + 1e-9 * bes.energy_mwh
        self._ids = (messages.setpoint.frame_id, messages.status.frame_id,
                     messages.heartbeat.frame_id)
        check_rega_path(controller, plant)
        self._settle = entry_point(settle, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, plant)
        self._bes_step = entry_point(bes_step, bes.soc_min_mwh, 0.0, 0.0, bes)
        self._anchor: Freshness | None = None  # the setpoints are numbered on from it
        self._anchor_tick = -1
        self._acked = self._sent = 0  # setpoints after the anchor: answered, sent
        self._resync: Freshness | None = None
        self._pending: dict[tuple[int, int], tuple[int, float, float]] = {}
        self._late: list = []
        self._measure = entry_point(measure, 0.0, 0.0, plant.agc)

    def warm_up(self) -> None:
        """Load the controller's compiled functions now, not in the first tick.

        The controller is stepped once and reset to the state it had.
        """
        saved = self.controller.state()
        self.controller.step(Observation(0.0, 0.0, self.plant.bes.energy_mwh / 2, 0.0, 0.0))
        self.controller.reset(saved)

    # ----------------------------------------------------------------- receiving
    def _reject(self, reason: str, frame: str) -> None:
        """Count a rejected frame; log it (rate-limited) with its arrival and its tick."""
        self.counters[f"rejected_{reason}"] += 1
        self.events.write_folded(self.clock(), event="rejected", reason=reason, frame=frame,
                                 tick=self.tick, time=self.wall())

    def _receive(self, timeout: float, expect: tuple[int, int] | None) -> Status | None:
        """Receive one frame within ``timeout``: the status answering ``expect`` or None.

        Heartbeats are recorded and checked against the setpoints sent
        (:meth:`_check_heartbeat`); a valid status that answers a setpoint whose status
        was missing is kept as late (:meth:`_take_late`); any other status is stale.
        """
        frame = self.link.recv(timeout)
        if frame is None:
            return None
        can_id, data = frame
        if can_id == self._ids[1]:
            try:
                status = self.messages.decode_status(data)
            except FrameError as exc:
                self._reject(exc.reason, "status")
                return None
            lo, hi = self._soc_range
            if abs(status.pe) > self._pe_limit or not lo <= status.soc <= hi:
                self._reject("range", "status")
                return None
            key = (status.sequence, status.mode)
            if expect is not None and key == expect:
                return status
            pending = self._pending.pop(key, None)
            if pending is None:
                self._reject("stale", "status")
            else:
                self._late.append((pending, status, self.clock(), self.tick, self.wall()))
            return None
        if can_id == self._ids[2]:
            try:
                beat = self.messages.decode_heartbeat(data)
            except FrameError as exc:
                self._reject(exc.reason, "heartbeat")
                return None
            self.heartbeat = beat
            self.last_heartbeat = self.clock()
            self.counters["heartbeats"] += 1
            self._check_heartbeat(beat)
            return None
        self.counters[unhandled_counter(can_id, self._ids[:1])] += 1
        return None

    def _check_heartbeat(self, beat: Heartbeat) -> None:
        """A BES state other than one the setpoints sent explain: number on from it.

        The BES's Session and LastSequence must lie between the last setpoint a status
        answered and the last one sent. Anything else (a BES restarted in a new session,
        a setpoint the BES applied that this runtime did not send, a replayed heartbeat)
        is a ``freshness mismatch`` fault, and the next setpoint follows the heartbeat.
        """
        if self._anchor is None:
            return
        state = Freshness(beat.session, beat.last_sequence)
        at = self.messages.distance(self._anchor, state)
        if self._acked <= at <= self._sent or state == self._resync:  # (already noticed)
            return
        self.counters["resyncs"] += 1
        self.bes_ok = False
        self.counters["faults"] += 1
        frm, to = (self.messages.advance(self._anchor, n) for n in (self._acked, self._sent))
        self.events.write_folded(  # a flood of forged heartbeats cannot fill the disk
            self.clock(), event="fault", reason="freshness mismatch", tick=self.tick,
            heartbeat={"session": state.session, "last_sequence": state.sequence},
            expected_from={"session": frm.session, "last_sequence": frm.sequence},
            expected_to={"session": to.session, "last_sequence": to.sequence},
            time=self.wall())
        self._resync = state

    def _service(self, timeout: float) -> None:
        self._receive(timeout, None)

    def _await_status(self, deadline: float, expect: tuple[int, int]) -> Status | None:
        while True:
            remaining = deadline - self.clock()
            if remaining <= 0:
                return None
            status = self._receive(remaining, expect)
            if status is not None:
                return status

    def connect(self) -> Heartbeat:
        """Wait for the first BES heartbeat (``runtime.connect_timeout_s``).

        Returns:
            The heartbeat (its SoC is S[0] of a fresh replay).

        Raises:
            AgcctlError: If none comes in time.

        """
        deadline = self.clock() + self.settings.connect_timeout_s
        while self.heartbeat is None:
            remaining = deadline - self.clock()
            if remaining <= 0:
                raise AgcctlError(
                    f"no BES heartbeat within {self.settings.connect_timeout_s:g} s: start the "
                    "emulator (agcctl emulator) on the same interface and channel")
            self._service(remaining)
        return self.heartbeat

    # ----------------------------------------------------------------- health
    def _fault(self, reason: str) -> None:
        if self.bes_ok:
            self.bes_ok = False
            self.counters["faults"] += 1
            self.events.write(event="fault", reason=reason, tick=self.tick, time=self.wall())

    def _jump(self, before: float, after: float, limit: float) -> None:
        """A reported SoC the BES cannot have reached: always a logged, counted fault."""
        self.bes_ok = False
        self.counters["faults"] += 1
        self.counters["soc_jumps"] += 1
        self.events.write(event="fault", reason="SoC jump", tick=self.tick, soc_from=before,
                          soc_to=after, limit_mwh=limit, time=self.wall())

    def _recover(self) -> None:
        self.bes_ok = True
        self.counters["recoveries"] += 1
        self.events.write(event="recovered", tick=self.tick, time=self.wall())

    def _explain(self, soc: float, status: Status, tick: int) -> None:
        """Log a status whose SoC the power it reports does not explain (with the amount).

        From the SoC before the tick, the BES's own step (:func:`agcctl.model.plant.bes_step`)
        at the reported power gives the SoC the BES must report, within two roundings.
        """
        explained = self._bes_step(soc, status.pe, status.pe, self.plant.bes)[1]
        amount = status.soc - explained
        if abs(amount) > self.soc_slack_mwh:
            self.counters["faults"] += 1
            self.counters["soc_unexplained"] += 1
            self.events.write(event="fault", reason="SoC unexplained", tick=tick,
                              soc_from=soc, soc_to=status.soc, pe=status.pe,
                              explained_soc=explained, amount_mwh=amount, time=self.wall())

    def _take_late(self, pe: float, soc: float, heard: int) -> tuple[float, float, int]:
        """Amend the ticks whose status came after their deadline; adopt the newest.

        Each late status is logged (``late_status``: the tick it answers, what the BES
        executed, when it came and in which tick); the newest one not older than the last
        status heard gives the BES's Pe and SoC from now on.
        """
        for (tick, sent, soc_before), status, arrived, in_tick, at in self._late:
            self.counters["late_statuses"] += 1
            self.events.write(event="late_status", tick=tick, pe=status.pe, soc=status.soc,
                              mode=MODE_NAMES.get(status.mode, status.mode),
                              fault=status.fault, rtt_ms=(arrived - sent) * 1e3,
                              arrived_in_tick=in_tick, time=at)
            if tick > heard and not status.fault:
                self._explain(soc_before, status, tick)
                pe, soc, heard = status.pe, status.soc, tick
        self._late.clear()
        return pe, soc, heard

    # ----------------------------------------------------------------- the loop
    def run(self, first_tick: int, state: PlantState, last: Freshness,
            stop_after: int | None = None, heard: int | None = None) -> dict[str, float]:
        """Run ticks ``first_tick`` … end of the ACE series (or ``stop_after`` ticks).

        Args:
            first_tick: Index of the first tick to run.
            state: Loop state at the start of that tick (Pe and S as last reported).
            last: Session and sequence of the setpoint before ``first_tick``'s (the BES's
                state at a fresh start); tick k sends the one ``k − first_tick + 1`` after.
            stop_after: Run at most this many ticks.
            heard: The last tick whose status reported ``state.soc`` (−1: the heartbeat
                before tick 0; default ``first_tick − 1``); bounds the first SoC jump check.

        Returns:
            Timing statistics of this session and the counters.

        """
        cfg = self.settings
        last_tick = len(self.w) if stop_after is None else min(len(self.w),
                                                               first_tick + stop_after)
        self.times = times = TickTimes(max(last_tick - first_tick, 0))
        paced = not cfg.lockstep
        period = self.plant.dt_s / cfg.speed
        plant, settle_tick = self.plant, self._settle
        controller, messages, link = self.controller, self.messages, self.link
        clock, wall, w, quantize = self.clock, self.wall, self.w, self.quantize.regd
        setpoint_id = self._ids[0]
        status_modulus = messages.status_sequence_modulus
        step, slack = self.soc_step_mwh, self.soc_slack_mwh
        heard = first_tick - 1 if heard is None else heard
        bes_soc = self.bes_soc
        pg, setpoint, pe, soc, integral, seen = (state.pg, state.setpoint, state.pe,
                                                 state.soc, state.integral, state.ace_seen)
        measure_ace = self._measure
        # the setpoint of first_tick may have gone out already (a crash before its line)
        self._anchor, self._anchor_tick, self._acked, self._sent = last, first_tick - 1, 0, 1
        self.tick = first_tick - 1  # a frame is logged in the tick it came in (or after)
        if self.heartbeat is not None:
            self._check_heartbeat(self.heartbeat)
        t0 = clock()
        started = t0
        for j in range(last_tick - first_tick):
            k = first_tick + j
            due = t0 + j * period
            if paced:
                wait_until(due, clock, self.sleep, self._service)
            self.tick = k
            if self._resync is not None:  # number on from the BES's state
                self._anchor, self._anchor_tick = self._resync, k - 1
                self._acked = self._sent = 0
                self._resync = None
            if self._late:
                pe, soc, heard = self._take_late(pe, soc, heard)
            start = clock()
            if self.bes_ok and start - self.last_heartbeat > cfg.heartbeat_timeout_s:
                self._fault("heartbeat lost")
            p_ace = w[k] + pg + pe
            seen = measure_ace(p_ace, seen, plant.agc)
            rega, regd_law = controller.step(Observation(seen, integral, soc, pg, pe))
            mode = MODE_REGULATE if self.bes_ok else MODE_STANDBY
            regd = quantize(regd_law) if mode == MODE_REGULATE else 0.0
            steps = k - self._anchor_tick
            fresh = messages.advance(self._anchor, steps)
            self._sent = steps
            sent = clock()
            try:
                link.send(setpoint_id, messages.encode_setpoint(regd, mode, fresh))
            except OSError:
                self.counters["send_errors"] += 1
            expect = (fresh.sequence % status_modulus, mode)
            status = self._await_status(
                min(sent + cfg.status_timeout_s, due + period / 2) if paced
                else sent + cfg.status_timeout_s, expect)
            got = clock()
            if status is None:
                outcome, regd, pe_next, soc_next = "missing", 0.0, 0.0, soc
                self.counters["missing"] += 1
                self._pending[expect] = (k, sent, soc)
                if len(self._pending) > PENDING_MAX:
                    del self._pending[next(iter(self._pending))]
                self._fault("no status")
            else:
                self._acked = max(self._acked, steps)
                limit = (k - heard) * step + slack  # the most S can have moved since
                jumped = abs(status.soc - soc) > limit
                heard = k
                pe_next, soc_next = status.pe, status.soc
                if status.fault:
                    outcome, regd = "fault", 0.0
                    self._fault("BES reports fault")
                else:
                    outcome = "jump" if jumped else "ok"
                    self.counters["statuses"] += 1
                if jumped:
                    self._jump(soc, soc_next, limit)
                else:
                    if not status.fault:
                        self._explain(soc, status, k)
                    if (outcome == "ok" and not self.bes_ok
                            and got - self.last_heartbeat <= cfg.heartbeat_timeout_s):
                        self._recover()
            self.counters["standby_ticks"] += mode == MODE_STANDBY
            pg_next, setpoint, integral_next = settle_tick(pg, setpoint, integral, seen, rega,
                                                           regd, pe_next, plant)
            late = start - due if paced else math.nan
            rtt = got - sent if status is not None else math.nan
            self.log.write((k, wall(), w[k], p_ace, rega, regd, pg, pe, soc, integral, regd_law,
                            MODE_NAMES[mode], fresh.session, fresh.sequence, outcome,
                            late * 1e3, rtt * 1e3, pg_next, setpoint,
                            pe_next, soc_next, integral_next, seen,
                            math.nan if bes_soc is None else bes_soc(),
                            *controller.state().values()))
            pg, pe, soc, integral = pg_next, pe_next, soc_next, integral_next
            self.soc, self.regd = soc, regd
            if self.on_tick is not None:
                self.on_tick(self)
            times.record(late, rtt, paced and clock() > due + period)
        elapsed = clock() - started
        return {**times.summary(), "elapsed_s": elapsed,
                "ticks_per_s": times.count / elapsed if elapsed > 0 else math.nan,
                "period_s": math.nan if not paced else period, **self.counters}

if __name__ == "__main__":
    print("python -m runtime.replay: error: moved; run python -m runtime replay, or agcctl "
          "replay (same options)", file=sys.stderr)
    sys.exit(2)
