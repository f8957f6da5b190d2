"""``agcctl replay|emulator|vcan`` on this host: python-can's virtual bus, emulator in a thread."""

import json
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from runtime_support import ace_signal, offline_replay, read_log, series

from agcctl.cli import main
from agcctl.config import Config
from agcctl.errors import AgcctlError
from runtime.bus import open_link
from runtime.commands import main as runtime_main
from runtime.commands import rate_text
from runtime.emulator import BesEmulator, EmulatorThread
from runtime.messages import BesMessages, Freshness
from runtime.ticklog import TickLog, parse_row, scan_log
from runtime.vcan import is_can_interface, kernel_has_vcan

M = BesMessages()
VIRTUAL = ["--interface", "virtual", "--local-emulator", "--no-progress"]


@pytest.fixture
def ace(tmp_path):
    path = tmp_path / "ace.npy"
    np.save(path, ace_signal(1200, seed=7))
    return path


def test_lockstep_replay_over_the_virtual_bus_equals_the_simulation(tmp_path, ace, capsys):
    out = tmp_path / "run"
    assert main(["replay", "--lockstep", "--controller", "pjm", "--data", str(ace),
                 "--channel", "cli-lockstep", "--out", str(out), *VIRTUAL]) == 0
    text = capsys.readouterr().out
    assert "ticks 1,200 in" in text and "rejected frames length 0, checksum 0" in text
    rows = read_log(out / "ticks.csv")
    expected = offline_replay(Config(), "pjm", np.load(ace), M)
    assert np.array_equal(series(rows), expected.data)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ticks"] == 1200 and summary["faults"] == 0
    assert summary["emulator"]["accepted"] == 1200
    assert summary["late_p99_ms"] is None  # lock-step: nothing is due
    assert json.loads((out / "run.json").read_text())["controller"] == "pjm"


def test_paced_replay_reports_jitter(tmp_path, ace, capsys):
    out = tmp_path / "paced"
    assert main(["replay", "--speed", "100", "--ticks", "40", "--data", str(ace),
                 "--channel", "cli-paced", "--out", str(out), *VIRTUAL]) == 0
    text = capsys.readouterr().out
    assert "tick start lateness: median" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ticks"] == 40 and summary["mode"] == "100x"
    assert f"({rate_text(summary['ticks_per_s'])} ticks/s)" in text
    assert 0.015 < summary["elapsed_s"] / 40 < 0.05  # a tick every 20 ms
    assert summary["late_median_ms"] >= 0.0


def test_resume_continues_after_the_last_complete_tick(tmp_path, ace, capsys):
    out = tmp_path / "resumed"
    args = ["replay", "--lockstep", "--data", str(ace), "--channel", "cli-resume",
            "--out", str(out), *VIRTUAL]
    assert main(args) == 0
    assert main([*args, "--resume", "--ticks", "300"]) == 2  # not the same replay
    assert "the logged replay has ticks = 1200, this one 300" in capsys.readouterr().err
    rows = read_log(out / "ticks.csv")
    lines = (out / "ticks.csv").read_text().splitlines(keepends=True)
    (out / "ticks.csv").write_text("".join(lines[:501]) + lines[501][:20])  # killed mid-line
    assert main([*args, "--resume"]) == 0
    text = capsys.readouterr().out
    assert "ticks 500–1199" in text and "dropping the torn last line 502 (20 bytes" in text
    resumed = read_log(out / "ticks.csv")
    assert [int(r["tick"]) for r in resumed] == list(range(1200))
    # everything logged before the crash is kept as it was, and the local emulator went on
    # from the BES state of the last line: the resumed ticks are the uninterrupted ones
    assert resumed[:500] == rows[:500]
    clock = ("wall_time", "late_ms", "rtt_ms")
    assert [{k: v for k, v in r.items() if k not in clock} for r in resumed] == \
        [{k: v for k, v in r.items() if k not in clock} for r in rows]


@pytest.mark.parametrize("rate, text", [(0.508, "0.508"), (0.5, "0.5"), (25.04, "25"),
                                        (908.4, "908"), (3456.7, "3,457")])
def test_rates_are_printed_as_measured(rate, text):
    assert rate_text(rate) == text  # at 1x: 0.508 ticks/s, not "1"


def test_replay_errors_are_one_line(tmp_path, ace, capsys):
    cases = [
        (["--ticks", "0"], "--ticks 0: expected a positive integer up to 432000000"),
        (["--ticks", "1201"], "--ticks 1201: expected 1 … 1200 (the series length)"),
        (["--speed", "-2"], "--speed -2.0: expected a positive number from 0.001 up to 1e6"),
        (["--data", str(tmp_path / "none.npy")], "cannot read"),
        (["--resume", "--out", str(tmp_path / "nothing")], "no replay to resume"),
        (["--interface", "no-such-interface"], "cannot open CAN bus no-such-interface"),
    ]
    for extra, message in cases:
        assert main(["replay", "--data", str(ace), "--out", str(tmp_path / "e"),
                     "--no-progress", *extra]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
        assert not (tmp_path / "e" / "ticks.csv").exists()


@pytest.mark.parametrize("args, message", [
    (["replay", "--speed=nan"], "--speed nan: expected a positive number from 0.001 up to 1e6"),
    (["replay", "--ticks", "1e3"], "--ticks '1e3': expected a positive integer up to"),
    (["emulator", "--duration", "0"], "--duration 0.0: expected a positive number up to 8.64e8"),
])
def test_python_m_runtime_checks_numeric_options_in_one_line(tmp_path, capsys, monkeypatch,
                                                              args, message):
    monkeypatch.chdir(tmp_path)
    assert runtime_main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"agcctl: error: {message}") and err.count("\n") == 1, err
    assert not list(tmp_path.iterdir())


