import dataclasses
import tomllib

import numpy as np
import pandas as pd
import pytest
import scipy.stats

from agcctl.data.ace import train_test_split
from agcctl.data.eras import ERA_2016
from agcctl.data.synthetic import (
    DEFAULT_START,
    DEFAULT_TOML,
    Events,
    SyntheticAceParams,
    default_dataset,
    draw_events,
    generate_ace,
    load_synthetic_params,
    nominal_std_mw,
    render_events,
)
from agcctl.errors import ConfigError

PARAMS = SyntheticAceParams()
TICKS_PER_DAY = 43_200


@pytest.fixture(scope="module")
def ace_45_days() -> np.ndarray:
    return generate_ace(PARAMS, 45, seed=11)


def only(**kwargs) -> SyntheticAceParams:
    """Default parameters with every part switched off except those given."""
    off = {"slow_std_mw": 0.0, "fast_std_mw": 0.0, "event_rate_per_day": 0.0,
           "fast_volatility_std": 0.0}
    off["daily_amplitude_mw"] = 0.0
    return dataclasses.replace(PARAMS, **{**off, **kwargs})


def test_same_seed_gives_identical_bits():
    a = generate_ace(PARAMS, 2, seed=3)
    b = generate_ace(PARAMS, 2, seed=3)
    assert a.dtype == np.float64
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, generate_ace(PARAMS, 2, seed=4))


def test_components_use_independent_streams():
    # Each part has its own random stream: switching the events off leaves the other
    # parts bit-identical, so the difference is exactly the event part on its own.
    full = generate_ace(PARAMS, 2, seed=5)
    without_events = generate_ace(dataclasses.replace(PARAMS, event_rate_per_day=0.0), 2, seed=5)
    events_only = generate_ace(only(event_rate_per_day=PARAMS.event_rate_per_day), 2, seed=5)
    assert np.any(events_only != 0.0)
    np.testing.assert_allclose(full - without_events, events_only, atol=1e-9)


def test_daily_profile():
    x = generate_ace(only(daily_amplitude_mw=30.0, daily_peak_hour=6.0), 1, seed=0)
    assert x.argmax() == 6 * 1800
    assert x.max() == pytest.approx(30.0) and x.min() == pytest.approx(-30.0)


@pytest.mark.parametrize(("n_days", "n"), [(1, 43_200), (0.5, 21_600), (45, 1_944_000)])
def test_length(n_days, n):
    assert generate_ace(PARAMS, n_days, seed=0).shape == (n,)


def test_nonpositive_length_is_rejected():
    with pytest.raises(ValueError, match="n_days"):
        generate_ace(PARAMS, 0, seed=0)


def test_heavy_tails(ace_45_days):
    assert scipy.stats.kurtosis(ace_45_days) > 0.0
    assert scipy.stats.jarque_bera(ace_45_days).pvalue < 0.001


def test_std_matches_configured_target(ace_45_days):
    target = nominal_std_mw(PARAMS)
    assert 400.0 <= target <= 500.0  # the 2020 era: ≈ 450 MW (docs/synthetic-data.md)
    assert abs(np.std(ace_45_days) / target - 1.0) < 0.3
    assert abs(np.mean(ace_45_days)) < 0.3 * target


def test_the_2016_surrogate_is_the_calmer_one():
    params = load_synthetic_params(ERA_2016.params_path)
    target = nominal_std_mw(params)
    assert 200.0 <= target <= 300.0  # ≈ 250 MW (docs/synthetic-data.md)
    assert abs(np.std(generate_ace(params, 15, seed=11)) / target - 1.0) < 0.3


@pytest.mark.parametrize(
    "part",
    [
        {"slow_std_mw": 180.0},
        {"fast_std_mw": 170.0},
        {"fast_std_mw": 170.0, "fast_volatility_std": 0.4},
    ],
)
def test_ar_parts_are_stationary_with_the_configured_std(part):
    x = generate_ace(only(**part), 45, seed=2)
    std = next(iter(part.values()))
    assert np.std(x) == pytest.approx(std, rel=0.1)
    assert np.std(x[:TICKS_PER_DAY]) == pytest.approx(std, rel=0.35)  # no start-up transient


