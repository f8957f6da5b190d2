"""Uncorrected-ACE input for a run: the embedded synthetic dataset or a user file."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from agcctl.config import SPLITS
from agcctl.data.eras import DEFAULT_ERA
from agcctl.data.readers import read_signals, segment_starts
from agcctl.data.synthetic import default_dataset, train_test_split
from agcctl.errors import DataError
from agcctl.timebase import STEP_S

__all__ = ["AceSeries", "TRAIN_DAYS", "load_ace", "load_ace_frame", "synthetic_frame"]

TRAIN_DAYS = 30.0
"""Default training length (days): the paper trains on 30 days and tests on 15."""


@dataclass(frozen=True)
class AceSeries:
    """An uncorrected-ACE series at the 2-s tick: one contiguous piece, or several.

    Attributes:
        values: ACE per tick (MW), float64, the pieces one after the other.
        start: Timestamp of the first tick.
        source: Human-readable origin (file name or "synthetic 2020 surrogate").
        split: The part of the data it is (``train``, ``test``, ``all`` or a named split).
        breaks: Positions in ``values`` where a new contiguous piece starts (after a gap in
            time); empty for one contiguous series.
    """

    values: np.ndarray
    start: pd.Timestamp
    source: str
    split: str
    breaks: tuple[int, ...] = ()

    @classmethod
    def from_frame(cls, frame: pd.DataFrame, source: str, split: str) -> AceSeries:
        """The series of a frame with column ``ace_mw`` on a DatetimeIndex (gaps = breaks)."""
        return cls(frame["ace_mw"].to_numpy(dtype=np.float64), frame.index[0], source, split,
                   tuple(int(b) for b in segment_starts(frame.index)))

    def pieces(self) -> list[np.ndarray]:
        """The contiguous pieces of ``values``, in time order."""
        return np.split(self.values, list(self.breaks))


def synthetic_frame(era: str = DEFAULT_ERA, n_days: float = 45) -> tuple[pd.DataFrame, str]:
    """The embedded synthetic dataset of an era, and its name.

    Args:
        era: Whose surrogate (:mod:`agcctl.data.eras`).
        n_days: Length (days); 45 = the paper's 30 training + 15 test days.

    Returns:
        ``(frame, source)``: a frame with a 2-s DatetimeIndex and column ``ace_mw``, and
        ``"synthetic <era> surrogate"``.

    Raises:
        DataError: If the surrogate is not sampled at the readers' 2-s step (the tick of
            every config).

    """
    frame, source = default_dataset(n_days=n_days, era=era), f"synthetic {era} surrogate"
    steps = np.unique(np.diff(frame.index.to_numpy()))
    if steps.size != 1 or steps[0] != np.timedelta64(STEP_S, "s"):
        raise DataError(f"{source}: time step {steps[0] / np.timedelta64(1, 's'):g} s "
                        f"(sampling.dt_s of its parameter file), expected {STEP_S} s, the "
                        "step of every ACE series and of simulation.dt_s")
    return frame, source


def load_ace_frame(data: str | Path | None, allow_segments: bool = False,
                   era: str = DEFAULT_ERA) -> tuple[pd.DataFrame, str]:
    """Load an ACE frame: the synthetic default dataset, or a validated file with ``ace_mw``.

    Args:
        data: Path of a canonical long file (CSV or parquet with ``timestamp`` and
            ``ace_mw``), or None for the embedded synthetic dataset.
        allow_segments: Accept a file with gaps in time (several contiguous pieces).
        era: Whose synthetic dataset, for ``data`` None (:func:`synthetic_frame`).

    Returns:
        ``(frame, source)``: a frame with a 2-s DatetimeIndex and column ``ace_mw``.

    Raises:
        DataError: If the file is unreadable, fails validation, has no ``ace_mw`` column or
            is not one contiguous series (unless ``allow_segments``), or as
            :func:`synthetic_frame`.
    """
    if data is None:
        return synthetic_frame(era)
    signals = read_signals(data)
    if "ace_mw" not in signals.frame.columns:
        raise DataError(
            f"{data}: no ace_mw column (found {', '.join(signals.frame.columns)}); "
            "simulation needs uncorrected ACE in MW"
        )
    segments = signals.segments()
    if len(segments) > 1 and not allow_segments:
        raise DataError(f"{data}: ACE has {len(segments)} separate segments; a run needs "
                        "one contiguous series")
    return signals.frame[["ace_mw"]], Path(data).name


def load_ace(data: str | Path | None, split: str | None = None,
             train_days: float = TRAIN_DAYS, era: str = DEFAULT_ERA) -> AceSeries:
    """Load the ACE series of a run.

    Args:
        data: File path, or None for the embedded synthetic dataset.
        split: ``train``, ``test`` or ``all``; None means ``test`` for the default data and
            ``all`` for a user file.
        train_days: Length of the training part (days).
        era: Whose synthetic dataset, for ``data`` None (:mod:`agcctl.data.eras`).

    Returns:
        The selected contiguous series.

    Raises:
        DataError: On bad data, or if the selected part is empty.
    """
    frame, source = load_ace_frame(data, era=era)
    split = split or ("test" if data is None else "all")
    if split not in SPLITS:
        raise DataError(f"unknown split {split!r}; expected one of {', '.join(SPLITS)}")
    if split != "all":
        try:
            train, test = train_test_split(frame, train_days)
        except ValueError as exc:
            raise DataError(f"{source}: cannot split {train_days:g} training days: {exc}; "
                            "use --split all") from None
        frame = train if split == "train" else test
    return AceSeries.from_frame(frame, source, split)
