"""Calibration by era: the 2016 (pre-2017 law) and 2020 (post-2017 law) real RegD records."""

import dataclasses
import math
import subprocess
import sys

import pytest
from tests_support import real_pjm_dir

from agcctl.config import Config, PjmConfig
from agcctl.data import calibration as cal
from agcctl.data import eras, pjm_files
from agcctl.data.synthetic import DEFAULT_TOML, load_synthetic_params

SYNTHETIC_2020 = eras.ERA_2020.params_path
"""The surrogate fitted to the 2020 era (docs/synthetic-data.md, 'Post-2017 surrogate')."""

CLAIMED_2020 = ("regd_mileage", "regd_mileage_std", "regd_std", "regd_kurtosis", "regd_at_limit",
                "regd_acf_10s", "regd_acf_30s", "regd_acf_60s", "regd_psd_0")
"""Statistics docs/synthetic-data.md reports as within 15 % of the real 2020 RegD days."""


def test_bad_era_is_one_line_and_exit_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "agcctl", "data", "calibrate", "--era", "2018",
                        "--no-fit", "--figures", str(tmp_path / "fig")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "--era" in lines[0] and "'2018'" in lines[0], lines[0]
    assert not (tmp_path / "fig").exists()


def test_eras_run_their_law_on_the_given_loop():
    assert eras.ERA_2016.loop_config().pjm == eras.PRE_2017_PJM
    assert eras.ERA_2020.loop_config().pjm == PjmConfig()  # the project's default law
    assert eras.ERAS[eras.DEFAULT_ERA] is eras.ERA_2020  # the default data's era is its law's
    assert DEFAULT_TOML == eras.ERA_2020.params_path
    varied = Config(agc=dataclasses.replace(Config().agc, ki_per_min=24.0))
    loop = eras.ERA_2016.loop_config(varied)
    assert loop.agc.ki_per_min == 24.0 and not loop.pjm.conditional


def test_era_statistics_omit_what_has_no_real_counterpart():
    assert set(cal.ERA_STATISTICS) == set(eras.ERAS)
    for era in eras.ERAS.values():
        keys = {s.key for s in cal.ERA_STATISTICS[era.name]}
        omitted = {key for key, _ in era.omitted}
        assert not keys & omitted
        assert keys | omitted == {s.key for s in cal.era_statistics("x")}
    assert {"regd_mileage_march", "rega_mileage_march"} <= {k for k, _ in eras.ERA_2020.omitted}
    with pytest.raises(ValueError, match="unknown statistic"):
        cal.era_statistics("x", ["nothing"])


@pytest.fixture(scope="module")
def real_2020() -> cal.RealRecord:
    return cal.real_record(real_pjm_dir(), era=eras.ERA_2020)


@pytest.mark.real_data
def test_the_2020_record_loads_with_finite_statistics(real_2020):
    assert real_2020.era is eras.ERA_2020
    assert len(real_2020.regd) == 3 and all(d.size == 43_200 for d in real_2020.regd)
    assert set(real_2020.stats) == {s.key for s in cal.ERA_STATISTICS["2020"]}
    assert all(math.isfinite(v) for v in real_2020.stats.values()), real_2020.stats
    # SOURCES.md: hourly mileage about 24-28, 5,110 / 6,347 / 5,250 samples exactly at +-1
    assert 24.0 <= real_2020.stats["regd_mileage"] <= 28.0
    assert real_2020.stats["regd_at_limit"] >= (5_110 + 6_347 + 5_250) / 129_600
    assert pjm_files.REGD_2020 == eras.ERA_2020.regd_file


def claimed_errors(params_toml, real: cal.RealRecord) -> dict[str, float]:
    """Relative errors of :data:`CLAIMED_2020` on the 2020 report's record (14 days, seed 2)."""
    check = cal.surrogate_record(load_synthetic_params(params_toml), 14, seed=2,
                                 cfg=eras.ERA_2020.loop_config())
    return {k: cal.relative_error(check.stats[k], real.stats[k]) for k in CLAIMED_2020}


@pytest.mark.real_data
def test_the_default_surrogate_matches_the_real_regd_of_its_era(real_2020):
    # the default dataset (data/synthetic-2020.toml, the dataclass defaults) against the real
    # days of its era: a surrogate whose RegD drifts from their std, clipping, mileage,
    # kurtosis or correlation fails here
    assert eras.ERAS[eras.DEFAULT_ERA] is real_2020.era
    errors = claimed_errors(DEFAULT_TOML, real_2020)
    assert all(abs(e) <= cal.WITHIN for e in errors.values()), errors


@pytest.mark.real_data
def test_the_2016_surrogate_fails_the_2020_check(real_2020):
    # the check has teeth: the 2016 values under the post-2017 law give half the RegD std
    errors = claimed_errors(eras.ERA_2016.params_path, real_2020)
    assert errors["regd_std"] < -0.4 and errors["regd_at_limit"] < -0.9, errors


@pytest.mark.real_data
def test_the_2020_report_lists_the_omitted_statistics(real_2020):
    check = cal.surrogate_record(load_synthetic_params(SYNTHETIC_2020), 1, seed=2,
                                 cfg=eras.ERA_2020.loop_config())
    text = cal.format_report(real_2020.stats, check.stats, eras.ERA_2020)
    assert "2-s days 2020-07-16/17/22" in text and "March 2016" not in text
    for key, why in eras.ERA_2020.omitted:
        assert f"not compared (era 2020): {key}: {why}" in text