def test_volatility_raises_kurtosis_of_the_fast_part():
    calm = generate_ace(only(fast_std_mw=100.0, fast_volatility_std=0.0), 10, seed=4)
    busy = generate_ace(only(fast_std_mw=100.0, fast_volatility_std=0.4), 10, seed=4)
    assert scipy.stats.kurtosis(busy) > scipy.stats.kurtosis(calm) + 0.5
    hourly = busy.reshape(-1, 1800).std(axis=1)
    assert hourly.max() / hourly.min() > 2.0  # calm and busy hours alternate


def test_default_dataset_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("AGCCTL_CACHE", str(tmp_path))
    first = default_dataset(n_days=1, seed=5)
    (entry,) = (tmp_path / "data").glob("*.parquet")

    def not_again(*args, **kwargs):
        raise AssertionError("generated although cached")

    monkeypatch.setattr("agcctl.data.synthetic.generate_ace", not_again)
    pd.testing.assert_frame_equal(default_dataset(n_days=1, seed=5), first, check_freq=False)
    with pytest.raises(AssertionError, match="generated although cached"):
        default_dataset(n_days=1, seed=6)  # another seed is another entry
    entry.write_bytes(b"truncated")
    monkeypatch.undo()
    monkeypatch.setenv("AGCCTL_CACHE", str(tmp_path))
    pd.testing.assert_frame_equal(default_dataset(n_days=1, seed=5), first, check_freq=False)
    assert pd.read_parquet(entry).equals(first)  # the broken entry was rebuilt


def test_fast_part_autocorrelation_matches_time_constant():
    x = generate_ace(only(fast_std_mw=100.0, fast_volatility_std=0.0), 10, seed=1)
    lag = int(PARAMS.fast_tau_s / PARAMS.dt_s)
    rho = np.corrcoef(x[:-lag], x[lag:])[0, 1]
    assert rho == pytest.approx(np.exp(-lag * PARAMS.dt_s / PARAMS.fast_tau_s), abs=0.05)


def test_events_present():
    rng = np.random.default_rng(0)
    events = draw_events(PARAMS, 45 * TICKS_PER_DAY, rng)
    expected = PARAMS.event_rate_per_day * (45 + PARAMS.event_duration_max_s / 86400)
    assert abs(events.start_s.size - expected) < 5 * np.sqrt(expected)
    assert np.all(events.duration_s >= PARAMS.event_duration_min_s)
    assert np.all(events.duration_s <= PARAMS.event_duration_max_s)
    magnitude = np.abs(events.amplitude_mw)
    assert np.all(magnitude >= PARAMS.event_amplitude_min_mw)
    assert np.all(magnitude <= PARAMS.event_amplitude_max_mw)
    assert np.any(events.amplitude_mw > 0) and np.any(events.amplitude_mw < 0)
    x = generate_ace(only(event_rate_per_day=PARAMS.event_rate_per_day), 45, seed=3)
    assert 0.02 < np.mean(x != 0.0) < 0.5
    assert np.max(np.abs(x)) >= PARAMS.event_amplitude_min_mw


def test_no_events_when_rate_is_zero():
    assert np.all(generate_ace(only(event_rate_per_day=0.0), 3, seed=1) == 0.0)


def test_event_trapezoid():
    events = Events(np.array([10.0]), np.array([30.0]), np.array([-100.0]))
    x = render_events(events, 25, dt_s=2.0, ramp_s=10.0)
    expected = np.zeros(25)
    since_start = np.arange(16) * 2.0  # ticks 5 … 20 are t = 10 … 40 s
    expected[5:21] = -100.0 * np.minimum(np.minimum(since_start, 30.0 - since_start) / 10.0, 1.0)
    np.testing.assert_allclose(x, expected)
    assert x[10] == -100.0 and x[5] == 0.0 and x[6] == -20.0


