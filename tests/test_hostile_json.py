"""Hostile class 3: metrics.json holding NaN or Infinity, which is not JSON.

Two roots. A run too short for a PJM scoring window has undefined PJM metrics: they are
written as ``null`` with the reason under ``null_values`` (agcctl.json_text), and every JSON
writer serializes with ``allow_nan=False``. ACE beyond the physical range (±1e6 MW) made
``ace2_mean`` overflow: the readers refuse it, naming the row. The members: data files of 1
and 100 rows (valid JSON, exit 0), ACE values beyond the range in CSV and parquet for each
command that reads them (exit 2, one line, output folder unchanged), the runtime's JSON
files (``summary.json`` with unmeasured timings as ``null``, ``run.json``, ``events.jsonl``,
``emulator --stats``), a document whose numbers must all be finite (refused, naming the
field), and the source of every JSON writer.
"""

from __future__ import annotations

import ast
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hostile_support import assert_one_line, run_cli, snapshot

from agcctl.errors import AgcctlError
from agcctl.json_text import NULL_VALUES, finite_json_text, json_text
from agcctl.metrics import NULL_REASONS
from runtime.session import SUMMARY_NULL_REASONS
from runtime.ticklog import EventLog, read_events

ROOT = Path(__file__).resolve().parents[1]

HASHING = {("agcctl/fsoc_file.py", "fingerprint"), ("agcctl/data/cache.py", "cache_key"),
           ("agcctl/cache_entry.py", "_plain")}
"""json.dumps calls whose text is hashed, never written."""


def strict_json(path: Path):
    """Parse like a strict JSON parser: NaN, Infinity and -Infinity are errors."""
    def refuse(constant):
        raise AssertionError(f"{path}: {constant} is not JSON")
    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


def ace_file(folder: Path, values, name: str = "ace.csv") -> Path:
    values = np.asarray(values, dtype=float)
    t = pd.date_range("2026-03-01", periods=values.size, freq=pd.Timedelta(seconds=2))
    path = folder / name
    frame = pd.DataFrame({"timestamp": t.strftime("%Y-%m-%d %H:%M:%S"), "ace_mw": values})
    if name.endswith(".parquet"):
        frame.assign(timestamp=t).to_parquet(path, index=False)
    else:
        frame.to_csv(path, index=False)
    return path


