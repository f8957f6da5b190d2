"""One set of controller options for every command, and one meaning of ``--controller lookup``.

A law registered from this module (``pgain``: RegD = clip(−K^D_p·P_ace, ±C_d), its gain the
config's ``lookup.kp``, so a second config file is a second gain set) is named on every
command that takes a controller, and joins the performance table as columns of its own;
``replay`` and the MPC's regrets run the same trained f_SoC as ``simulate`` and say so.
"""

from __future__ import annotations

import json
import shlex

import law_support
import numpy as np
import pandas as pd
import pytest
from conftest import write_ace_csv
from law_support import ProportionalController, ProportionalParams
from runtime_support import read_log, series

from agcctl.cli import main
from agcctl.cli.options import command_line_table, designed_gains
from agcctl.config import load_config
from agcctl.controllers import build_controller
from agcctl.controllers.lookup import shipped_table_path
from agcctl.data.ace import load_ace
from agcctl.fsoc_file import read_table_file
from agcctl.model.loop import Plant, PlantState
from agcctl.sim.simulate import simulate, simulate_reference
from runtime.messages import BesMessages, FrameQuantization

SIZE = "size-200mw-15min"
VIRTUAL = ["--interface", "virtual", "--local-emulator", "--no-progress", "--lockstep"]


class PgainParams(ProportionalParams):
    """The parameters of ``pgain``, a type of its own."""


class PgainController(ProportionalController):
    name = "pgain"
    params_type = PgainParams

    @classmethod
    def gain(cls, cfg):
        """K^D_p of the config: a second config file is a second gain set."""
        return cfg.lookup.kp


@pytest.fixture(scope="module", autouse=True)
def registered():
    yield from law_support.registered(PgainController)  # after agcctl.cli was imported


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("agcctl: error:") and "\n" not in err
    return err


@pytest.fixture(scope="module")
def ace_file(tmp_path_factory):
    """1.5 days of ACE-like data at 2 s: 1 training day, half a test day."""
    return write_ace_csv(tmp_path_factory.mktemp("data") / "ace.csv", 64_800, seed=11)


@pytest.fixture(scope="module")
def gentle(tmp_path_factory):
    """A second gain set of ``pgain`` for the same plant as SIZE: a config file of its own."""
    path = tmp_path_factory.mktemp("configs") / "gentle.toml"
    size = load_config(SIZE)  # the size's plant, another K^D_p
    assert size.lookup.kp != 0.25
    path.write_text(f"[bes]\npower_mw = {size.bes.power_mw}\nduration_min = "
                    f"{size.bes.duration_min}\n[lookup]\nkp = 0.25\n")
    return path


# ---------------------------------------------------------------------- one set of options
@pytest.mark.parametrize("command", [
    ["simulate", "--controller", "nope"],
    ["analyze", "--controller", "nope"],
    ["replay", "--controller", "nope", *VIRTUAL],
    ["mpc", "--compare", "pjm,nope"],
    ["table", "--controller", "nope=gentle.toml"],
    ["regress", "--controller", "nope"],
])
def test_an_unknown_controller_is_one_line_naming_the_registered_ones(tmp_path, capsys,
                                                                      monkeypatch, command):
    monkeypatch.chdir(tmp_path)
    assert main(command) == 2
    err = one_error_line(capsys)
    assert "unknown controller 'nope'; expected one of lookup, lqr, pjm, pgain" in err
    assert list(tmp_path.iterdir()) == []


