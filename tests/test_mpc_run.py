"""MPC replay products: the full-horizon oracle, the table column and ``agcctl mpc``."""

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest
from conftest import synthetic_w

from agcctl.cli import main
from agcctl.config import Config
from agcctl.controllers import build_controller
from agcctl.data.ace import load_ace
from agcctl.errors import AgcctlError
from agcctl.metrics import MAX_FALLBACK_SHARE, fallback_validity, invalid_reason
from agcctl.model.loop import Plant, PlantState
from agcctl.mpc.column import mpc_table_column
from agcctl.mpc.oracle import solve_oracle
from agcctl.mpc.run import objective, reference_warning, regret, simulate_mpc
from agcctl.sim.simulate import simulate
from agcctl.timebase import day_ticks

N = 30
TICKS = 120


def small_cfg(deadband: bool = True) -> Config:
    cfg = Config()
    gen = cfg.generator if deadband else dataclasses.replace(cfg.generator,
                                                             deadband_fraction=0.0)
    return dataclasses.replace(cfg, generator=gen,
                               mpc=dataclasses.replace(cfg.mpc, horizon_ticks=N))


@pytest.fixture(scope="module")
def w():
    return synthetic_w(TICKS + N + 1, seed=11)


def test_oracle_bounds_the_receding_horizon_mpc(w):
    cfg = small_cfg(deadband=False)
    oracle = solve_oracle(cfg, w[:TICKS + 1])
    mpc = simulate_mpc(cfg, w, TICKS)
    assert oracle.replay_objective <= mpc.objective
    # without a deadband the model is the plant: the plan does on the plant what it predicts
    np.testing.assert_allclose(oracle.plan.p_ace[:-1], oracle.replay["p_ace"][1:], atol=1e-2)
    assert oracle.plan.regd.shape == (TICKS,)
    assert oracle.stats.counts["solve_failures"] == 0
    assert oracle.objective == pytest.approx(
        np.mean(oracle.plan.p_ace ** 2) + 60.0 * oracle.e2_mean)


def test_oracle_keeps_the_mpc_weight_per_stage(monkeypatch):
    # 900 ticks of the first test day of the default data, max_iter cut with the span (a
    # day: 4,000): at the weight per stage of a day-long oracle at the unscaled cost scale
    # (96 times less than the MPC's) the solves stop unconverged, as that day's did
    from agcctl.mpc import oracle as oracle_module

    cfg = Config()
    cfg = dataclasses.replace(cfg, mpc=dataclasses.replace(cfg.mpc, max_iter=1000))
    w_day = load_ace(None, "test").values[:901]
    assert oracle_module.oracle_cost_scale(cfg, 900) == 2 * cfg.mpc.cost_scale
    solved = solve_oracle(cfg, w_day)
    assert solved.stats.counts["solve_failures"] == 0
    day = day_ticks(1.0, cfg.simulation.dt_s)
    monkeypatch.setattr(oracle_module, "oracle_cost_scale",
                        lambda cfg, n: cfg.mpc.cost_scale * n / day)
    with pytest.raises(AgcctlError, match="oracle: no pass solved .*maximum iterations"):
        solve_oracle(cfg, w_day)


