"""The error bar of the table's MPC column: its replan interval against the every-tick re-solve.

The column replans every ``mpc.table_replan_ticks`` = m ticks, a fraction 1/m of the
solves of the every-tick re-solve (``replan_ticks`` = 1, the reference of ``agcctl mpc``).
How far that moves J is measured, per size, on two pieces of the test split, each replayed
from the configuration's initial state both ways:

* the first piece (the column's own first ticks), and
* of the later pieces, the one with the largest mean uncorrected ACE² (ties: the earliest),

each ``mpc.error_days`` long (at most the column's span) and whole: a piece is one of the
consecutive blocks of that length from the start of the split whose horizon still fits in
the data. The error bar is the larger relative difference |J_m − J_1| / J_1 of the two
(docs/mpc.md, 'The error bar of the table's column'), measured by
:func:`agcctl.mpc.column.join_column` from the pieces of
:func:`agcctl.mpc.column.column_plan`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agcctl.metrics import ace2_mean

__all__ = ["ErrorBar", "error_pieces"]


def error_pieces(w_test: np.ndarray, piece_ticks: int, horizon_ticks: int) -> list[int]:
    """Start ticks of the pieces that measure the error bar.

    Args:
        w_test: Uncorrected ACE of the test split (MW).
        piece_ticks: Length of a piece (ticks).
        horizon_ticks: The MPC's horizon N (a piece reads N ticks past its end).

    Returns:
        ``[0]`` and, where a later whole piece fits, the start of the one with the largest
        mean ACE²: ``[0, start]``.
    """
    blocks = (len(w_test) - horizon_ticks) // piece_ticks
    if blocks < 2:
        return [0]
    w = np.asarray(w_test, dtype=float)
    means = [ace2_mean(w[i * piece_ticks:(i + 1) * piece_ticks]) for i in range(1, blocks)]
    return [0, (1 + int(np.argmax(means))) * piece_ticks]


@dataclass(frozen=True)
class ErrorBar:
    """The measured error bar of the MPC column.

    Attributes:
        replan_ticks: The column's replan interval m.
        piece_ticks: Length of each piece (ticks).
        starts: Start tick of each piece in the test split.
        objectives: J of the column's setting on each piece (MW²).
        references: J of the every-tick re-solve on each piece (MW²).
    """

    replan_ticks: int
    piece_ticks: int
    starts: tuple[int, ...]
    objectives: tuple[float, ...]
    references: tuple[float, ...]

    @property
    def differences(self) -> tuple[float, ...]:
        """(J_m − J_1) / J_1 per piece (0 where both are 0)."""
        return tuple(0.0 if j1 == jm else (jm - j1) / j1
                     for jm, j1 in zip(self.objectives, self.references, strict=True))

    @property
    def value(self) -> float:
        """The error bar: the largest |(J_m − J_1) / J_1| over the pieces (0 without any)."""
        return max((abs(d) for d in self.differences), default=0.0)

    def metrics(self) -> dict[str, float]:
        """The figures a table row's MPC column carries (``error_bar``, ``error_…``)."""
        out = {"replan_ticks": float(self.replan_ticks), "error_bar": self.value,
               "error_ticks": float(self.piece_ticks), "error_pieces": float(len(self.starts))}
        for i, (start, diff) in enumerate(zip(self.starts, self.differences, strict=True)):
            out[f"error_start_{i}"] = float(start)
            out[f"error_diff_{i}"] = diff
        return out
