"""The MPC column chained against in day pieces with warm-ups: how long a warm-up must be.

For each size, replays the first ``--days`` test days of the default data as the table's
MPC column does (its replan interval ``mpc.table_replan_ticks``, the size's w_e from the
shipped full baseline): once chained from the config's initial state, and in pieces of one
day, each later piece after a warm-up of W ticks from that same initial state (dropped),
for each W of ``--warmups``. The first piece is the chained run's first day itself, so it is
not replayed again. Prints J of each and the relative difference pieced − chained, the
replays one process per size side by side. The last line is for tracking::

    mpc_pieces: days=… warmups=… worst_rel_diff=<per warm-up, over the sizes>
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from agcctl.config import load_config
from agcctl.data.ace import load_ace
from agcctl.mpc.column import (
    MpcPiece,
    PieceResult,
    column_plan,
    piece_ace,
    replay_piece,
)
from agcctl.mpc.run import series_objective
from agcctl.perftable.regress import baseline_path
from agcctl.timebase import day_ticks


def objective(cfg, soc_weight: float, results: list[PieceResult]) -> float:
    """J over the pieces' kept ticks, as one series."""
    return series_objective(np.concatenate([r.p_ace for r in results]),
                            np.concatenate([r.soc for r in results]), soc_weight,
                            cfg.bes.energy_mwh)


def measure(size: str, soc_weight: float, days: int, warmups: list[int]) -> dict:
    """Chained J and pieced J per warm-up of one size."""
    cfg = load_config(size)
    w = load_ace(None, "test").values
    day = day_ticks(1.0, cfg.simulation.dt_s)
    chained = column_plan(cfg, w, days * day).column
    assert len(chained) == 1
    whole = replay_piece(cfg, piece_ace(cfg, w, chained[0]), soc_weight, chained[0])
    first = PieceResult(whole.p_ace[:day], whole.soc[:day], {})
    j_chained = objective(cfg, soc_weight, [whole])
    pieced = {}
    for warmup in warmups:
        pieces = [first]
        for start in range(day, days * day, day):
            piece = MpcPiece(start, day, warmup, cfg.mpc.table_replan_ticks)
            pieces.append(replay_piece(cfg, piece_ace(cfg, w, piece), soc_weight, piece))
        pieced[warmup] = objective(cfg, soc_weight, pieces)
    return {"size": size, "chained": j_chained, "pieced": pieced}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="size-200mw-15min,size-400mw-15min")
    parser.add_argument("--days", type=int, default=2)
    parser.add_argument("--warmups", default="0,450,1800", help="warm-up lengths (ticks)")
    args = parser.parse_args()
    sizes = args.sizes.split(",")
    warmups = [int(x) for x in args.warmups.split(",")]
    rows = {row["size"]: row for row in json.loads(
        baseline_path("full").read_text(encoding="utf-8"))["rows"]}
    with ProcessPoolExecutor(len(sizes)) as pool:
        found = list(pool.map(measure, sizes, [rows[s]["soc_weight"] for s in sizes],
                              [args.days] * len(sizes), [warmups] * len(sizes)))
    worst = {warmup: 0.0 for warmup in warmups}
    for row in found:
        cfg = load_config(row["size"])
        print(f"{row['size']} (w_e {rows[row['size']]['soc_weight']:g}, m = "
              f"{cfg.mpc.table_replan_ticks}): chained J {row['chained']:,.2f} MW² over "
              f"{args.days} days")
        for warmup, j in row["pieced"].items():
            diff = (j - row["chained"]) / row["chained"]
            worst[warmup] = max(worst[warmup], abs(diff))
            print(f"  pieces of 1 day, warm-up {warmup:5d} ticks: J {j:,.2f} MW²  "
                  f"pieced − chained {diff:+.2e}")
    print(f"mpc_pieces: days={args.days} warmups={','.join(map(str, warmups))} worst_rel_diff="
          + ",".join(f"{worst[w]:.2e}" for w in warmups))


if __name__ == "__main__":
    main()
