
import numpy as np
import pytest
from scipy.signal import lfilter

from agcctl.pjm_score import PerformanceScore, performance_score

POWER_MW = 200.0
TICKS_PER_DAY = 43200


def regd_like(n: int, seed: int = 0, tau_s: float = 30.0) -> np.ndarray:
    """Smooth, non-periodic RegD-like command within ±C_d (MW)."""
    rng = np.random.default_rng(seed)
    a = np.exp(-2.0 / tau_s)
    x = lfilter([1.0], [1.0, -a], rng.standard_normal(n))
    return 0.9 * POWER_MW * x / np.abs(x).max()


def follower(regd: np.ndarray, delay_ticks: int = 0, gain: float = 1.0) -> np.ndarray:
    """pe with pe[k + 1] = gain · regd[k − delay_ticks] (zero before the command starts)."""
    pe = np.zeros_like(regd)
    pe[1 + delay_ticks :] = gain * regd[: regd.size - 1 - delay_ticks]
    return pe


@pytest.fixture(scope="module")
def regd_day() -> np.ndarray:
    return regd_like(TICKS_PER_DAY)


def test_perfect_follower_scores_one(regd_day):
    score = performance_score(regd_day, follower(regd_day), POWER_MW)
    assert score.accuracy == pytest.approx(1.0, abs=1e-12)
    assert score.delay == 1.0
    assert score.precision == 1.0
    assert score.score == pytest.approx(1.0, abs=1e-12)
    assert np.all(score.window_shift_s == 0.0)


def test_follower_delayed_60_s(regd_day):
    score = performance_score(regd_day, follower(regd_day, delay_ticks=30), POWER_MW)
    assert score.accuracy == pytest.approx(1.0, abs=1e-9)
    assert score.delay == pytest.approx(0.8)
    assert np.all(score.window_shift_s == 60.0)
    assert score.precision < 0.9


def test_half_amplitude_follower_has_precision_one_half(regd_day):
    score = performance_score(regd_day, follower(regd_day, gain=0.5), POWER_MW)
    assert score.precision == pytest.approx(0.5)
    assert score.accuracy == pytest.approx(1.0, abs=1e-12)
    assert score.delay == 1.0
    assert score.score == pytest.approx(2.5 / 3.0)


def test_independent_noise_has_low_accuracy(regd_day):
    noise = np.random.default_rng(5).normal(0.0, 50.0, regd_day.size)
    score = performance_score(regd_day, noise, POWER_MW)
    # The Manual's shift maximizes correlation + delay score: for noise the delay score
    # decides, so the shifts stay short and the delay score is high (see docs/metrics.md).
    assert score.accuracy < 0.35
    assert score.delay > 0.85 and np.median(score.window_shift_s) <= 20.0
    assert score.score < 0.6
    # The max over 31 shifts of 30-sample correlations of independent signals is the
    # maximum of 31 noisy estimates of 0, about 0.35, not 0, at scattered shifts.
    by_correlation = performance_score(regd_day, noise, POWER_MW, shift_rule="max_correlation")
    assert 0.25 < by_correlation.accuracy < 0.5
    assert np.std(by_correlation.window_shift_s) > 60.0


