"""The error bar of the table's MPC column: its replan interval against the every-tick re-solve."""

import dataclasses

import numpy as np
import pytest
from conftest import synthetic_w

from agcctl.config import Config
from agcctl.mpc.column import held_past_end, mpc_table_column
from agcctl.mpc.error_bar import error_pieces
from agcctl.mpc.run import simulate_mpc

N = 30
PIECE = 40
"""Ticks of a piece: mpc.error_days below."""


def small_cfg(replan: int = 3, error_ticks: int = PIECE) -> Config:
    cfg = Config()
    return dataclasses.replace(cfg, mpc=dataclasses.replace(
        cfg.mpc, horizon_ticks=N, table_replan_ticks=replan,
        error_days=error_ticks * cfg.simulation.dt_s / 86400))


def test_pieces_are_the_first_and_the_later_whole_one_of_largest_ace2():
    w = np.ones(5 * PIECE + N)
    w[3 * PIECE + 7] = 9.0
    assert error_pieces(w, PIECE, N) == [0, 3 * PIECE]
    w[1 * PIECE] = 9.0  # a tie: the earlier
    assert error_pieces(w, PIECE, N) == [0, PIECE]
    w[5 * PIECE + 3] = 99.0  # past the last piece whose horizon fits: no piece there
    assert error_pieces(w, PIECE, N) == [0, PIECE]
    assert error_pieces(w[:2 * PIECE + N - 1], PIECE, N) == [0]


def test_error_bar_is_the_larger_difference_of_two_independent_replays():
    cfg = small_cfg()
    w = synthetic_w(4 * PIECE + N, seed=3)
    w[2 * PIECE:3 * PIECE] *= 3.0  # the piece of largest ACE²
    col = mpc_table_column(cfg, w, 60.0, n_ticks=PIECE)
    assert col["error_ticks"] == PIECE and col["error_pieces"] == 2
    assert (col["error_start_0"], col["error_start_1"]) == (0, 2 * PIECE)
    diffs, first = [], None
    for start in (0, 2 * PIECE):
        piece = w[start:start + PIECE + N]
        j = {m: simulate_mpc(dataclasses.replace(cfg, mpc=dataclasses.replace(
            cfg.mpc, replan_ticks=m)), piece, PIECE, soc_weight=60.0).objective for m in (1, 3)}
        diffs.append((j[3] - j[1]) / j[1])
        first = first or j[3]
    assert [col["error_diff_0"], col["error_diff_1"]] == pytest.approx(diffs, rel=1e-12)
    assert col["error_bar"] == max(abs(d) for d in diffs) > 0  # m = 3 does move J
    assert first == col["objective"]  # the column's own span is the first piece at m = 3
    longer = mpc_table_column(cfg, w, 60.0, n_ticks=2 * PIECE)
    assert longer["error_ticks"] == PIECE and longer["error_diff_0"] == col["error_diff_0"]


def test_every_tick_column_has_no_error_and_replays_no_piece(monkeypatch):
    from agcctl.mpc import column

    cfg = small_cfg(replan=1)
    w = synthetic_w(4 * PIECE + N, seed=3)
    calls = []
    original = column.simulate_mpc
    monkeypatch.setattr(column, "simulate_mpc",
                        lambda *a, **k: calls.append(a) or original(*a, **k))
    col = mpc_table_column(cfg, w, 60.0, n_ticks=PIECE)
    assert len(calls) == 1 and col["error_bar"] == 0.0 and col["error_pieces"] == 0
    assert col["replans"] == PIECE


def test_a_column_over_the_whole_split_holds_the_last_ace_for_its_last_plans():
    w = synthetic_w(3 * PIECE, seed=4)
    held = held_past_end(w, len(w), N)
    assert len(held) == len(w) + N and (held[len(w):] == w[-1]).all()
    assert held[:len(w)].tolist() == w.tolist()
    assert held_past_end(w, len(w) - N, N) is w
    col = mpc_table_column(small_cfg(), w, 60.0, n_ticks=len(w))
    assert col["ticks"] == len(w) and col["error_pieces"] == 2  # the pieces' horizons fit
    assert col.get("solve_failures", 0.0) == 0.0