def test_replay_without_a_bes_says_so(tmp_path, ace, capsys):
    cfg = tmp_path / "quick.toml"
    cfg.write_text("[bes]\npower_mw = 200\nduration_min = 15\n[runtime]\n"
                   "connect_timeout_s = 0.3\n")
    assert main(["replay", "--config", str(cfg), "--data", str(ace), "--interface",
                 "virtual", "--channel", "cli-nobody", "--out", str(tmp_path / "x"),
                 "--no-progress"]) == 2
    assert "no BES heartbeat within 0.3 s" in capsys.readouterr().err
    assert not list((tmp_path / "x").glob("*")), "a replay that never started left files"


def test_npy_input_is_validated(tmp_path, capsys):
    bad = tmp_path / "bad.npy"
    np.save(bad, np.array([1.0, np.nan]))
    assert main(["replay", "--data", str(bad), "--no-progress"]) == 2
    assert "bad.npy: ACE: non-finite value at tick 1" in capsys.readouterr().err
    np.save(bad, np.zeros((3, 2)))
    assert main(["replay", "--data", str(bad), "--no-progress"]) == 2
    assert "expected a one-dimensional series, got shape (3, 2)" in capsys.readouterr().err
    np.save(bad, np.array(["a"]))
    assert main(["replay", "--data", str(bad), "--no-progress"]) == 2
    assert "expected a numeric array of ACE in MW" in capsys.readouterr().err


@pytest.mark.parametrize("values, message", [
    ([1.0, 1e300, 2.0], "bad.npy: ACE: value 1e+300 at tick 1 outside ±1e6 MW, the physical "
     "range of uncorrected ACE"),
    ([0.0, -1.5e6], "bad.npy: ACE: value -1.5e+06 at tick 1 outside ±1e6 MW"),
    (5.0, "bad.npy: ACE: expected a one-dimensional series, got shape ()"),
])
def test_npy_input_has_the_range_and_shape_of_the_data_files(tmp_path, capsys, values,
                                                             message):
    bad = tmp_path / "bad.npy"
    np.save(bad, np.array(values))
    out = tmp_path / "out"
    assert main(["replay", "--lockstep", "--data", str(bad), "--channel", "cli-npy-range",
                 "--out", str(out), *VIRTUAL]) == 2
    err = capsys.readouterr().err
    assert err.startswith("agcctl: error: ") and message in err and err.count("\n") == 1, err
    assert not out.exists()


@pytest.mark.parametrize("option", ["--interface", "--channel", "--dbc"])
def test_empty_bus_option_is_refused(tmp_path, capsys, option):
    ace = tmp_path / "ace.npy"
    np.save(ace, np.zeros(5))
    args = ["replay", "--lockstep", "--data", str(ace), "--out", str(tmp_path / "out"),
            "--no-progress", "--local-emulator", "--interface", "virtual", option, ""]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err == (f"agcctl: error: {option} '': expected a {option[2:]} name, or leave the "
                   f"option out for can.{option[2:]}\n"), err
    assert not (tmp_path / "out").exists()


def test_emulator_command_answers_setpoints_and_reports(tmp_path, capsys):
    link = open_link("virtual", "cli-emulator", [M.status.frame_id, M.heartbeat.frame_id])
    stats = tmp_path / "emu.json"
    seen = {}

    def client():  # the emulator command needs the main thread (signal handlers)
        frame = None
        deadline = time.monotonic() + 60  # start-up of a loaded machine
        while frame is None or frame[0] != M.heartbeat.frame_id:
            frame = link.recv(deadline - time.monotonic())
            if frame is None:
                return
        beat = M.decode_heartbeat(frame[1])  # the setpoint goes to the BES's session
        first = M.encode_setpoint(20.0, 1, M.advance(Freshness(beat.session, 0), 1))
        link.send(M.setpoint.frame_id, first)
        while (frame := link.recv(2.0)) is not None and frame[0] != M.status.frame_id:
            pass
        seen["status"] = None if frame is None else M.decode_status(frame[1])
        link.send(M.setpoint.frame_id, first[:5])
        link.send(M.setpoint.frame_id, M.encode_setpoint(
            20.0, 1, Freshness((beat.session + 1) % 256, 2)))

    thread = threading.Thread(target=client)
    thread.start()
    try:
        assert main(["emulator", "--interface", "virtual", "--channel", "cli-emulator",
                     "--duration", "1.5", "--stats", str(stats)]) == 0
    finally:
        thread.join()
        link.close()
    assert seen["status"].pe == 20.0 and seen["status"].sequence == 1
    report = json.loads(stats.read_text())
    assert report["accepted"] == 1 and report["rejected_length"] == 1
    assert report["rejected_session"] == 1
    assert "emulator: ready on virtual:cli-emulator" in capsys.readouterr().out


