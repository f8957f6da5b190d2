"""Where the real PJM files are, and readers for the ones :func:`read_signals` does not cover.

The files live outside the repository, in ``../shared/data/pjm`` beside it (its
``SOURCES.md`` gives their provenance); they are read, never copied.
"""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from agcctl.data.readers import read_signals
from agcctl.errors import DataError

__all__ = ["DEFAULT_PJM_DIR", "HOURLY_MILEAGE", "PJM_DIR_ENV", "REGA_2017", "REGD_2016",
           "REGD_2020", "pjm_dir", "pjm_file", "read_hourly_mileage", "read_rega", "read_regd"]

DEFAULT_PJM_DIR = Path(__file__).resolve().parents[3] / "shared" / "data" / "pjm"
"""``../shared/data/pjm`` relative to the repository root."""

PJM_DIR_ENV = "AGCCTL_PJM_DATA"
"""Environment variable that overrides :data:`DEFAULT_PJM_DIR`."""

REGD_2016 = "pjm_regd_2016-03-01_to_07_2s_bolunxu.csv.gz"
"""RegD, 7 consecutive days 2016-03-01 … 07 (pre-2017, 15-minute neutral)."""

REGD_2020 = "pjm_regd_2020-07-16_17_22_2s.csv.gz"
"""RegD, 2020-07-16, 17 and 22 (conditionally neutral)."""

REGA_2017 = "pjm_rega_2017-08-01_02_16h-24h_2s_gmlc.csv"
"""RegA, 2017-08-01 and 02, 16:00–24:00."""

HOURLY_MILEAGE = "pjm_hourly_mileage_prices_2016-03_to_2017-02_bolunxu.csv.gz"
"""Hourly RegA and RegD mileage, 2016-03 … 2017-02."""


def pjm_dir(data_dir: str | Path | None = None) -> Path:
    """The folder of the real files: ``data_dir``, else ``$AGCCTL_PJM_DATA``, else the default."""
    if data_dir is not None:
        return Path(data_dir)
    return Path(os.environ.get(PJM_DIR_ENV) or DEFAULT_PJM_DIR)


def pjm_file(name: str, data_dir: str | Path | None = None) -> Path:
    """Path of one real PJM file.

    Raises:
        DataError: If the file is not there; the message says what is expected where.

    """
    path = pjm_dir(data_dir) / name
    if not path.is_file():
        raise DataError(
            f"{path}: real PJM data file missing (expected the folder shared/data/pjm beside "
            f"the repository, or ${PJM_DIR_ENV}, holding the files of its SOURCES.md)"
        )
    return path


def read_regd(name: str, data_dir: str | Path | None = None) -> pd.Series:
    """Normalized RegD (p.u.) of a real file, on its 2-s DatetimeIndex."""
    return read_signals(pjm_file(name, data_dir)).frame["regd"]


def read_rega(name: str = REGA_2017, data_dir: str | Path | None = None) -> pd.Series:
    """Normalized RegA (p.u.) of a real file, on its 2-s DatetimeIndex."""
    return read_signals(pjm_file(name, data_dir), signal="rega").frame["rega"]


def read_hourly_mileage(data_dir: str | Path | None = None) -> pd.DataFrame:
    """PJM's hourly mileage (columns ``rega_mileage``, ``regd_mileage``) by nominal hour.

    Raises:
        DataError: If the file is missing or lacks the expected columns.

    """
    path = pjm_file(HOURLY_MILEAGE, data_dir)
    frame = pd.read_csv(path, parse_dates=["nominal_hour_start"])
    missing = {"nominal_hour_start", "rega_mileage", "regd_mileage"} - set(frame.columns)
    if missing:
        raise DataError(f"{path}: missing column(s) {', '.join(sorted(missing))}")
    return frame.set_index("nominal_hour_start")[["rega_mileage", "regd_mileage"]]
