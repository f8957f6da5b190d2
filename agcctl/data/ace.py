"""The ACE a run reads: the embedded synthetic dataset or a user file, split for training.

One home for every command's input: :func:`load_ace` (a run's series), :func:`load_split` and
:func:`load_training` (the training and test splits of the table and of ``train``),
:func:`load_real_splits` (the real-data table), :func:`load_ace_values` (the replay's, which
also reads a ``.npy`` array) and :func:`train_test_split` (the one split by days).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from agcctl.config import SPLITS
from agcctl.data.eras import DEFAULT_ERA
from agcctl.data.readers import read_signals, segment_starts
from agcctl.data.synthetic import default_dataset
from agcctl.errors import DataError
from agcctl.series import ace_series
from agcctl.timebase import STEP_S

__all__ = ["AceSeries", "DATASET_DAYS", "REAL_TESTS", "SplitData", "TRAIN_DAYS", "load_ace",
           "load_ace_frame", "load_ace_values", "load_real_splits", "load_split",
           "load_training", "synthetic_frame", "train_test_split"]

TRAIN_DAYS = 30.0
"""Default training length (days): the paper trains on 30 days and tests on 15."""

DATASET_DAYS = 45.0
"""Length of the embedded dataset (days): the paper's 30 training and 15 test days."""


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


def synthetic_frame(era: str = DEFAULT_ERA, n_days: float = DATASET_DAYS
                    ) -> tuple[pd.DataFrame, str]:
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


def train_test_split(
    frame: pd.DataFrame, train_days: float = 30
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Split a time-indexed frame into the first ``train_days`` days and the rest.

    Args:
        frame: Frame with a sorted DatetimeIndex.
        train_days: Length of the training part (days from the first timestamp).

    Returns:
        ``(train, test)``: rows before ``first + train_days`` and rows from then on.

    Raises:
        ValueError: If the index is not a sorted DatetimeIndex, or either part would be
            empty.

    """
    if not isinstance(frame.index, pd.DatetimeIndex) or not frame.index.is_monotonic_increasing:
        raise ValueError("frame must have a sorted DatetimeIndex")
    if not (math.isfinite(train_days) and train_days > 0):
        raise ValueError(f"train_days = {train_days!r}: expected a positive number")
    cut = frame.index[0] + pd.Timedelta(days=train_days)
    n_train = int(frame.index.searchsorted(cut, side="left"))
    if n_train >= len(frame):
        raise ValueError(
            f"train_days = {train_days!r} covers the whole frame "
            f"({frame.index[0]} … {frame.index[-1]}): nothing left to test on"
        )
    return frame.iloc[:n_train], frame.iloc[n_train:]


@dataclass(frozen=True)
class SplitData:
    """Training and test series of one run."""

    train: AceSeries
    test: AceSeries


def load_split(data: str | Path | None = None, train_days: float = TRAIN_DAYS, *,
               days: float = DATASET_DAYS, era: str = DEFAULT_ERA) -> SplitData:
    """Load the data of a run and split it into training and test parts.

    Args:
        data: Canonical ACE file, or None for the default synthetic dataset.
        train_days: Days of the training split.
        days: Days of the default synthetic dataset (ignored for a user file).
        era: Whose synthetic dataset, for ``data`` None (:mod:`agcctl.data.eras`).

    Returns:
        The two series: the training split contiguous, the test split contiguous or in
        several pieces where the file has gaps in time (each piece is run from the initial
        state, as the performance table does).

    Raises:
        DataError: If the data cannot be read or split into two non-empty parts, or the
            training split has a gap.

    """
    if data is None:
        frame, source = synthetic_frame(era, days)
    else:
        frame, source = load_ace_frame(data, allow_segments=True)
    try:
        train, test = train_test_split(frame, train_days)
    except ValueError as exc:
        raise DataError(f"{source}: cannot split {train_days:g} training days: {exc}") from None
    if len(train) == 0:
        raise DataError(f"{source}: the training split is empty")
    split = SplitData(AceSeries.from_frame(train, source, "train"),
                      AceSeries.from_frame(test, source, "test"))
    if split.train.breaks:
        at = train.index[split.train.breaks[0]]
        raise DataError(f"{source}: the {train_days:g} training days have a gap in time before "
                        f"{at}; training needs one contiguous series")
    return split


def load_training(data: str | Path | None = None, train_days: float | None = None,
                  era: str = DEFAULT_ERA) -> AceSeries:
    """The series to train on: a training split, or a whole user file.

    Args:
        data: Canonical ACE file, or None for the default synthetic dataset.
        train_days: Days of the training split; None means :data:`TRAIN_DAYS` for the
            default data and the whole file for a user file.
        era: Whose synthetic dataset, for ``data`` None (:mod:`agcctl.data.eras`).

    Returns:
        The contiguous training series.

    Raises:
        DataError: If the data cannot be read or split.

    """
    if data is not None and train_days is None:
        frame, source = load_ace_frame(data)
        return AceSeries.from_frame(frame, source, "all")
    return load_split(data, TRAIN_DAYS if train_days is None else train_days, era=era).train


REAL_TESTS = ("test_2016", "test_2020")
"""Test splits of the real-data table (docs/real-data.md)."""


def load_real_splits(data_dir: str | Path | None = None) -> dict[str, SplitData]:
    """The real-data table's data: train on March 2016, test on 2016 and on July 2020.

    Args:
        data_dir: Folder of the real PJM files; default
            :func:`agcctl.data.pjm_files.pjm_dir`.

    Returns:
        ``{"test_2016": …, "test_2020": …}``, both with the same training split
        (2016-03-01 … 05); ``test_2020`` has two pieces (07-16 … 17 and 07-22).

    Raises:
        DataError: If a real file is missing or invalid.

    """
    from agcctl.data.real_ace import real_data_splits  # the real files: only when asked for

    frames = real_data_splits(data_dir=data_dir)
    source = "real-RegD ACE"
    train = AceSeries.from_frame(frames["train"], source, "train")
    return {name: SplitData(train, AceSeries.from_frame(frames[name], source, name))
            for name in REAL_TESTS}


def load_ace_values(data: str | None, split: str | None, era: str | None = None
                    ) -> tuple[np.ndarray, str]:
    """An ACE series as values and a description of where it comes from (the replay's input).

    Args:
        data: A canonical data file, a ``.npy`` array (MW per tick, read with numpy only),
            or None for the embedded synthetic dataset.
        split: Part of the data (see :func:`load_ace`); not for ``.npy``.
        era: Whose embedded dataset (:mod:`agcctl.data.eras`); None: the default era.

    Returns:
        ``(values, source)``.

    Raises:
        DataError: If the file is unreadable or not a finite one-dimensional series within
            the data readers' ±1e6 MW (:func:`agcctl.series.ace_series`).

    """
    if data is not None and data.endswith(".npy"):
        if split not in (None, "all"):
            raise DataError(f"{data}: --split needs a dated data file, not a .npy array")
        try:
            values = np.load(data, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise DataError(f"{data}: cannot read: {exc}") from None
        if values.dtype.kind not in "fiu":
            raise DataError(f"{data}: expected a numeric array of ACE in MW, got dtype "
                            f"{values.dtype}")
        return ace_series(values, f"{data}: ACE", allow_empty=False), Path(data).name
    ace = load_ace(data, split) if era is None else load_ace(data, split, era=era)
    return ace.values, f"{ace.source} [{ace.split}] from {ace.start}"