def test_hand_computed_example_max_correlation_without_slope_rule():
    # The shift of the highest correlation, no slope rule (the reading of GMLC-1-4-2's
    # perf_score; the Manual's rule on the same data: tests/test_pjm_score_manual.py).
    # dt = sample = 10 s, windows of 3 samples, shifts 0 and 10 s, C_d = 1 MW.
    regd = np.array([0.0, 1.0, 2.0, 2.0, 2.0, 2.0, 5.0, 9.0])
    pe = np.array([99.0, 0.0, 0.0, 1.0, 2.0, 1.0, 1.0, 1.0])
    # s = [0,1,2 | 2,2,2 | 5], r = [0,0,1 | 2,1,1 | 1]
    # window 0: corr(δ=0) = √3/2, corr(δ=10) = 1 -> accuracy 1, delay 2/3,
    #           precision 1 − (2/3)/1 = 1/3
    # window 1: constant signal, non-constant / other-level response -> accuracy 0,
    #           δ* = 0 -> delay 1, precision 1 − (2/3)/2 = 2/3
    score = performance_score(
        regd, pe, 1.0, dt_s=10.0, sample_s=10.0, window_s=30.0, max_shift_s=10.0,
        low_std_threshold=0.0, shift_rule="max_correlation",
    )
    np.testing.assert_array_equal(score.window_slope_rule, [False, False])
    np.testing.assert_allclose(score.window_accuracy, [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(score.window_delay, [2 / 3, 1.0])
    np.testing.assert_allclose(score.window_precision, [1 / 3, 2 / 3])
    np.testing.assert_allclose(score.window_score, [2 / 3, 5 / 9])
    np.testing.assert_array_equal(score.window_shift_s, [10.0, 0.0])
    np.testing.assert_array_equal(score.window_start_tick, [0, 3])
    assert score.accuracy == pytest.approx(0.5)
    assert score.delay == pytest.approx(5 / 6)
    assert score.precision == pytest.approx(0.5)
    assert score.score == pytest.approx(11 / 18)


def test_score_does_not_depend_on_the_rating_scale():
    regd = regd_like(5000, seed=3)
    pe = follower(regd, delay_ticks=7, gain=0.8) + np.random.default_rng(1).normal(0, 5, 5000)
    a = performance_score(regd, pe, POWER_MW)
    b = performance_score(3.0 * regd, 3.0 * pe, 3.0 * POWER_MW)
    np.testing.assert_allclose(a.window_score, b.window_score, atol=1e-12)


def test_constant_windows():
    # A flat signal is scored by the slope rule: two flat series have equal slopes
    n = 1000
    level = np.full(n, 50.0)
    same = performance_score(level, level, POWER_MW)
    assert same.accuracy == 1.0 and same.precision == 1.0 and same.delay == 1.0
    assert same.window_slope_rule.all()
    other = performance_score(level, np.full(n, 20.0), POWER_MW)
    assert other.accuracy == 1.0 and other.delay == 1.0
    assert other.precision == pytest.approx(1 - 30 / 50)
    zero = performance_score(np.zeros(n), np.zeros(n), POWER_MW)
    assert zero.score == 1.0
    idle_signal = performance_score(np.zeros(n), np.full(n, 1.0), POWER_MW)
    assert idle_signal.precision == 0.0 and idle_signal.accuracy == 1.0
    # without the slope rule: the degenerate rules of docs/metrics.md
    assert performance_score(level, level, POWER_MW, low_std_threshold=0.0).accuracy == 1.0
    assert performance_score(level, np.full(n, 20.0), POWER_MW,
                             low_std_threshold=0.0).accuracy == 0.0
    assert performance_score(np.zeros(n), np.full(n, 1.0), POWER_MW,
                             low_std_threshold=0.0).accuracy == 0.0


def test_varying_signal_against_a_flat_response():
    # ρ = 0 at every shift: accuracy 0, and the coincident rule takes δ = 0 (delay 1)
    regd = regd_like(1000, seed=8)
    score = performance_score(regd, np.full(regd.size, 10.0), POWER_MW)
    assert score.accuracy == 0.0 and score.delay == 1.0
    assert not score.window_slope_rule.any()


def test_window_count_and_dropping():
    # 648,000 ticks -> 647,999 aligned pairs -> 129,600 samples at 10 s; windows need
    # 30 samples plus up to 30 samples of shift: floor((129600 − 30) / 30) = 4319.
    regd = regd_like(648_000, seed=2)
    score = performance_score(regd, follower(regd), POWER_MW)
    assert score.n_windows == 4319
    # One window needs 30 + 30 samples at 10 s: 296 aligned pairs, i.e. 297 ticks.
    assert performance_score(regd[:297], follower(regd[:297]), POWER_MW).n_windows == 1
    assert performance_score(regd[:296], follower(regd[:296]), POWER_MW).n_windows == 0


def test_too_short_record_gives_nan():
    score = performance_score(np.ones(100), np.ones(100), POWER_MW)
    assert isinstance(score, PerformanceScore)
    assert np.isnan(score.score) and score.n_windows == 0
    assert score.window_score.shape == (0,)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"pe": np.zeros(9)}, "differ in length"),
        ({"regd": np.r_[np.zeros(9), np.nan]}, "regd: non-finite value at tick 9"),
        ({"power_mw": 0.0}, "power_mw"),
        ({"sample_s": 3.0}, "sample_s / dt_s"),
        ({"window_s": 25.0}, "window_s / sample_s"),
        ({"max_shift_s": -10.0}, "max_shift_s"),
        ({"dt_s": -2.0}, "dt_s"),
        ({"low_std_threshold": -0.1}, "low_std_threshold"),
        ({"low_std_threshold": np.nan}, "low_std_threshold"),
        ({"shift_rule": "best"}, "shift_rule"),
    ],
)
def test_invalid_input_is_rejected(kwargs, message):
    args = {"regd": np.zeros(10), "pe": np.zeros(10), "power_mw": POWER_MW, **kwargs}
    with pytest.raises(ValueError, match=message):
        performance_score(args.pop("regd"), args.pop("pe"), args.pop("power_mw"), **args)