def test_event_running_at_start_and_end_is_cut():
    events = Events(np.array([-20.0, 40.0]), np.array([40.0, 40.0]), np.array([50.0, 50.0]))
    x = render_events(events, 25, dt_s=2.0, ramp_s=0.0)
    np.testing.assert_array_equal(x[:11], 50.0)
    np.testing.assert_array_equal(x[11:20], 0.0)
    np.testing.assert_array_equal(x[20:], 50.0)


def test_repo_toml_equals_dataclass_defaults():
    assert load_synthetic_params() == SyntheticAceParams()
    with DEFAULT_TOML.open("rb") as handle:
        document = tomllib.load(handle)
    keys = {f"{section}.{name}" for section, table in document.items() for name in table}
    assert keys == {f.metadata["toml"] for f in dataclasses.fields(SyntheticAceParams)}


def write(tmp_path, text: str):
    path = tmp_path / "synthetic.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[slow]\ntau_s = -5\n", "slow.tau_s = -5: expected a positive number"),
        ("[slow]\ntau = 5\n", "slow.tau: unknown key"),
        ("[noise]\nstd_mw = 5\n", "noise.std_mw: unknown key"),
        ("slow = 3\n", "slow = 3: expected a \\[slow\\] table"),
        ('[fast]\nstd_mw = "big"\n', "fast.std_mw = 'big': expected a number"),
        ("[fast]\nstd_mw = true\n", "fast.std_mw = True: expected a number"),
        ("[fast]\ndof = 2\n", "fast.dof = 2: expected a number > 2"),
        ("[fast]\nstd_mw = nan\n", "fast.std_mw = nan: expected a finite number"),
        ("[daily]\npeak_hour = 24\n", "daily.peak_hour = 24: expected a number in \\[0, 24\\)"),
        (
            "[events]\namplitude_min_mw = 600\n",
            "events.amplitude_min_mw = 600: expected at most events.amplitude_max_mw = 307.4",
        ),
        (
            "[events]\nramp_s = 400\n",
            "events.duration_min_s = 600: expected at least 2 × events.ramp_s = 800",
        ),
        ("[slow\n", "invalid TOML"),
    ],
)
def test_toml_validation(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(ConfigError, match=f"^{path}: {message}"):
        load_synthetic_params(path)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_synthetic_params(tmp_path / "absent.toml")


def test_partial_toml_keeps_other_defaults(tmp_path):
    params = load_synthetic_params(write(tmp_path, "[slow]\nstd_mw = 100\n"))
    assert params == dataclasses.replace(PARAMS, slow_std_mw=100.0)


def test_default_dataset_and_split():
    frame = default_dataset(n_days=3, seed=9)
    assert list(frame.columns) == ["ace_mw"]
    assert frame.index.name == "timestamp"
    assert isinstance(frame.index, pd.DatetimeIndex)
    assert frame.index[0] == DEFAULT_START == pd.Timestamp("2026-01-01 00:00:00")
    assert (frame.index[1] - frame.index[0]) == pd.Timedelta(seconds=2)
    assert len(frame) == 3 * TICKS_PER_DAY
    np.testing.assert_array_equal(frame["ace_mw"].to_numpy(), generate_ace(PARAMS, 3, seed=9))
    train, test = train_test_split(frame, train_days=2)
    assert len(train) == 2 * TICKS_PER_DAY and len(test) == TICKS_PER_DAY
    assert test.index[0] == DEFAULT_START + pd.Timedelta(days=2)
    assert train.index[-1] < test.index[0]


def test_default_dataset_is_45_days_split_30_15():
    train, test = train_test_split(default_dataset())
    assert len(train) == 30 * TICKS_PER_DAY and len(test) == 15 * TICKS_PER_DAY


def test_split_errors():
    frame = default_dataset(n_days=1, seed=0)
    with pytest.raises(ValueError, match="nothing left to test"):
        train_test_split(frame, train_days=1)
    with pytest.raises(ValueError, match="train_days"):
        train_test_split(frame, train_days=-1)
    with pytest.raises(ValueError, match="DatetimeIndex"):
        train_test_split(frame.reset_index(), train_days=0.5)


def test_invalid_params_rejected_directly():
    with pytest.raises(ValueError, match="slow.tau_s = 0"):
        SyntheticAceParams(slow_tau_s=0.0)
