"""What the regression baseline holds that the table chose is chosen on the training split.

The test days move the test metrics (and the test data's fingerprint) and nothing else:
w_e, the tuning, both f_SoC tables, the designed K^D_p, K^D_I and w_e with their search and
the designed LQR gain stay bit for bit (docs/regression.md, "What the baseline holds").
"""

import dataclasses
import json

import numpy as np
import pytest
from conftest import synthetic_w, write_ace_csv

from agcctl.config import load_config
from agcctl.data.ace import SplitData, load_split
from agcctl.perftable.profiles import PROFILES
from agcctl.perftable.regress import OPTIONAL_ROW_KEYS, ROW_KEYS, baseline_document, compare
from agcctl.perftable.report import run_document, to_json
from agcctl.perftable.run import run_table

CHOSEN_ON_TRAINING = ("soc_weight", "tuning", "f_soc", "thin_bins", "designed",
                      "designed_f_soc", "lqr_designed_gain")
"""Row entries of the baseline that the run chose (on the training split)."""

DESCRIBED = ("size", "label", "window_ticks", "columns")
"""Row entries that name the row or its columns; ``metrics`` is the test split's."""

SIZE = "size-400mw-15min"


@pytest.fixture(scope="module")
def split(tmp_path_factory):
    """One training day and half a test day of ACE-like data."""
    path = write_ace_csv(tmp_path_factory.mktemp("data") / "ace.csv", 64_800, seed=5)
    return load_split(path, 1.0)


def baseline_of(data: SplitData) -> dict:
    """The baseline document of a one-size quick run on ``data``, as its JSON reads back."""
    run = run_table([load_config(SIZE)], data, PROFILES["quick"], grid=[10.0, 100.0],
                    design=True)
    return json.loads(to_json(baseline_document(run_document(run))))


def with_test_values(data: SplitData, values: np.ndarray) -> SplitData:
    """``data`` with the test split's values replaced (same length, same times)."""
    assert values.shape == data.test.values.shape
    return dataclasses.replace(data, test=dataclasses.replace(data.test, values=values))


def test_every_entry_of_a_row_is_either_chosen_or_described_or_the_test_metrics():
    assert sorted(ROW_KEYS + OPTIONAL_ROW_KEYS) == sorted(
        CHOSEN_ON_TRAINING + DESCRIBED + ("metrics",))


def test_the_test_days_move_the_test_metrics_and_nothing_the_table_chose(split):
    base = baseline_of(split)
    row = base["rows"][0]
    assert set(CHOSEN_ON_TRAINING) <= set(row)  # the designed entries are in the baseline
    assert row["designed"]["soc_weight"] in (10.0, 100.0)
    assert len(row["designed_f_soc"]) == len(row["f_soc"])
    assert len(row["lqr_designed_gain"]) > 0
    n = split.test.values.size
    for values in (1.5 * split.test.values, synthetic_w(n, seed=99)):
        moved = baseline_of(with_test_values(split, values))
        other = moved["rows"][0]
        for key in CHOSEN_ON_TRAINING:
            assert other[key] == row[key], key
        assert moved["data"]["train"] == base["data"]["train"]
        assert moved["data"]["test"]["fingerprint"] != base["data"]["test"]["fingerprint"]
        for column, metrics in row["metrics"].items():
            assert other["metrics"][column]["ace2_mean"] != metrics["ace2_mean"], column
        drifts = compare(base, moved)
        assert drifts and all(d.where.startswith(("data.test.", f"rows[{SIZE}].metrics."))
                              for d in drifts), [str(d) for d in drifts]