@pytest.mark.parametrize("rows", [1, 2, 100])
def test_short_runs_write_valid_json_with_null_and_a_reason(tmp_path, rows):
    data = ace_file(tmp_path, 50.0 * np.sin(np.arange(rows) / 10.0))
    out = tmp_path / "out"
    done = run_cli("simulate", "--controller", "pjm", "--data", str(data), "--out", str(out),
                   cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    summary = strict_json(out / "metrics.json")
    metrics = summary["metrics"]
    for name, reason in NULL_REASONS.items():
        assert metrics[name] is None and summary[NULL_VALUES][f"metrics.{name}"] == reason
    assert all(math.isfinite(v) for k, v in metrics.items() if k not in NULL_REASONS)
    assert summary["ticks"] == rows


def test_a_short_mpc_replay_writes_valid_json(tmp_path):
    data = ace_file(tmp_path, 30.0 * np.sin(np.arange(600) / 10.0))
    out = tmp_path / "out"
    done = run_cli("mpc", "--data", str(data), "--days", "0.001", "--compare", "pjm",
                   "--out", str(out), "--no-progress", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    summary = strict_json(out / "metrics.json")
    assert summary["metrics"]["pjm_score"] is None
    assert summary[NULL_VALUES]["metrics.pjm_score"] == NULL_REASONS["pjm_score"]


def test_ace_at_the_limit_is_accepted_and_its_metrics_are_finite(tmp_path):
    data = ace_file(tmp_path, np.r_[np.full(200, 1e6), np.full(200, -1e6)])
    out = tmp_path / "out"
    done = run_cli("simulate", "--data", str(data), "--out", str(out), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    summary = strict_json(out / "metrics.json")
    assert all(math.isfinite(v) for v in summary["metrics"].values())


ACE_MEMBERS = [
    ("simulate", "ace.csv", 1e300), ("simulate", "ace.csv", -1e300),
    ("simulate", "ace.csv", 1e200), ("simulate", "ace.csv", 1000000.5),
    ("simulate", "ace.csv", -1e7), ("simulate", "ace.parquet", 1e300),
    ("mpc", "ace.csv", 1e300), ("train", "ace.parquet", -1e250),
]


@pytest.mark.parametrize("command, name, value", ACE_MEMBERS)
def test_ace_beyond_the_physical_range_is_refused(tmp_path, command, name, value):
    w = 50.0 * np.sin(np.arange(1000) / 10.0)
    w[600] = value
    data = ace_file(tmp_path, w, name)
    out = tmp_path / "out"
    out.mkdir()
    (out / "metrics.json").write_text("{\"old\": true}\n")
    before = snapshot(tmp_path)
    args = [command, "--data", str(data), "--out",
            str(out / "t.npz") if command == "train" else str(out)]
    done = run_cli(*args, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    row = "row 602" if name.endswith(".csv") else "row 601"  # CSV line; parquet data row
    assert_one_line(done.stderr, name, row, "'ace_mw'", f"value {value:g} outside ±1e6 MW")
    assert snapshot(tmp_path) == before


def test_json_text_writes_null_and_the_reason_for_every_number_that_is_not_finite():
    doc = {"metrics": {"pjm_score": float("nan"), "ace2_mean": 2.0}, "regret": [np.inf, 1.0],
           "n": np.int64(3), "x": np.float64(-np.inf)}
    text = json_text(doc, NULL_REASONS)
    back = json.loads(text, parse_constant=lambda c: pytest.fail(c))
    assert back["metrics"] == {"pjm_score": None, "ace2_mean": 2.0}
    assert back["regret"] == [None, 1.0] and back["n"] == 3 and back["x"] is None
    assert back[NULL_VALUES] == {"metrics.pjm_score": NULL_REASONS["pjm_score"],
                                 "regret[0]": "not a finite number (inf)",
                                 "x": "not a finite number (-inf)"}
    assert NULL_VALUES not in json.loads(json_text({"a": 1.0}))


def test_finite_json_text_refuses_a_number_that_is_not_finite_naming_the_field():
    doc = {"ticks": 3, "initial_state": {"pg": 0.0, "soc": float("nan")}, "x": [1.0, np.inf]}
    with pytest.raises(AgcctlError) as refused:
        finite_json_text(doc, "out/run.json")
    message = str(refused.value)
    assert message == ("out/run.json: field 'initial_state.soc' is not a finite number (nan); "
                       "not written")
    doc["initial_state"]["soc"] = 1.5
    with pytest.raises(AgcctlError, match=r"field 'x\[1\]' is not a finite number \(inf\)"):
        finite_json_text(doc, "out/run.json")
    doc["x"] = [1.0, np.float64(2.0)]
    assert json.loads(finite_json_text(doc, "out/run.json")) == {
        "ticks": 3, "initial_state": {"pg": 0.0, "soc": 1.5}, "x": [1.0, 2.0]}


def test_an_event_with_a_number_that_is_not_finite_is_a_valid_json_line(tmp_path):
    events = EventLog(tmp_path / "events.jsonl", truncate=True)
    events.write(event="fault", reason="SoC jump", tick=4, soc_from=float("nan"), soc_to=2.0)
    events.write(event="recovered", tick=5, time=1.25)
    events.close()
    lines = (tmp_path / "events.jsonl").read_text(encoding="utf-8").splitlines()
    assert len(lines) == 2
    back = [json.loads(line, parse_constant=lambda c: pytest.fail(c)) for line in lines]
    assert back == read_events(tmp_path / "events.jsonl")
    assert back[0]["soc_from"] is None and back[0]["soc_to"] == 2.0
    assert back[0][NULL_VALUES] == {"soc_from": "not a finite number (nan)"}
    assert back[1] == {"event": "recovered", "tick": 5, "time": 1.25}


def test_runtime_files_are_valid_json_with_the_reason_of_each_null(tmp_path):
    np.save(tmp_path / "ace.npy", 30.0 * np.sin(np.arange(40) / 5.0))
    out = tmp_path / "run"
    done = subprocess.run(
        [sys.executable, "-m", "runtime", "replay", "--lockstep", "--controller", "pjm",
         "--data", str(tmp_path / "ace.npy"), "--interface", "virtual", "--channel", "json",
         "--local-emulator", "--no-progress", "--out", str(out)],
        capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    summary = strict_json(out / "summary.json")
    assert summary["ticks"] == 40 and summary["rtt_median_ms"] > 0
    nulls = {k for k, v in summary.items() if v is None and k != "emulator"}
    assert nulls == {"late_median_ms", "late_p99_ms", "late_max_ms", "period_s"}  # lock-step
    assert summary[NULL_VALUES] == {k: SUMMARY_NULL_REASONS[k] for k in nulls}
    run = strict_json(out / "run.json")
    assert NULL_VALUES not in run and all(math.isfinite(v) for v in run["initial_state"].values())
    assert (out / "events.jsonl").read_text(encoding="utf-8") == ""
    stats = tmp_path / "stats.json"
    done = subprocess.run(
        [sys.executable, "-m", "runtime", "emulator", "--interface", "virtual", "--channel",
         "json", "--duration", "0.2", "--stats", str(stats)],
        capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    report = strict_json(stats)
    assert math.isfinite(report["soc_mwh"]) and report["accepted"] == 0
    line = done.stdout.splitlines()[-1]
    assert json.loads(line.removeprefix("emulator: stopped · ")) == report


def json_writers():
    """(file, enclosing function, has allow_nan=False) of every json.dump/json.dumps call."""
    found = []
    for top in ("agcctl", "runtime"):
        for path in sorted((ROOT / top).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            rel = str(path.relative_to(ROOT))

            def visit(node: ast.AST, function: str, rel: str = rel) -> None:
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    function = node.name
                if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                        and node.func.attr in ("dump", "dumps")
                        and isinstance(node.func.value, ast.Name) and node.func.value.id == "json"):
                    strict = any(k.arg == "allow_nan" and isinstance(k.value, ast.Constant)
                                 and k.value.value is False for k in node.keywords)
                    found.append((rel, function, strict))
                for child in ast.iter_child_nodes(node):
                    visit(child, function)

            visit(tree, "<module>")
    return found


def test_every_json_writer_refuses_nan_and_infinity():
    loose = {(f, fn) for f, fn, strict in json_writers() if not strict} - HASHING
    assert not loose, f"json.dump(s) without allow_nan=False (use agcctl.json_text): {loose}"
    writers = {(f, fn) for f, fn, _ in json_writers()}
    assert ("agcctl/json_text.py", "json_text") in writers
