"""``agcctl train``, ``table`` and ``regress``: outputs, caching, drift, and bad input."""

import json
import socket

import numpy as np
import pandas as pd
import pytest
from conftest import write_ace_csv

from agcctl.cli import main
from agcctl.cli import table as cli_table
from agcctl.config import load_config
from agcctl.controllers.lookup import load_table
from agcctl.fsoc_file import read_table_file
from agcctl.lqr_design import controller_gain
from agcctl.perftable.regress import BASELINE_DIR, compare, load_baseline, without_mpc
from agcctl.perftable.run import designed_configs
from agcctl.training.gains import GainTuning

SIZES = "size-200mw-15min,size-400mw-15min"


@pytest.fixture(scope="module")
def ace_file(tmp_path_factory):
    """1.5 days of ACE-like data at 2 s from midnight: 1 training day, half a test day."""
    return write_ace_csv(tmp_path_factory.mktemp("data") / "ace.csv", 64_800, seed=11)


def small_run(ace_file, *extra):
    return ["--profile", "quick", "--data", str(ace_file), "--train-days", "1",
            "--sizes", SIZES, "--soc-weights", "10,100", "--no-progress", *extra]


def one_error_line(capsys):
    err = capsys.readouterr().err.strip()
    assert err.startswith("agcctl: error:") and "\n" not in err
    return err


def cache_line(capsys):
    printed = capsys.readouterr().out.splitlines()
    return next(line for line in printed if line.startswith("tables from the cache"))


def test_table_writes_reports_figures_and_reuses_the_cache(ace_file, tmp_path, capsys):
    out, cache = tmp_path / "out", tmp_path / "cache"
    assert main(["table", *small_run(ace_file, "--out", str(out), "--cache", str(cache))]) == 0
    printed = capsys.readouterr().out
    assert "[32.6]" in printed and "[26.6]" in printed  # the paper's values beside ours
    document = json.loads((out / "table.json").read_text())
    rows = document["rows"]
    assert [r["size"] for r in rows] == SIZES.split(",")
    for row in rows:
        assert set(row["metrics"]) == {"proposed", "lqr", "pjm", "lqr_designed",
                                       "proposed_designed"}
        designed = row["designed"]
        chosen = next(p for p in designed["points"] if (p["kp"], p["ki_per_min"], p[
            "soc_weight"]) == (designed["kp"], designed["ki_per_min"], designed["soc_weight"]))
        assert chosen["stable"] and chosen["fast_radius"] <= 0.9 < max(
            p["fast_radius"] for p in designed["points"])  # K^D_p = 1 is refused
        assert designed["trainings"] == sum(p["trained"] for p in designed["points"])
        lqr = designed_configs(load_config(row["size"]), GainTuning.from_dict(designed))[0]
        assert row["lqr_designed_gain"] == controller_gain(lqr).tolist()
        assert row["soc_weight"] in (10.0, 100.0)
        assert row["tuning"]["chosen"] == row["soc_weight"]
        ace = row["metrics"]
        expected = 100 * (ace["lqr"]["ace2_mean"] - ace["proposed"]["ace2_mean"]) / ace[
            "lqr"]["ace2_mean"]
        assert row["improvement_pct"]["ace2_mean"]["lqr"] == pytest.approx(expected)
    csv = pd.read_csv(out / "table.csv")
    assert list(csv["size"]) == SIZES.split(",")
    assert csv["ace2_mean proposed"].tolist() == [r["metrics"]["proposed"]["ace2_mean"]
                                                  for r in rows]
    assert (out / "table.md").read_text().startswith("| BES | w_e |")
    for name in ["fsoc.png", "trace.png", "pareto-size-200mw-15min.png",
                 "pareto-size-400mw-15min.png"]:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    cfg = load_config("size-400mw-15min")
    table = load_table(out / "tables" / "size-400mw-15min.npz", cfg.lookup.bins, cfg)
    assert table.tolist() == rows[1]["f_soc"]
    designed = read_table_file(out / "tables" / "size-400mw-15min-designed.npz")
    assert designed.f_soc.tolist() == rows[1]["designed_f_soc"]
    assert designed.metadata["compatibility"]["lookup.kp"] == rows[1]["designed"]["kp"]

    again = tmp_path / "again"
    assert main(["table", *small_run(ace_file, "--out", str(again), "--cache", str(cache))]) == 0
    assert cache_line(capsys).endswith(": size-200mw-15min, size-400mw-15min")
    assert json.loads((again / "table.json").read_text())["rows"] == rows

    # a damaged cache entry is recomputed, to the same numbers
    damaged = sorted(cache.glob("table-size-400mw-15min-*.npz"))
    assert len(damaged) == 2  # at the paper's gains and at the designed ones
    for entry in damaged:
        entry.write_bytes(b"truncated")
    for kind in ("tuning", "gains"):
        for entry in cache.glob(f"{kind}-size-400mw-15min-*.json"):
            entry.write_text("{")
    assert main(["table", *small_run(ace_file, "--out", str(again), "--cache", str(cache))]) == 0
    assert cache_line(capsys).endswith(": size-200mw-15min")
    assert json.loads((again / "table.json").read_text())["rows"] == rows


