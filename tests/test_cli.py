"""The agcctl command line: outputs, and one-line errors with exit code 2 for bad input."""

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from agcctl.cli import main


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "agcctl", *args], capture_output=True,
                          text=True, timeout=300)


def ace_file(tmp_path, n=3000, step_s=2, name="ace.csv"):
    t = pd.date_range("2026-03-01", periods=n, freq=pd.Timedelta(seconds=step_s))
    w = 100.0 * np.sin(np.arange(n) / 200.0)
    p = tmp_path / name
    pd.DataFrame({"timestamp": t.strftime("%Y-%m-%d %H:%M:%S"), "ace_mw": w}).to_csv(
        p, index=False)
    return p


def test_simulate_writes_series_and_metrics(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["simulate", "--controller", "pjm", "--data", str(ace_file(tmp_path)),
                 "--out", str(out)]) == 0
    series = pd.read_parquet(out / "series.parquet")
    assert list(series.columns) == ["w", "p_ace", "rega", "regd", "pg", "pe", "soc",
                                    "integral"]
    assert len(series) == 3000
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["controller"] == "pjm" and summary["split"] == "all"
    assert summary["metrics"]["ace2_mean"] == pytest.approx(np.mean(series["p_ace"] ** 2))
    assert "ace2_mean" in capsys.readouterr().out


def test_reference_flag_gives_the_same_series(tmp_path):
    data = ace_file(tmp_path, n=500)
    for flag, name in [([], "fast"), (["--reference"], "ref")]:
        assert main(["simulate", "--controller", "lqr", "--data", str(data), "--out",
                     str(tmp_path / name), *flag]) == 0
    a = pd.read_parquet(tmp_path / "fast" / "series.parquet")
    b = pd.read_parquet(tmp_path / "ref" / "series.parquet")
    pd.testing.assert_frame_equal(a, b)


def test_lqr_command_prints_gains(capsys):
    assert main(["lqr"]) == 0
    out = capsys.readouterr().out
    assert "control.lqr" in out and "0.4309" in out


def test_help_reads():
    r = run_cli("--help")
    assert r.returncode == 0 and "simulate" in r.stdout and "lqr" in r.stdout
    r = run_cli("simulate", "--help")
    assert "--controller" in r.stdout and "--data" in r.stdout


def bad_config(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("case", [
    "unknown-controller", "missing-key", "negative-capacity", "negative-energy",
    "efficiency", "gap", "nan", "1s-step", "text", "empty", "not-found",
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, case):
    out = tmp_path / "out"
    args = ["simulate", "--out", str(out)]
    good_data = ["--data", str(ace_file(tmp_path))]
    if case == "unknown-controller":
        args += ["--controller", "pid", *good_data]
        expect = "unknown controller 'pid'"
    elif case in ("missing-key", "negative-capacity", "negative-energy", "efficiency"):
        text = {
            "missing-key": "[bes]\npower_mw = 200.0\n",
            "negative-capacity": "[bes]\npower_mw = -200.0\nduration_min = 15.0\n",
            "negative-energy": "[bes]\npower_mw = 200.0\nduration_min = -15.0\n",
            "efficiency": "[bes]\npower_mw = 200.0\nduration_min = 15.0\n"
                          "charge_efficiency = 1.5\n",
        }[case]
        args += ["--config", str(bad_config(tmp_path, text)), *good_data]
        expect = {"missing-key": "missing required key", "negative-capacity": "power_mw",
                  "negative-energy": "duration_min", "efficiency": "charge_efficiency"}[case]
    else:
        p = ace_file(tmp_path, step_s=1 if case == "1s-step" else 2)
        lines = p.read_text().splitlines()
        if case == "gap":
            del lines[100:103]
        elif case == "nan":
            lines[50] = lines[50].split(",")[0] + ",nan"
        elif case == "text":
            lines[50] = lines[50].split(",")[0] + ",abc"
        elif case == "empty":
            lines = []
        p.write_text("\n".join(lines) + ("\n" if lines else ""))
        if case == "not-found":
            p = tmp_path / "missing.csv"
        args += ["--data", str(p)]
        expect = {"gap": "gap", "nan": "NaN", "1s-step": "1 s", "text": "abc",
                  "empty": "empty", "not-found": "not found"}[case]
    r = run_cli(*args)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert expect.lower() in lines[0].lower(), lines[0]
    assert not out.exists() or not any(out.iterdir())
