"""Benchmark the real-time runtime: round trips, lock-step rate, real-time jitter, memory.

Host (python-can ``virtual`` bus, BES emulator in a second thread: the software's own
cost; the process is pinned to one CPU, where its two threads take turns on the GIL):

* setpoint → status round trip, median and p99 (target p99 ≤ 0.5 ms);
* lock-step replay rate over one day (43,200 ticks; target ≥ 3,000 ticks/s) and the RSS
  over that day (target: flat within ±5 % after the first 10 %);
* real time (1×) for ``--rt-seconds`` (default 600 s = 300 ticks): tick start lateness
  p99 (target ≤ 2 ms) and deadline misses (target 0).

QEMU guest (``.ci/vcan-guest``: real vcan0, the emulator as its own process): the raw
AF_CAN echo round trip of ``runtime/qemu/can_pingpong.py`` (kernel and process switches
only), the setpoint → status round trip, and the lock-step rate (target ≥ 150 ticks/s);
their differences show where a tick's time goes. ``--guest-part`` is that half on its own
(run it on a host with vcan0 to measure there).

The last line is for tracking:

    runtime: host_rtt_p99_ms=… host_lockstep_tps=… guest_rtt_p99_ms=… guest_lockstep_tps=… rt_jitter_p99_ms=…
"""  # noqa: E501

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from agcctl.config import load_config
from runtime.bus import open_link
from runtime.emulator import BesEmulator, EmulatorThread
from runtime.messages import DEFAULT_DBC, BesMessages, Freshness
from runtime.session import run_replay

ROOT = Path(__file__).resolve().parents[1]
DAY_TICKS = 43_200
GUEST_TAG = "guest-result: "


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def percentiles(values_s) -> tuple[float, float]:
    v = np.asarray(values_s) * 1e3
    return float(np.median(v)), float(np.percentile(v, 99))


def bes_state(link, messages: BesMessages, timeout_s: float = 300.0) -> Freshness:
    """The session and last sequence of the BES's next heartbeat (where setpoints go on)."""
    end = time.monotonic() + timeout_s
    while (left := end - time.monotonic()) > 0:
        got = link.recv(left)
        if got is not None and got[0] == messages.heartbeat.frame_id:
            beat = messages.decode_heartbeat(got[1])
            return Freshness(beat.session, beat.last_sequence)
    raise RuntimeError(f"no BES heartbeat within {timeout_s:g} s")


def round_trips(link, messages: BesMessages, n: int, warmup: int = 50) -> list[float]:
    """Time ``n`` setpoint → status round trips as the replay does them (encode, send, wait,
    decode), numbered on from the BES's heartbeat."""
    rtts = []
    status_id = messages.status.frame_id
    last = bes_state(link, messages)
    for k in range(n + warmup):
        fresh = messages.advance(last, k + 1)
        frame = messages.encode_setpoint(1.0 + (k % 7), 1, fresh)
        t0 = time.perf_counter()
        link.send(messages.setpoint.frame_id, frame)
        while True:
            got = link.recv(5.0)
            if got is None:
                raise RuntimeError(f"no status for round trip {k}")
            if got[0] == status_id:
                status = messages.decode_status(got[1])
                break
        t1 = time.perf_counter()
        assert status.sequence == fresh.sequence % messages.status_sequence_modulus
        if k >= warmup:
            rtts.append(t1 - t0)
    return rtts


def load_ace(ticks: int) -> np.ndarray:
    from agcctl.data.ace import load_ace as load

    w = load(None, "test").values
    assert w.size >= ticks, f"the test split has {w.size} ticks, fewer than {ticks}"
    return w[:ticks]


def replay(cfg, w, folder: Path, channel: str, interface: str = "virtual", *,
           lockstep: bool, local: bool, on_tick=None) -> dict:
    settings = dataclasses.replace(cfg.runtime, lockstep=lockstep, speed=1.0)
    return run_replay(cfg, "lookup", w, "bench", folder, interface=interface,
                      channel=channel, dbc=DEFAULT_DBC, settings=settings,
                      local_emulator=local, on_tick=on_tick)


