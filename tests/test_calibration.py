"""Surrogate calibration against the real PJM files: statistics, fit, report, figures."""

import dataclasses
import shutil

import numpy as np
import pytest
from tests_support import real_pjm_dir

from agcctl.data import calibration as cal
from agcctl.data.eras import ERA_2016
from agcctl.data.signal_stats import (
    autocorrelation,
    band_powers,
    hourly_mileage,
    normality_tests,
    power_spectrum,
)
from agcctl.data.synthetic import (
    DEFAULT_TOML,
    SyntheticAceParams,
    default_dataset,
    load_synthetic_params,
)

CLAIMED = ("regd_mileage", "regd_mileage_march", "regd_std", "regd_at_limit", "regd_acf_10s",
           "regd_acf_30s", "regd_acf_60s", "regd_acf_120s", "regd_psd_0", "regd_psd_1",
           "rega_std")
"""Statistics that docs/synthetic-data.md reports as within 15 % of the real 2016 value."""

SURROGATE_2016 = load_synthetic_params(ERA_2016.params_path)
"""The surrogate of the 2016 era, which this file's tests check against the March 2016 week."""


@pytest.fixture(scope="module")
def real() -> cal.RealRecord:
    return cal.real_record(real_pjm_dir(), era=ERA_2016)


@pytest.mark.real_data
def test_real_statistics_match_the_documented_provenance(real):
    # SOURCES.md: RegD day-average hourly mileage 14.1-15.8 in 2016-03-01..07; the 2-s
    # mileage agrees with PJM's hourly file; RegA of 2017-08 has std-like spread ~0.5
    assert 14.1 <= real.stats["regd_mileage"] <= 15.8
    assert real.stats["regd_mileage_march"] == pytest.approx(real.stats["regd_mileage"], rel=0.1)
    assert len(real.regd) == 7 and all(d.size == 43_200 for d in real.regd)
    assert len(real.rega) == 2 and all(d.size == 14_400 for d in real.rega)
    assert set(real.stats) == {s.key for s in cal.ERA_STATISTICS["2016"]}


@pytest.mark.real_data
def test_committed_parameters_reproduce_the_report(real):
    check = cal.surrogate_record(SURROGATE_2016, 14, seed=2, cfg=ERA_2016.loop_config())
    errors = {k: cal.relative_error(check.stats[k], real.stats[k]) for k in CLAIMED}
    assert all(abs(e) <= cal.WITHIN for e in errors.values()), errors


def test_surrogate_ace_is_not_normal():
    tests = normality_tests(default_dataset()["ace_mw"].to_numpy())
    assert tests["jarque_bera_p"] < 0.001 and tests["lilliefors_p"] < 0.001


def test_normality_tests_accept_gaussian_noise():
    x = np.random.default_rng(5).standard_normal(200_000)
    tests = normality_tests(x)
    assert tests["jarque_bera_p"] > 0.001 and tests["lilliefors_p"] > 0.001


@pytest.mark.real_data
def test_fit_lowers_the_objective(real):
    start = dataclasses.replace(SURROGATE_2016, fast_std_mw=1.5 * SURROGATE_2016.fast_std_mw)
    fit = cal.calibrate(real.stats, start, n_days=1, seed=3, max_evaluations=12, era=ERA_2016)
    assert fit.objective < fit.start_objective
    assert fit.evaluations >= 12
    for name in set(dataclasses.asdict(start)) - set(cal.FITTED):
        assert getattr(fit.params, name) == getattr(start, name)


@pytest.mark.real_data
def test_fit_needs_positive_start(real):
    with pytest.raises(Exception, match="fast_volatility_std = 0.0: calibration starts"):
        cal.calibrate(real.stats, SyntheticAceParams(fast_volatility_std=0.0), 1, 1, 2,
                      era=ERA_2016)


@pytest.mark.real_data
def test_report_and_figures(real, tmp_path):
    check = cal.surrogate_record(SURROGATE_2016, 1, seed=2, cfg=ERA_2016.loop_config())
    text = cal.format_report(real.stats, check.stats, ERA_2016)
    statistics = cal.ERA_STATISTICS["2016"]
    for s in statistics:
        assert s.label in text
    assert text.splitlines()[-1].startswith(f"{len(statistics) - text.count(' NO ')} of ")
    paths = cal.save_figures(real, check, tmp_path / "fig")
    assert sorted(p.name for p in paths) == ["autocorrelation.png", "histogram.png", "psd.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in paths)


def test_update_params_toml_keeps_comments(tmp_path):
    path = tmp_path / "synthetic.toml"
    shutil.copy(DEFAULT_TOML, path)
    params = dataclasses.replace(load_synthetic_params(), slow_std_mw=123.25, fast_dof=5.5)
    cal.update_params_toml(path, params)
    assert load_synthetic_params(path) == params
    assert path.read_text().count("#") == DEFAULT_TOML.read_text().count("#")


def test_mileage_acf_and_bands_on_known_signals():
    ramp = np.arange(3600) * 0.001  # one hour at 1 tick/s: mileage 0.001·3599
    assert hourly_mileage([ramp], 3600) == pytest.approx([3.599])
    x = np.random.default_rng(0).standard_normal(50_000)
    acf = autocorrelation([x], [0, 1, 5])
    assert acf[0] == pytest.approx(1.0) and abs(acf[1]) < 0.02 and abs(acf[2]) < 0.02
    f, p = power_spectrum([x], dt_s=2.0)
    # white noise of variance 1 spreads evenly over 0..0.25 Hz: power ∝ band width
    bands = band_powers(f, p)
    widths = np.array([1 / s - 1 / lg for lg, s in ((8192, 600), (600, 120), (120, 30), (30, 4))])
    np.testing.assert_allclose(bands, widths / 0.25, rtol=0.2)
