"""Helpers of the runtime tests: a fake clock, a BES on the other end of a fake bus, the
offline run a replay must equal, and reading the replay's output."""

from __future__ import annotations

import csv
import dataclasses
import heapq
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from agcctl.config import Config
from agcctl.controllers import build_controller
from agcctl.model.loop import Plant, PlantState
from agcctl.sim.compiled import COLUMNS
from agcctl.sim.simulate import simulate_reference
from runtime.emulator import BesEmulator
from runtime.messages import BesMessages, FrameQuantization


class FakeClock:
    """A monotonic clock that only moves when something sleeps or waits."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        self.t += max(seconds, 0.0)


class LoopbackBes:
    """A frame link whose other end is a :class:`BesEmulator`, on a :class:`FakeClock`.

    Each setpoint is answered ``delay_s`` after it was sent, heartbeats come every
    ``heartbeat_interval_s``. ``alive = False`` silences the BES; ``tamper`` may replace
    the answer by a list of frames (delivered in order, 1 µs apart).
    """

    def __init__(self, emulator: BesEmulator, clock: FakeClock, delay_s: float = 2e-4,
                 heartbeat_interval_s: float = 1.0) -> None:
        self.emulator = emulator
        self.clock = clock
        self.delay_s = delay_s
        self.interval = heartbeat_interval_s
        self.alive = True
        self.tamper: Callable[[int, bytes], list[bytes]] | None = None
        self.before_send: Callable[[], None] | None = None
        self.sent: list[tuple[float, int, bytes]] = []
        self._queue: list[tuple[float, int, int, bytes]] = []
        self._n = 0
        self._next_beat = clock.t
        m = emulator.messages
        self.status_id, self.heartbeat_id = m.status.frame_id, m.heartbeat.frame_id

    def _push(self, at: float, can_id: int, data: bytes) -> None:
        heapq.heappush(self._queue, (at, self._n, can_id, data))
        self._n += 1

    def _beats_until(self, horizon: float) -> None:
        while self._next_beat <= horizon:
            if self.alive:  # its content is the BES's state when it is delivered
                self._push(self._next_beat, self.heartbeat_id, b"")
            self._next_beat += self.interval

    def send(self, can_id: int, data: bytes) -> None:
        if self.before_send is not None:
            self.before_send()
        self.sent.append((self.clock.t, can_id, data))
        if not self.alive:
            return
        reply = self.emulator.on_frame(can_id, data)
        if reply is None:
            return
        frames = [reply] if self.tamper is None else self.tamper(self.emulator.counters[
            "accepted"], reply)
        for i, frame in enumerate(frames):
            self._push(self.clock.t + self.delay_s + 1e-6 * i, self.status_id, frame)

    def recv(self, timeout: float) -> tuple[int, bytes] | None:
        horizon = self.clock.t + max(timeout, 0.0)
        self._beats_until(horizon)
        if self._queue and self._queue[0][0] <= horizon:
            at, _, can_id, data = heapq.heappop(self._queue)
            self.clock.t = max(self.clock.t, at)
            if can_id == self.heartbeat_id and not data:
                data = self.emulator.heartbeat()
            return can_id, data
        self.clock.t = max(horizon, math.nextafter(self.clock.t, math.inf))  # time moves on
        return None

    def close(self) -> None:
        pass


def generous_config(connect_timeout_s: float, extra: str = "") -> str:
    """A 200 MW / 15 min config with generous status and heartbeat timeouts (TOML text).

    A loaded machine or the slow guest must not turn a slow status into a missing one.
    """
    return ("[bes]\npower_mw = 200.0\nduration_min = 15.0\n[runtime]\nstatus_timeout_s = 5.0\n"
            f"heartbeat_timeout_s = 10.0\nconnect_timeout_s = {connect_timeout_s!r}\n{extra}")


def offline_replay(cfg: Config, controller: str, w: np.ndarray, messages: BesMessages,
                   soc0: float | None = None):
    """The simulator run that a lock-step replay of ``w`` must equal to the last bit
    (from the BES's initial SoC, or ``soc0``)."""
    plant = Plant.from_config(cfg)
    state = PlantState.from_config(cfg)
    if soc0 is not None:
        state = dataclasses.replace(state, soc=soc0)
    return simulate_reference(build_controller(cfg, controller), w, plant, state,
                              quantize=FrameQuantization(messages))


def read_log(path: Path) -> list[dict[str, str]]:
    """The rows of a tick log, as text."""
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def series(rows: list[dict[str, str]]) -> np.ndarray:
    """The simulator columns of tick-log rows, shape (8, n), parsed exactly."""
    return np.array([[float(r[c]) for r in rows] for c in COLUMNS])


def ace_signal(n: int, seed: int = 0) -> np.ndarray:
    """A cheap ACE-like signal (no scipy: the CAN tests also run in the slow QEMU guest)."""
    rng = np.random.default_rng(seed)
    slow = np.cumsum(rng.standard_normal(n)) * 3.0
    return slow - np.linspace(0, slow[-1], n) + 60.0 * rng.standard_normal(n) + \
        120.0 * np.sin(np.arange(n) / 40.0)
