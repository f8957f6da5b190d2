"""Run profiles of the performance table: how much data and how fine a training."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from agcctl.data.ace import DATASET_DAYS, TRAIN_DAYS, SplitData, load_split
from agcctl.data.eras import DEFAULT_ERA

__all__ = ["PROFILES", "Profile"]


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

    def split(self, data: str | Path | None = None, train_days: float | None = None,
              era: str = DEFAULT_ERA) -> SplitData:
        """The training and test splits of a run of this profile.

        Args:
            data: Canonical ACE file, or None for the default synthetic dataset of
                :attr:`days` days.
            train_days: Days of the training split; None means :attr:`train_days`.
            era: Whose synthetic dataset, for ``data`` None (:mod:`agcctl.data.eras`).

        Returns:
            The two series.

        Raises:
            DataError: As :func:`agcctl.data.ace.load_split`.

        """
        train = self.train_days if train_days is None else train_days
        return load_split(data, train, days=self.days, era=era)


PROFILES = {
    "full": Profile("full", DATASET_DAYS, TRAIN_DAYS, None, None,
                    "the paper's split: 30 training and 15 test days, every window start"),
    "quick": Profile("quick", 6.0, 4.0, 8, 48,
                     "4 training and 2 test days, window stride 8, tuning stride 48"),
}
"""The built-in profiles by name."""