def test_regress_passes_on_its_own_baseline_and_reports_drift(ace_file, tmp_path, capsys):
    baseline = tmp_path / "baseline.json"
    args = small_run(ace_file, "--baseline", str(baseline))
    assert main(["regress", *args]) == 2  # no baseline yet
    assert "--update-baseline" in one_error_line(capsys)
    assert main(["regress", *args, "--update-baseline"]) == 0
    assert main(["regress", *args]) == 0
    assert "no drift" in capsys.readouterr().out
    document = json.loads(baseline.read_text())
    document["rows"][0]["metrics"]["lqr"]["ace2_mean"] *= 1 + 1e-5
    document["rows"][1]["f_soc"][7] += 1.0
    # what the design for the 2-s loop chose is compared too, with the same tolerance
    document["rows"][0]["designed"]["kp"] *= 1 + 1e-5
    document["rows"][0]["designed"]["ki_per_min"] *= 1 + 1e-5
    document["rows"][0]["designed"]["soc_weight"] *= 1 + 1e-5
    document["rows"][1]["designed_f_soc"][3] += 1.0
    document["rows"][1]["lqr_designed_gain"][0] *= 1 + 1e-5
    baseline.write_text(json.dumps(document))
    assert main(["regress", *args]) == 1
    printed = capsys.readouterr().out
    assert "7 difference(s)" in printed
    assert "rows[size-200mw-15min].metrics.lqr.ace2_mean" in printed
    assert "rows[size-400mw-15min].f_soc[7]" in printed and "1 of 500 entries" in printed
    for key in ("kp", "ki_per_min", "soc_weight"):
        assert f"rows[size-200mw-15min].designed.{key}: " in printed
    assert "rows[size-400mw-15min].designed_f_soc[3]" in printed
    assert "rows[size-400mw-15min].lqr_designed_gain[0]" in printed
    assert main(["regress", *args, "--rtol", "1e-4"]) == 1  # the f_soc changes stay
    printed = capsys.readouterr().out
    assert "2 difference(s)" in printed and "designed_f_soc[3]" in printed
    for row in document["rows"]:  # a baseline from before the designed entries drifts
        for key in ("designed", "designed_f_soc", "lqr_designed_gain"):
            del row[key]
    baseline.write_text(json.dumps(document))
    assert main(["regress", *args, "--rtol", "1e-4"]) == 1
    printed = capsys.readouterr().out
    assert "rows[size-200mw-15min].designed: baseline 'missing' -> now 'present'" in printed


