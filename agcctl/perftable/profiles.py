"""Run profiles of the performance table and the data they run on."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from agcctl.data.synthetic import default_dataset, train_test_split
from agcctl.errors import DataError
from agcctl.inputs import AceSeries, load_ace_frame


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
               train_days: float | None = None) -> SplitData:
    """Load the data of a table run and split it into training and test parts.

    Args:
        profile: Run profile (its ``days`` sizes the default synthetic dataset).
        data: Canonical ACE file, or None for the default synthetic dataset.
        train_days: Days of the training split; None means the profile's.

    Returns:
        The two contiguous series.

    Raises:
        DataError: If the data cannot be read or split into two non-empty parts.

    """
    if data is None:
        frame, source = default_dataset(n_days=profile.days), "synthetic default"
    else:
        frame, source = load_ace_frame(data)
    days = profile.train_days if train_days is None else train_days
    try:
        train, test = train_test_split(frame, days)
    except ValueError as exc:
        raise DataError(f"{source}: cannot split {days:g} training days: {exc}") from None
    if len(train) == 0:
        raise DataError(f"{source}: the training split is empty")
    return SplitData(_series(train, source, "train"), _series(test, source, "test"))


def load_training(data: str | Path | None = None, train_days: float | None = None
                  ) -> AceSeries:
    """The series to train on: a training split, or a whole user file.

    Args:
        data: Canonical ACE file, or None for the default synthetic dataset.
        train_days: Days of the training split; None means the full profile's 30 days for
            the default data and the whole file for a user file.

    Returns:
        The contiguous training series.

    Raises:
        DataError: If the data cannot be read or split.

    """
    if data is not None and train_days is None:
        frame, source = load_ace_frame(data)
        return _series(frame, source, "all")
    return load_split(PROFILES["full"], data, train_days).train


def _series(frame: pd.DataFrame, source: str, split: str) -> AceSeries:
    return AceSeries(frame["ace_mw"].to_numpy(dtype=np.float64), frame.index[0], source, split)