def test_table_column_reports_means_ticks_counters_and_regrets(w):
    cfg = small_cfg()
    col = mpc_table_column(cfg, w, 60.0, n_ticks=TICKS - 10)
    assert col["ticks"] == TICKS - 10
    assert col["objective"] == pytest.approx(col["ace2_mean"] + 60.0 * col["e2_mean"])
    # a plan every mpc.table_replan_ticks ticks (the first one may take several passes)
    assert col["replan_ticks"] == cfg.mpc.table_replan_ticks == 3
    assert col["replans"] == -(-(TICKS - 10) // 3) and col.get("solve_failures", 0.0) == 0.0
    assert all(isinstance(v, float) for v in col.values())
    # each causal controller on the same ticks from the same state, with the given table
    table = np.full(cfg.lookup.bins, 30.0)
    pjm = simulate(build_controller(cfg, "pjm"), w[:TICKS - 10], Plant.from_config(cfg),
                   PlantState.from_config(cfg))
    j_pjm = objective(pjm, 60.0, cfg.bes.energy_mwh)
    assert col["objective_pjm"] == pytest.approx(j_pjm, rel=1e-12)
    assert col["regret_pjm"] == pytest.approx((j_pjm - col["objective"]) / col["objective"])
    other = mpc_table_column(cfg, w, 60.0, n_ticks=TICKS - 10, table=table)
    assert other["objective_lookup"] != col["objective_lookup"]
    assert other["objective_pjm"] == col["objective_pjm"]
    assert {f"regret_{c}" for c in ("lookup", "lqr", "pjm")} <= set(col)


def write_inputs(tmp_path, n, nan_at=None):
    cfg = tmp_path / "small.toml"
    cfg.write_text(f"[bes]\npower_mw = 200.0\nduration_min = 15.0\n[mpc]\nhorizon_ticks = {N}\n")
    w = synthetic_w(n, seed=5)
    if nan_at is not None:
        w[nan_at] = np.nan
    t = pd.date_range("2026-03-01", periods=n, freq="2s")
    data = tmp_path / "ace.csv"
    pd.DataFrame({"timestamp": t.strftime("%Y-%m-%d %H:%M:%S"), "ace_mw": w}).to_csv(
        data, index=False)
    return cfg, data


def test_cli_writes_series_metrics_counters_and_regret(tmp_path, capsys):
    cfg, data = write_inputs(tmp_path, 200)
    out = tmp_path / "out"
    days = 150 * 2.0 / 86400
    assert main(["mpc", "--config", str(cfg), "--data", str(data), "--days", str(days),
                 "--out", str(out), "--compare", "pjm,lookup", "--no-progress",
                 "--oracle"]) == 0
    series = pd.read_parquet(out / "series.parquet")
    assert len(series) == 150 and "regd" in series
    summary = json.loads((out / "metrics.json").read_text())
    assert summary["ticks"] == 150 and set(summary["regret"]) == {"pjm", "lookup"}
    assert summary["mpc"]["solves"] >= 150 and "tick_p99_ms" in summary["mpc"]
    assert summary["metrics"]["ace2_mean"] == pytest.approx(np.mean(series["p_ace"] ** 2))
    assert summary["valid"] is True and summary["fallback_share"] == 0.0
    oracle = summary["oracle"]  # its gap to the receding-horizon run's J on the same ticks
    assert oracle["gap_to_mpc"] == pytest.approx(
        (oracle["replay_objective"] - summary["metrics"]["objective"])
        / summary["metrics"]["objective"], rel=1e-12)
    said = capsys.readouterr()
    assert "regret" in said.out and summary["mpc"].get("solve_failures", 0) == 0
    assert f"{100 * oracle['gap_to_mpc']:+.2f} % from the MPC's J" in said.out
    assert "warning" not in said.err


def failing_solver(monkeypatch, max_iter=2):
    """OSQP settings under which no solve converges (the config refuses such a max_iter)."""
    from agcctl.mpc import controller

    real = controller.osqp_settings
    monkeypatch.setattr(controller, "osqp_settings",
                        lambda cfg: dataclasses.replace(real(cfg), max_iter=max_iter,
                                                        check_termination=1))


def test_cli_marks_a_run_of_fallbacks_invalid(tmp_path, capsys, monkeypatch):
    cfg, data = write_inputs(tmp_path, 200)
    failing_solver(monkeypatch)
    days = 150 * 2.0 / 86400
    assert main(["mpc", "--config", str(cfg), "--data", str(data), "--days", str(days),
                 "--out", str(tmp_path / "out"), "--compare", "pjm", "--no-progress"]) == 0
    summary = json.loads((tmp_path / "out" / "metrics.json").read_text())
    moves = sum(summary["mpc"].get(f"fallback_{k}_moves", 0) for k in ("plan", "pjm"))
    assert moves == 150
    assert summary["valid"] is False and summary["fallback_share"] == 1.0
    assert summary["invalid"].startswith("150 of 150 moves (100 %) were fallbacks")
    said = capsys.readouterr()
    assert "INVALID: 150 of 150 moves" in said.out
    err = said.err.strip()
    assert err.startswith("agcctl: warning: 150 of 150 moves were fallbacks") and "\n" not in err
    assert "J is not the MPC reference's" in err


def test_validity_by_the_share_of_fallback_moves():
    assert fallback_validity({}, 100) == {"fallback_share": 0.0, "valid": 1.0}
    ticks = round(1 / MAX_FALLBACK_SHARE)
    at = fallback_validity({"fallback_plan_moves": 1.0}, ticks)
    assert at["valid"] == 1.0 and invalid_reason(at, ticks) is None
    over = fallback_validity({"fallback_plan_moves": 1.0, "fallback_pjm_moves": 1.0}, ticks)
    assert over["valid"] == 0.0 and over["fallback_share"] == 2 * MAX_FALLBACK_SHARE
    assert invalid_reason(over, ticks).startswith("2 of 100 moves (2 %) were fallbacks")


def test_table_column_of_fallbacks_is_marked_invalid(monkeypatch):
    from agcctl.perftable.report import format_text, invalid_mpc, to_csv, to_markdown

    cfg, w = small_cfg(), synthetic_w(TICKS + N, seed=2)
    good = mpc_table_column(cfg, w, 60.0, n_ticks=TICKS)
    assert good["valid"] == 1.0 and good["fallback_share"] == 0.0
    failing_solver(monkeypatch)
    col = mpc_table_column(cfg, w, 60.0, n_ticks=TICKS)
    assert col["valid"] == 0.0 and col["fallback_share"] == 1.0
    col = {k.replace("_lookup", "_proposed"): v for k, v in col.items()}  # a table row's names
    row = {"label": "200MW/15min", "size": "size-200mw-15min", "soc_weight": 60.0,
           "metrics": {"proposed": {}, "lqr": {}, "pjm": {}, "mpc": col},
           "improvement_pct": {i: {"lqr": 0.0, "pjm": 0.0} for i in ("ace2_mean", "e2_mean")},
           "paper": None, "paper_improvement_pct": None}
    [line] = invalid_mpc([row])
    assert line.startswith("INVALID: 200MW/15min: the mpc column: 120 of 120 moves")
    assert line in format_text([row]) and f"**{line}**" in to_markdown([row])
    assert "120 INVALID" in format_text([row])
    head, values = to_csv([row]).splitlines()
    assert dict(zip(head.split(","), values.split(",")))["mpc valid"] == "0.0"
    row["metrics"]["mpc"] = good
    assert invalid_mpc([row]) == [] and "INVALID" not in format_text([row])


def test_regret_where_the_mpc_objective_is_zero():
    assert regret(3.0, 2.0) == 0.5
    assert regret(0.0, 0.0) == 0.0
    assert regret(1e-9, 0.0) == float("inf")


def test_cli_on_zero_ace_reports_zero_regrets(tmp_path, capsys):
    cfg, data = write_inputs(tmp_path, 200)
    t = pd.date_range("2026-03-01", periods=200, freq="2s")
    pd.DataFrame({"timestamp": t.strftime("%Y-%m-%d %H:%M:%S"), "ace_mw": 0.0}).to_csv(
        data, index=False)
    days = 150 * 2.0 / 86400
    assert main(["mpc", "--config", str(cfg), "--data", str(data), "--days", str(days),
                 "--out", str(tmp_path / "out"), "--compare", "pjm,lqr", "--no-progress"]) == 0
    summary = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert summary["metrics"]["objective"] == 0.0
    assert [row["regret"] for row in summary["regret"].values()] == [0.0, 0.0]
    assert capsys.readouterr().err == ""


def test_reference_warning_names_the_rivals_that_beat_the_mpc_and_fallbacks_come_first():
    cfg = Config()
    assert reference_warning(cfg, 10.0, {"pjm": 30.0, "lqr": 10.0}, {}, 100) is None
    said = reference_warning(cfg, 10.0, {"pjm": 30.0, "lqr": 9.5, "lookup": 2.0}, {}, 100)
    assert said.startswith("lqr (J = 9.5), lookup (J = 2) beat the MPC reference (J = 10 MW²) "
                           "on these 100 ticks: here it is no bound")
    assert "pjm" not in said and "generator deadband (2 MW)" in said and "\n" not in said
    fell = reference_warning(cfg, 10.0, {"lqr": 9.5}, {"fallback_pjm_moves": 3.0}, 100)
    assert fell.startswith("3 of 100 moves were fallbacks after failed solves")


def test_cli_warns_when_a_causal_controller_beats_the_mpc(tmp_path, capsys):
    # a slow 10 MW sine: the generator deadband (2 MW), which the plan leaves out after the
    # next tick, holds Pg where the 15-minute plan expects it to move; PJM and LQR end up
    # below the MPC (measured in docs/mpc.md, 'When the MPC is no bound')
    cfg = tmp_path / "slow.toml"
    cfg.write_text("[bes]\npower_mw = 200.0\nduration_min = 15.0\n")
    n = 43 + 451
    t = pd.date_range("2026-03-01", periods=n, freq="2s")
    w = 10.0 * np.sin(2 * np.pi * np.arange(n) * 2.0 / 43_200)
    data = tmp_path / "slow.csv"
    pd.DataFrame({"timestamp": t.strftime("%Y-%m-%d %H:%M:%S"), "ace_mw": w}).to_csv(
        data, index=False)
    days = 43 * 2.0 / 86400
    assert main(["mpc", "--config", str(cfg), "--data", str(data), "--days", str(days),
                 "--out", str(tmp_path / "out"), "--compare", "pjm,lqr", "--no-progress"]) == 0
    summary = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert summary["ticks"] == 43 and summary["mpc"].get("fallback_pjm_moves", 0) == 0
    assert max(row["regret"] for row in summary["regret"].values()) < 0
    err = capsys.readouterr().err.strip()
    assert err.startswith("agcctl: warning: pjm (J = ") and "\n" not in err
    assert ", lqr (J = " in err and "beat the MPC reference" in err and "no bound" in err


def test_table_warns_per_size_whose_mpc_column_is_no_bound(capsys):
    from types import SimpleNamespace

    from agcctl.cli.table import _warn_no_bound

    cfg = Config()
    good = {"objective": 5.0, "ticks": 10.0, "objective_proposed": 6.0, "objective_lqr": 7.0,
            "objective_pjm": 8.0}
    bad = {**good, "objective_lqr": 4.0}
    run = SimpleNamespace(sizes=[SimpleNamespace(cfg=cfg, metrics={"mpc": good}),
                                 SimpleNamespace(cfg=cfg, metrics={"mpc": bad}),
                                 SimpleNamespace(cfg=cfg, metrics={})])
    _warn_no_bound(run)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith(f"agcctl: warning: {cfg.name}: lqr (J = 4) beat the MPC reference")


@pytest.mark.parametrize("extra, message", [
    (["--days", "1"], "needs 43230 ticks of ACE, but the data have 200"),
    (["--soc-weight", "-1"], "--soc-weight -1.0: expected a number >= 0"),
    (["--compare", "pjm,magic"], "unknown controller"),
    (["--compare", ""], "--compare '': expected some of lookup, lqr, pjm or none"),
    (["--compare", "pjm,,lqr"], "--compare 'pjm,,lqr': item 2 is empty; expected some of"),
    (["--days", "0"], "--days 0.0: expected a positive number"),
])
def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, capsys, extra, message):
    cfg, data = write_inputs(tmp_path, 200)
    out = tmp_path / "out"
    args = ["mpc", "--config", str(cfg), "--data", str(data), "--out", str(out),
            "--days", "0.001", *extra]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not out.exists()


def test_cli_nan_in_the_data_is_an_error(tmp_path, capsys):
    cfg, data = write_inputs(tmp_path, 200, nan_at=120)
    assert main(["mpc", "--config", str(cfg), "--data", str(data), "--days", "0.001",
                 "--out", str(tmp_path / "out")]) == 2
    assert "agcctl: error:" in capsys.readouterr().err