def test_train_writes_a_table_file(ace_file, tmp_path, capsys):
    out = tmp_path / "t.npz"
    assert main(["train", "--data", str(ace_file), "--train-days", "1", "--stride", "10",
                 "--soc-weight", "30", "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "w_e = 30" in printed and "windows/s" in printed
    cfg = load_config(None)
    assert load_table(out, cfg.lookup.bins, cfg).shape == (cfg.lookup.bins,)
    # the lookup controller runs with it from the command line; another size refuses it
    assert main(["simulate", "--data", str(ace_file), "--fsoc", str(out), "--out",
                 str(tmp_path / "sim")]) == 0
    capsys.readouterr()
    assert main(["simulate", "--config", "size-300mw-15min", "--data", str(ace_file),
                 "--fsoc", str(out), "--out", str(tmp_path / "sim2")]) == 2
    assert "bes.power_mw" in one_error_line(capsys)
    assert not (tmp_path / "sim2").exists()


def test_train_on_a_whole_user_file(ace_file, tmp_path, capsys):
    out = tmp_path / "t.npz"
    assert main(["train", "--data", str(ace_file), "--stride", "40", "--out", str(out),
                 "--no-progress"]) == 0
    assert "[all, 64,800 ticks]" in capsys.readouterr().out
    assert read_table_file(out).metadata["data"]["ticks"] == 64_800


def test_an_extra_column_joins_the_table(ace_file):
    from agcctl.perftable.profiles import PROFILES
    from agcctl.perftable.report import columns, table_rows, to_markdown
    from agcctl.perftable.run import run_table

    calls = []

    def bound(cfg, w_test, soc_weight, f_soc, rivals):
        calls.append((cfg.name, w_test.size, soc_weight, f_soc.shape))
        assert list(rivals) == ["proposed", "lqr", "pjm"]  # no designed columns in this run
        assert rivals["proposed"][1] == "lookup" and np.array_equal(rivals["proposed"][2], f_soc)
        assert rivals["pjm"] == (cfg, "pjm", None)
        return {"ace2_mean": 1000.0, "e2_mean": 2.0}

    data = PROFILES["quick"].split(ace_file, 1.0)
    run = run_table([load_config("size-200mw-15min")], data, PROFILES["quick"], tune=False,
                    extra_columns={"mpc": bound})
    cfg = load_config("size-200mw-15min")
    assert calls == [(cfg.name, 21_600, cfg.training.soc_weight, (cfg.lookup.bins,))]
    rows = table_rows(run)
    assert columns(rows) == ["proposed", "lqr", "pjm", "mpc"]
    assert rows[0]["metrics"]["mpc"] == {"ace2_mean": 1000.0, "e2_mean": 2.0}
    assert "ACE² mpc" in to_markdown(rows) and "| 1.0 [–] |" in to_markdown(rows)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("args, message", [
    (["--train-days", "0.005"], "shorter than one window"),
    (["--tune", "--soc-weights", ","], "--soc-weights ',': item 1 is empty; expected "
     "comma-separated numbers >= 0, e.g. 10,30,100"),
    (["--tune", "--soc-weights", "1,,2"], "--soc-weights '1,,2': item 2 is empty"),
    (["--tune", "--soc-weights", ""], "--soc-weights '': expected comma-separated numbers"),
    (["--tune", "--soc-weights", "1,-2"], "w_e = -2.0"),
    (["--tune", "--soc-weights", "a,b"], "--soc-weights"),
    (["--soc-weight", "-1"], "--soc-weight"),
    (["--stride", "0"], "--stride"),
    (["--scheduler", "tcp://127.0.0.1:{port}"], "no Dask scheduler there"),
])
def test_train_bad_input_is_one_line_exit_2_and_writes_nothing(ace_file, tmp_path, capsys,
                                                               args, message):
    args = [a.replace("{port}", str(free_port())) for a in args]
    out = tmp_path / "t.npz"
    code = main(["train", "--data", str(ace_file), "--train-days", "1", "--out", str(out),
                 "--no-progress", *args])
    assert code == 2
    assert message in one_error_line(capsys)
    assert not out.exists() and list(tmp_path.iterdir()) == []


def no_work(*args, **kwargs):
    pytest.fail("the command started its work before refusing its input")


@pytest.mark.parametrize("name", ["t.csv", "t.txt", "t", "t.NPZ"])
def test_train_refuses_an_out_that_is_no_npz_before_the_work(ace_file, tmp_path, capsys,
                                                              monkeypatch, name):
    monkeypatch.setattr(cli_table, "load_training", no_work)
    out = tmp_path / name
    assert main(["train", "--data", str(ace_file), "--out", str(out), "--no-progress"]) == 2
    assert one_error_line(capsys) == (f"agcctl: error: {out}: unsupported output format for "
                                      "an f_SoC table (use .npz)")
    assert list(tmp_path.iterdir()) == []


def shipped_quick_baseline(edit):
    document = json.loads((BASELINE_DIR / "table-quick.json").read_text())
    edit(document)
    return json.dumps(document)


def put_row(key, value):
    return lambda document: document["rows"][0].update({key: value})


def drop_row_key(key):
    return lambda document: document["rows"][0].pop(key)


def inf_metric(document):
    document["rows"][0]["metrics"]["lqr"]["ace2_mean"] = float("inf")


def repeat_row(document):
    document["rows"].append(document["rows"][0])


BAD_BASELINES = [
    ("list", "[]", "baseline is a list, expected an object with the keys profile, data, rows"),
    ("nan", '{"a": NaN}', "cannot read baseline: NaN is not valid JSON"),
    ("no rows", '{"profile": "quick", "data": {}}',
     "baseline field rows is missing (expected a list, one row per size)"),
    ("data list", '{"profile": "quick", "data": [], "rows": []}',
     "baseline field data is a list, expected an object"),
    ("row number", '{"profile": "quick", "data": {}, "rows": [3]}',
     "baseline field rows[0] is a number, expected an object"),
    ("inf metric", shipped_quick_baseline(inf_metric),
     "cannot read baseline: Infinity is not valid JSON"),
    ("no f_soc", shipped_quick_baseline(drop_row_key("f_soc")),
     "baseline field rows[0].f_soc is missing"),
    ("size number", shipped_quick_baseline(put_row("size", 200)),
     "baseline field rows[0].size is a number, expected a string"),
    ("size twice", shipped_quick_baseline(repeat_row),
     "= 'size-200mw-15min': the size of rows[0] too, expected one row per size"),
]


def test_regress_with_mpc_compares_the_column_within_its_error_bar(ace_file, tmp_path, capsys):
    baseline = tmp_path / "baseline.json"
    args = ["--profile", "quick", "--data", str(ace_file), "--train-days", "1", "--sizes",
            "size-200mw-15min", "--soc-weights", "10,100", "--no-progress", "--baseline",
            str(baseline)]
    mpc = ["--with-mpc", "--mpc-days", "0.002"]  # 86 ticks, and two pieces of 86 for the bar
    assert main(["regress", *args, "--update-baseline"]) == 0
    assert main(["regress", *args, *mpc]) == 2  # refused before the work
    assert "rows[0].metrics.mpc is missing" in one_error_line(capsys)
    assert main(["regress", *args, *mpc, "--update-baseline"]) == 0
    assert main(["regress", *args, *mpc]) == 0
    assert main(["regress", *args]) == 0  # the MPC column is --with-mpc's to check
    assert capsys.readouterr().out.count("no drift") == 2
    document = json.loads(baseline.read_text())
    column = document["rows"][0]["metrics"]["mpc"]
    bar = column["error_bar"]
    assert 1e-9 < bar < 0.05 and column["replan_ticks"] == 3 and column["error_pieces"] == 2

    def drifts(**changes):
        edited = json.loads(json.dumps(document))
        edited["rows"][0]["metrics"]["mpc"].update(changes)
        return [str(d) for d in compare(document, edited)]

    j, r = column["objective"], column["regret_pjm"]
    assert drifts(objective=j * (1 + bar / 2), solves=1.0) == []  # within; not compared
    assert drifts(regret_pjm=r + bar * (1 + abs(r)) / 2) == []
    found = drifts(objective=j * (1 + 3 * bar), regret_pjm=r + 3 * bar * (1 + abs(r)),
                   ticks=column["ticks"] + 1)
    assert len(found) == 3
    assert [f.split(":")[0] for f in found] == [
        f"rows[size-200mw-15min].metrics.mpc.{key}" for key in ("objective", "ticks",
                                                                 "regret_pjm")]
    assert "beyond the error bar" in found[2]
    assert compare(document, without_mpc(document)) != []  # a missing column is drift
    # the hint that rewrites the baseline keeps --with-mpc
    edited = json.loads(json.dumps(document))
    edited["rows"][0]["metrics"]["mpc"]["ticks"] += 1
    baseline.write_text(json.dumps(edited))
    assert main(["regress", *args, *mpc]) == 1
    assert "--mpc-days 0.002 --with-mpc --update-baseline" in capsys.readouterr().out


@pytest.mark.parametrize("name, text, message", BAD_BASELINES, ids=[b[0] for b in BAD_BASELINES])
def test_regress_reports_a_malformed_baseline_as_bad_input_not_drift(tmp_path, capsys,
                                                                    monkeypatch, name, text,
                                                                    message):
    monkeypatch.setattr(cli_table, "_table_run", no_work)
    baseline = tmp_path / "b.json"
    baseline.write_text(text)
    assert main(["regress", "--baseline", str(baseline), "--sizes", "size-200mw-15min"]) == 2
    line = one_error_line(capsys)
    assert line.startswith(f"agcctl: error: {baseline}: ") and message in line


def test_every_shipped_baseline_is_a_baseline():
    for path in sorted(BASELINE_DIR.glob("table-*.json")):
        assert {row["size"] for row in load_baseline(path)["rows"]} >= {"size-200mw-15min"}


@pytest.mark.parametrize("command", ["table", "regress"])
def test_an_empty_size_in_the_list_is_refused(tmp_path, capsys, monkeypatch, command):
    monkeypatch.setattr(cli_table, "_table_run", no_work)
    monkeypatch.chdir(tmp_path)
    assert main([command, "--sizes", "size-200mw-15min,,size-400mw-15min"]) == 2
    assert one_error_line(capsys) == ("agcctl: error: --sizes 'size-200mw-15min,,size-400mw-"
                                      "15min': item 2 is empty; expected comma-separated config "
                                      "names")
    assert list(tmp_path.iterdir()) == []


def test_corrupted_table_file_is_one_line_exit_2(ace_file, tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 broken")
    assert main(["simulate", "--data", str(ace_file), "--fsoc", str(bad), "--out",
                 str(tmp_path / "sim")]) == 2
    assert "cannot read f_SoC table" in one_error_line(capsys)


def test_table_bad_input(ace_file, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["table", *small_run(ace_file, "--out", str(out), "--no-cache",
                                     "--train-days", "0.005")]) == 2
    assert "shorter than one window" in one_error_line(capsys)
    assert main(["table", *small_run(ace_file, "--out", str(out), "--no-cache",
                                     "--trace-size", "size-300mw-15min")]) == 2
    assert "--trace-size" in one_error_line(capsys)
    assert main(["table", *small_run(ace_file, "--out", str(out), "--no-cache",
                                     "--trace-day", "3")]) == 2
    assert "--trace-day 3" in one_error_line(capsys)
    assert not out.exists()


def test_table_with_mpc_adds_the_bound_and_the_regrets(ace_file, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["table", *small_run(ace_file, "--out", str(out), "--no-cache",
                                     "--sizes", "size-200mw-15min", "--with-mpc",
                                     "--mpc-days", "0.005")]) == 0
    text = capsys.readouterr().out
    assert "regret" in text and "the MPC reference" in text
    row = json.loads((out / "table.json").read_text())["rows"][0]
    mpc = row["metrics"]["mpc"]
    assert mpc["ticks"] == 216 and mpc["replans"] == 216 / 3 and mpc["replan_ticks"] == 3
    # its error bar against the every-tick re-solve, on two pieces of its own length
    assert mpc["error_ticks"] == 216 and mpc["error_pieces"] == 2
    assert mpc["error_bar"] == max(abs(mpc["error_diff_0"]), abs(mpc["error_diff_1"])) > 0
    assert f"±{100 * mpc['error_bar']:.3f}%" in text
    compared = ("proposed", "lqr", "pjm", "lqr_designed", "proposed_designed")
    assert {f"regret_{c}" for c in compared} <= set(mpc)  # every causal column of the row
    for column in compared:
        j = mpc[f"objective_{column}"]
        assert mpc[f"regret_{column}"] == pytest.approx((j - mpc["objective"]) / mpc["objective"])
    # the bound is a bound: over 216 ticks no causal controller beats the hindsight MPC
    assert min(mpc[f"regret_{c}"] for c in compared) > 0
    # the designed columns' J is that of their own controllers, not a copy of the paper's
    assert mpc["objective_lqr_designed"] != mpc["objective_lqr"]
    markdown = (out / "table.md").read_text()
    assert " | regret proposed | " in markdown and " | regret proposed_designed | " in markdown
    head = (out / "table.csv").read_text().splitlines()[0]
    assert "mpc regret_proposed" in head and "mpc regret_lqr_designed" in head
    assert "mpc error_bar" in head and "mpc replan_ticks" in head
    assert f"±{100 * mpc['error_bar']:.3f}%" in markdown
    assert "regret lqr_designed" in text
    assert (out / "regret.png").stat().st_size > 10_000


@pytest.mark.parametrize("args, message", [
    (["--with-mpc", "--mpc-days", "0"], "--mpc-days 0.0: expected a positive"),
    (["--with-mpc", "--mpc-days", "0.51"], "replays 22,032 ticks, but"),
    (["--with-mpc", "--mpc-days", "1e-9"], "--mpc-days 1e-09: expected at least one tick of 2 s"),
    (["--mpc-days", "0.1"], "--mpc-days: only with --with-mpc"),
])
def test_table_with_mpc_bad_input(ace_file, tmp_path, capsys, args, message):
    out = tmp_path / "out"
    assert main(["table", *small_run(ace_file, "--out", str(out), "--no-cache", *args)]) == 2
    assert message in one_error_line(capsys)
    assert not out.exists()


def test_paper_improvements_match_the_papers_text():
    from agcctl.perftable.paper import PAPER_TABLE, paper_values
    from agcctl.perftable.report import improvement_pct

    # §IV: "reduce output ACE error by up to 10.74 % compared to LQR, and 10.68 % compared
    # to PJM ... SoC deviation by up to 48.92 % compared to LQR, and 33.09 % compared to PJM"
    best = {}
    for size in PAPER_TABLE:
        values = paper_values(size)
        for index in ("ace2_mean", "e2_mean"):
            for other in ("lqr", "pjm"):
                pct = improvement_pct(values["proposed"][index], values[other][index])
                best[index, other] = max(best.get((index, other), -np.inf), pct)
    assert round(best["ace2_mean", "lqr"], 2) == 10.74
    assert round(best["ace2_mean", "pjm"], 2) == 10.68
    assert round(best["e2_mean", "lqr"], 2) == 48.92
    assert round(best["e2_mean", "pjm"], 2) == 33.09
