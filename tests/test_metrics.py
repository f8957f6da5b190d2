import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from agcctl.metrics import (
    ace2_mean,
    ace_p99_abs,
    ace_rms,
    compute_metrics,
    e2_mean,
    equivalent_full_cycles,
    share_at_soc_limits,
    throughput_mwh,
)
from agcctl.pjm_score import performance_score

BES = {"energy_mwh": 50.0, "power_mw": 200.0, "soc_min_mwh": 0.0, "soc_max_mwh": 50.0}
METRIC_KEYS = {
    "ace2_mean",
    "e2_mean",
    "ace_rms",
    "ace_p99_abs",
    "throughput_mwh",
    "equivalent_full_cycles",
    "share_at_soc_limits",
    "pjm_score",
    "pjm_accuracy",
    "pjm_delay",
    "pjm_precision",
}


def small_run() -> dict[str, np.ndarray]:
    return {
        "w": np.array([1.0, 2.0, 3.0, 4.0]),
        "p_ace": np.array([3.0, -4.0, 0.0, 1.0]),
        "regd": np.array([-3.0, 4.0, 0.0, 0.0]),
        "pe": np.array([0.0, -180.0, 180.0, 0.0]),
        "soc": np.array([25.0, 0.0, 50.0, 35.0]),
    }


def long_run(n: int = 20_000) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    regd = np.clip(np.cumsum(rng.normal(0, 3, n)), -200, 200)
    pe = np.r_[0.0, regd[:-1]]
    return {
        "p_ace": rng.normal(0, 150, n),
        "regd": regd,
        "pe": pe,
        "soc": np.clip(25 + np.cumsum(rng.normal(0, 0.05, n)), 0, 50),
    }


def test_hand_computed_values():
    m = compute_metrics(small_run(), **BES)
    assert set(m) == METRIC_KEYS
    assert m["ace2_mean"] == pytest.approx((9 + 16 + 0 + 1) / 4)
    assert m["ace_rms"] == pytest.approx(np.sqrt(6.5))
    assert m["ace_p99_abs"] == pytest.approx(3.0 + 0.97 * 1.0)  # |P_ace| sorted 0,1,3,4
    assert m["e2_mean"] == pytest.approx((0 + 625 + 625 + 100) / 4)
    assert m["throughput_mwh"] == pytest.approx(360.0 * 2.0 / 3600.0)
    assert m["equivalent_full_cycles"] == pytest.approx(0.2 / 100.0)
    assert m["share_at_soc_limits"] == pytest.approx(0.5)
    assert np.isnan(m["pjm_score"])  # far shorter than one scoring window


def test_dataframe_input_equals_mapping_input():
    run = long_run()
    from_map = compute_metrics(run, **BES)
    from_frame = compute_metrics(pd.DataFrame(run), **BES)
    assert from_map == from_frame


def test_pjm_fields_come_from_performance_score():
    run = long_run()
    m = compute_metrics(run, **BES)
    score = performance_score(run["regd"], run["pe"], BES["power_mw"])
    assert m["pjm_score"] == score.score
    assert m["pjm_accuracy"] == score.accuracy
    assert m["pjm_delay"] == score.delay
    assert m["pjm_precision"] == score.precision
    assert m["pjm_score"] > 0.9  # the response is the command one tick later


def test_dt_changes_throughput():
    run = small_run()
    assert compute_metrics(run, **BES, dt_s=1.0)["throughput_mwh"] == pytest.approx(0.1)


def test_tick_that_does_not_divide_the_pjm_sample_is_rejected():
    with pytest.raises(ValueError, match="sample_s / dt_s"):
        compute_metrics(small_run(), **BES, dt_s=4.0)


def test_share_at_limits_uses_relative_tolerance():
    # tolerance 1e-9 · E = 5e-8 MWh
    soc = np.array([1e-8, 6e-8, 50.0 - 4e-8, 25.0])
    assert share_at_soc_limits(soc, 50.0, 0.0, 50.0) == pytest.approx(0.5)
    assert share_at_soc_limits(np.array([5.0, 45.0]), 50.0, 5.0, 45.0) == 1.0


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda r: r.pop("soc"), "missing series: soc"),
        (lambda r: r.update(pe=np.zeros(3)), "differ in length"),
        (lambda r: r.update(p_ace=np.array([1.0, np.nan, 0.0, 0.0])), "'p_ace'.*tick 1"),
        (lambda r: r.update(regd=np.zeros((2, 2))), "one-dimensional"),
        (lambda r: [r.update({k: np.zeros(0)}) for k in list(r)], "empty"),
    ],
)
def test_invalid_series_are_rejected(change, message):
    run = small_run()
    change(run)
    with pytest.raises(ValueError, match=message):
        compute_metrics(run, **BES)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"energy_mwh": 0.0}, "energy_mwh"),
        ({"power_mw": -1.0}, "power_mw"),
        ({"power_mw": float("nan")}, "power_mw"),
        ({"dt_s": 0.0}, "dt_s"),
        ({"soc_min_mwh": 50.0}, "soc_min_mwh < soc_max_mwh"),
    ],
)
def test_invalid_ratings_are_rejected(override, message):
    with pytest.raises(ValueError, match=message):
        compute_metrics(small_run(), **{**BES, **override})


finite = st.floats(-1e4, 1e4, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(arrays(np.float64, st.integers(1, 200), elements=finite))
def test_metric_identities(x):
    assert ace_rms(x) ** 2 == pytest.approx(ace2_mean(x), rel=1e-9, abs=1e-9)
    assert 0.0 <= ace_p99_abs(x) <= np.max(np.abs(x))
    assert throughput_mwh(x) == throughput_mwh(-x) >= 0.0
    assert equivalent_full_cycles(x, 10.0) == pytest.approx(throughput_mwh(x) / 20.0)
    soc = np.clip(x, 0.0, 100.0)
    assert 0.0 <= share_at_soc_limits(soc, 100.0, 0.0, 100.0) <= 1.0
    assert e2_mean(soc, 100.0) <= 2500.0 + 1e-9