def test_vcan_up_explains_a_kernel_without_vcan(capsys):
    if is_can_interface("vcan0") or kernel_has_vcan():
        pytest.fail("this test checks the message on a kernel without vcan; this one has it "
                    "(the guest tests cover vcan up there)", pytrace=False)
    assert main(["vcan", "up"]) == 2
    err = capsys.readouterr().err
    assert "cannot create vcan0" in err and "has no vcan support" in err
    assert ".ci/vcan-guest" in err and err.count("\n") == 1


def test_light_entry_points_do_not_import_pandas_or_scipy_signal():
    code = ("import sys, runtime.replay, runtime.emulator, runtime.commands;"
            "bad = [m for m in ('pandas', 'scipy.signal', 'control', 'cvxpy', 'cantools', 'can')"
            " if m in sys.modules]; print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"


def test_local_emulator_thread_serves_a_link():
    cfg = Config()
    link = open_link("virtual", "cli-thread", [M.status.frame_id, M.heartbeat.frame_id])
    emu = EmulatorThread(BesEmulator.from_config(cfg, M),
                         open_link("virtual", "cli-thread", [M.setpoint.frame_id]), 0.05)
    try:
        beats = 0
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            frame = link.recv(end - time.monotonic())
            beats += frame is not None and frame[0] == M.heartbeat.frame_id
        assert 5 <= beats <= 12  # every 50 ms
    finally:
        emu.stop()
        link.close()


def test_tick_log_drops_only_a_torn_last_line_and_checks_columns(tmp_path):
    path = tmp_path / "t.csv"
    columns = ("tick", "x", "mode")
    log = TickLog.create(path, columns)
    log.write((0, 0.1, "regulate"))
    log.write((1, 1 / 3, "standby"))
    log.close()
    with path.open("a") as f:
        f.write("2,0.5")
    tail = scan_log(path, columns)
    assert tail.last == {"tick": 1, "x": 1 / 3, "mode": "standby"}
    assert (tail.rows, tail.last_line, tail.torn_line, tail.torn_bytes) == (2, 3, 4, 5)
    assert path.read_text().endswith("2,0.5")  # a scan changes nothing
    TickLog.resume(path, columns, tail).close()
    assert path.read_text().endswith("standby\n")
    assert parse_row(columns, "3,abc,regulate\n") is None
    assert parse_row(columns, "3,0.5,regulate") is None
    with pytest.raises(AgcctlError, match="columns .* differ"):
        scan_log(path, ("tick", "y", "mode"))
    header = "tick,x,mode\n"
    for body, problem in [
        ("0,0.1,regulate\n1,abc,standby\n2,0.5,regulate\n", "line 3: x = 'abc' is not a number"),
        ("0,0.1,regulate\n1,nan,standby\n", "line 3: x = nan is not finite"),
        ("0,0.1,regulate\n1,inf,standby\n2,0.5,regulate\n", "line 3: x = inf is not finite"),
        ("0,0.1,regulate\n2,0.2,standby\n", "line 3: tick 2, expected 1"),
        ("1,0.1,regulate\n", "line 2: tick 1, expected 0"),
        ("0,0.1,regulate\n1,0.2\n2,0.3,standby", "line 3: 2 fields, expected 3"),
        ("0,0.1,regulate\n1,0.2,idle\n", "line 3: mode = 'idle': expected one of"),
        ("0,0.1,regulate\n\n", "line 3: 1 fields, expected 3"),
    ]:
        path.write_text(header + body)
        with pytest.raises(AgcctlError, match=problem) as err:
            scan_log(path, columns)
        assert "only a torn last line may be dropped" in str(err.value)
        assert path.read_text() == header + body
    path.write_text(header + "0,nan,regulate\n")
    assert scan_log(path, columns, nan_ok={"x"}).rows == 1  # where nan is allowed
    path.write_text("tick,x,mo")  # killed while the header was written: no tick, no header
    assert scan_log(path, columns).header is False
    assert scan_log(tmp_path / "none.csv", columns) is None


def test_live_status_line_shows_the_replay_state(capsys):
    from types import SimpleNamespace

    from runtime.commands import _StatusLine
    from runtime.timing import TickTimes

    times = TickTimes(5)
    line = _StatusLine(0, 5)
    replay = SimpleNamespace(counters={"faults": 1, "rejected_checksum": 2, "rejected_stale": 1},
                             times=times, bes_ok=False, regd=-12.5, soc=24.75)
    for late in (0.001, 0.003):
        times.record(late, 0.0002, False)
        line(replay)
    line.close()
    err = capsys.readouterr().err
    assert "BES STANDBY" in err and "RegD   -12.50 MW" in err
    assert "late 1.00 ms" in err  # the text is refreshed every 0.5 s
    assert "faults 1 rejected 3" in err