def test_a_registered_law_runs_in_simulate_analyze_and_the_mpc_regrets(tmp_path, capsys,
                                                                       ace_file):
    out = tmp_path / "sim"
    assert main(["simulate", "--controller", "pgain", "--config", SIZE, "--data",
                 str(ace_file), "--split", "all", "--out", str(out)]) == 0
    cfg = load_config(SIZE)
    w = load_ace(str(ace_file), "all").values
    expected = simulate(build_controller(cfg, "pgain"), w, Plant.from_config(cfg),
                        PlantState.from_config(cfg))
    regd = pd.read_parquet(out / "series.parquet")["regd"].to_numpy()
    np.testing.assert_array_equal(regd, expected["regd"])
    assert "pgain" in capsys.readouterr().out
    assert main(["analyze", "--controller", "pgain", "--config", SIZE, "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["controller"] == "pgain" and len(report["poles"]) >= 4
    # no SoC feedback: the energy integrator stays a pole at z = 1 (marginal), unlike lookup
    assert report["spectral_radius"] == pytest.approx(1.0, abs=1e-9)
    mpc = tmp_path / "mpc"
    assert main(["mpc", "--config", SIZE, "--data", str(ace_file), "--split", "all",
                 "--days", "0.002", "--compare", "pgain,pjm", "--out", str(mpc),
                 "--no-progress"]) == 0
    regret = json.loads((mpc / "metrics.json").read_text())["regret"]
    assert list(regret) == ["pgain", "pjm"] and regret["pgain"]["regret"] > 0
    assert "pgain" in capsys.readouterr().out


# ---------------------------------------------------------------------- one meaning of lookup
def quantized_lookup(cfg, w, table):
    """The quantized simulation that a lock-step replay of ``w`` must equal bit for bit."""
    return simulate_reference(build_controller(cfg, "lookup", table), w, Plant.from_config(cfg),
                              PlantState.from_config(cfg),
                              quantize=FrameQuantization(BesMessages()))


def test_replay_and_simulate_run_the_same_shipped_fsoc_and_say_so(tmp_path, capsys):
    cfg = load_config(None)
    shipped = read_table_file(shipped_table_path(cfg)).f_soc
    said = command_line_table(cfg, None)[1]
    assert said.startswith("trained f_SoC shipped with agcctl")
    out = tmp_path / "replay"
    assert main(["replay", "--ticks", "1500", "--channel", "lookup-shipped", "--out",
                 str(out), *VIRTUAL]) == 0
    assert f"  {said}\n" in capsys.readouterr().out
    w = load_ace(None, None).values[:1500]  # the embedded test split, as replay reads it
    rows = read_log(out / "ticks.csv")
    np.testing.assert_array_equal(series(rows), quantized_lookup(cfg, w, shipped).data)
    # the placeholder f_SoC (what replay ran before) is another controller on these ticks
    assert not np.array_equal(series(rows), quantized_lookup(cfg, w, None).data)
    assert json.loads((out / "summary.json").read_text())["fsoc"] == said
    assert json.loads((out / "run.json").read_text())["fsoc"] == said
    sim = tmp_path / "sim"
    assert main(["simulate", "--out", str(sim)]) == 0
    assert f"  {said}\n" in capsys.readouterr().out
    assert json.loads((sim / "metrics.json").read_text())["fsoc"] == said


def test_replay_takes_fsoc_and_designed_gains_like_simulate(tmp_path, capsys):
    cfg = load_config(SIZE)
    w = load_ace(None, None).values[:300]
    designed, table, said = designed_gains(cfg)
    out = tmp_path / "designed"
    assert main(["replay", "--config", SIZE, "--gains", "designed", "--ticks", "300",
                 "--channel", "lookup-designed", "--out", str(out), *VIRTUAL]) == 0
    assert f"  {said}\n" in capsys.readouterr().out
    np.testing.assert_array_equal(series(read_log(out / "ticks.csv")),
                                  quantized_lookup(designed, w, table).data)
    fsoc = tmp_path / "flat.csv"
    fsoc.write_text("\n".join(["3.5"] * cfg.lookup.bins) + "\n")
    out = tmp_path / "file"
    assert main(["replay", "--config", SIZE, "--fsoc", str(fsoc), "--ticks", "300",
                 "--channel", "lookup-file", "--out", str(out), *VIRTUAL]) == 0
    np.testing.assert_array_equal(series(read_log(out / "ticks.csv")),
                                  quantized_lookup(cfg, w, np.full(cfg.lookup.bins, 3.5)).data)
    assert json.loads((out / "summary.json").read_text())["fsoc"] == f"f_SoC from {fsoc}"
    # a resume must run the same f_SoC
    assert main(["replay", "--config", SIZE, "--ticks", "300", "--channel", "lookup-file",
                 "--out", str(out), "--resume", *VIRTUAL]) == 2
    assert "the logged replay has fsoc = 'f_SoC from" in one_error_line(capsys)


def test_the_mpc_regret_of_lookup_runs_the_shipped_fsoc_and_says_so(tmp_path, capsys,
                                                                     ace_file):
    from agcctl.mpc.run import objective

    out = tmp_path / "mpc"
    assert main(["mpc", "--config", SIZE, "--data", str(ace_file), "--split", "all",
                 "--days", "0.002", "--compare", "lookup", "--out", str(out),
                 "--no-progress"]) == 0
    cfg = load_config(SIZE)
    table, said = command_line_table(cfg, None)
    assert f"  lookup: {said}\n" in capsys.readouterr().out
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["fsoc"] == said
    w = load_ace(str(ace_file), "all").values[:summary["ticks"]]
    run = simulate(build_controller(cfg, "lookup", table), w, Plant.from_config(cfg),
                   PlantState.from_config(cfg))
    assert summary["regret"]["lookup"]["objective"] == objective(run, summary["soc_weight"],
                                                                 cfg.bes.energy_mwh)
    assert main(["mpc", "--config", SIZE, "--compare", "pjm", "--gains", "designed"]) == 2
    assert "which --compare leaves out" in one_error_line(capsys)


def test_train_takes_the_designed_gains(ace_file, tmp_path, capsys):
    out = tmp_path / "designed.npz"
    assert main(["train", "--config", SIZE, "--gains", "designed", "--data", str(ace_file),
                 "--train-days", "1", "--stride", "60", "--soc-weight", "100", "--out",
                 str(out), "--no-progress"]) == 0
    designed, _, _ = designed_gains(load_config(SIZE))
    assert "  gains designed for the 2-s loop, K^D_p = " in capsys.readouterr().out
    trained = read_table_file(out).metadata["compatibility"]
    assert (trained["lookup.kp"], trained["lookup.ki_per_min"]) == (designed.lookup.kp,
                                                                    designed.lookup.ki_per_min)


# ---------------------------------------------------------------------- columns of your own
def small_table(ace_file, *extra):
    return ["--profile", "quick", "--data", str(ace_file), "--train-days", "1",
            "--sizes", SIZE, "--soc-weights", "10,100", "--no-progress", "--no-designed",
            "--no-cache", *extra]


def test_table_columns_of_registered_laws_with_their_configs(ace_file, gentle, tmp_path,
                                                             capsys):
    out = tmp_path / "table"
    assert main(["table", *small_table(ace_file, "--out", str(out), "--controller", "pgain",
                                       "--controller", f"pgain={gentle}", "--with-mpc",
                                       "--mpc-days", "0.005")]) == 0
    text = capsys.readouterr().out
    row = json.loads((out / "table.json").read_text())["rows"][0]
    assert list(row["metrics"]) == ["proposed", "lqr", "pjm", "pgain", "pgain-gentle", "mpc"]
    assert row["columns"] == {"pgain": {"controller": "pgain", "config": SIZE},
                              "pgain-gentle": {"controller": "pgain", "config": "gentle"}}
    # each column is its own gain set, run on the row's test split from its initial state
    from agcctl.perftable.profiles import PROFILES
    from agcctl.perftable.run import test_metrics

    pieces = PROFILES["quick"].split(ace_file, 1.0).test.pieces()
    assert row["metrics"]["pgain"] == test_metrics(load_config(SIZE), pieces, "pgain")
    assert row["metrics"]["pgain-gentle"] == test_metrics(load_config(gentle), pieces, "pgain")
    assert row["metrics"]["pgain"] != row["metrics"]["pgain-gentle"]
    mpc = row["metrics"]["mpc"]
    for column in ("pgain", "pgain-gentle"):
        j = mpc[f"objective_{column}"]
        assert mpc[f"regret_{column}"] == pytest.approx((j - mpc["objective"]) / mpc["objective"])
    assert "pgain-gentle" in text and "regret pgain-gentle" in text
    assert "ACE² pgain-gentle" in (out / "table.md").read_text()
    head = (out / "table.csv").read_text().splitlines()[0]
    assert "ace2_mean pgain-gentle" in head and "mpc regret_pgain-gentle" in head
    assert (out / f"pareto-{SIZE}.png").stat().st_size > 10_000
    assert (out / "regret.png").stat().st_size > 10_000


def test_regress_keeps_the_columns_of_a_users_nightly(ace_file, gentle, tmp_path, capsys):
    base = tmp_path / "nightly.json"
    common = ["regress", *small_table(ace_file)[:-2], "--baseline", str(base)]
    columns = ["--controller", f"pgain={gentle}"]
    assert main([*common, *columns, "--update-baseline"]) == 0
    row = json.loads(base.read_text())["rows"][0]
    assert "pgain-gentle" in row["metrics"] and row["columns"]["pgain-gentle"]["config"] == \
        "gentle"
    capsys.readouterr()
    assert main([*common, *columns]) == 0
    assert "no drift" in capsys.readouterr().out
    assert main(common) == 1  # the same run without the user's column is a drift
    text = capsys.readouterr().out
    hint = shlex.split(text.split("regenerate the baseline with: ")[1].splitlines()[0])
    assert "pgain-gentle" in text and hint == [  # every option of the run, so the same table
        "agcctl", "regress", "--profile", "quick", "--sizes", SIZE, "--data", str(ace_file),
        "--train-days", "1", "--soc-weights", "10,100", "--baseline", str(base),
        "--update-baseline"]
    changed = tmp_path / "v2" / "gentle.toml"  # the same column, other gains
    changed.parent.mkdir()
    changed.write_text(gentle.read_text().replace("kp = 0.25", "kp = 0.3"))
    assert main([*common, "--controller", f"pgain={changed}"]) == 1
    assert "metrics.pgain-gentle" in capsys.readouterr().out


def test_a_column_config_for_another_plant_is_refused_before_the_work(ace_file, tmp_path,
                                                                      capsys):
    other = tmp_path / "other.toml"
    other.write_text("[bes]\npower_mw = 250.0\nduration_min = 15.0\n")
    out = tmp_path / "table"
    assert main(["table", *small_table(ace_file, "--out", str(out), "--controller",
                                       f"pgain={other}")]) == 2
    err = one_error_line(capsys)
    assert f"--controller pgain=other: other is for another plant than {SIZE}" in err
    assert "bes.power_mw = 250.0 there, 200.0 in" in err
    assert not out.exists()
    assert main(["table", *small_table(ace_file, "--out", str(out), "--controller", "lqr")]) == 2
    assert "the table has a column 'lqr' already" in one_error_line(capsys)


def test_the_python_api_takes_the_same_name_config_pairs(ace_file, gentle):
    from agcctl.perftable.mpc_column import MpcColumn
    from agcctl.perftable.profiles import PROFILES
    from agcctl.perftable.report import columns, regret_columns, table_rows
    from agcctl.perftable.run import run_table

    data = PROFILES["quick"].split(ace_file, 1.0)
    run = run_table([load_config(SIZE)], data, PROFILES["quick"], tune=False,
                    controllers=[("pgain", None), ("pgain", load_config(gentle))],
                    extra_columns={"mpc": MpcColumn(days=0.002)})
    rows = table_rows(run)
    assert columns(rows) == ["proposed", "lqr", "pjm", "pgain", "pgain-gentle", "mpc"]
    assert regret_columns(rows) == ["proposed", "lqr", "pjm", "pgain", "pgain-gentle"]
