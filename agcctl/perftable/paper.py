"""The paper's Table I (docs/regression.md), for side-by-side display only (not a target)."""

from __future__ import annotations

__all__ = ["PAPER_CONTROLLERS", "PAPER_TABLE", "paper_values"]

PAPER_CONTROLLERS = ("proposed", "lqr", "pjm")
"""Column order of the paper's table."""

PAPER_TABLE: dict[str, dict[str, tuple[float, float, float]]] = {
    "size-200mw-15min": {"ace2_k": (32.6, 34.3, 36.5), "e2": (110.7, 101.9, 116.1)},
    "size-200mw-20min": {"ace2_k": (31.0, 32.4, 33.9), "e2": (152.3, 160.1, 174.7)},
    "size-200mw-30min": {"ace2_k": (29.5, 29.8, 30.6), "e2": (216.4, 310.9, 323.4)},
    "size-200mw-60min": {"ace2_k": (24.5, 26.4, 26.3), "e2": (730.3, 1015.7, 1008.6)},
    "size-300mw-15min": {"ace2_k": (28.6, 29.8, 31.3), "e2": (158.7, 206.5, 176.7)},
    "size-400mw-15min": {"ace2_k": (26.6, 29.8, 28.8), "e2": (189.2, 370.4, 218.9)},
}
"""Mean P_ace² (×10³ MW²) and mean e² (MWh²) per size, in :data:`PAPER_CONTROLLERS` order."""


def paper_values(size: str) -> dict[str, dict[str, float]] | None:
    """``{controller: {"ace2_mean": MW², "e2_mean": MWh²}}`` of a size, None if not in the paper."""
    row = PAPER_TABLE.get(size)
    if row is None:
        return None
    return {name: {"ace2_mean": row["ace2_k"][i] * 1e3, "e2_mean": row["e2"][i]}
            for i, name in enumerate(PAPER_CONTROLLERS)}