def host_part(args, cfg, messages: BesMessages, folder: Path) -> dict:
    cpus = os.sched_getaffinity(0)
    if not args.no_pin:
        os.sched_setaffinity(0, {max(cpus)})
    out = {"pinned": not args.no_pin}
    try:
        link = open_link("virtual", "bench-rtt",
                         [messages.status.frame_id, messages.heartbeat.frame_id])
        emulator = EmulatorThread(BesEmulator.from_config(cfg, messages),
                                  open_link("virtual", "bench-rtt",
                                            [messages.setpoint.frame_id]),
                                  cfg.emulator.heartbeat_interval_s)
        try:
            rtts = round_trips(link, messages, args.rtt_n)
        finally:
            emulator.stop()
            link.close()
        out["rtt_median_ms"], out["rtt_p99_ms"] = percentiles(rtts)
        print(f"host round trip ({args.rtt_n} setpoint → status, virtual bus, emulator "
              f"thread): median {out['rtt_median_ms']:.3f} ms, p99 {out['rtt_p99_ms']:.3f} ms")

        w = load_ace(args.day_ticks)
        samples = []

        def sample(r) -> None:
            if r.tick % 1000 == 0:
                samples.append((r.tick, rss_mb()))

        s = replay(cfg, w, folder / "day", "bench-day", lockstep=True, local=True,
                   on_tick=sample)
        warm = [m for t, m in samples if t >= args.day_ticks // 10]
        out["lockstep_tps"] = s["ticks_per_s"]
        out["rss_start_mb"], out["rss_end_mb"] = warm[0], warm[-1]
        out["rss_change_pct"] = 100 * (max(warm, key=lambda m: abs(m - warm[0])) - warm[0]) \
            / warm[0]
        print(f"host lock-step replay: {s['ticks']:,} ticks ({s['ticks'] / DAY_TICKS:g} day of "
              f"2-s ticks) in "
              f"{s['elapsed_s']:.1f} s = {s['ticks_per_s']:,.0f} ticks/s; status round trip "
              f"median {s['rtt_median_ms']:.3f} ms, p99 {s['rtt_p99_ms']:.3f} ms")
        print(f"host memory over the day: RSS {warm[0]:.1f} MB at tick "
              f"{args.day_ticks // 10:,}, {warm[-1]:.1f} MB at the end; largest change "
              f"{out['rss_change_pct']:+.2f} % (target within ±5 %)")
    finally:
        os.sched_setaffinity(0, cpus)
    if args.rt_seconds > 0:
        n = max(int(args.rt_seconds / cfg.simulation.dt_s), 2)
        s = replay(cfg, load_ace(n), folder / "rt", "bench-rt", lockstep=False, local=True)
        out.update(rt_ticks=s["ticks"], rt_jitter_median_ms=s["late_median_ms"],
                   rt_jitter_p99_ms=s["late_p99_ms"], rt_jitter_max_ms=s["late_max_ms"],
                   rt_misses=s["deadline_misses"])
        print(f"host real time 1x: {s['ticks']} ticks over {s['elapsed_s']:.0f} s; tick start "
              f"lateness median {s['late_median_ms']:.3f} ms, p99 {s['late_p99_ms']:.3f} ms, "
              f"max {s['late_max_ms']:.3f} ms; deadline misses {s['deadline_misses']}")
    return out


def guest_emulator_command(config: Path) -> list[str]:
    """The guest's emulator process: the runtime's own entry (as ``agcctl emulator``)."""
    return [sys.executable, "-m", "runtime", "emulator", "--config", str(config)]


def guest_part(args, messages: BesMessages, folder: Path) -> dict:
    """Real vcan0, the emulator as a separate process (run inside the guest)."""
    out = {}
    raw = subprocess.run([sys.executable, str(ROOT / "runtime/qemu/can_pingpong.py"), "-n",
                          "1000", "--raw"], capture_output=True, text=True, timeout=600)
    match = re.search(r"= (\d+) rt/s.*p50 ([\d.]+) ms, p99 ([\d.]+) ms", raw.stdout)
    if match:
        out.update(raw_rt_per_s=float(match[1]), raw_rtt_median_ms=float(match[2]),
                   raw_rtt_p99_ms=float(match[3]))
    print("raw AF_CAN echo:", raw.stdout.strip() or raw.stderr.strip(), flush=True)
    config = folder / "bench.toml"
    config.write_text("[bes]\npower_mw = 200.0\nduration_min = 15.0\n"
                      "[runtime]\nstatus_timeout_s = 5.0\nheartbeat_timeout_s = 10.0\n")
    t0 = time.monotonic()
    emulator = subprocess.Popen(guest_emulator_command(config), cwd=ROOT,
                                stdout=subprocess.PIPE, text=True)
    try:
        assert "ready" in emulator.stdout.readline(), "the emulator did not start"
        out["emulator_start_s"] = time.monotonic() - t0
        link = open_link("socketcan", "vcan0",
                         [messages.status.frame_id, messages.heartbeat.frame_id])
        try:
            rtts = round_trips(link, messages, args.guest_rtt_n)
        finally:
            link.close()
        out["rtt_median_ms"], out["rtt_p99_ms"] = percentiles(rtts)
        print(f"guest round trip ({args.guest_rtt_n} setpoint → status, emulator process): "
              f"median {out['rtt_median_ms']:.3f} ms, p99 {out['rtt_p99_ms']:.3f} ms",
              flush=True)
        w = np.load(args.ace)[:args.guest_ticks]
        s = replay(load_config(config), w, folder / "guest", "vcan0", "socketcan",
                   lockstep=True, local=False)
        out.update(lockstep_tps=s["ticks_per_s"], lockstep_rtt_median_ms=s["rtt_median_ms"],
                   tick_ms=1e3 / s["ticks_per_s"])
        print(f"guest lock-step replay: {s['ticks']:,} ticks in {s['elapsed_s']:.1f} s = "
              f"{s['ticks_per_s']:.0f} ticks/s ({out['tick_ms']:.2f} ms a tick, of which the "
              f"status round trip median {s['rtt_median_ms']:.2f} ms)", flush=True)
    finally:
        emulator.terminate()
        emulator.communicate(timeout=60)
    return out


def run_guest(args, folder: Path) -> dict | None:
    ace = folder / "guest-ace.npy"
    np.save(ace, load_ace(args.guest_ticks))
    cmd = [str(ROOT / ".ci/vcan-guest"), "--timeout", "1200", "--", sys.executable,
           str(Path(__file__).resolve()), "--guest-part", "--ace", str(ace),
           "--guest-ticks", str(args.guest_ticks), "--guest-rtt-n", str(args.guest_rtt_n)]
    print(f"guest: {' '.join(cmd[:4])} -- … (boots QEMU; a few minutes)", flush=True)
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=1500)
    result = None
    for line in proc.stdout.splitlines():
        if line.startswith(GUEST_TAG):
            result = json.loads(line[len(GUEST_TAG):])
        else:
            print("  " + line)
    if result is None:
        print(f"guest part failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}")
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="shorter runs: 2,000 round trips, a quarter day, 60 s real time")
    parser.add_argument("--rt-seconds", type=float, default=None,
                        help="length of the real-time run (default 600; --quick 60; 0: skip)")
    parser.add_argument("--rtt-n", type=int, default=None, help="host round trips (5,000)")
    parser.add_argument("--day-ticks", type=int, default=None,
                        help="ticks of the lock-step and memory run (43,200 = 1 day)")
    parser.add_argument("--guest-ticks", type=int, default=3000)
    parser.add_argument("--guest-rtt-n", type=int, default=2000)
    parser.add_argument("--no-guest", action="store_true", help="skip the QEMU guest part")
    parser.add_argument("--no-pin", action="store_true",
                        help="do not pin the host part to one CPU")
    parser.add_argument("--fifo", type=int, default=0, metavar="PRIO",
                        help="run under SCHED_FIFO with this priority (root; as 'chrt -f')")
    parser.add_argument("--guest-part", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--ace", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    args.rt_seconds = args.rt_seconds if args.rt_seconds is not None else (
        60.0 if args.quick else 600.0)
    args.rtt_n = args.rtt_n or (2000 if args.quick else 5000)
    args.day_ticks = args.day_ticks or (DAY_TICKS // 4 if args.quick else DAY_TICKS)
    if args.fifo:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.fifo))

    cfg = load_config("size-200mw-15min")
    messages = BesMessages()
    with tempfile.TemporaryDirectory(prefix="bench-runtime-") as tmp:
        folder = Path(tmp)
        if args.guest_part:
            print(GUEST_TAG + json.dumps(guest_part(args, messages, folder)), flush=True)
            return
        print(f"load {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} on {os.cpu_count()} "
              f"CPUs; scheduling {'SCHED_FIFO ' + str(args.fifo) if args.fifo else 'normal'}")
        host = host_part(args, cfg, messages, folder)
        guest = None if args.no_guest else run_guest(args, folder)
    if guest:
        print(f"guest breakdown: raw echo round trip {guest.get('raw_rtt_median_ms', 'n/a')} ms"
              f" (kernel + 2 process switches), with the emulator's decode/bes_step/encode "
              f"{guest['rtt_median_ms']:.2f} ms, whole lock-step tick {guest['tick_ms']:.2f} ms "
              f"(+ controller, plant, codec and log in the runtime)")
    print(f"load at the end {os.getloadavg()[0]:.2f}")

    def fmt(value):
        return "nan" if value is None else f"{value:.3f}" if value < 100 else f"{value:.0f}"

    g = guest or {}
    print(f"runtime: host_rtt_p99_ms={fmt(host['rtt_p99_ms'])} "
          f"host_lockstep_tps={fmt(host['lockstep_tps'])} "
          f"guest_rtt_p99_ms={fmt(g.get('rtt_p99_ms'))} "
          f"guest_lockstep_tps={fmt(g.get('lockstep_tps'))} "
          f"rt_jitter_p99_ms={fmt(host.get('rt_jitter_p99_ms'))}")


if __name__ == "__main__":
    main()
