"""The MPC column planned as independent replays: chained, or day pieces with warm-ups."""

import dataclasses

import numpy as np
import pytest
from conftest import synthetic_w

from agcctl.config import Config
from agcctl.mpc.column import MpcPiece, column_plan, mpc_table_column, piece_ace, replay_piece

N = 30


def cfg_of(piece_ticks: int = 0, warmup: int = 10, error_ticks: int = 40) -> Config:
    cfg = Config()
    day = 86400 / cfg.simulation.dt_s
    return dataclasses.replace(cfg, mpc=dataclasses.replace(
        cfg.mpc, horizon_ticks=N, piece_days=piece_ticks / day, warmup_ticks=warmup,
        error_days=error_ticks / day))


def test_a_plan_cuts_the_span_into_pieces_with_warm_ups_and_runs_each_replay_once():
    w = synthetic_w(200 + N, seed=2)
    plan = column_plan(cfg_of(piece_ticks=40), w, 100)
    assert plan.column == (MpcPiece(0, 40, 0, 3), MpcPiece(40, 40, 10, 3),
                           MpcPiece(80, 20, 10, 3))
    starts = [at_m.start for at_m, _ in plan.error]
    assert starts[0] == 0 and len(starts) == 2
    # the first error piece at m is the column's first piece: replayed once
    assert plan.replays.count(MpcPiece(0, 40, 0, 3)) == 1
    assert len(plan.replays) == 3 + 3
    chained = column_plan(cfg_of(), w, 100)
    assert chained.column == (MpcPiece(0, 100, 0, 3),)


def test_the_pieced_column_is_its_pieces_kept_ticks_and_the_first_is_the_chained_start():
    w = synthetic_w(200 + N, seed=2)
    cfg = cfg_of(piece_ticks=40)
    col = mpc_table_column(cfg, w, 60.0, n_ticks=100)
    assert (col["ticks"], col["pieces"], col["warmup_ticks"]) == (100, 3, 10)
    kept = [replay_piece(cfg, piece_ace(cfg, w, p), 60.0, p) for p in column_plan(
        cfg, w, 100).column]
    assert [len(r.p_ace) for r in kept] == [40, 40, 20]  # the warm-ups are dropped
    p_ace = np.concatenate([r.p_ace for r in kept])
    soc = np.concatenate([r.soc for r in kept])
    j = np.mean(p_ace ** 2) + 60.0 * np.mean((soc - cfg.bes.energy_mwh / 2) ** 2)
    assert col["objective"] == pytest.approx(j, rel=1e-12)
    chained = replay_piece(cfg, piece_ace(cfg, w, MpcPiece(0, 100, 0, 3)), 60.0,
                           MpcPiece(0, 100, 0, 3))
    np.testing.assert_array_equal(kept[0].p_ace, chained.p_ace[:40])
    # a warm-up from the initial state makes the later pieces differ from the chained run
    assert not np.array_equal(kept[1].p_ace, chained.p_ace[40:80])
    whole = mpc_table_column(cfg_of(), w, 60.0, n_ticks=100)
    assert whole["pieces"] == 1 and whole["objective"] != col["objective"]
    assert whole["objective_pjm"] == col["objective_pjm"]  # the causal ones run chained


@pytest.mark.slow
def test_an_hour_of_warm_up_puts_day_pieces_within_the_error_bar_of_the_chained_column():
    # the shipped default (m, warm-up) on the first two test days of the default data, the
    # size at its shipped w_e (300); the bound is m = 3's error bar measured on the first
    # test day at that w_e (docs/mpc.md, 'The error bar of the table's column': −6.5e-5)
    import json
    from pathlib import Path

    from agcctl.config import load_config
    from agcctl.data.ace import load_ace
    from agcctl.timebase import day_ticks

    size = "size-200mw-15min"
    root = Path(__file__).resolve().parents[1]
    row = next(r for r in json.loads((root / "data" / "baseline" / "table-full.json")
                                     .read_text(encoding="utf-8"))["rows"] if r["size"] == size)
    cfg = load_config(size)
    cfg = dataclasses.replace(cfg, mpc=dataclasses.replace(cfg.mpc, piece_days=1.0))
    w = load_ace(None, "test").values
    day = day_ticks(1.0, cfg.simulation.dt_s)
    pieces = column_plan(cfg, w, 2 * day).column
    assert [(p.start, p.warmup) for p in pieces] == [(0, 0), (day, cfg.mpc.warmup_ticks)]
    chained = MpcPiece(0, 2 * day, 0, cfg.mpc.table_replan_ticks)
    whole = replay_piece(cfg, piece_ace(cfg, w, chained), row["soc_weight"], chained)
    later = replay_piece(cfg, piece_ace(cfg, w, pieces[1]), row["soc_weight"], pieces[1])

    def j(p_ace, soc):
        return np.mean(p_ace ** 2) + row["soc_weight"] * np.mean(
            (soc - cfg.bes.energy_mwh / 2) ** 2)

    j_chained = j(whole.p_ace, whole.soc)
    j_pieced = j(np.concatenate([whole.p_ace[:day], later.p_ace]),
                 np.concatenate([whole.soc[:day], later.soc]))
    assert row["soc_weight"] == 300.0
    assert abs(j_pieced - j_chained) / j_chained < 6.5e-5
