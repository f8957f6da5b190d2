"""Run profiles of the performance table and the data they run on."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from agcctl.data.eras import DEFAULT_ERA
from agcctl.data.synthetic import train_test_split
from agcctl.errors import DataError
from agcctl.inputs import AceSeries, load_ace_frame, synthetic_frame

__all__ = ["PROFILES", "Profile", "REAL_TESTS", "SplitData", "load_real_splits", "load_split",
           "load_training"]


@dataclass(frozen=True)
class Profile:
    """How much data and how fine a training a table run uses.

    Attributes:
        name: Profile name.
        days: Days of the default synthetic dataset (ignored for a user file).
        train_days: Days of the training split; the rest is the test split.
        stride: Window-start stride of the final training; None means each config's
            ``training.stride``.
        tune_stride: Stride of the w_e tuning; None means ``training.tune_stride``.
        description: One line for the help text.

    """

    name: str
    days: float
    train_days: float
    stride: int | None
    tune_stride: int | None
    description: str


PROFILES = {
    "full": Profile("full", 45.0, 30.0, None, None,
                    "the paper's split: 30 training and 15 test days, every window start"),
    "quick": Profile("quick", 6.0, 4.0, 8, 48,
                     "4 training and 2 test days, window stride 8, tuning stride 48"),
}
"""The built-in profiles by name."""


@dataclass(frozen=True)
class SplitData:
    """Training and test series of one run."""

    train: AceSeries
    test: AceSeries


def load_split(profile: Profile, data: str | Path | None = None,
               train_days: float | None = None, era: str = DEFAULT_ERA) -> SplitData:
    """Load the data of a table run and split it into training and test parts.

    Args:
        profile: Run profile (its ``days`` sizes the default synthetic dataset).
        data: Canonical ACE file, or None for the default synthetic dataset.
        train_days: Days of the training split; None means the profile's.
        era: Whose synthetic dataset, for ``data`` None (:mod:`agcctl.data.eras`).

    Returns:
        The two series: the training split contiguous, the test split contiguous or in
        several pieces where the file has gaps in time (each piece is run from the initial
        state, see :func:`agcctl.perftable.run.test_metrics`).

    Raises:
        DataError: If the data cannot be read or split into two non-empty parts, or the
            training split has a gap.

    """
    if data is None:
        frame, source = synthetic_frame(era, profile.days)
    else:
        frame, source = load_ace_frame(data, allow_segments=True)
    days = profile.train_days if train_days is None else train_days
    try:
        train, test = train_test_split(frame, days)
    except ValueError as exc:
        raise DataError(f"{source}: cannot split {days:g} training days: {exc}") from None
    if len(train) == 0:
        raise DataError(f"{source}: the training split is empty")
    split = SplitData(AceSeries.from_frame(train, source, "train"),
                      AceSeries.from_frame(test, source, "test"))
    if split.train.breaks:
        at = train.index[split.train.breaks[0]]
        raise DataError(f"{source}: the {days:g} training days have a gap in time before "
                        f"{at}; training needs one contiguous series")
    return split


def load_training(data: str | Path | None = None, train_days: float | None = None,
                  era: str = DEFAULT_ERA) -> AceSeries:
    """The series to train on: a training split, or a whole user file.

    Args:
        data: Canonical ACE file, or None for the default synthetic dataset.
        train_days: Days of the training split; None means the full profile's 30 days for
            the default data and the whole file for a user file.
        era: Whose synthetic dataset, for ``data`` None (:mod:`agcctl.data.eras`).

    Returns:
        The contiguous training series.

    Raises:
        DataError: If the data cannot be read or split.

    """
    if data is not None and train_days is None:
        frame, source = load_ace_frame(data)
        return AceSeries.from_frame(frame, source, "all")
    return load_split(PROFILES["full"], data, train_days, era).train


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
